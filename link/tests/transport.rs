//! The tokio transports over real loopback sockets (port 0 everywhere) and a pseudo-terminal pair.

use laei_link::transport::AutopilotId;
use laei_link::{ConnectionSpec, Encoder, Link, LinkStats, MavMessage};
use mavlink::dialects::common::*;
use std::time::Duration;

fn hb() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        mavlink_version: 3,
        ..Default::default()
    })
}

async fn recv(link: &mut Link) -> laei_link::Received {
    tokio::time::timeout(Duration::from_secs(5), link.recv())
        .await
        .expect("frame within 5 s")
        .expect("link open")
}

#[tokio::test]
async fn udpin_answers_whoever_sent_last() {
    let server = Link::open(&ConnectionSpec::parse("udpin:127.0.0.1:0").expect("spec"))
        .await
        .expect("bind");
    let port = server.local_addr().expect("addr").port();
    let mut server = server;
    let mut client =
        Link::open(&ConnectionSpec::parse(&format!("udpout:127.0.0.1:{port}")).expect("spec"))
            .await
            .expect("open");
    let mut enc = Encoder::new(1, 191);
    client.send(enc.encode(&hb()));
    let f = recv(&mut server).await;
    assert_eq!(f.header.system_id, 1);
    // The server now knows where to answer.
    server.send(Encoder::new(1, 1).encode(&hb()));
    let back = recv(&mut client).await;
    assert_eq!(back.header.component_id, 1);
    // A second client takes over the conversation (PX4 answers the latest sender too).
    let mut other =
        Link::open(&ConnectionSpec::parse(&format!("udpout:127.0.0.1:{port}")).expect("spec"))
            .await
            .expect("open");
    other.send(Encoder::new(2, 191).encode(&hb()));
    assert_eq!(recv(&mut server).await.header.system_id, 2);
    server.send(Encoder::new(1, 1).encode(&hb()));
    assert_eq!(recv(&mut other).await.header.component_id, 1);
}

#[tokio::test]
async fn garbage_datagrams_are_counted_and_the_link_keeps_working() {
    let mut server = Link::open(&ConnectionSpec::parse("udpin:127.0.0.1:0").expect("spec"))
        .await
        .expect("bind");
    let addr = server.local_addr().expect("addr");
    let raw = tokio::net::UdpSocket::bind("127.0.0.1:0")
        .await
        .expect("bind");
    raw.send_to(&[1, 2, 3, 4, 5], addr).await.expect("send");
    raw.send_to(&[0xFD, 9, 0, 0], addr).await.expect("send");
    raw.send_to(&Encoder::new(3, 1).encode(&hb()), addr)
        .await
        .expect("send");
    assert_eq!(recv(&mut server).await.header.system_id, 3);
    assert_eq!(LinkStats::get(&server.stats().garbage_bytes), 5);
    assert_eq!(LinkStats::get(&server.stats().bad_frames), 1);
}

#[tokio::test]
async fn tcp_link_recovers_after_the_peer_goes_away() {
    let mut server = Link::open(&ConnectionSpec::parse("tcpin:127.0.0.1:0").expect("spec"))
        .await
        .expect("listen");
    let port = server.local_addr().expect("addr").port();
    let spec = ConnectionSpec::parse(&format!("tcpout:127.0.0.1:{port}")).expect("spec");
    for round in 0..2u8 {
        let client = Link::open(&spec).await.expect("connect");
        // The connection is made in the background; resend until the server hears us.
        let mut heard = None;
        for _ in 0..50 {
            client.send(Encoder::new(10 + round, 191).encode(&hb()));
            if let Ok(Some(f)) =
                tokio::time::timeout(Duration::from_millis(100), server.recv()).await
            {
                heard = Some(f);
                break;
            }
        }
        assert_eq!(
            heard.expect("server hears the client").header.system_id,
            u32::from(10 + round)
        );
        drop(client); // the peer goes away; the server accepts the next one without a restart
    }
}

