use super::*;
use laei_config::Fleet;
use mavlink::MavHeader;
use mavlink::dialects::common::*;
use serde_json::Value;
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};

const WAIT: Duration = Duration::from_secs(5);

fn example_fleet() -> Fleet {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../fleet.toml");
    Fleet::load(&path).expect("fleet.toml")
}

fn ephemeral(fleet: Fleet) -> MockOptions {
    MockOptions {
        listen_base: 0,
        remote_base: 0,
        gcs_listen_base: 0,
        gcs_remote: "none".into(),
        ..MockOptions::new(fleet)
    }
}

fn long(command: MavCmd, p: [f32; 3]) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        command,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    })
}

fn vel_sp(vz: f32) -> MavMessage {
    MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        vz,
        type_mask: PositionTargetTypemask::from_bits_retain(0x09c7),
        target_system: 1,
        target_component: 1,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        ..Default::default()
    })
}

fn gcs_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        mavlink_version: 3,
        ..Default::default()
    })
}

/// A raw MAVLink client of one vehicle.
struct Client {
    sock: Arc<UdpSocket>,
    enc: Encoder,
    framer: Framer,
    to: SocketAddr,
}

impl Client {
    async fn bind() -> Self {
        let sock = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
        Self {
            sock: Arc::new(sock),
            enc: Encoder::new(255, 190),
            framer: Framer::new(),
            to: SocketAddr::from(([127, 0, 0, 1], 9)),
        }
    }
    fn port(&self) -> u16 {
        self.sock.local_addr().expect("addr").port()
    }
    async fn send(&mut self, msg: &MavMessage) {
        let bytes = self.enc.encode(msg);
        self.sock.send_to(&bytes, self.to).await.expect("send");
    }
    /// Receives until `f` picks something or `timeout` passes.
    async fn recv_until<T>(
        &mut self,
        timeout: Duration,
        mut f: impl FnMut(&MavHeader, &MavMessage) -> Option<T>,
    ) -> Option<T> {
        let end = tokio::time::Instant::now() + timeout;
        let mut buf = vec![0u8; 65_536];
        loop {
            let left = end.checked_duration_since(tokio::time::Instant::now())?;
            let (n, _) = tokio::time::timeout(left, self.sock.recv_from(&mut buf))
                .await
                .ok()?
                .ok()?;
            for r in self.framer.push_datagram(&buf[..n]) {
                if let Some(t) = f(&r.header, &r.msg) {
                    return Some(t);
                }
            }
        }
    }
    /// Waits (up to 5 s) for `n` ACKs of `command`, then 100 ms more for any extra.
    async fn acks(&mut self, command: MavCmd, n: usize) -> Vec<MavResult> {
        let mut out = Vec::new();
        for (limit, within) in [(n, WAIT), (usize::MAX, Duration::from_millis(100))] {
            self.recv_until(within, |_, m| {
                if let MavMessage::COMMAND_ACK(a) = m
                    && a.command == command
                {
                    out.push(a.result);
                }
                (out.len() >= limit).then_some(())
            })
            .await;
        }
        out
    }
    /// Streams `msg` at 20 Hz from a second encoder until the handle is aborted.
    fn stream(&self, msg: MavMessage) -> JoinHandle<()> {
        let (sock, to) = (Arc::clone(&self.sock), self.to);
        tokio::spawn(async move {
            let mut enc = Encoder::new(255, 190);
            let mut iv = tokio::time::interval(Duration::from_millis(50));
            loop {
                iv.tick().await;
                let _ = sock.send_to(&enc.encode(&msg), to).await;
            }
        })
    }
}

struct Control {
    lines: tokio::io::Lines<BufReader<tokio::net::tcp::OwnedReadHalf>>,
    wr: tokio::net::tcp::OwnedWriteHalf,
}

