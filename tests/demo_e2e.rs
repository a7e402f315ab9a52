//! The README's main command, end to end: five real `laei bridge` processes fly the shipped
//! fleet against a real `laei mock-px4` process over loopback UDP MAVLink.

use laei_link::MavMessage;
use std::process::Command;

fn demo(args: &[&str]) -> (std::process::Output, serde_json::Value, tempfile::TempDir) {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = Command::new(env!("CARGO_BIN_EXE_laei"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["demo", "--out"])
        .arg(dir.path())
        // Demos run in parallel here: no fixed GCS ports, nothing sent to a real GCS on 14550.
        .args(["--gcs-base", "0", "--gcs-remote", "none"])
        .args(args)
        .output()
        .expect("run laei demo");
    let summary = std::fs::read(dir.path().join("summary.json")).unwrap_or_else(|_| {
        panic!(
            "no summary.json; stdout:\n{}\nstderr:\n{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        )
    });
    (
        out,
        serde_json::from_slice(&summary).expect("summary.json is JSON"),
        dir,
    )
}

#[test]
fn demo_flies_every_uav_to_its_goal_without_collisions() {
    let (out, summary, dir) = demo(&[]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "demo failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Signed by default (issue 19), with a fresh key.
    assert_eq!(summary["signed"], true, "{summary}");
    assert!(dir.path().join("swarm.key").exists());
    let uavs = summary["uavs"].as_array().expect("uavs");
    assert_eq!(uavs.len(), 5);
    for u in uavs {
        assert_eq!(u["reached"], true, "{u}");
        assert_eq!(u["collisions"], 0, "{u}");
        assert!(u["time_s"].as_f64().expect("time_s") > 0.0);
        assert!(
            u["min_separation_m"].as_f64().expect("min_separation_m") > 1.0,
            "{u}"
        );
        assert_eq!(
            u["bridge_exit"], 0,
            "bridge exits cleanly after landing: {u}"
        );
    }
    assert!(stdout.contains("reached"), "prints the table");
    for name in ["trajectories.svg", "trajectories.png", "world.json"] {
        assert!(dir.path().join(name).exists(), "{name}");
    }
    // Each tlog holds both directions: PX4's heartbeat and the bridge's setpoints.
    for id in 1..=5 {
        let bytes = std::fs::read(dir.path().join(format!("vehicle-{id}.tlog"))).expect("tlog");
        let (frames, stats) = laei_link::tlog::read_tlog(&bytes);
        assert_eq!(stats.crc_errors, 0);
        assert!(
            frames
                .iter()
                .any(|(_, f)| f.header.component_id == 1
                    && matches!(f.msg, MavMessage::HEARTBEAT(_)))
        );
        assert!(frames.iter().any(|(_, f)| f.header.component_id == 191
            && matches!(f.msg, MavMessage::SET_POSITION_TARGET_LOCAL_NED(_))));
        // `[px4] mute_streams`: the bridge asked ATTITUDE (30) and GLOBAL_POSITION_INT (33) off
        // on its link, and PX4 stopped sending them, the rest of its streams going on.
        for id in [30u32, 33] {
            let asked = frames.iter().find_map(|(t, f)| match &f.msg {
                MavMessage::COMMAND_LONG(c)
                    if f.header.component_id == 191
                        && c.command
                            == mavlink::dialects::common::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL
                        && c.param1 == id as f32 =>
                {
                    Some((*t, c.param2))
                }
                _ => None,
            });
            let (at, interval) = asked.unwrap_or_else(|| panic!("message {id}: no request"));
            assert_eq!(interval, -1.0);
            let after = |t: &u64| *t > at + 200_000;
            let kept = frames
                .iter()
                .filter(|(t, f)| after(t) && mavlink::Message::message_id(&f.msg) == id)
                .count();
            assert_eq!(kept, 0, "message {id} still streamed after it was muted");
            assert!(
                frames
                    .iter()
                    .filter(|(t, f)| after(t) && matches!(f.msg, MavMessage::LOCAL_POSITION_NED(_)))
                    .count()
                    > 100,
                "positions keep coming"
            );
        }
    }
    // …and pymavlink's mavlogdump reads them.
    let python = std::env::var("LAEI_PYTHON")
        .unwrap_or_else(|_| format!("{}/.venv/bin/python", env!("CARGO_MANIFEST_DIR")));
    let dump = Command::new(python)
        .args([
            "-m",
            "pymavlink.tools.mavlogdump",
            "--types",
            "HEARTBEAT,SET_POSITION_TARGET_LOCAL_NED",
        ])
        .arg(dir.path().join("vehicle-1.tlog"))
        .output()
        .expect("run mavlogdump (./scripts/test.sh sets up .venv with pymavlink)");
    let text = String::from_utf8_lossy(&dump.stdout);
    assert!(
        dump.status.success(),
        "{}",
        String::from_utf8_lossy(&dump.stderr)
    );
    assert!(
        text.contains("HEARTBEAT {type : 2, autopilot : 12"),
        "PX4's heartbeat in the dump"
    );
    assert!(
        text.contains("SET_POSITION_TARGET_LOCAL_NED"),
        "the bridge's setpoints in the dump"
    );
    same_decisions_in_process(&summary);
}

/// One control pipeline (issue 18): the canonical mission flown in process (`laei_sim::fly`: the
/// same bridge, mock and supervisor cores on a virtual clock, every output delivered) makes the
/// same decisions as the five processes of `laei demo`: the same goal for every UAV at the end,
/// every UAV there, no collision, and paths of the same length up to the processes' timing.
fn same_decisions_in_process(summary: &serde_json::Value) {
    let root = env!("CARGO_MANIFEST_DIR");
    let fleet = laei_config::Fleet::load(std::path::Path::new(&format!("{root}/fleet.toml")))
        .expect("fleet.toml");
    let model = laei_policy::Policy::load_dir(std::path::Path::new(&format!("{root}/models/laei")))
        .expect("the shipped model")
        .model();
    let opts = laei_sim::SimOptions {
        policy: Some(model),
        supervisor: true,
        ..Default::default()
    };
    let flown = laei_sim::fly(&fleet, &opts).expect("in-process mission");
    assert!(flown.finished, "in process: {:?}", flown.phases);
    let metrics = laei_sim::evaluate_against(&fleet, &flown.report, &flown.final_goals);
    let demo_goals = summary["final_goals"].as_array().expect("final_goals");
    let demo_uavs = summary["uavs"].as_array().expect("uavs");
    for (i, m) in metrics.iter().enumerate() {
        let g = flown.final_goals[i];
        let d = &demo_goals[i];
        let (dx, dy) = (d[0].as_f64().expect("x"), d[1].as_f64().expect("y"));
        assert!(
            (g.x - dx).abs() < 1e-6 && (g.y - dy).abs() < 1e-6,
            "UAV {}: in process it ends at goal ({}, {}), in the demo at ({dx}, {dy})",
            m.id,
            g.x,
            g.y
        );
        assert!(m.reached && m.collisions == 0, "in process: {m:?}");
        let demo_path = demo_uavs[i]["path_length_m"]
            .as_f64()
            .expect("path_length_m");
        let ratio = m.path_length_m / demo_path;
        assert!(
            (0.8..1.25).contains(&ratio),
            "UAV {}: path {:.1} m in process, {demo_path:.1} m in the demo",
            m.id,
            m.path_length_m
        );
    }
}

fn assert_ok(out: &std::process::Output) {
    assert!(
        out.status.success(),
        "demo failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

fn read_json(path: &std::path::Path) -> serde_json::Value {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_slice(&bytes).expect("JSON")
}

/// Issue #4, end to end (1): UAV 3 killed mid-mission → the mothership detects it within 2 s of
/// its last state, sends recovery goals, the four survivors reach them with 0 collisions.
#[test]
fn a_uav_killed_mid_mission_is_detected_and_the_survivors_reach_recovery_goals() {
    let (out, summary, dir) = demo(&["--kill-uav", "3", "--at", "12"]);
    assert_ok(&out);
    for u in summary["uavs"].as_array().expect("uavs") {
        assert_eq!(u["collisions"], 0, "{u}");
        if u["id"] == 3 {
            assert_eq!(u["killed"], true);
        } else {
            // `reached` is judged against the goal each bridge flew to at the end.
            assert_eq!(u["reached"], true, "{u}");
        }
    }
    let sup = &summary["supervision"];
    assert_eq!(sup["detections"], 1, "{sup}");
    assert!(sup["recoveries"].as_u64() >= Some(1), "{sup}");
    let primary = read_json(&dir.path().join("mothership-primary.json"));
    let failed = primary["events"]
        .as_array()
        .expect("events")
        .iter()
        .find(|e| e["event"] == "uav_failed" && e["id"] == 3)
        .expect("UAV 3 detected");
    // Detected by silence: `silent_s` is the time since its last state.
    assert!(
        failed["silent_s"].as_f64().expect("silent_s") <= 2.0,
        "{failed}"
    );
    // Every survivor acknowledged the recovery epoch and flies it.
    for id in [1, 2, 4, 5] {
        let b = read_json(&dir.path().join(format!("bridge-{id}.json")));
        assert!(
            b["final_epoch"].as_u64() >= primary["epoch"].as_u64(),
            "{b}"
        );
    }
}

/// Issue #4, end to end (2), (3) and (5): the primary is killed (SIGKILL) → the backup takes over
/// within 3 s with a higher term, no UAV stops flying, the assignments are preserved; the primary
/// restarted on its journal resumes its epoch and steps down to the backup's term.
#[test]
fn the_backup_takes_over_from_a_killed_primary_which_returns_and_steps_down() {
    let (out, summary, dir) = demo(&[
        "--kill-mothership",
        "--at",
        "8",
        "--restart-mothership-after",
        "6",
    ]);
    assert_ok(&out);
    for u in summary["uavs"].as_array().expect("uavs") {
        assert_eq!(u["collisions"], 0, "{u}");
        assert_eq!(u["reached"], true, "{u}");
    }
    let sup = &summary["supervision"];
    assert_eq!(sup["takeovers"], 1, "{sup}");
    assert_eq!(sup["step_downs"], 1, "{sup}");
    let backup = read_json(&dir.path().join("mothership-backup.json"));
    let took = backup["events"]
        .as_array()
        .expect("events")
        .iter()
        .find(|e| e["event"] == "took_over")
        .expect("took over");
    assert!(took["silent_s"].as_f64().expect("silent_s") < 3.0, "{took}");
    assert_eq!(took["term"], 2);
    let primary = read_json(&dir.path().join("mothership-primary.json"));
    assert_eq!(primary["resumed_from_journal"], true, "{primary}");
    assert_eq!(primary["active_at_end"], false, "{primary}");
    assert_eq!(primary["term"], 2, "{primary}");
    for id in 1..=5 {
        let b = read_json(&dir.path().join(format!("bridge-{id}.json")));
        // Re-associated to the backup's term; the assignment (epoch) survived the takeover.
        assert_eq!(b["final_term"], 2, "{b}");
        assert!(b["final_epoch"].as_u64() >= Some(1), "{b}");
    }
}

/// Issue #4, end to end (4): with the swarm link signed (the default), a rogue endpoint's unsigned
/// and forged reassignments (and its high-term heartbeat) are refused and counted by every bridge.
#[test]
fn a_rogue_reassignment_is_refused_on_a_signed_link() {
    let (out, summary, dir) = demo(&["--rogue-at", "8"]);
    assert_ok(&out);
    for u in summary["uavs"].as_array().expect("uavs") {
        assert_eq!(u["collisions"], 0, "{u}");
        assert_eq!(u["reached"], true, "{u}");
    }
    for id in 1..=5 {
        let b = read_json(&dir.path().join(format!("bridge-{id}.json")));
        // 1 heartbeat + 5 assignments, unsigned and forged.
        assert!(b["swarm_auth_rejected"].as_u64() >= Some(12), "{b}");
        assert_eq!(b["final_term"], 1, "{b}");
    }
    let key = std::fs::read_to_string(dir.path().join("swarm.key")).expect("key");
    for log in ["mothership-primary.log", "bridge-1.log"] {
        let text = std::fs::read_to_string(dir.path().join(log)).expect("log");
        assert!(!text.contains(key.trim()), "{log} shows the key");
    }
}

/// Chaos on the swarm link (issue #6): 20 % loss and 200 ± 20 ms latency at the relay. The
/// mission completes with 0 collisions, and the relay really dropped a fifth. The link is signed
/// (the default): the jitter reorders frames, and the replay window takes them (issue 19).
#[test]
fn the_mission_completes_on_a_swarm_link_with_20_percent_loss_and_200_ms_latency() {
    let (out, summary, dir) = demo(&[
        "--swarm-loss",
        "0.2",
        "--swarm-latency-ms",
        "200",
        "--swarm-jitter-ms",
        "20",
    ]);
    assert_ok(&out);
    for u in summary["uavs"].as_array().expect("uavs") {
        assert_eq!(u["reached"], true, "{u}");
        assert_eq!(u["collisions"], 0, "{u}");
    }
    let imp = &summary["swarm_impairment"];
    let received = imp["received"].as_f64().expect("received");
    let lost = imp["lost"].as_f64().expect("lost");
    assert!(received > 1000.0, "{imp}");
    assert!((lost / received - 0.2).abs() < 0.03, "{imp}");
    assert_eq!(summary["signed"], true);
    for id in 1..=5 {
        let b = read_json(&dir.path().join(format!("bridge-{id}.json")));
        assert_eq!(b["swarm_auth_rejected"], 0, "reordered frames refused: {b}");
    }
}

/// Chaos (issue #6): the supervisors' links cut for 10 s mid-flight. The bridges fly on in
/// fallback autonomy, re-associate when the link returns, and no goal, epoch or UAV is lost: the
/// supervisors do not mistake their own deafness for failures.
#[test]
fn a_10_s_cut_of_the_supervisor_links_loses_no_goal_and_fails_no_uav() {
    let (out, summary, dir) = demo(&[
        "--swarm-cut-at",
        "8",
        "--swarm-cut-for",
        "10",
        "--swarm-cut-supervisors",
    ]);
    assert_ok(&out);
    let sup = &summary["supervision"];
    assert_eq!(sup["detections"], 0, "{sup}");
    assert_eq!(sup["recoveries"], 0, "{sup}");
    assert!(summary["swarm_impairment"]["cut_dropped"].as_u64() > Some(100));
    for (k, u) in summary["uavs"].as_array().expect("uavs").iter().enumerate() {
        assert_eq!(u["reached"], true, "{u}");
        assert_eq!(u["collisions"], 0, "{u}");
        let b = read_json(&dir.path().join(format!("bridge-{}.json", k + 1)));
        assert!(b["guidance"]["fallbacks"].as_u64() >= Some(1), "{b}");
        assert!(b["guidance"]["reassociations"].as_u64() >= Some(2), "{b}");
        assert_eq!(b["final_epoch"], 1, "the assignment survived: {b}");
    }
}

/// Chaos (issue #6): UAV 2's PX4 link cut both ways for 5 s mid-flight. PX4 (the mock) loses the
/// setpoint stream and flies its offboard-loss failsafe (AUTO.RTL after COM_OF_LOSS_T = 1 s, then
/// lands and disarms); the bridge reports the lost link, yields to the failsafe, never asks for
/// OFFBOARD again nor streams to the vehicle in RTL, and exits with status 3 once PX4 has landed
/// it. The mothership fails UAV 2 and the other four fly recovery goals with 0 collisions.
#[test]
fn a_5_s_px4_link_cut_lets_the_failsafe_fly_and_the_swarm_recovers_without_it() {
    let (out, summary, _dir) = demo(&["--cut-px4", "2@10:5"]);
    assert_ok(&out);
    let cut = &summary["px4_cut"];
    assert_eq!(cut["bridge_reported_link_lost"], true, "{cut}");
    assert_eq!(cut["px4_failsafe_rtl_seen"], true, "{cut}");
    assert_eq!(cut["bridge_final_phase"], "yielded", "{cut}");
    // It stops when its stream stops (no position, past COM_OF_LOSS_T) or when it sees PX4's
    // failsafe, whichever it learns first; either way it never takes the vehicle back.
    assert!(
        cut["bridge_yield_kind"].as_str().is_some_and(|k| [
            "own_stall",
            "failsafe",
            "px4_link_lost"
        ]
        .contains(&k)),
        "{cut}"
    );
    assert_eq!(cut["bridge_set_mode_after_failsafe"], 0, "{cut}");
    assert_eq!(cut["bridge_setpoints_after_failsafe"], 0, "{cut}");
    assert_eq!(cut["px4_final"]["armed"], false, "PX4 landed it: {cut}");
    for u in summary["uavs"].as_array().expect("uavs") {
        assert_eq!(u["collisions"], 0, "{u}");
        if u["id"] == 2 {
            assert_eq!(u["bridge_exit"], 3, "{u}");
        } else {
            assert_eq!(u["reached"], true, "{u}");
            assert_eq!(u["bridge_exit"], 0, "{u}");
        }
    }
    let sup = &summary["supervision"];
    assert!(sup["detections"].as_u64() >= Some(1), "{sup}");
    assert!(sup["recoveries"].as_u64() >= Some(1), "{sup}");
}

/// Chaos (issue #6): for 5 s mid-flight, garbage (random bytes, truncated and corrupted frames,
/// runs of start markers) at every UDP socket — each vehicle's PX4 port, each bridge's PX4 port,
/// the relay and through it every bridge's and mothership's swarm socket — and HTTP junk at the
/// admin APIs. The mission completes; every process survives and counted what it dropped.
#[test]
fn garbage_on_every_socket_while_flying_is_dropped_counted_and_survived() {
    let (out, summary, _dir) = demo(&["--garbage-at", "8", "--garbage-for", "5"]);
    assert_ok(&out);
    let g = &summary["garbage"];
    assert_eq!(g["every_process_survived"], true, "{g}");
    assert!(g["sent"]["datagrams"].as_u64() > Some(3000), "{g}");
    assert!(g["sent"]["udp_targets"].as_u64() >= Some(11), "{g}");
    assert!(g["sent"]["admin_requests"].as_u64() >= Some(20), "{g}");
    assert_eq!(
        g["sent"]["admin_requests"], g["sent"]["admin_answered"],
        "{g}"
    );
    for v in g["mock"].as_array().expect("mock") {
        assert!(v["rx_garbage_bytes"].as_u64() > Some(0), "{v}");
    }
    for b in g["bridges"].as_array().expect("bridges") {
        // The bridges' `udpout` PX4 sockets are connected to the mock: the kernel drops what
        // anyone else sends there (link/tests/transport.rs), so none of it reaches a bridge.
        assert_eq!(b["px4_garbage_bytes"], 0, "{b}");
        assert_eq!(b["px4_bad_frames"], 0, "{b}");
        assert!(b["swarm_rejected"].as_u64() > Some(0), "{b}");
    }
    for m in g["motherships"].as_array().expect("motherships") {
        let rejected: u64 = m["swarm_rejected"]
            .as_object()
            .map(|o| o.values().filter_map(|v| v.as_u64()).sum())
            .unwrap_or(0);
        assert!(rejected > 0, "{m}");
    }
    for u in summary["uavs"].as_array().expect("uavs") {
        assert_eq!(u["reached"], true, "{u}");
        assert_eq!(u["collisions"], 0, "{u}");
    }
}

/// Every process below `pid` (children, their children, …), from /proc.
fn descendants(pid: u32) -> Vec<u32> {
    let mut found = Vec::new();
    let mut todo = vec![pid];
    while let Some(p) = todo.pop() {
        let Ok(tasks) = std::fs::read_dir(format!("/proc/{p}/task")) else {
            continue;
        };
        for t in tasks.flatten() {
            let kids = std::fs::read_to_string(t.path().join("children")).unwrap_or_default();
            for k in kids.split_whitespace().filter_map(|k| k.parse().ok()) {
                found.push(k);
                todo.push(k);
            }
        }
    }
    found
}

/// A process that still runs (not gone, not a zombie waiting for its reaper).
fn running(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|s| {
            let state = s.rsplit_once(')')?.1.split_whitespace().next()?.to_owned();
            Some(state != "Z" && state != "X")
        })
        .unwrap_or(false)
}

#[test]
fn a_sigkilled_demo_leaves_no_mock_bridge_or_mothership_flying() {
    use std::io::BufRead;
    let dir = tempfile::tempdir().expect("tempdir");
    let mut demo = Command::new(env!("CARGO_BIN_EXE_laei"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["demo", "--out"])
        .arg(dir.path())
        // Demos run in parallel here: no fixed GCS ports, nothing sent to a real GCS on 14550.
        .args(["--gcs-base", "0", "--gcs-remote", "none"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("run laei demo");
    let stderr = demo.stderr.take().expect("stderr piped");
    // The motherships start after the mock and before the bridges: wait for them, then for the
    // five bridges to be there too.
    let mut lines = std::io::BufReader::new(stderr).lines();
    let up = lines
        .by_ref()
        .map_while(Result::ok)
        .any(|l| l.contains("motherships up"));
    assert!(up, "the demo never started its motherships");
    let pid = demo.id();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    let children = loop {
        let d = descendants(pid);
        // mock + 2 motherships + 5 bridges
        if d.len() >= 8 || std::time::Instant::now() > deadline {
            break d;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    assert!(children.len() >= 8, "children of the demo: {children:?}");
    demo.kill().expect("SIGKILL the demo");
    let _ = demo.wait();
    // Each child sees its stdin pipe close and exits; they are reparented, so poll /proc.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    let mut left: Vec<u32> = children.clone();
    while !left.is_empty() && std::time::Instant::now() < deadline {
        left.retain(|p| running(*p));
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    assert!(
        left.is_empty(),
        "still running after the demo was SIGKILLed: {left:?}"
    );
}
