//! The fleet map over real loopback sockets (port 0): the page, the arena, the event stream
//! (format, rate, supervisor events, the token, CORS) and the server limits a stream lives under.

use laei_config::Fleet;
use laei_mothership::daemon::{MothershipOptions, MothershipSummary, run};
use laei_mothership::supervisor::{Role, SupervisorConfig};
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tokio::time::Instant;

fn fleet() -> Fleet {
    Fleet::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../fleet.toml"
    )))
    .expect("fleet.toml")
}

/// A daemon on loopback ports; stop it with the sender.
struct Daemon {
    addr: String,
    stop: tokio::sync::oneshot::Sender<()>,
    task: tokio::task::JoinHandle<Result<MothershipSummary, laei_mothership::daemon::DaemonError>>,
    _dir: tempfile::TempDir,
}

fn start(token: Option<&str>) -> Daemon {
    let dir = tempfile::tempdir().expect("tmp");
    let admin = std::net::TcpListener::bind("127.0.0.1:0").expect("admin");
    let addr = admin.local_addr().expect("addr").to_string();
    let opts = MothershipOptions {
        config: SupervisorConfig::from_fleet(&fleet(), Role::Primary),
        swarm: std::net::UdpSocket::bind("127.0.0.1:0").expect("swarm"),
        endpoints: vec![],
        key: None,
        journal: dir.path().join("journal.json"),
        admin: Some(admin),
        admin_token: token.map(str::to_string),
        events_log: None,
    };
    let (stop, rx) = tokio::sync::oneshot::channel::<()>();
    let task = tokio::spawn(run(opts, async {
        let _ = rx.await;
    }));
    Daemon {
        addr,
        stop,
        task,
        _dir: dir,
    }
}

impl Daemon {
    async fn stop(self) {
        let _ = self.stop.send(());
        self.task.await.expect("join").expect("run");
    }
}

/// A whole answer: status, headers (lower-case names) and body.
async fn http(
    addr: &str,
    method: &str,
    path: &str,
    body: &str,
    extra: &[(&str, &str)],
) -> (u16, Vec<(String, String)>, String) {
    let mut s = connect(addr).await;
    let extra: String = extra.iter().map(|(k, v)| format!("{k}: {v}\r\n")).collect();
    let req = format!(
        "{method} {path} HTTP/1.1\r\nHost: x\r\n{extra}Content-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    );
    s.write_all(req.as_bytes()).await.expect("write");
    let mut out = Vec::new();
    tokio::time::timeout(Duration::from_secs(10), s.read_to_end(&mut out))
        .await
        .expect("answered in time")
        .expect("read");
    let text = String::from_utf8_lossy(&out).to_string();
    let (head, body) = text.split_once("\r\n\r\n").expect("http");
    let (code, headers) = parse_head(head);
    (code, headers, body.to_string())
}

fn parse_head(head: &str) -> (u16, Vec<(String, String)>) {
    let mut lines = head.lines();
    let code = lines
        .next()
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|c| c.parse().ok())
        .expect("status");
    let headers = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(k, v)| (k.trim().to_ascii_lowercase(), v.trim().to_string()))
        .collect();
    (code, headers)
}

fn header<'a>(h: &'a [(String, String)], name: &str) -> Option<&'a str> {
    h.iter().find(|(k, _)| k == name).map(|(_, v)| v.as_str())
}

/// Connects (the listener is bound before `run` starts, so it accepts at once).
async fn connect(addr: &str) -> TcpStream {
    TcpStream::connect(addr).await.expect("connect")
}

/// A server-sent-events reader over a raw socket (chunked body decoded).
struct Sse {
    sock: TcpStream,
    raw: Vec<u8>,
    text: String,
    code: u16,
    headers: Vec<(String, String)>,
}

impl Sse {
    async fn open(addr: &str, path: &str, extra: &[(&str, &str)]) -> Sse {
        let mut sock = connect(addr).await;
        let extra: String = extra.iter().map(|(k, v)| format!("{k}: {v}\r\n")).collect();
        let req =
            format!("GET {path} HTTP/1.1\r\nHost: x\r\nAccept: text/event-stream\r\n{extra}\r\n");
        sock.write_all(req.as_bytes()).await.expect("write");
        let mut raw = Vec::new();
        let deadline = Instant::now() + Duration::from_secs(5);
        let head_end = loop {
            if let Some(i) = raw.windows(4).position(|w| w == b"\r\n\r\n") {
                break i;
            }
            let mut buf = [0u8; 4096];
            let n = tokio::time::timeout_at(deadline, sock.read(&mut buf))
                .await
                .expect("head in time")
                .expect("read");
            assert!(n > 0, "closed before the head");
            raw.extend_from_slice(&buf[..n]);
        };
        let head = String::from_utf8_lossy(&raw[..head_end]).to_string();
        let (code, headers) = parse_head(&head);
        let raw = raw[head_end + 4..].to_vec();
        Sse {
            sock,
            raw,
            text: String::new(),
            code,
            headers,
        }
    }