impl Control {
    async fn connect(addr: SocketAddr) -> Self {
        let (rd, wr) = TcpStream::connect(addr)
            .await
            .expect("connect")
            .into_split();
        Self {
            lines: BufReader::new(rd).lines(),
            wr,
        }
    }
    async fn req(&mut self, line: &str) -> Value {
        self.wr
            .write_all(format!("{line}\n").as_bytes())
            .await
            .expect("write");
        let resp = tokio::time::timeout(WAIT, self.lines.next_line())
            .await
            .expect("response in time")
            .expect("read");
        serde_json::from_str(&resp.expect("a line")).expect("JSON response")
    }
}

async fn start(opts: MockOptions) -> (Ready, JoinHandle<Result<WorldReport, MockError>>) {
    let (tx, rx) = oneshot::channel();
    let task = tokio::spawn(run(opts, tx));
    let ready = tokio::time::timeout(WAIT, rx)
        .await
        .expect("ready in time")
        .expect("ready");
    (ready, task)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn example_fleet_over_udp_arm_offboard_control_and_garbage() {
    let (ready, task) = start(ephemeral(example_fleet())).await;
    assert_eq!(ready.vehicles.len(), 5);
    assert_eq!(ready.vehicles[0].sysid, 1);
    let mut c = Client::bind().await;
    c.to = ready.vehicles[0].listen;

    answers_a_gcs_heartbeat(&mut c).await;
    drops_garbage_and_refuses_an_unknown_command(&mut c).await;
    refuses_to_arm_without_a_setpoint_stream(&mut c).await;
    let streaming = arms_and_flies_offboard(&mut c).await;

    let mut ctl = Control::connect(ready.control).await;
    control_refuses_bad_requests_and_reports_vehicle_1(&mut ctl).await;
    killed_vehicle_1_falls_silent(&mut ctl, &mut c, streaming).await;
    shutdown_returns_the_report(&mut ctl, task).await;
}

/// It answers whoever talks to it: vehicle 1's heartbeat, in PX4's initial mode.
async fn answers_a_gcs_heartbeat(c: &mut Client) {
    c.send(&gcs_heartbeat()).await;
    let hb = c
        .recv_until(WAIT, |h, m| match m {
            MavMessage::HEARTBEAT(hb) if h.system_id == 1 && h.component_id == 1 => {
                Some(hb.clone())
            }
            _ => None,
        })
        .await
        .expect("a heartbeat");
    assert_eq!((hb.custom_mode, hb.base_mode.bits()), (0x0304_0000, 0x1d));
}

/// Garbage is dropped and counted; the vehicle carries on and refuses an unknown command.
async fn drops_garbage_and_refuses_an_unknown_command(c: &mut Client) {
    c.sock
        .send_to(b"\x01\x02 definitely not mavlink \xfd\x09", c.to)
        .await
        .expect("send");
    c.send(&long(MavCmd::MAV_CMD_WAYPOINT_USER_1, [0.0; 3]))
        .await;
    assert_eq!(
        c.acks(MavCmd::MAV_CMD_WAYPOINT_USER_1, 1).await,
        [MavResult::MAV_RESULT_UNSUPPORTED]
    );
}

/// Arm without a setpoint stream in OFFBOARD: rejected; then back to AUTO.LOITER (hold).
async fn refuses_to_arm_without_a_setpoint_stream(c: &mut Client) {
    c.send(&long(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 6.0, 0.0]))
        .await;
    assert_eq!(c.acks(MavCmd::MAV_CMD_DO_SET_MODE, 2).await.len(), 2);
    c.send(&long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0.0, 0.0]))
        .await;
    assert_eq!(
        c.acks(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1).await,
        [MavResult::MAV_RESULT_TEMPORARILY_REJECTED]
    );
    c.send(&long(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 4.0, 3.0]))
        .await;
    assert_eq!(
        c.acks(MavCmd::MAV_CMD_DO_SET_MODE, 2).await,
        [MavResult::MAV_RESULT_ACCEPTED; 2]
    );
}

