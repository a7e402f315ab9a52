//! The launch gate over real processes and sockets: `laei mock-px4`, a primary `laei mothership`,
//! one `laei bridge` started without `--auto-launch`, and the operator's console. The bridge stays
//! on the ground, reporting its checklist, until `laei fleet launch` launches it; a launch that the
//! checklist blocks is refused, naming the check, and `--force` overrides only what an operator may.

use std::io::{BufRead, BufReader, Write};
use std::net::{SocketAddr, TcpStream, UdpSocket};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

fn laei() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_laei"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

/// Kills the process when the test ends, passing or panicking.
struct Kill(Child);

impl Drop for Kill {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `cmd` and reads its `READY {json}` line.
fn start(cmd: &mut Command) -> (Kill, serde_json::Value) {
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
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
fn relay() -> SocketAddr {
    let sock = UdpSocket::bind("127.0.0.1:0").expect("relay");
    let addr = sock.local_addr().expect("addr");
    std::thread::spawn(move || {
        let mut peers: Vec<SocketAddr> = Vec::new();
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

fn mock_vehicle(control: &str, id: u64) -> serde_json::Value {
    let mut s = TcpStream::connect(control).expect("mock control");
    s.write_all(b"{\"cmd\":\"status\"}\n").expect("write");
    let mut line = String::new();
    BufReader::new(s).read_line(&mut line).expect("read");
    let v: serde_json::Value = serde_json::from_str(&line).expect("status json");
    v["vehicles"]
        .as_array()
        .and_then(|a| a.iter().find(|x| x["id"] == id).cloned())
        .expect("vehicle")
}

fn fleet(admin: &str, args: &[&str]) -> Output {
    laei()
        .args(["fleet", "--admin", admin])
        .args(args)
        .output()
        .expect("laei fleet")
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[test]
fn a_bridge_without_auto_launch_stays_on_the_ground_until_the_console_launches_it() {
    let dir = tempfile::tempdir().expect("tmp");
    let relay = relay().to_string();
    let (_mock, ready) = start(laei().args([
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
    let (_primary, ms) = start(
        laei()
            .args(["mothership", "--fleet", "fleet.toml", "--role", "primary"])
            .args(["--bind", "127.0.0.1:0", "--admin", "127.0.0.1:0"])
            .args(["--endpoint", &relay])
            .arg("--journal")
            .arg(dir.path().join("primary.journal.json")),
    );
    let admin = ms["admin"].as_str().expect("admin").to_string();
    let _bridge = Kill(
        laei()
            .args(["bridge", "--fleet", "fleet.toml", "--uav", "1"])
            .args(["--px4", &format!("udpout:{px4}")])
            .args(["--swarm-bind", "127.0.0.1:0", "--swarm-endpoint", &relay])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("bridge"),
    );

    // Ready on the ground: PX4 ready, the supervisor heard; only the absent neighbours no-go.
    let start_t = Instant::now();
    let status = loop {
        let o = fleet(&admin, &["--json", "status"]);
        if o.status.success() {
            let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
            let u = v["uavs"]
                .as_array()
                .and_then(|a| a.iter().find(|u| u["id"] == 1).cloned());
            if let Some(u) = u
                && u["phase"] == "ready"
                && u["checks"]["px4_prearm"] == "go"
                && u["checks"]["supervisor"] == "go"
            {
                break u;
            }
        }
        assert!(
            start_t.elapsed() < Duration::from_secs(30),
            "the bridge never reported ready"
        );
        std::thread::sleep(Duration::from_millis(300));
    };
    assert_eq!(status["checks"]["neighbors"], "no-go", "{status}");
    assert_eq!(status["checks"]["fleet_match"], "go", "{status}");
    assert_eq!(status["go"], false, "{status}");
    assert_eq!(status["px4_mode"], "AUTO.LOITER", "{status}");
    // Ten seconds on the ground: nothing armed it.
    std::thread::sleep(Duration::from_secs(10));
    let v = mock_vehicle(&control, 1);
    assert_eq!(v["armed"], false, "{v}");
    let table = text(&fleet(&admin, &["status"]));
    assert!(table.contains("no-go: neighbors"), "{table}");

    // A launch the checklist blocks is refused by the mothership, naming the check.
    let refused = fleet(&admin, &["launch", "1"]);
    assert!(!refused.status.success(), "{}", text(&refused));
    assert!(text(&refused).contains("neighbors"), "{}", text(&refused));
    assert_eq!(mock_vehicle(&control, 1)["armed"], false);

    // Forced past the neighbours (an operator's call): the UAV's own answer, then it arms.
    let forced = fleet(&admin, &["launch", "1", "--force"]);
    assert!(forced.status.success(), "{}", text(&forced));
    assert!(
        text(&forced).contains("UAV 1: launched"),
        "{}",
        text(&forced)
    );
    let t = Instant::now();
    while mock_vehicle(&control, 1)["armed"] != true {
        assert!(
            t.elapsed() < Duration::from_secs(20),
            "not armed after the launch"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
}