#[tokio::test]
async fn serial_link_over_a_pty_pair() {
    if std::process::Command::new("socat")
        .arg("-V")
        .output()
        .is_err()
    {
        panic!("socat is needed for the serial test (./scripts/test.sh installs it)");
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let mut socat = std::process::Command::new("socat")
        .arg(format!("pty,raw,echo=0,link={}", a.display()))
        .arg(format!("pty,raw,echo=0,link={}", b.display()))
        .spawn()
        .expect("socat");
    for _ in 0..100 {
        if a.exists() && b.exists() {
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let mut left = Link::open(
        &ConnectionSpec::parse(&format!("serial:{}:921600", a.display())).expect("spec"),
    )
    .await
    .expect("open a");
    let right = Link::open(
        &ConnectionSpec::parse(&format!("serial:{}:921600", b.display())).expect("spec"),
    )
    .await
    .expect("open b");
    let mut enc = Encoder::new(5, 191);
    for _ in 0..3 {
        right.send(enc.encode(&hb()));
    }
    for seq in 0..3u8 {
        assert_eq!(recv(&mut left).await.header.sequence, seq);
    }
    let _ = socat.kill();
    let _ = socat.wait();
}

#[tokio::test]
async fn opening_a_missing_serial_device_is_a_clear_error() {
    let err = Link::open(&ConnectionSpec::parse("serial:/dev/does-not-exist:57600").expect("spec"))
        .await
        .expect_err("no device");
    assert!(err.to_string().contains("/dev/does-not-exist"), "{err}");
}

#[tokio::test]
async fn a_paced_udp_link_reads_only_when_paced_and_then_reads_everything_queued() {
    let mut server = Link::open_paced(&ConnectionSpec::parse("udpin:127.0.0.1:0").expect("spec"))
        .await
        .expect("bind");
    let addr = server.local_addr().expect("addr");
    let raw = tokio::net::UdpSocket::bind("127.0.0.1:0")
        .await
        .expect("bind");
    for sys in 1..=3u8 {
        raw.send_to(&Encoder::new(sys, 1).encode(&hb()), addr)
            .await
            .expect("send");
    }
    raw.send_to(&[1, 2, 3], addr).await.expect("send garbage");
    // Loopback datagrams are in the socket's buffer once sent; the link task has run its turns.
    for _ in 0..10 {
        tokio::task::yield_now().await;
    }
    assert!(server.try_recv().is_none(), "read before it was paced");
    server.pace();
    let got: Vec<u32> = [
        recv(&mut server).await,
        recv(&mut server).await,
        recv(&mut server).await,
    ]
    .iter()
    .map(|f| f.header.system_id)
    .collect();
    assert_eq!(got, vec![1, 2, 3], "in order, all of them, in one pace");
    assert_eq!(LinkStats::get(&server.stats().garbage_bytes), 3);
    // It learned the sender and answers it without being paced.
    server.send(Encoder::new(9, 1).encode(&hb()));
    let mut back = [0u8; 280];
    let (n, _) = tokio::time::timeout(Duration::from_secs(5), raw.recv_from(&mut back))
        .await
        .expect("answer within 5 s")
        .expect("recv");
    assert!(n > 0);
    assert_eq!(LinkStats::get(&server.stats().frames_out), 1);
}

/// A `udpout` link's socket is connected to its peer: the kernel drops datagrams from anyone
/// else, so another process on the network cannot pose as the autopilot.
#[tokio::test]
async fn a_paced_udpout_link_hears_only_its_peer() {
    let px4 = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
    let spec = format!("udpout:{}", px4.local_addr().expect("addr"));
    let mut link = Link::open_paced(&ConnectionSpec::parse(&spec).expect("spec"))
        .await
        .expect("open");
    link.send(Encoder::new(191, 191).encode(&hb()));
    let mut buf = [0u8; 280];
    let (_, bridge) = px4
        .recv_from(&mut buf)
        .expect("the link's frame reaches its peer");
    let intruder = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
    intruder
        .send_to(&Encoder::new(66, 1).encode(&hb()), bridge)
        .expect("send");
    intruder.send_to(&[0xfd, 1, 2, 3], bridge).expect("send");
    px4.send_to(&Encoder::new(1, 1).encode(&hb()), bridge)
        .expect("send");
    link.pace();
    let got: Vec<u32> = std::iter::from_fn(|| link.try_recv())
        .map(|f| f.header.system_id)
        .collect();
    assert_eq!(got, vec![1], "only the peer's frame");
    assert_eq!(LinkStats::get(&link.stats().garbage_bytes), 0);
    assert_eq!(LinkStats::get(&link.stats().frames_out), 1);
}

#[tokio::test]
async fn a_paced_tcp_link_is_an_ordinary_one() {
    let mut server = Link::open(&ConnectionSpec::parse("tcpin:127.0.0.1:0").expect("spec"))
        .await
        .expect("listen");
    let port = server.local_addr().expect("addr").port();
    let mut client = Link::open_paced(
        &ConnectionSpec::parse(&format!("tcpout:127.0.0.1:{port}")).expect("spec"),
    )
    .await
    .expect("connect");
    client.pace(); // no effect on a stream link
    // The client connects in its task; send until the server hears it.
    let mut enc = Encoder::new(4, 191);
    let heard = loop {
        client.send(enc.encode(&hb()));
        if let Ok(Some(f)) = tokio::time::timeout(Duration::from_millis(200), server.recv()).await {
            break f;
        }
    };
    assert_eq!(heard.header.system_id, 4);
}

/// Paces `link` until PX4's frame (system 1) with `marker` as its sequence number has been read
/// (every datagram sent before it is in the socket's buffer then), and returns the system ids
/// read on the way.
fn pace_until(link: &mut Link, marker: u8) -> Vec<u32> {
    pace_until_frame(link, 1, marker)
}

fn pace_until_frame(link: &mut Link, system: u32, marker: u8) -> Vec<u32> {
    let mut got = Vec::new();
    for _ in 0..100_000 {
        link.pace();
        let mut seen = false;
        while let Some(f) = link.try_recv() {
            seen |= f.header.system_id == system && f.header.sequence == marker;
            got.push(f.header.system_id);
        }
        if seen {
            return got;
        }
        std::thread::yield_now();
    }
    panic!("the marker frame never arrived; read {got:?}");
}

fn heartbeat_seq(sys: u8, comp: u8, seq: u8) -> Vec<u8> {
    let mut enc = Encoder::new(sys, comp);
    for _ in 0..seq {
        enc.encode(&hb());
    }
    enc.encode(&hb())
}

async fn pinned_link() -> (Link, std::net::SocketAddr) {
    let link = Link::open_paced_pinned(
        &ConnectionSpec::parse("udpin:127.0.0.1:0").expect("spec"),
        AutopilotId::PX4,
    )
    .await
    .expect("bind");
    let addr = link.local_addr().expect("addr");
    (link, addr)
}

/// Nothing waits for a datagram that must not come: the frame the link sent to PX4 has
/// arrived, and loopback delivers in order, so one to the rogue would be there too.
fn nothing_waiting(sock: &std::net::UdpSocket) -> bool {
    sock.set_nonblocking(true).expect("nonblocking");
    let mut buf = [0u8; 280];
    matches!(sock.recv_from(&mut buf), Err(e) if e.kind() == std::io::ErrorKind::WouldBlock)
}

#[tokio::test]
async fn a_pinned_udpin_link_drops_and_counts_other_addresses_after_pinning() {
    let (mut link, addr) = pinned_link().await;
    let px4 = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
    let rogue = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
    px4.send_to(&heartbeat_seq(1, 1, 1), addr).expect("send");
    assert_eq!(pace_until(&mut link, 1), vec![1]);
    assert_eq!(link.autopilot(), Some(px4.local_addr().expect("addr")));
    // A rogue posing as PX4 (same ids), with garbage and another system id, then PX4 again.
    rogue.send_to(&heartbeat_seq(1, 1, 7), addr).expect("send");
    rogue.send_to(&[0xfd, 1, 2, 3], addr).expect("send");
    rogue.send_to(&heartbeat_seq(66, 1, 0), addr).expect("send");
    px4.send_to(&heartbeat_seq(1, 1, 2), addr).expect("send");
    assert_eq!(pace_until(&mut link, 2), vec![1], "only PX4's frame");
    let stats = link.stats();
    assert_eq!(LinkStats::get(&stats.foreign_datagrams), 3);
    assert_eq!(LinkStats::get(&stats.frames_in), 2);
    assert_eq!(
        LinkStats::get(&stats.garbage_bytes),
        0,
        "foreign datagrams are not decoded"
    );
    // Setpoints go to PX4 only, even though the rogue sent last.
    link.send(Encoder::new(191, 191).encode(&hb()));
    let mut buf = [0u8; 280];
    px4.set_read_timeout(Some(Duration::from_secs(5)))
        .expect("timeout");
    let (_, from) = px4.recv_from(&mut buf).expect("PX4 hears the link");
    assert_eq!(from, addr);
    assert!(nothing_waiting(&rogue), "the rogue was answered");
    assert_eq!(LinkStats::get(&link.stats().frames_out), 1);
}

#[tokio::test]
async fn a_rogue_that_talks_first_with_other_ids_does_not_pin() {
    let (mut link, addr) = pinned_link().await;
    let px4 = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
    let rogue = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
    // Another system, and PX4's system with another component: neither pins, neither is read.
    rogue.send_to(&heartbeat_seq(66, 1, 0), addr).expect("send");
    rogue
        .send_to(&heartbeat_seq(1, 191, 3), addr)
        .expect("send");
    // A marker from a third socket (a GCS, system 255) tells when the rogue's have been read.
    let gcs = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
    gcs.send_to(&heartbeat_seq(255, 1, 0), addr).expect("send");
    px4.send_to(&heartbeat_seq(1, 1, 5), addr).expect("send");
    assert_eq!(pace_until(&mut link, 5), vec![1], "PX4's frame only");
    assert_eq!(LinkStats::get(&link.stats().foreign_datagrams), 3);
    assert_eq!(link.autopilot(), Some(px4.local_addr().expect("addr")));
    link.send(Encoder::new(191, 191).encode(&hb()));
    let mut buf = [0u8; 280];
    px4.set_read_timeout(Some(Duration::from_secs(5)))
        .expect("timeout");
    px4.recv_from(&mut buf).expect("PX4 hears the link");
    assert!(nothing_waiting(&rogue), "the rogue was answered");
    assert!(nothing_waiting(&gcs), "the GCS was answered");
}

#[tokio::test]
async fn a_pinned_link_sends_nothing_before_the_autopilot_is_heard() {
    let (mut link, addr) = pinned_link().await;
    let rogue = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
    rogue.send_to(&heartbeat_seq(66, 1, 0), addr).expect("send");
    let px4 = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
    // PX4's first datagram only tells when the rogue's has been read; sending before it fails.
    let mut seen_rogue = false;
    for _ in 0..100_000 {
        link.pace();
        if LinkStats::get(&link.stats().foreign_datagrams) == 1 {
            seen_rogue = true;
            break;
        }
        std::thread::yield_now();
    }
    assert!(seen_rogue);
    assert!(link.try_recv().is_none());
    assert_eq!(link.autopilot(), None);
    link.send(Encoder::new(191, 191).encode(&hb()));
    assert_eq!(LinkStats::get(&link.stats().send_failures), 1);
    assert_eq!(LinkStats::get(&link.stats().frames_out), 0);
    px4.send_to(&heartbeat_seq(1, 1, 9), addr).expect("send");
    assert_eq!(pace_until(&mut link, 9), vec![1]);
    assert!(nothing_waiting(&rogue), "the rogue was answered");
}

/// An unpinned paced link and a `udpout` one keep today's behaviour (see the tests above); the
/// pin does not apply to `udpout`, whose socket is connected.
#[tokio::test]
async fn a_pinned_udpout_link_is_a_connected_one() {
    let px4 = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
    let spec = format!("udpout:{}", px4.local_addr().expect("addr"));
    let mut link = Link::open_paced_pinned(
        &ConnectionSpec::parse(&spec).expect("spec"),
        AutopilotId::PX4,
    )
    .await
    .expect("open");
    link.send(Encoder::new(191, 191).encode(&hb()));
    let mut buf = [0u8; 280];
    let (_, bridge) = px4.recv_from(&mut buf).expect("reaches its peer");
    // PX4 here sends with another id: a connected link takes it (no pin applies).
    px4.send_to(&heartbeat_seq(7, 7, 4), bridge).expect("send");
    assert_eq!(pace_until_frame(&mut link, 7, 4), vec![7]);
    assert_eq!(link.autopilot(), None);
    assert_eq!(LinkStats::get(&link.stats().foreign_datagrams), 0);
}

/// The paced socket's receive buffer is as large as the kernel allows up to 4 MiB, so that an
/// owner stalled for seconds finds what PX4 sent meanwhile: 3 s of SITL's onboard link (~470
/// datagrams a second) all wait for one pace.
#[cfg(target_os = "linux")]
#[tokio::test]
async fn a_paced_link_buffers_seconds_of_px4_traffic() {
    let mut link = Link::open_paced(&ConnectionSpec::parse("udpin:127.0.0.1:0").expect("spec"))
        .await
        .expect("bind");
    let addr = link.local_addr().expect("addr");
    let rmem_max: usize = std::fs::read_to_string("/proc/sys/net/core/rmem_max")
        .expect("rmem_max")
        .trim()
        .parse()
        .expect("a number");
    let granted = link.receive_buffer().expect("granted");
    assert_eq!(
        granted,
        2 * rmem_max.min(4 << 20),
        "Linux reports twice the size set"
    );
    if rmem_max < 1 << 20 {
        eprintln!("net.core.rmem_max is {rmem_max}: too small to buffer seconds of traffic");
        return;
    }
    let px4 = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
    let mut enc = Encoder::new(2, 1);
    let n = 1410;
    for _ in 0..n {
        px4.send_to(&enc.encode(&hb()), addr).expect("send");
    }
    px4.send_to(&heartbeat_seq(1, 1, 0), addr).expect("send");
    let got = pace_until(&mut link, 0);
    assert_eq!(got.len(), n + 1, "datagrams lost while the owner was away");
}