/// Prime, wait for PX4's pre-arm checks (STANDBY), arm, OFFBOARD, climb; returns the stream.
async fn arms_and_flies_offboard(c: &mut Client) -> JoinHandle<()> {
    let streaming = c.stream(vel_sp(-1.0));
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let standby = c
        .recv_until(WAIT, |_, m| match m {
            MavMessage::HEARTBEAT(hb) if hb.system_status == MavState::MAV_STATE_STANDBY => {
                Some(())
            }
            _ => None,
        })
        .await;
    assert!(standby.is_some(), "never STANDBY");
    // Resend like a GCS would if the ACK is lost on a loaded machine.
    let mut arm = Vec::new();
    for _ in 0..3 {
        c.send(&long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0.0, 0.0]))
            .await;
        arm = c.acks(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1).await;
        if !arm.is_empty() {
            break;
        }
    }
    assert_eq!(arm, [MavResult::MAV_RESULT_ACCEPTED]);
    c.send(&long(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 6.0, 0.0]))
        .await;
    assert_eq!(
        c.acks(MavCmd::MAV_CMD_DO_SET_MODE, 2).await,
        [MavResult::MAV_RESULT_ACCEPTED; 2]
    );
    let armed = c
        .recv_until(WAIT, |_, m| match m {
            MavMessage::HEARTBEAT(hb) if hb.base_mode.bits() == 0x91 => Some(hb.custom_mode),
            _ => None,
        })
        .await;
    assert_eq!(armed, Some(0x0006_0000));
    streaming
}