    /// Moves every complete chunk from `raw` to `text`.
    fn dechunk(&mut self) {
        loop {
            let Some(eol) = self.raw.windows(2).position(|w| w == b"\r\n") else {
                return;
            };
            let size = usize::from_str_radix(
                String::from_utf8_lossy(&self.raw[..eol])
                    .split(';')
                    .next()
                    .unwrap_or("")
                    .trim(),
                16,
            )
            .expect("chunk size");
            if self.raw.len() < eol + 2 + size + 2 {
                return;
            }
            let data = &self.raw[eol + 2..eol + 2 + size];
            self.text.push_str(&String::from_utf8_lossy(data));
            self.raw.drain(..eol + 2 + size + 2);
        }
    }

    /// The next event (`event` name, `data`, whole text), or `None` at the deadline or the end.
    async fn next(&mut self, deadline: Instant) -> Option<(String, String, String)> {
        loop {
            self.dechunk();
            if let Some(end) = self.text.find("\n\n") {
                let block: String = self.text.drain(..end + 2).collect();
                let field = |name: &str| {
                    block
                        .lines()
                        .filter_map(|l| l.strip_prefix(name))
                        .map(|v| v.strip_prefix(' ').unwrap_or(v).to_string())
                        .collect::<Vec<_>>()
                        .join("\n")
                };
                let (event, data) = (field("event:"), field("data:"));
                if event.is_empty() && data.is_empty() {
                    continue; // a comment
                }
                return Some((event, data, block));
            }
            let mut buf = [0u8; 8192];
            match tokio::time::timeout_at(deadline, self.sock.read(&mut buf)).await {
                Ok(Ok(n)) if n > 0 => self.raw.extend_from_slice(&buf[..n]),
                _ => return None,
            }
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_page_is_served_whole_and_refers_to_no_other_host() {
    let d = start(None);
    let (code, h, body) = http(&d.addr, "GET", "/", "", &[]).await;
    assert_eq!(code, 200);
    assert!(header(&h, "content-type").is_some_and(|c| c.starts_with("text/html")));
    assert!(body.contains(r#"id="fleet-map""#), "the map's root element");
    assert!(body.contains(r#"id="act-hold""#) && body.contains(r#"id="term""#));
    assert!(
        !body.contains("http://") && !body.contains("https://"),
        "no reference to another host"
    );
    assert!(!body.contains("<script src") && !body.contains("@import"));
    let csp = header(&h, "content-security-policy").expect("csp");
    assert!(csp.contains("default-src 'none'"), "{csp}");
    d.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_arena_is_the_fleet_files_bounds_obstacles_and_goals() {
    let d = start(None);
    let f = fleet();
    let (code, _, body) = http(&d.addr, "GET", "/map/arena", "", &[]).await;
    assert_eq!(code, 200, "{body}");
    let a: laei_mothership::map::Arena = serde_json::from_str(&body).expect("arena json");
    assert_eq!(a.bounds, f.mission.bounds);
    assert_eq!(a.obstacles, f.obstacles);
    assert!(!a.obstacles.is_empty());
    assert_eq!(a.uavs, vec![1, 2, 3, 4, 5]);
    assert_eq!(a.goals.len(), 5);
    assert_eq!(a.goals[2].uav, 3);
    assert_eq!(a.goals[2].pos, f.uavs[2].goal);
    assert_eq!(a.scale_m, f.transform.scale_m);
    assert_eq!(a.heading_deg, f.transform.heading_deg);
    assert_eq!(a.role, Role::Primary);
    d.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_stream_sends_status_at_5_hz_or_more_and_supervisor_events_as_they_happen() {
    let d = start(None);
    let mut sse = Sse::open(&d.addr, "/events", &[]).await;
    assert_eq!(sse.code, 200);
    assert!(
        header(&sse.headers, "content-type").is_some_and(|c| c.starts_with("text/event-stream"))
    );
    let started = Instant::now();
    let deadline = started + Duration::from_millis(1500);
    let mut statuses = 0;
    let mut retry = false;
    while let Some((event, data, block)) = sse.next(deadline).await {
        retry |= block.lines().any(|l| l.starts_with("retry:"));
        if event == "status" {
            let s: laei_mothership::status::FleetStatus =
                serde_json::from_str(&data).expect("status json");
            assert_eq!(s.uavs.len(), 5);
            assert!(s.active);
            statuses += 1;
        }
    }
    assert!(statuses >= 5, "{statuses} status events in 1.5 s");
    assert!(retry, "retry: tells the browser to reconnect");
    // A supervisor event arrives as it happens.
    let (code, _, body) = http(&d.addr, "POST", "/fail", r#"{"uav": 2}"#, &[]).await;
    assert_eq!(code, 200, "{body}");
    let deadline = Instant::now() + Duration::from_secs(3);
    let mut failed = None;
    while let Some((event, data, _)) = sse.next(deadline).await {
        if event == "supervisor" {
            let e: serde_json::Value = serde_json::from_str(&data).expect("event json");
            if e["event"] == "uav_failed" {
                failed = Some(e);
                break;
            }
        }
    }
    let e = failed.expect("uav_failed on the stream");
    assert_eq!(e["id"], 2, "{e}");
    assert!(
        e["t"].as_f64().is_some() && e["unix_s"].as_f64().is_some(),
        "{e}"
    );
    // A stream opened later starts with the recent events.
    let mut late = Sse::open(&d.addr, "/events", &[]).await;
    let deadline = Instant::now() + Duration::from_secs(3);
    let mut replayed = false;
    while let Some((event, data, _)) = late.next(deadline).await {
        if event == "supervisor" && data.contains("uav_failed") {
            replayed = true;
            break;
        }
    }
    assert!(replayed, "the recent events are replayed to a new stream");
    drop((sse, late));
    d.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn with_a_token_the_stream_and_the_arena_need_it_as_a_header_or_a_query() {
    let d = start(Some("s3cr+t/x"));
    // The page itself has no secret: it asks for the token.
    assert_eq!(http(&d.addr, "GET", "/", "", &[]).await.0, 200);
    for path in ["/events", "/map/arena", "/status"] {
        let no = Sse::open(&d.addr, path, &[]).await;
        assert_eq!(no.code, 401, "{path} without the token");
        let wrong = Sse::open(&d.addr, &format!("{path}?token=s3cr"), &[]).await;
        assert_eq!(wrong.code, 401, "{path} with a wrong token");
        let ok = Sse::open(&d.addr, &format!("{path}?x=1&token=s3cr%2Bt%2Fx"), &[]).await;
        assert_eq!(ok.code, 200, "{path} with ?token=");
        let bearer = Sse::open(&d.addr, path, &[("Authorization", "Bearer s3cr+t/x")]).await;
        assert_eq!(bearer.code, 200, "{path} with the bearer header");
    }
    let mut sse = Sse::open(&d.addr, "/events?token=s3cr%2Bt%2Fx", &[]).await;
    let first = sse.next(Instant::now() + Duration::from_secs(2)).await;
    assert_eq!(first.map(|e| e.0).as_deref(), Some("status"));
    // Actions take the header only.
    let (code, _, _) = http(
        &d.addr,
        "POST",
        "/command?token=s3cr%2Bt%2Fx",
        r#"{"command": "hold"}"#,
        &[],
    )
    .await;
    assert_eq!(code, 401, "no token in the query of a POST");
    drop(sse);
    d.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_peer_page_may_read_status_and_events_but_no_foreign_site_can() {
    let d = start(None);
    let origin = "http://127.0.0.1:8751";
    let (code, h, _) = http(&d.addr, "GET", "/status", "", &[("Origin", origin)]).await;
    assert_eq!(code, 200);
    assert_eq!(header(&h, "access-control-allow-origin"), Some(origin));
    let sse = Sse::open(&d.addr, "/events", &[("Origin", origin)]).await;
    assert_eq!(
        header(&sse.headers, "access-control-allow-origin"),
        Some(origin)
    );
    drop(sse);
    let (_, h, _) = http(
        &d.addr,
        "GET",
        "/status",
        "",
        &[("Origin", "http://evil.example")],
    )
    .await;
    assert_eq!(header(&h, "access-control-allow-origin"), None);
    // Only those two GET endpoints.
    let (_, h, _) = http(&d.addr, "GET", "/map/arena", "", &[("Origin", origin)]).await;
    assert_eq!(header(&h, "access-control-allow-origin"), None);
    let (_, h, _) = http(
        &d.addr,
        "POST",
        "/command",
        r#"{"command": "hold"}"#,
        &[("Origin", origin)],
    )
    .await;
    assert_eq!(header(&h, "access-control-allow-origin"), None);
    d.stop().await;
    // With a token any origin may ask (and must send it); its refusal is readable too.
    let d = start(Some("tok"));
    let (code, h, _) = http(
        &d.addr,
        "GET",
        "/status",
        "",
        &[("Origin", "http://10.0.0.6:8751")],
    )
    .await;
    assert_eq!(code, 401);
    assert_eq!(
        header(&h, "access-control-allow-origin"),
        Some("http://10.0.0.6:8751")
    );
    d.stop().await;
}
