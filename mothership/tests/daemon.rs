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
    };
    (opts, addr)
}

async fn http(
    addr: &str,
    method: &str,
    path: &str,
    body: &str,
    token: Option<&str>,
) -> (u16, serde_json::Value) {
    let mut s = tokio::net::TcpStream::connect(addr).await.expect("connect");
    let auth = token
        .map(|t| format!("Authorization: Bearer {t}\r\n"))
        .unwrap_or_default();
    let req = format!(
        "{method} {path} HTTP/1.1\r\nHost: x\r\n{auth}Content-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    );
    s.write_all(req.as_bytes()).await.expect("write");
    let mut out = Vec::new();
    s.read_to_end(&mut out).await.expect("read");
    let text = String::from_utf8_lossy(&out).to_string();
    let (head, body) = text.split_once("\r\n\r\n").expect("http");
    let code = head
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .expect("status");
    (
        code,
        serde_json::from_str(body.trim()).unwrap_or(serde_json::Value::Null),
    )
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
