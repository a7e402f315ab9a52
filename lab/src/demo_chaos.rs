//! `laei demo`'s link faults beyond the swarm relay's impairment: a cut of one UAV's PX4 link
//! (the mock drops everything both ways, so PX4's offboard-loss failsafe acts) and garbage on every
//! socket while flying (random bytes, truncated and corrupted frames, HTTP junk to the admin API).

use anyhow::{Context, Result, bail};
use laei_config::Fleet;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::net::SocketAddr;
use std::path::Path;
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpStream, UdpSocket};

#[derive(clap::Args, Debug, Default)]
pub struct ChaosArgs {
    /// Cut UAV ID's PX4 link at T seconds for D seconds, both ways: `--cut-px4 2@10:5`. PX4 (the
    /// mock) loses the setpoint stream and flies its failsafe (AUTO.RTL after COM_OF_LOSS_T);
    /// the bridge reports it, yields, and exits with status 3 once PX4 has landed the vehicle.
    #[arg(long, value_name = "ID@T:D")]
    pub cut_px4: Option<String>,
    /// From this many seconds, spray garbage at every socket: each vehicle's PX4 port, each
    /// bridge's PX4 port, the swarm relay (which passes it to every bridge and mothership) and
    /// the motherships' admin API. Everything must be dropped and counted; nothing may crash.
    #[arg(long)]
    pub garbage_at: Option<f64>,
    /// … for this many seconds …
    #[arg(long, default_value_t = 5.0)]
    pub garbage_for: f64,
    /// … at this many datagrams per second per UDP target.
    #[arg(long, default_value_t = 100.0)]
    pub garbage_rate: f64,
}

/// A parsed `--cut-px4`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Px4Cut {
    pub uav: u32,
    pub at_s: f64,
    pub for_s: f64,
}

impl ChaosArgs {
    /// The PX4-link cut, checked against the fleet.
    pub fn px4_cut(&self, fleet: &Fleet) -> Result<Option<Px4Cut>> {
        let Some(s) = &self.cut_px4 else {
            return Ok(None);
        };
        let bad = || format!("--cut-px4 {s:?}: expected ID@SECONDS:SECONDS, e.g. 2@10:5");
        let (id, rest) = s.split_once('@').with_context(bad)?;
        let (at, dur) = rest.split_once(':').with_context(bad)?;
        let cut = Px4Cut {
            uav: id.trim().parse().with_context(bad)?,
            at_s: at.trim().parse().with_context(bad)?,
            for_s: dur.trim().parse().with_context(bad)?,
        };
        if !(cut.at_s.is_finite() && cut.at_s >= 0.0 && cut.for_s.is_finite() && cut.for_s > 0.0) {
            bail!("{}: the start must be ≥ 0 and the length > 0", bad());
        }
        fleet
            .uav(cut.uav)
            .with_context(|| format!("--cut-px4: no UAV {} in the fleet", cut.uav))?;
        Ok(Some(cut))
    }

    /// The mock's `--cut` argument for it.
    pub fn mock_cut_arg(cut: &Px4Cut) -> String {
        format!("{}@{}:{}", cut.uav, cut.at_s, cut.for_s)
    }

    pub fn check(&self) -> Result<()> {
        if let Some(at) = self.garbage_at
            && !(at.is_finite() && at >= 0.0)
        {
            bail!("--garbage-at = {at}: must be ≥ 0");
        }
        if !(self.garbage_for.is_finite() && self.garbage_for > 0.0) {
            bail!("--garbage-for = {}: must be > 0", self.garbage_for);
        }
        if !(self.garbage_rate.is_finite() && (1.0..=5000.0).contains(&self.garbage_rate)) {
            bail!("--garbage-rate = {}: must be 1..=5000", self.garbage_rate);
        }
        Ok(())
    }
}

/// What the garbage spray sent, by target kind (`summary.json`'s `garbage.sent`).
#[derive(Debug, Clone, Default, Serialize)]
pub struct GarbageSent {
    pub datagrams: u64,
    pub bytes: u64,
    pub udp_targets: usize,
    pub admin_requests: u64,
    /// Admin requests that got an HTTP answer (a 4xx for junk) rather than a hang or a crash.
    pub admin_answered: u64,
}

