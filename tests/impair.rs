//! `laei impair`: the UDP impairment proxy as a process. Latency is added both ways, a cut drops
//! everything inside its window, and bad parameters are named.

use std::io::{BufRead, BufReader};
use std::net::UdpSocket;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn laei() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_laei"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

#[test]
fn the_proxy_delays_both_ways_and_a_cut_drops_its_window() {
    let echo = UdpSocket::bind("127.0.0.1:0").expect("bind");
    let echo_addr = echo.local_addr().expect("addr");
    std::thread::spawn(move || {
        let mut buf = [0u8; 256];
        while let Ok((n, from)) = echo.recv_from(&mut buf) {
            let _ = echo.send_to(&buf[..n], from);
        }
    });
    let mut proxy = laei()
        .args(["impair", "--listen", "127.0.0.1:0", "--forward"])
        .arg(echo_addr.to_string())
        .args(["--latency-ms", "40", "--cut-at", "1.0", "--cut-for", "1.0"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn");
    let mut out = BufReader::new(proxy.stdout.take().expect("stdout"));
    let mut line = String::new();
    out.read_line(&mut line).expect("READY");
    let started = Instant::now();
    let ready: serde_json::Value =
        serde_json::from_str(line.trim().strip_prefix("READY ").expect("READY")).expect("json");
    let listen = ready["listen"].as_str().expect("listen").to_string();
    let client = UdpSocket::bind("127.0.0.1:0").expect("bind");
    client
        .set_read_timeout(Some(Duration::from_millis(400)))
        .expect("timeout");
    let mut buf = [0u8; 256];
    // Before the cut: each round trip takes at least 2 × 40 ms.
    for k in 0..5u8 {
        let t = Instant::now();
        client.send_to(&[k], &listen).expect("send");
        let (n, _) = client.recv_from(&mut buf).expect("echo through the proxy");
        assert_eq!(&buf[..n], &[k]);
        assert!(
            t.elapsed() >= Duration::from_millis(80),
            "{:?}",
            t.elapsed()
        );
    }
    // Inside the cut window (1.0 .. 2.0 s after start): nothing comes back.
    while started.elapsed() < Duration::from_millis(1200) {
        std::thread::sleep(Duration::from_millis(20));
    }
    client.send_to(&[9], &listen).expect("send");
    assert!(client.recv_from(&mut buf).is_err(), "cut");
    // After it: through again.
    while started.elapsed() < Duration::from_millis(2300) {
        std::thread::sleep(Duration::from_millis(20));
    }
    client.send_to(&[7], &listen).expect("send");
    let (n, _) = client.recv_from(&mut buf).expect("after the cut");
    assert_eq!(&buf[..n], &[7]);
    let _ = Command::new("kill").arg(proxy.id().to_string()).status();
    let mut rest = String::new();
    let _ = std::io::Read::read_to_string(&mut out, &mut rest);
    let _ = proxy.wait();
    let stats: serde_json::Value = serde_json::from_str(rest.trim()).expect("counters");
    assert_eq!(stats["up"]["cut"], 1, "{stats}");
    assert_eq!(stats["up"]["delivered"], 6, "{stats}");
}

#[test]
fn bad_impairment_parameters_are_named() {
    for (args, needle) in [
        (&["--loss", "1.5"][..], "--loss = 1.5"),
        (&["--latency-ms=-3"][..], "--latency-ms"),
    ] {
        let out = laei()
            .args([
                "impair",
                "--listen",
                "127.0.0.1:0",
                "--forward",
                "127.0.0.1:9",
            ])
            .args(args)
            .output()
            .expect("run");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success());
        assert!(err.contains(needle), "{err}");
    }
    let out = laei()
        .args(["demo", "--swarm-loss", "2"])
        .output()
        .expect("run");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("--swarm-loss = 2"),
        "{err}"
    );
}
