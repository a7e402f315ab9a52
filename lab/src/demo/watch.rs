//! Watching a demo fly: the mock's progress on the terminal, the bridges' exits, and the faults
//! injected on their schedule (the primary mothership killed and restarted, a rogue's guidance,
//! garbage sprayed at every socket).

use super::world::World;
use super::{DemoArgs, Setup, control};
use anyhow::Result;
use indicatif::{ProgressBar, ProgressStyle};
use laei_config::Fleet;
use std::collections::HashSet;
use std::net::SocketAddr;
use std::time::{Duration, Instant};
use tokio::net::UdpSocket;
use tokio::process::Child;

/// How the watch ended: each bridge's exit code (fleet order; `None`: still running), whether
/// the run timed out, and the garbage spray if one was started.
pub(super) struct Watched {
    pub(super) exits: Vec<Option<i32>>,
    pub(super) timed_out: bool,
    pub(super) spray: Option<tokio::task::JoinHandle<crate::demo_chaos::GarbageSent>>,
}

/// Watches the flight every 0.5 s, injecting each fault at its time, until every vehicle is done
/// or every bridge (but the killed ones) has exited, or `--timeout`; then gives the bridges their
/// grace to exit on their own.
pub(super) async fn watch(a: &DemoArgs, s: &Setup, w: &mut World) -> Result<Watched> {
    let pb = ProgressBar::new_spinner();
    pb.set_style(
        ProgressStyle::with_template("{spinner} {elapsed:>4} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_spinner()),
    );
    let mut flown: HashSet<u32> = HashSet::new();
    let mut exits: Vec<Option<i32>> = vec![None; w.bridges.len()];
    let deadline = Instant::now() + Duration::from_secs_f64(a.timeout);
    let mut last_log = Instant::now();
    let mut timed_out = false;
    let mut faults = Faults::default();
    loop {
        tokio::time::sleep(Duration::from_millis(500)).await;
        let t = s.started.elapsed().as_secs_f64();
        faults.inject(a, s, w, t).await?;
        poll_exits(&mut w.bridges, &mut exits);
        let status = control(w.ready.control, &serde_json::json!({"cmd": "status"})).await?;
        let (done, total, msg) = progress(&status, &mut flown);
        pb.set_message(msg.clone());
        pb.tick();
        if pb.is_hidden() && last_log.elapsed() > Duration::from_secs(5) {
            eprintln!("[{:5.1} s] {msg}", s.started.elapsed().as_secs_f64());
            last_log = Instant::now();
        }
        let all_exited = exits
            .iter()
            .enumerate()
            .all(|(i, e)| e.is_some() || s.killed.contains(&w.bridges[i].0));
        if (done == total && total > 0) || all_exited {
            break;
        }
        if Instant::now() > deadline {
            timed_out = true;
            break;
        }
    }
    pb.finish_and_clear();
    if !timed_out {
        await_exits(&mut w.bridges, &mut exits, &s.killed).await;
    }
    Ok(Watched {
        exits,
        timed_out,
        spray: faults.spray,
    })
}

/// The faults injected so far: the rogue's guidance sent, the garbage spray started.
#[derive(Default)]
struct Faults {
    rogue_sent: bool,
    spray: Option<tokio::task::JoinHandle<crate::demo_chaos::GarbageSent>>,
}

impl Faults {
    /// At `t` s into the run: kills the primary mothership and later restarts it, sends the
    /// rogue's guidance, starts the garbage spray — each once, when its time has come.
    async fn inject(&mut self, a: &DemoArgs, s: &Setup, w: &mut World, t: f64) -> Result<()> {
        if let (Some(sv), Some(at)) = (w.supervisors.as_mut(), s.kill_mothership_at) {
            if a.kill_mothership && sv.killed_at.is_none() && t >= at {
                sv.kill_primary(t).await;
                eprintln!("[{t:5.1} s] killed the primary mothership (SIGKILL)");
            }
            if let (Some(after), Some(k)) = (a.restart_mothership_after, sv.killed_at)
                && sv.restarted_at.is_none()
                && t >= k + after
            {
                sv.restart_primary(t).await?;
                eprintln!("[{t:5.1} s] restarted the primary mothership on its journal");
            }
        }
        if let Some(at) = a.rogue_at
            && !self.rogue_sent
            && t >= at
        {
            self.rogue_sent = true;
            send_rogue_guidance(&s.fleet, w.relay.addr).await?;
            eprintln!("[{t:5.1} s] a rogue endpoint sent unsigned and forged reassignments");
        }
        if let Some(at) = a.chaos.garbage_at
            && self.spray.is_none()
            && t >= at
        {
            let targets = spray_targets(
                &w.ready,
                &w.bridges_ready,
                w.relay.addr,
                w.supervisors.as_ref(),
            );
            eprintln!(
                "[{t:5.1} s] spraying garbage at {} UDP sockets and {} admin APIs for {} s",
                targets.udp.len(),
                targets.admin.len(),
                a.chaos.garbage_for
            );
            self.spray = Some(tokio::spawn(crate::demo_chaos::spray(
                targets,
                a.chaos.garbage_for,
                a.chaos.garbage_rate,
                7,
            )));
        }
        Ok(())
    }
}

/// Records the exit codes of bridges that have exited since the last look.
fn poll_exits(bridges: &mut [(u32, Child)], exits: &mut [Option<i32>]) {
    for ((_, child), exit) in bridges.iter_mut().zip(exits.iter_mut()) {
        if exit.is_none()
            && let Ok(Some(status)) = child.try_wait()
        {
            *exit = Some(status.code().unwrap_or(-1));
        }
    }
}

/// A rogue on the swarm link: a high-term supervisor heartbeat and, for every UAV, a
/// reassignment to the geofence's corner, once unsigned and once signed with a key of its own.
async fn send_rogue_guidance(fleet: &Fleet, relay: SocketAddr) -> Result<()> {
    use laei_proto::dialect as ld;
    let sock = UdpSocket::bind("127.0.0.1:0").await?;
    let forged = {
        let mut k = [0x5au8; 32];
        k[0] = 1;
        laei_proto::SigningKey::from_bytes(k)
    };
    let [x0, y0, ..] = fleet.mission.bounds;
    for key in [None, Some(forged)] {
        let mut codec = laei_proto::Codec::new(66, laei_proto::SUPERVISOR_COMPONENT, key);
        let ts = laei_proto::signing_timestamp_now();
        let mut msgs = vec![ld::MavMessage::LAEI_SUPERVISOR_HEARTBEAT(
            ld::LAEI_SUPERVISOR_HEARTBEAT_DATA {
                term: 1000,
                epoch: 1000,
                failed: [0; 32],
                supervisor_id: 66,
                role: ld::LaeiSupervisorRole::LAEI_SUPERVISOR_ROLE_PRIMARY,
                state: ld::LaeiSupervisorState::LAEI_SUPERVISOR_STATE_ACTIVE,
                recoveries: 0,
                fleet_hash: 0,
            },
        )];
        for u in &fleet.uavs {
            msgs.push(ld::MavMessage::LAEI_GOAL_ASSIGNMENT(
                ld::LAEI_GOAL_ASSIGNMENT_DATA {
                    term: 1000,
                    epoch: 1000,
                    goal_x: x0 as f32,
                    goal_y: y0 as f32,
                    target_uav: u8::try_from(u.id).unwrap_or(0),
                    goal_id: 99,
                },
            ));
        }
        for m in &msgs {
            sock.send_to(&codec.encode(m, ts), relay).await?;
        }
    }
    Ok(())
}

/// The watcher's line from the mock's status: how many vehicles are in each mode, collisions,
/// and how many are done (killed, or flown and disarmed again); `flown` collects every vehicle
/// seen armed. Returns (done, vehicles, line).
fn progress(status: &serde_json::Value, flown: &mut HashSet<u32>) -> (usize, usize, String) {
    let vehicles = status["vehicles"].as_array().cloned().unwrap_or_default();
    let mut done = 0;
    let mut counts = std::collections::BTreeMap::<String, usize>::new();
    for v in &vehicles {
        let id = v["id"].as_u64().unwrap_or(0) as u32;
        let armed = v["armed"].as_bool().unwrap_or(false);
        let dead = v["killed"].as_bool().unwrap_or(false);
        if armed {
            flown.insert(id);
        }
        let mode = v["mode"].as_str().unwrap_or("?").to_string();
        *counts
            .entry(if dead {
                "killed".into()
            } else if armed {
                mode
            } else {
                "disarmed".into()
            })
            .or_default() += 1;
        if dead || (flown.contains(&id) && !armed) {
            done += 1;
        }
    }
    let summary: Vec<String> = counts.iter().map(|(k, n)| format!("{n} {k}")).collect();
    let msg = format!(
        "{} | collisions {} | {done}/{} done",
        summary.join(", "),
        status["collisions"],
        vehicles.len()
    );
    (done, vehicles.len(), msg)
}

/// Every socket of the run the garbage goes to: the mock's vehicles, each bridge's PX4 side (from
/// its READY line), the relay, and the supervisors' admin APIs.
fn spray_targets(
    mock: &laei_mock_px4::Ready,
    bridges: &crate::launch::ReadyBridges,
    relay: SocketAddr,
    supervisors: Option<&crate::demo_supervisors::Supervisors>,
) -> crate::demo_chaos::GarbageTargets {
    let mut targets = crate::demo_chaos::GarbageTargets::default();
    targets.udp.extend(mock.vehicles.iter().map(|v| v.listen));
    if let Ok(r) = bridges.lock() {
        targets
            .udp
            .extend(r.values().filter_map(crate::demo_chaos::bridge_px4_port));
    }
    targets.udp.push(relay);
    if let Some(s) = supervisors {
        targets.admin.extend(
            s.admins()
                .iter()
                .filter_map(|a| a.parse::<SocketAddr>().ok()),
        );
    }
    targets
}

/// The mock sees the disarm first: gives each bridge (but the killed ones) up to 5 s to notice
/// and exit by itself.
async fn await_exits(
    bridges: &mut [(u32, Child)],
    exits: &mut [Option<i32>],
    killed: &HashSet<u32>,
) {
    let grace = Instant::now() + Duration::from_secs(5);
    while Instant::now() < grace {
        poll_exits(bridges, exits);
        if exits
            .iter()
            .enumerate()
            .all(|(i, e)| e.is_some() || killed.contains(&bridges[i].0))
        {
            return;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}