/// The control port refuses bad requests, and its status shows vehicle 1 armed in OFFBOARD.
async fn control_refuses_bad_requests_and_reports_vehicle_1(ctl: &mut Control) {
    assert!(ctl.req("this is not json").await.get("error").is_some());
    assert!(
        ctl.req(r#"{"cmd":"fly-to-the-moon"}"#)
            .await
            .get("error")
            .is_some()
    );
    assert!(
        ctl.req(r#"{"cmd":"kill","id":99}"#)
            .await
            .get("error")
            .is_some()
    );
    let st = ctl.req(r#"{"cmd":"status"}"#).await;
    let v0 = &st["vehicles"][0];
    assert_eq!(st["vehicles"].as_array().map(Vec::len), Some(5));
    assert_eq!(
        (
            v0["id"].as_u64(),
            v0["mode"].as_str(),
            v0["armed"].as_bool()
        ),
        (Some(1), Some("OFFBOARD"), Some(true))
    );
    assert!(
        v0["rx_garbage_bytes"].as_u64().is_some_and(|n| n > 0),
        "{v0}"
    );
    assert!(v0["rx_frames"].as_u64().is_some_and(|n| n > 20), "{v0}");
    // Vehicle 0 started at VMAS (-1.2, -1.0): world NED (-10, -12).
    assert!(
        (v0["north"].as_f64().unwrap_or(0.0) + 10.0).abs() < 0.5,
        "{v0}"
    );
    assert_eq!(st["collisions"].as_u64(), Some(0));
}

/// Kill vehicle 1 over the control port: it falls silent and the status and report say so.
async fn killed_vehicle_1_falls_silent(
    ctl: &mut Control,
    c: &mut Client,
    streaming: JoinHandle<()>,
) {
    assert_eq!(
        ctl.req(r#"{"cmd":"kill","id":1}"#).await["ok"].as_bool(),
        Some(true)
    );
    streaming.abort();
    // Whatever was in flight drains, then silence.
    c.recv_until(Duration::from_millis(200), |_, _| None::<()>)
        .await;
    assert!(
        c.recv_until(Duration::from_millis(700), |_, _| Some(()))
            .await
            .is_none(),
        "a killed vehicle still talks"
    );
    let st = ctl.req(r#"{"cmd":"status"}"#).await;
    assert_eq!(st["vehicles"][0]["killed"].as_bool(), Some(true));
    let report = ctl.req(r#"{"cmd":"report"}"#).await;
    assert_eq!(report["vehicles"].as_array().map(Vec::len), Some(5));
}

/// Shutdown over the control port: `run` returns the world report.
async fn shutdown_returns_the_report(
    ctl: &mut Control,
    task: JoinHandle<Result<WorldReport, MockError>>,
) {
    assert_eq!(
        ctl.req(r#"{"cmd":"shutdown"}"#).await["ok"].as_bool(),
        Some(true)
    );
    let report = tokio::time::timeout(WAIT, task)
        .await
        .expect("run returns")
        .expect("join")
        .expect("report");
    assert!(report.vehicles[0].killed);
    assert!(report.vehicles[0].final_state.armed);
    assert!(report.real_time_factor.is_some_and(|f| f > 0.5 && f < 1.5));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn streams_to_the_remote_port_from_boot_records_tlog_and_stops_after_duration() {
    let mut c = Client::bind().await;
    let dir = std::env::temp_dir().join(format!("laei-mock-px4-test-{}", std::process::id()));
    let opts = MockOptions {
        listen_base: 0,
        remote_base: c.port(),
        gcs_listen_base: 0,
        gcs_remote: "none".into(),
        tlog_dir: Some(dir.clone()),
        duration: Some(Duration::from_millis(1500)),
        ..MockOptions::for_vehicles(1)
    };
    let (ready, task) = start(opts).await;
    assert_eq!(ready.vehicles[0].remote.port(), c.port());
    c.to = ready.vehicles[0].listen;
    // Nothing sent yet, and heartbeats arrive.
    let hb = c
        .recv_until(WAIT, |_, m| {
            matches!(m, MavMessage::HEARTBEAT(_)).then_some(())
        })
        .await;
    assert!(hb.is_some());
    c.send(&gcs_heartbeat()).await;
    let report = tokio::time::timeout(WAIT, task)
        .await
        .expect("duration ends run")
        .expect("join")
        .expect("report");
    assert!(report.sim_time_s >= 1.4);
    let bytes = std::fs::read(dir.join("vehicle-1.tlog")).expect("tlog");
    let (frames, stats) = laei_link::tlog::read_tlog(&bytes);
    assert_eq!(stats.crc_errors, 0);
    assert!(
        frames
            .iter()
            .filter(|(_, f)| f.header.system_id == 1)
            .count()
            > 200
    );
    assert!(frames.iter().any(|(_, f)| f.header.system_id == 255));
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn loss_and_latency_faults() {
    let mut opts = ephemeral(MockOptions::for_vehicles(1).fleet);
    opts.faults.loss_pct = 100.0;
    let (ready, task) = start(opts).await;
    let mut c = Client::bind().await;
    c.to = ready.vehicles[0].listen;
    c.send(&gcs_heartbeat()).await;
    assert!(
        c.recv_until(Duration::from_millis(600), |_, _| Some(()))
            .await
            .is_none(),
        "100 % loss let something through"
    );

    let mut ctl = Control::connect(ready.control).await;
    assert_eq!(
        ctl.req(r#"{"cmd":"loss","percent":0}"#).await["ok"].as_bool(),
        Some(true)
    );
    assert!(
        ctl.req(r#"{"cmd":"loss","percent":120}"#)
            .await
            .get("error")
            .is_some()
    );
    assert_eq!(
        ctl.req(r#"{"cmd":"latency","ms":200}"#).await["ok"].as_bool(),
        Some(true)
    );
    c.send(&gcs_heartbeat()).await;
    assert!(
        c.recv_until(WAIT, |_, m| matches!(m, MavMessage::HEARTBEAT(_))
            .then_some(()))
            .await
            .is_some()
    );
    let t0 = tokio::time::Instant::now();
    c.send(&long(MavCmd::MAV_CMD_WAYPOINT_USER_1, [0.0; 3]))
        .await;
    let got = c
        .recv_until(WAIT, |_, m| {
            matches!(m, MavMessage::COMMAND_ACK(_)).then_some(())
        })
        .await;
    assert!(got.is_some());
    let rtt = t0.elapsed();
    assert!(
        rtt >= Duration::from_millis(390) && rtt < Duration::from_millis(2000),
        "round trip {rtt:?}"
    );

    // A cut silences it for its window.
    assert_eq!(
        ctl.req(r#"{"cmd":"latency","ms":0}"#).await["ok"].as_bool(),
        Some(true)
    );
    assert_eq!(
        ctl.req(r#"{"cmd":"cut","id":1,"seconds":1.0}"#).await["ok"].as_bool(),
        Some(true)
    );
    c.recv_until(Duration::from_millis(150), |_, _| None::<()>)
        .await;
    assert!(
        c.recv_until(Duration::from_millis(400), |_, _| Some(()))
            .await
            .is_none(),
        "cut let something through"
    );
    assert!(
        c.recv_until(Duration::from_secs(2), |_, m| matches!(
            m,
            MavMessage::ATTITUDE(_)
        )
        .then_some(()))
            .await
            .is_some()
    );

    assert_eq!(
        ctl.req(r#"{"cmd":"shutdown"}"#).await["ok"].as_bool(),
        Some(true)
    );
    assert!(
        tokio::time::timeout(WAIT, task)
            .await
            .expect("run returns")
            .expect("join")
            .is_ok()
    );
}

#[test]
fn synthetic_fleets_validate() {
    for n in [1, 2, 5, 17, 100, 250] {
        let f = MockOptions::for_vehicles(n).fleet;
        assert_eq!(f.uavs.len(), n);
        f.validate().expect("valid fleet");
    }
    assert_eq!(MockOptions::for_vehicles(0).fleet.uavs.len(), 1);
}

#[test]
fn bad_options_are_refused() {
    let mut o = MockOptions::for_vehicles(2);
    o.faults.kill = vec![(5, 1.0)];
    assert!(matches!(check_options(&o), Err(MockError::Invalid(_))));
    o.faults.kill.clear();
    o.physics_hz = f64::NAN;
    assert!(check_options(&o).is_err());
    o.physics_hz = 100.0;
    o.prearm_s = Some(-1.0);
    assert!(check_options(&o).is_err());
    o.prearm_s = Some(0.0);
    assert!(check_options(&o).is_ok());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn gcs_link_on_a_taken_port_falls_back_to_a_free_one_and_answers_two_peers() {
    // Someone (PX4 SITL, another mock) holds the fixed GCS port.
    let taken = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
    let port = taken.local_addr().expect("addr").port();
    let opts = MockOptions {
        listen_base: 0,
        remote_base: 0,
        gcs_listen_base: port,
        gcs_remote: "none".into(),
        duration: Some(Duration::from_secs(10)),
        ..MockOptions::for_vehicles(1)
    };
    let (ready, task) = start(opts).await;
    let gcs = ready.vehicles[0].gcs;
    assert_ne!(gcs.port(), port);
    assert_ne!(gcs, ready.vehicles[0].listen);
    assert_eq!(ready.vehicles[0].gcs_remote, None);
    // Two ground stations on the one GCS port: both get the streams.
    let mut a = Client::bind().await;
    let mut b = Client::bind().await;
    a.to = gcs;
    b.to = gcs;
    a.send(&gcs_heartbeat()).await;
    b.send(&gcs_heartbeat()).await;
    for c in [&mut a, &mut b] {
        let hb = c
            .recv_until(WAIT, |h, m| {
                matches!(m, MavMessage::HEARTBEAT(_) if h.system_id == 1).then_some(())
            })
            .await;
        assert!(hb.is_some());
    }
    task.abort();
}

#[test]
fn gcs_remote_option_parses_host_port_none_and_port_zero() {
    use super::gcs_link::parse_remote;
    assert_eq!(
        parse_remote("127.0.0.1:14550").expect("ok"),
        Some(("127.0.0.1".into(), 14550))
    );
    assert_eq!(parse_remote("none").expect("ok"), None);
    assert_eq!(parse_remote("127.0.0.1:0").expect("ok"), None);
    assert_eq!(
        parse_remote("[::1]:14550").expect("ok"),
        Some(("::1".into(), 14550))
    );
    assert!(parse_remote("localhost").is_err());
    assert!(parse_remote("host:99999").is_err());
    let bad = MockOptions {
        gcs_remote: "nope".into(),
        ..MockOptions::for_vehicles(1)
    };
    assert!(super::options::check_options(&bad).is_err());
}