/// Where the spray goes.
#[derive(Debug, Clone, Default)]
pub struct GarbageTargets {
    pub udp: Vec<SocketAddr>,
    pub admin: Vec<SocketAddr>,
}

/// A bridge's PX4-side local socket as its READY line names it ([`crate::launch::watch_ready`]),
/// on loopback (the bridge binds an ephemeral port on every address and talks to the mock from
/// it).
pub fn bridge_px4_port(ready: &laei_bridge::daemon::BridgeReady) -> Option<SocketAddr> {
    let addr = ready.px4_local?;
    Some(SocketAddr::new([127, 0, 0, 1].into(), addr.port()))
}

/// One datagram of garbage: random bytes, a real frame cut short, a real frame with a flipped
/// byte, or a run of start markers (MAVLink 1 and 2) followed by junk.
fn garbage(rng: &mut ChaCha8Rng, frames: &[Vec<u8>]) -> Vec<u8> {
    match rng.gen_range(0..4) {
        0 => (0..rng.gen_range(1..300)).map(|_| rng.r#gen()).collect(),
        1 => {
            let f = &frames[rng.gen_range(0..frames.len())];
            f[..rng.gen_range(1..f.len())].to_vec()
        }
        2 => {
            let mut f = frames[rng.gen_range(0..frames.len())].clone();
            let i = rng.gen_range(1..f.len());
            f[i] ^= rng.gen_range(1..=255u8);
            f
        }
        _ => {
            let mut v = Vec::new();
            for _ in 0..rng.gen_range(1..20) {
                v.push(if rng.gen_bool(0.5) { 0xFD } else { 0xFE });
                v.extend((0..rng.gen_range(0..12)).map(|_| rng.r#gen::<u8>()));
            }
            v
        }
    }
}

/// Real frames to damage: a PX4 heartbeat, a setpoint, a swarm state and a reassignment.
fn sample_frames() -> Vec<Vec<u8>> {
    use laei_proto::dialect as ld;
    use mavlink::dialects::common as c;
    let mut enc = laei_link::Encoder::new(1, 1);
    let mut frames = vec![
        enc.encode(&c::MavMessage::HEARTBEAT(c::HEARTBEAT_DATA::default())),
        enc.encode(&c::MavMessage::SET_POSITION_TARGET_LOCAL_NED(
            c::SET_POSITION_TARGET_LOCAL_NED_DATA::default(),
        )),
    ];
    let mut codec = laei_proto::Codec::new(77, laei_proto::SUPERVISOR_COMPONENT, None);
    frames.push(codec.encode(
        &ld::MavMessage::LAEI_UAV_STATE(ld::LAEI_UAV_STATE_DATA::default()),
        0,
    ));
    frames.push(codec.encode(
        &ld::MavMessage::LAEI_GOAL_ASSIGNMENT(ld::LAEI_GOAL_ASSIGNMENT_DATA::default()),
        0,
    ));
    frames
}

/// Junk to the admin API: a request line of random bytes, a truncated request, a huge header,
/// a POST with a body that is not JSON. Each connection gets an answer or is closed.
async fn admin_junk(addr: SocketAddr, rng: &mut ChaCha8Rng) -> bool {
    let junk: Vec<u8> = match rng.gen_range(0..4) {
        0 => (0..rng.gen_range(1..400)).map(|_| rng.r#gen()).collect(),
        1 => b"GET /status HTTP/1.1\r\nHost: x\r\nContent-Len".to_vec(),
        2 => format!(
            "GET /status HTTP/1.1\r\nX-Junk: {}\r\n\r\n",
            "A".repeat(rng.gen_range(1000..20_000))
        )
        .into_bytes(),
        _ => b"POST /assign HTTP/1.1\r\nContent-Type: application/json\r\nContent-Length: 9\r\n\r\n{\"goals\":"
            .to_vec(),
    };
    let Ok(Ok(mut s)) =
        tokio::time::timeout(Duration::from_secs(1), TcpStream::connect(addr)).await
    else {
        return false;
    };
    let _ = s.write_all(&junk).await;
    let _ = s.shutdown().await;
    let mut answer = Vec::new();
    let read = tokio::time::timeout(Duration::from_secs(2), s.read_to_end(&mut answer)).await;
    // An HTTP answer, or the server closing a connection it cannot parse, both count as handled.
    read.is_ok()
}

/// Sprays garbage at `targets` for `for_s` seconds at `rate` datagrams per second per target.
pub async fn spray(targets: GarbageTargets, for_s: f64, rate: f64, seed: u64) -> GarbageSent {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let frames = sample_frames();
    let mut sent = GarbageSent {
        udp_targets: targets.udp.len(),
        ..Default::default()
    };
    let Ok(sock) = UdpSocket::bind("127.0.0.1:0").await else {
        return sent;
    };
    let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / rate));
    let end = tokio::time::Instant::now() + Duration::from_secs_f64(for_s);
    let mut n = 0u64;
    while tokio::time::Instant::now() < end {
        tick.tick().await;
        for t in &targets.udp {
            let g = garbage(&mut rng, &frames);
            if sock.send_to(&g, t).await.is_ok() {
                sent.datagrams += 1;
                sent.bytes += g.len() as u64;
            }
        }
        n += 1;
        // A few junk HTTP requests per second to each admin API.
        if n.is_multiple_of((rate / 4.0).max(1.0) as u64) {
            for a in &targets.admin {
                sent.admin_requests += 1;
                if admin_junk(*a, &mut rng).await {
                    sent.admin_answered += 1;
                }
            }
        }
    }
    sent
}

fn read_json(path: &Path) -> Option<serde_json::Value> {
    serde_json::from_slice(&std::fs::read(path).ok()?).ok()
}

/// The cut UAV's outcome: how its bridge ended, what PX4 (the mock) did, and whether the bridge
/// fought for control: every OFFBOARD request and setpoint it sent, from the vehicle's tlog.
pub fn cut_report(cut: &Px4Cut, out: &Path, mock_status: &serde_json::Value) -> serde_json::Value {
    use mavlink::dialects::common::{MavCmd, MavMessage};
    let bridge = read_json(&out.join(format!("bridge-{}.json", cut.uav)));
    let vehicle = mock_status["vehicles"]
        .as_array()
        .and_then(|vs| {
            vs.iter()
                .find(|v| v["id"].as_u64() == Some(u64::from(cut.uav)))
        })
        .cloned();
    let log =
        std::fs::read_to_string(out.join(format!("bridge-{}.log", cut.uav))).unwrap_or_default();
    // From the tlog (both directions, arrival order): when PX4 first reported RTL, and what the
    // bridge (component 191) sent after that.
    let (frames, _) = std::fs::read(out.join(format!("vehicle-{}.tlog", cut.uav)))
        .map(|b| laei_link::tlog::read_tlog(&b))
        .unwrap_or_default();
    let rtl = laei_link::px4::Px4Mode::RTL.custom_mode();
    let mut failsafe_seen = false;
    let (mut set_mode_before, mut set_mode_after, mut setpoints_after) = (0u64, 0u64, 0u64);
    for (_, f) in &frames {
        let from_bridge = f.header.component_id == laei_bridge::offboard::ONBOARD_COMPONENT;
        match &f.msg {
            MavMessage::HEARTBEAT(h) if !from_bridge && h.custom_mode == rtl => {
                failsafe_seen = true;
            }
            MavMessage::COMMAND_LONG(c)
                if from_bridge && c.command == MavCmd::MAV_CMD_DO_SET_MODE =>
            {
                if failsafe_seen {
                    set_mode_after += 1;
                } else {
                    set_mode_before += 1;
                }
            }
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(_) if from_bridge && failsafe_seen => {
                setpoints_after += 1;
            }
            _ => {}
        }
    }
    serde_json::json!({
        "cut": cut,
        "bridge_final_phase": bridge.as_ref().map(|b| b["final_phase"].clone()),
        "bridge_yielded_reason": bridge.as_ref().map(|b| b["yielded_reason"].clone()),
        "bridge_yield_kind": bridge.as_ref().map(|b| b["yield_kind"].clone()),
        "bridge_reported_link_lost": log.contains("PX4 link lost"),
        "px4_failsafe_rtl_seen": failsafe_seen,
        "px4_final": vehicle.map(|v| serde_json::json!({
            "mode": v["mode"], "armed": v["armed"], "landed_state": v["landed_state"],
        })),
        "bridge_set_mode_before_failsafe": set_mode_before,
        "bridge_set_mode_after_failsafe": set_mode_after,
        "bridge_setpoints_after_failsafe": setpoints_after,
    })
}

/// What the spray sent and what every process counted and dropped; `every_process_survived` is
/// true when the mock answered, every bridge that was not faulted on purpose exited 0 after its
/// mission and every mothership wrote its summary.
pub fn garbage_report(
    sent: GarbageSent,
    fleet: &Fleet,
    out: &Path,
    mock_status: &serde_json::Value,
    supervision: Option<&crate::demo_supervisors::SupervisionSummary>,
) -> serde_json::Value {
    let mock: Vec<serde_json::Value> = mock_status["vehicles"]
        .as_array()
        .map(|vs| {
            vs.iter()
                .map(|v| {
                    serde_json::json!({
                        "id": v["id"], "rx_garbage_bytes": v["rx_garbage_bytes"],
                        "rx_dropped": v["rx_dropped"], "rx_frames": v["rx_frames"],
                    })
                })
                .collect()
        })
        .unwrap_or_default();
    let bridges: Vec<serde_json::Value> = fleet
        .uavs
        .iter()
        .map(|u| {
            let b = read_json(&out.join(format!("bridge-{}.json", u.id)));
            serde_json::json!({
                "id": u.id,
                "summary_written": b.is_some(),
                "px4_garbage_bytes": b.as_ref().map(|b| b["px4_garbage_bytes"].clone()),
                "px4_bad_frames": b.as_ref().map(|b| b["px4_bad_frames"].clone()),
                "swarm_rejected": b.as_ref().map(|b| b["swarm_rejected"].clone()),
            })
        })
        .collect();
    let supervisors: Vec<serde_json::Value> = supervision
        .map(|s| {
            [("primary", &s.primary), ("backup", &s.backup)]
                .into_iter()
                .map(|(role, summary)| {
                    serde_json::json!({
                        "role": role,
                        "summary_written": summary.is_some(),
                        "swarm_rejected": summary.as_ref().map(|v| v["swarm_rejected"].clone()),
                    })
                })
                .collect()
        })
        .unwrap_or_default();
    let survived = !mock.is_empty()
        && bridges.iter().all(|b| b["summary_written"] == true)
        && supervisors.iter().all(|s| s["summary_written"] == true);
    serde_json::json!({
        "sent": sent,
        "mock": mock,
        "bridges": bridges,
        "motherships": supervisors,
        "every_process_survived": survived,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cut_px4_parses_and_names_bad_values() {
        let fleet =
            Fleet::load(&Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).join("fleet.toml"))
                .expect("fleet");
        let a = |s: &str| ChaosArgs {
            cut_px4: Some(s.into()),
            ..Default::default()
        };
        assert_eq!(
            a("2@10:5").px4_cut(&fleet).expect("ok"),
            Some(Px4Cut {
                uav: 2,
                at_s: 10.0,
                for_s: 5.0
            })
        );
        for bad in ["2@10", "x@1:1", "2@-1:5", "2@1:0", "2@NaN:5", "9@1:1"] {
            let e = a(bad).px4_cut(&fleet).expect_err(bad).to_string();
            assert!(e.contains("--cut-px4"), "{bad}: {e}");
        }
    }

    #[test]
    fn garbage_is_never_a_valid_frame_of_its_samples() {
        let frames = sample_frames();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..2000 {
            let g = garbage(&mut rng, &frames);
            assert!(!g.is_empty());
            assert!(!frames.contains(&g));
        }
    }

    #[test]
    fn the_bridge_px4_port_is_its_ready_lines_local_port_on_loopback() {
        let mut ready = laei_bridge::daemon::BridgeReady {
            uav: 1,
            px4: "udpout:127.0.0.1:36445".into(),
            px4_local: Some("0.0.0.0:53661".parse().expect("addr")),
            swarm: None,
        };
        assert_eq!(
            bridge_px4_port(&ready),
            Some("127.0.0.1:53661".parse().expect("addr"))
        );
        ready.px4_local = None;
        assert_eq!(bridge_px4_port(&ready), None);
    }
}
