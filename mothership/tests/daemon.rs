//! The daemon shell over real loopback sockets (port 0): the admin API with and without a
//! token, request validation, the journal on disk and a damaged journal.

use laei_config::Fleet;
use laei_mothership::daemon::{DaemonError, MothershipOptions, run};
use laei_mothership::supervisor::{Role, SupervisorConfig};
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};

fn fleet() -> Fleet {
    Fleet::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../fleet.toml"
    )))
    .expect("fleet.toml")
}

fn options(dir: &std::path::Path, token: Option<&str>) -> (MothershipOptions, String) {
    let admin = std::net::TcpListener::bind("127.0.0.1:0").expect("admin");
    let addr = admin.local_addr().expect("addr").to_string();
    let opts = MothershipOptions {
        config: SupervisorConfig::from_fleet(&fleet(), Role::Primary),
        swarm: std::net::UdpSocket::bind("127.0.0.1:0").expect("swarm"),
        endpoints: vec![],
        key: None,
        journal: dir.join("journal.json"),
        admin: Some(admin),
        admin_token: token.map(str::to_string),
        events_log: Some(dir.join("events.jsonl")),
    };
    (opts, addr)
}

/// One request through the console's own client (`laei-fleet`): status code and JSON answer.
async fn http(
    addr: &str,
    method: &str,
    path: &str,
    body: &str,
    token: Option<&str>,
) -> (u16, serde_json::Value) {
    laei_fleet::Client::new(addr.to_string(), token.map(str::to_string))
        .request(method, path, body)
        .await
        .expect("an answer")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn admin_api_answers_checks_requests_and_journals_them() {
    let dir = tempfile::tempdir().expect("tmp");
    let (opts, addr) = options(dir.path(), None);
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let task = tokio::spawn(run(opts, async {
        let _ = stop_rx.await;
    }));
    tokio::time::sleep(Duration::from_millis(200)).await;
    let (code, status) = http(&addr, "GET", "/status", "", None).await;
    assert_eq!(code, 200, "{status}");
    assert_eq!(status["active"], true);
    assert_eq!(status["uavs"].as_array().map(Vec::len), Some(5));
    let (code, e) = http(
        &addr,
        "POST",
        "/assign",
        r#"{"uav": 3, "x": 9.0, "y": 0.0}"#,
        None,
    )
    .await;
    assert_eq!(code, 400);
    assert!(
        e["error"].as_str().expect("error").contains("geofence"),
        "{e}"
    );
    let (code, e) = http(&addr, "POST", "/assign", r#"{"uav": 3, "x": 1.0}"#, None).await;
    assert_eq!(code, 400, "missing field: {e}");
    let (code, e) = http(&addr, "POST", "/params", r#"{"eta": {"v_max": 42}}"#, None).await;
    assert_eq!(code, 400);
    assert!(e["error"].as_str().expect("error").contains("v_max"), "{e}");
    let (code, e) = http(&addr, "POST", "/command", r#"{"command": "dance"}"#, None).await;
    assert_eq!(code, 400, "{e}");
    let (code, ok) = http(
        &addr,
        "POST",
        "/assign",
        r#"{"uav": 3, "x": 1.0, "y": 0.25}"#,
        None,
    )
    .await;
    assert_eq!(code, 200, "{ok}");
    let epoch = ok["epoch"].as_u64().expect("epoch");
    // Journalled before it was sent.
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("journal.json")).expect("journal"))
            .expect("json");
    assert_eq!(j["epoch"].as_u64(), Some(epoch));
    assert_eq!(j["goals"]["3"]["pos"], serde_json::json!([1.0, 0.25]));
    // Marked failed by the operator: the event is in the events file as it happens (a SIGKILL
    // would not lose it), before the daemon stops.
    let (code, ok) = http(&addr, "POST", "/fail", r#"{"uav": 2}"#, None).await;
    assert_eq!(code, 200, "{ok}");
    let mut line = None;
    for _ in 0..50 {
        line = std::fs::read_to_string(dir.path().join("events.jsonl"))
            .unwrap_or_default()
            .lines()
            .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
            .find(|e| e["event"] == "uav_failed");
        if line.is_some() {
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let e = line.expect("uav_failed in events.jsonl");
    assert_eq!(e["id"], 2, "{e}");
    assert!(e["unix_s"].as_f64().is_some(), "{e}");
    let _ = stop_tx.send(());
    let summary = task.await.expect("join").expect("run");
    assert!(summary.journal_writes >= 2);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn with_a_token_the_admin_api_refuses_requests_without_it() {
    let dir = tempfile::tempdir().expect("tmp");
    let (opts, addr) = options(dir.path(), Some("s3cret"));
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let task = tokio::spawn(run(opts, async {
        let _ = stop_rx.await;
    }));
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert_eq!(http(&addr, "GET", "/status", "", None).await.0, 401);
    assert_eq!(
        http(&addr, "GET", "/status", "", Some("wrong")).await.0,
        401
    );
    assert_eq!(
        http(&addr, "GET", "/status", "", Some("s3cret")).await.0,
        200
    );
    let _ = stop_tx.send(());
    task.await.expect("join").expect("run");
}

#[tokio::test]
async fn an_admin_api_off_loopback_needs_a_token() {
    let dir = tempfile::tempdir().expect("tmp");
    let (mut opts, _) = options(dir.path(), None);
    opts.admin = Some(std::net::TcpListener::bind("0.0.0.0:0").expect("bind"));
    let err = run(opts, async {}).await.expect_err("refused");
    assert!(matches!(err, DaemonError::AdminNeedsToken(_)), "{err}");
}

#[tokio::test]
async fn a_damaged_journal_is_a_clear_start_up_error() {
    let dir = tempfile::tempdir().expect("tmp");
    std::fs::write(
        dir.path().join("journal.json"),
        b"{\"format\": \"laei-journal/1\", \"term\": 3, \"ep",
    )
    .expect("write");
    let (opts, _) = options(dir.path(), None);
    let err = run(opts, async {}).await.expect_err("refused");
    let text = err.to_string();
    assert!(
        text.contains("journal.json") && text.contains("damaged"),
        "{text}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn slow_clients_that_never_finish_their_headers_cannot_starve_the_admin_api() {
    use laei_mothership::admin::{AdminReply, router};
    use laei_mothership::admin_serve::{ServeLimits, serve};
    let (tx, mut rx) = tokio::sync::mpsc::channel(8);
    tokio::spawn(async move {
        while let Some((_, reply)) = rx.recv().await {
            let reply: tokio::sync::oneshot::Sender<AdminReply> = reply;
            let _ = reply.send(AdminReply::Ok(serde_json::json!({ "ok": true })));
        }
    });
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let addr = listener.local_addr().expect("addr").to_string();
    let limits = ServeLimits {
        max_connections: 4,
        header_timeout: Duration::from_millis(300),
        connection_timeout: Duration::from_secs(2),
        ..ServeLimits::default()
    };
    tokio::spawn(serve(listener, router(tx, None), limits));
    // Ten clients that start a request and never finish its head (no token needed to do it).
    let mut slow = Vec::new();
    for _ in 0..10 {
        let mut s = tokio::net::TcpStream::connect(&addr)
            .await
            .expect("connect");
        s.write_all(b"GET /status HTTP/1.1\r\nHost: x\r\nX-Slow: ")
            .await
            .expect("write");
        slow.push(s);
    }
    // A real request is still answered: the slow ones lose their slots at the header deadline.
    let started = std::time::Instant::now();
    let (code, body) = tokio::time::timeout(
        Duration::from_secs(5),
        http(&addr, "GET", "/status", "", None),
    )
    .await
    .expect("answered");
    assert_eq!(code, 200, "{body}");
    assert!(started.elapsed() < Duration::from_secs(5));
    // And every slow client was cut off, not left holding a file handle.
    for mut s in slow {
        let mut buf = [0u8; 256];
        let n = tokio::time::timeout(Duration::from_secs(3), s.read(&mut buf))
            .await
            .expect("closed by the server")
            .unwrap_or(0);
        let text = String::from_utf8_lossy(&buf[..n]);
        assert!(n == 0 || text.starts_with("HTTP/1.1 408"), "{text}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn guidance_that_cannot_be_journalled_is_not_sent_and_the_client_is_told() {
    use laei_proto::dialect::MavMessage;
    let dir = tempfile::tempdir().expect("tmp");
    let (mut opts, addr) = options(dir.path(), None);
    let sink = tokio::net::UdpSocket::bind("127.0.0.1:0")
        .await
        .expect("sink");
    opts.endpoints = vec![sink.local_addr().expect("addr")];
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let task = tokio::spawn(run(opts, async {
        let _ = stop_rx.await;
    }));
    tokio::time::sleep(Duration::from_millis(200)).await;
    // The journal's next write fails: its temporary file's name is taken by a directory.
    let blocker = dir.path().join("journal.tmp");
    std::fs::create_dir(&blocker).expect("block the journal");
    let (code, e) = http(
        &addr,
        "POST",
        "/assign",
        r#"{"uav": 3, "x": 1.0, "y": 0.25}"#,
        None,
    )
    .await;
    assert_eq!(code, 503, "{e}");
    assert!(
        e["error"].as_str().expect("error").contains("journal"),
        "{e}"
    );
    let mut codec = laei_proto::Codec::new(9, 9, None);
    let new_goal = |m: &MavMessage| {
        matches!(m, MavMessage::LAEI_GOAL_ASSIGNMENT(a)
            if a.target_uav == 3 && (a.goal_y - 0.25).abs() < 1e-6)
    };
    let mut buf = vec![0u8; 2048];
    let until = tokio::time::Instant::now() + Duration::from_millis(1500);
    while let Ok(Ok(n)) = tokio::time::timeout_at(until, sink.recv(&mut buf)).await {
        for f in codec.decode(&buf[..n], 0).into_iter().flatten() {
            assert!(!new_goal(&f.msg), "an unjournalled assignment was sent");
        }
    }
    // The journal heals: the assignment is journalled, then sent.
    std::fs::remove_dir(&blocker).expect("unblock");
    let until = tokio::time::Instant::now() + Duration::from_secs(10);
    let mut sent = false;
    while !sent {
        let Ok(Ok(n)) = tokio::time::timeout_at(until, sink.recv(&mut buf)).await else {
            break;
        };
        sent = codec
            .decode(&buf[..n], 0)
            .into_iter()
            .flatten()
            .any(|f| new_goal(&f.msg));
    }
    assert!(
        sent,
        "the assignment was never sent after the journal healed"
    );
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("journal.json")).expect("journal"))
            .expect("json");
    assert_eq!(j["goals"]["3"]["pos"], serde_json::json!([1.0, 0.25]));
    let _ = stop_tx.send(());
    task.await.expect("join").expect("run");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restarted_mothership_refuses_a_capture_taken_before_the_restart() {
    use laei_proto::dialect::*;
    use laei_proto::{Codec, SigningKey, signing_timestamp_now};
    let dir = tempfile::tempdir().expect("tmp");
    let key = SigningKey::from_bytes([7; 32]);
    let state = MavMessage::LAEI_UAV_STATE(LAEI_UAV_STATE_DATA {
        uav_id: 1,
        phase: LaeiPhase::LAEI_PHASE_READY,
        ..Default::default()
    });
    // A bridge's signed frame, captured by an attacker on its way to the mothership.
    let captured = Codec::new(1, 191, Some(key.clone())).encode(&state, signing_timestamp_now());
    let mut refused = Vec::new();
    for _run in 0..2 {
        let (mut opts, _) = options(dir.path(), None);
        opts.key = Some(key.clone());
        opts.admin = None;
        let to = opts.swarm.local_addr().expect("addr");
        let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
        let task = tokio::spawn(run(opts, async {
            let _ = stop_rx.await;
        }));
        tokio::time::sleep(Duration::from_millis(200)).await;
        let tx = tokio::net::UdpSocket::bind("127.0.0.1:0")
            .await
            .expect("tx");
        tx.send_to(&captured, to).await.expect("send");
        tokio::time::sleep(Duration::from_millis(300)).await;
        let _ = stop_tx.send(());
        let summary = task.await.expect("join").expect("run");
        refused.push(summary.swarm_rejected.get("replayed").copied().unwrap_or(0));
    }
    // First run: the frame is new. After the restart it is a replay (before: accepted again,
    // being within the new-stream window).
    assert_eq!(refused, vec![0, 1]);
    assert!(dir.path().join("journal.streams").exists());
}
