//! What several end-to-end tests share: a child killed with the test, and the demo's readiness.
#![allow(dead_code)]

use std::path::Path;
use std::time::{Duration, Instant};

/// A child process killed (and reaped) when the test ends, however it ends.
pub struct Kill(pub std::process::Child);

impl Drop for Kill {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The demo's `OUT/ready.json` (its pid, the supervisors' admin APIs, the fleet map's address)
/// once it is written; panics with `log()` if the demo exits first or `within` passes.
pub fn demo_ready(
    out: &Path,
    demo: &mut std::process::Child,
    within: Duration,
    log: impl Fn() -> String,
) -> serde_json::Value {
    let file = out.join("ready.json");
    let t = Instant::now();
    loop {
        if let Some(v) = std::fs::read(&file)
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok())
        {
            return v;
        }
        if let Ok(Some(status)) = demo.try_wait() {
            panic!("the demo exited ({status}) before it was ready:\n{}", log());
        }
        assert!(
            t.elapsed() < within,
            "no {} within {within:?}:\n{}",
            file.display(),
            log()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The child's stderr, read on a thread of its own so the child never blocks on a full pipe,
/// line by line into the returned channel.
pub fn stderr_lines(child: &mut std::process::Child) -> std::sync::mpsc::Receiver<String> {
    use std::io::{BufRead, BufReader};
    let stderr = child.stderr.take().expect("the child's stderr is piped");
    let (tx, rx) = std::sync::mpsc::channel::<String>();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    rx
}

/// The `laei` binary this test build made, run from the repository (where fleet.toml is).
pub fn laei() -> std::process::Command {
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_laei"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

/// Starts `cmd` and reads its `READY {json}` line.
pub fn start(cmd: &mut std::process::Command) -> (Kill, serde_json::Value) {
    use std::io::{BufRead, BufReader};
    let mut child = cmd
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("spawn");
    let stdout = child.stdout.take().expect("stdout");
    let mut lines = BufReader::new(stdout).lines();
    let ready = loop {
        let line = lines.next().expect("a READY line").expect("read");
        if let Some(json) = line.strip_prefix("READY ") {
            break serde_json::from_str(json).expect("READY json");
        }
    };
    (Kill(child), ready)
}

/// The broadcast medium: every datagram goes to every other address that has sent one.
pub fn relay() -> std::net::SocketAddr {
    let sock = std::net::UdpSocket::bind("127.0.0.1:0").expect("relay");
    let addr = sock.local_addr().expect("addr");
    std::thread::spawn(move || {
        let mut peers: Vec<std::net::SocketAddr> = Vec::new();
        let mut buf = [0u8; 2048];
        while let Ok((n, from)) = sock.recv_from(&mut buf) {
            if !peers.contains(&from) {
                peers.push(from);
            }
            for p in peers.iter().filter(|p| **p != from) {
                let _ = sock.send_to(&buf[..n], p);
            }
        }
    });
    addr
}

/// Vehicle `id` as the mock's control socket reports it.
pub fn mock_vehicle(control: &str, id: u64) -> serde_json::Value {
    use std::io::{BufRead, BufReader, Write};
    let mut s = std::net::TcpStream::connect(control).expect("mock control");
    s.write_all(b"{\"cmd\":\"status\"}\n").expect("write");
    let mut line = String::new();
    BufReader::new(s).read_line(&mut line).expect("read");
    let v: serde_json::Value = serde_json::from_str(&line).expect("status json");
    v["vehicles"]
        .as_array()
        .and_then(|a| a.iter().find(|x| x["id"] == id).cloned())
        .expect("vehicle")
}

/// `laei fleet --admin ADMIN ARGS`.
pub fn fleet_at(admin: &str, args: &[&str]) -> std::process::Output {
    laei()
        .args(["fleet", "--admin", admin])
        .args(args)
        .output()
        .expect("laei fleet")
}

/// Standard output and error of `o`, for assertions.
pub fn text(o: &std::process::Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// One UAV's world over real processes: `laei mock-px4` (every vehicle of fleet.toml), a primary
/// `laei mothership` and UAV 1's `laei bridge` without `--auto-launch`, on a relay. Everything is
/// killed when it is dropped.
pub struct OneUav {
    _dir: tempfile::TempDir,
    _mock: Kill,
    _primary: Kill,
    _bridge: Kill,
    /// The mock's control socket and the mothership's admin API.
    pub control: String,
    pub admin: String,
}

impl OneUav {
    pub fn start() -> Self {
        let dir = tempfile::tempdir().expect("tmp");
        let relay = relay().to_string();
        let (mock, ready) = start(laei().args([
            "mock-px4",
            "--fleet",
            "fleet.toml",
            "--listen-base",
            "0",
            "--remote-base",
            "0",
            "--control",
            "127.0.0.1:0",
        ]));
        let control = ready["control"].as_str().expect("control").to_string();
        let px4 = ready["vehicles"][0]["listen"]
            .as_str()
            .expect("listen")
            .to_string();
        let (primary, ms) = start(
            laei()
                .args(["mothership", "--fleet", "fleet.toml", "--role", "primary"])
                .args(["--bind", "127.0.0.1:0", "--admin", "127.0.0.1:0"])
                .args(["--endpoint", &relay])
                .arg("--journal")
                .arg(dir.path().join("primary.journal.json")),
        );
        let admin = ms["admin"].as_str().expect("admin").to_string();
        let bridge = Kill(
            laei()
                .args(["bridge", "--fleet", "fleet.toml", "--uav", "1"])
                .args(["--px4", &format!("udpout:{px4}")])
                .args(["--swarm-bind", "127.0.0.1:0", "--swarm-endpoint", &relay])
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::null())
                .spawn()
                .expect("bridge"),
        );
        Self {
            _dir: dir,
            _mock: mock,
            _primary: primary,
            _bridge: bridge,
            control,
            admin,
        }
    }
}
