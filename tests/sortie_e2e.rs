//! Sortie after sortie over real processes (issue 29): `laei mock-px4`, a primary `laei
//! mothership` and one `laei bridge`, nothing restarted. Each `laei fleet launch` flies a sortie
//! to a landing; once landed and disarmed the bridge is ready again, though PX4 is left in
//! OFFBOARD on the ground (where it refuses to arm without an offboard signal: the launch's
//! priming stream is that signal), and the next launch flies again.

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

/// UAV 1 as the mothership reports it.
fn uav1(admin: &str) -> Option<serde_json::Value> {
    let o = fleet(admin, &["--json", "status"]);
    if !o.status.success() {
        return None;
    }
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).ok()?;
    v["uavs"]
        .as_array()
        .and_then(|a| a.iter().find(|u| u["id"] == 1).cloned())
}

fn wait_for(what: &str, within: Duration, mut f: impl FnMut() -> bool) {
    let t = Instant::now();
    while !f() {
        assert!(t.elapsed() < within, "{what}: not within {within:?}");
        std::thread::sleep(Duration::from_millis(300));
    }
}

#[test]
fn three_sorties_in_a_row_without_restarting_anything() {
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
    for sortie in 1..=3 {
        // Ready on the ground, PX4's checks passing or deferred to the launch's stream.
        wait_for(
            &format!("ready for sortie {sortie}"),
            Duration::from_secs(40),
            || {
                uav1(&admin)
                    .is_some_and(|u| u["phase"] == "ready" && u["checks"]["px4_prearm"] != "no-go")
            },
        );
        let launched = fleet(&admin, &["launch", "1", "--force"]);
        assert!(
            launched.status.success(),
            "sortie {sortie}: {}",
            text(&launched)
        );
        wait_for(
            &format!("sortie {sortie} airborne"),
            Duration::from_secs(30),
            || mock_vehicle(&control, 1)["armed"] == true,
        );
        wait_for(
            &format!("sortie {sortie} in the mission"),
            Duration::from_secs(30),
            || uav1(&admin).is_some_and(|u| u["phase"] == "mission"),
        );
        wait_for(
            &format!("sortie {sortie} landed and disarmed"),
            Duration::from_secs(90),
            || {
                let v = mock_vehicle(&control, 1);
                v["armed"] == false
                    && uav1(&admin).is_some_and(|u| u["phase"] == "landed" || u["phase"] == "ready")
            },
        );
    }
    let v = mock_vehicle(&control, 1);
    assert_eq!(v["armed"], false, "{v}");
}
