//! The model check: a breadth-first search over every interleaving, up to `DEPTH` events from
//! each of the mission's phases, of what PX4, the link, an operator and the bridge's own loop can
//! do, run through the real [`Bridge`] core (the fallback controller with its horizontal command
//! switched off: the authority rules do not depend on it). PX4 is an adversary: its heartbeat may
//! show any arming state in any mode the bridge may see, a pilot may change either without a
//! heartbeat showing it yet, ACKs are accepted, denied, temporarily rejected or lost, positions
//! come or stop, and the loop runs or stalls. States are merged by what the state machine keeps
//! (times relative to now). Every transition is checked against:
//!
//! 1. no ARM after a disarm the bridge did not ask for, within a launch;
//! 2. no PX4 command and no setpoint after a mode or arming change it did not ask for, once a
//!    heartbeat has shown it; before one shows it, no repeated copy of a command;
//! 3. nothing but heartbeats to PX4 once yielded;
//! 4. at most `arm_attempts` ARMs per launch;
//! 5. an operator's HOLD, LAND or RTL accepted in every phase from the launch to the mission,
//!    and no ARM or OFFBOARD request after it in that launch.

use super::*;
use std::collections::HashMap;

/// Events from each seed phase (the issue asks for at least 10).
const DEPTH: usize = 10;
/// How far a running loop's tick advances time, and a stalled one's.
const TICK_MS: u64 = 800;
const STALL_MS: u64 = 2000;

/// The heartbeats explored: one mode of each class (`mode_class`); ALTCTL and TAKEOFF are
/// POSCTL's class, which `modes_of_one_class_are_judged_alike` checks against the rule itself.
const EXPLORED_MODES: [Px4Mode; 5] = [
    Px4Mode::OFFBOARD,
    Px4Mode::POSCTL,
    Px4Mode::LOITER,
    Px4Mode::RTL,
    Px4Mode::LAND,
];

/// PX4's truth (which the bridge sees only through heartbeats and status messages).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
struct Env {
    armed: bool,
    mode: Px4Mode,
    air: bool,
    prearm: bool,
    position: bool,
}

/// What the properties remember of the current launch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
struct Ghost {
    asked_arm: bool,
    asked_disarm: bool,
    asked_offboard: bool,
    asked_land: bool,
    asked_rtl: bool,
    /// An arming or mode change nobody asked the bridge's PX4 for, shown in a heartbeat; not
    /// shown yet; a disarm among them.
    outside_shown: bool,
    outside_silent: bool,
    outside_disarm: bool,
    arms: u32,
    /// An operator's HOLD, LAND or RTL was accepted in this launch.
    stopped: bool,
    /// PX4 armed on this launch's ARM; on the last ARM sent.
    armed_by_us: bool,
    arm_took: bool,
    /// The last ARM_DISARM sent was an ARM (not a DISARM).
    last_was_arm: bool,
    /// A heartbeat has arrived since the last command went out, showing no outside change.
    vouched: bool,
    /// What the last heartbeat showed (armed, mode).
    seen: Option<(bool, Px4Mode)>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Ev {
    /// A heartbeat showing this (PX4's state becomes it).
    Heartbeat {
        armed: bool,
        mode: Px4Mode,
    },
    /// PX4's state changes, no heartbeat yet (a pilot's switch, an arm or disarm).
    Silent {
        armed: bool,
        mode: Px4Mode,
    },
    /// A heartbeat showing PX4's state as it is.
    Reveal,
    Air(bool),
    Prearm(bool),
    Position(bool),
    Ack(MavResult),
    Operator(ld::LaeiCommand),
    Tick,
    Stall,
}

#[derive(Clone)]
struct Node {
    bridge: Bridge,
    now: u64,
    env: Env,
    ghost: Ghost,
    /// Changes of PX4's state (heartbeats that change it, silent changes, landed state, pre-arm,
    /// position) still allowed on this path, and operator commands.
    budget: u8,
    commands: u8,
}

/// Operator commands on one path.
const OPERATOR_COMMANDS: u8 = 2;

/// Changes of PX4's state on one path: every interleaving of up to `DEPTH` events with up to
/// this many of them.
const ENV_CHANGES: u8 = 4;

/// Whether `ev` changes PX4's state in `n`.
fn changes_env(n: &Node, ev: Ev) -> bool {
    match ev {
        Ev::Heartbeat { armed, mode } => armed != n.env.armed || mode != n.env.mode,
        Ev::Silent { .. } | Ev::Air(_) | Ev::Prearm(_) | Ev::Position(_) => true,
        _ => false,
    }
}

/// POSCTL, ALTCTL and TAKEOFF are one class to every rule (a mode nobody asked for, not a
/// failsafe's): states that differ only by which of them are merged.
fn mode_class(m: Option<Px4Mode>) -> Option<Px4Mode> {
    m.map(|m| {
        if m == Px4Mode::ALTCTL || m == Px4Mode::TAKEOFF {
            Px4Mode::POSCTL
        } else {
            m
        }
    })
}

/// A property broken: what, after which events.
#[derive(Debug)]
struct Violation {
    property: &'static str,
    trace: Vec<(Ev, &'static str)>,
    detail: String,
}

fn events(n: &Node) -> Vec<Ev> {
    let mut v = Vec::new();
    for armed in [false, true] {
        for mode in EXPLORED_MODES {
            v.push(Ev::Heartbeat { armed, mode });
        }
    }
    let e = n.env;
    v.push(Ev::Silent {
        armed: !e.armed,
        mode: e.mode,
    });
    v.push(Ev::Silent {
        armed: e.armed,
        mode: Px4Mode::POSCTL,
    });
    v.push(Ev::Reveal);
    v.push(Ev::Air(!e.air));
    v.push(Ev::Prearm(!e.prearm));
    v.push(Ev::Position(!e.position));
    if let Some(cmd) = n.bridge.commands.in_flight() {
        v.push(Ev::Ack(MavResult::MAV_RESULT_ACCEPTED));
        // PX4 does not refuse an ARM it has carried out.
        if !(cmd == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM
            && n.ghost.last_was_arm
            && n.ghost.arm_took)
        {
            v.push(Ev::Ack(MavResult::MAV_RESULT_DENIED));
            v.push(Ev::Ack(MavResult::MAV_RESULT_TEMPORARILY_REJECTED));
        }
    }
    use ld::LaeiCommand::*;
    for c in [
        LAEI_COMMAND_LAUNCH,
        LAEI_COMMAND_START,
        LAEI_COMMAND_HOLD,
        LAEI_COMMAND_LAND,
        LAEI_COMMAND_RTL,
    ] {
        v.push(Ev::Operator(c));
    }
    v.push(Ev::Tick);
    v.push(Ev::Stall);
    v
}

fn launched(p: &Phase) -> bool {
    !matches!(
        p,
        Phase::WaitPx4
            | Phase::WaitPosition
            | Phase::Ready
            | Phase::Landed { .. }
            | Phase::Yielded { .. }
    )
}

fn status_of(armed: bool) -> MavState {
    if armed {
        MavState::MAV_STATE_ACTIVE
    } else {
        MavState::MAV_STATE_STANDBY
    }
}

/// Whether a change of PX4's (armed, mode) from `from` to `to` is one nobody asked this
/// bridge's PX4 for, and whether it is a disarm.
fn unasked(g: &Ghost, from: (bool, Px4Mode), to: (bool, Px4Mode), air: bool) -> (bool, bool) {
    let mut outside = to.0 && !from.0 && !g.asked_arm;
    let mut disarm = false;
    if !to.0 && from.0 {
        // PX4 disarms by itself once landed: what NAV_LAND asks for.
        let landed_itself = !air && g.asked_land;
        if !(g.asked_disarm || landed_itself) {
            outside = true;
            disarm = true;
        }
    }
    if to.1 != from.1 {
        let asked = (to.1 == Px4Mode::OFFBOARD && g.asked_offboard)
            || (to.1 == Px4Mode::LAND && g.asked_land)
            || (to.1 == Px4Mode::RTL && g.asked_rtl);
        outside |= !asked;
    }
    (outside, disarm)
}

/// PX4's state moves from `n.env` to `to` (no heartbeat yet).
fn judge_change(n: &mut Node, to: Env) {
    let (outside, disarm) = unasked(
        &n.ghost,
        (n.env.armed, n.env.mode),
        (to.armed, to.mode),
        n.env.air,
    );
    if outside && launched(n.bridge.phase()) {
        n.ghost.outside_silent = true;
        // Property 1 is about a vehicle this launch armed.
        n.ghost.outside_disarm |= disarm && n.ghost.armed_by_us;
    }
    if to.armed && !n.env.armed {
        n.ghost.armed_by_us = n.ghost.asked_arm;
        n.ghost.arm_took = n.ghost.asked_arm;
    }
    n.env = to;
}

/// A heartbeat shows PX4's state: a change from the last one shown that nobody asked for is
/// one the bridge can know of.
fn judge_shown(n: &mut Node) {
    let shown = (n.env.armed, n.env.mode);
    if let Some(seen) = n.ghost.seen {
        let (outside, _) = unasked(&n.ghost, seen, shown, n.env.air);
        if outside && launched(n.bridge.phase()) {
            n.ghost.outside_shown = true;
        }
    }
    n.ghost.seen = Some(shown);
    n.ghost.vouched = !n.ghost.outside_shown;
    // Whatever changed unseen is now shown (or undone).
    n.ghost.outside_silent = false;
}

fn deliver(b: &mut Bridge, t: u64, msg: &MavMessage) -> Vec<Output> {
    b.on_mavlink(ms(t), &PX4, msg)
}

fn heartbeat_of(env: Env) -> MavMessage {
    heartbeat(env.mode, env.armed, status_of(env.armed))
}

/// What PX4 streams between ticks, and the leader's heartbeat.
fn streams(n: &mut Node) -> Vec<Output> {
    let (t, e) = (n.now, n.env);
    let b = &mut n.bridge;
    let mut out = supervisor_heartbeat(b, t, 1);
    let health = if e.prearm {
        MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK
    } else {
        MavSysStatusSensor::empty()
    };
    out.extend(deliver(
        b,
        t,
        &MavMessage::SYS_STATUS(SYS_STATUS_DATA {
            onboard_control_sensors_health: health,
            battery_remaining: 90,
            ..Default::default()
        }),
    ));
    let landed_state = if e.air {
        MavLandedState::MAV_LANDED_STATE_IN_AIR
    } else {
        MavLandedState::MAV_LANDED_STATE_ON_GROUND
    };
    out.extend(deliver(
        b,
        t,
        &MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
            landed_state,
            ..Default::default()
        }),
    ));
    if e.position {
        out.extend(deliver(
            b,
            t,
            &MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                time_boot_ms: t as u32,
                z: if e.air { -5.0 } else { 0.0 },
                ..Default::default()
            }),
        ));
    }
    out
}

/// Applies `ev` to `n`: the outputs, and a broken property if any.
fn step(n: &mut Node, ev: Ev, seq: &mut u32) -> Result<(), (&'static str, String)> {
    let before = n.bridge.phase().clone();
    let mut out = Vec::new();
    let mut accepted_stop = None;
    match ev {
        Ev::Heartbeat { armed, mode } => {
            let to = Env {
                armed,
                mode,
                ..n.env
            };
            judge_change(n, to);
            judge_shown(n);
            out = deliver(&mut n.bridge, n.now, &heartbeat_of(n.env));
        }
        Ev::Silent { armed, mode } => {
            let to = Env {
                armed,
                mode,
                ..n.env
            };
            judge_change(n, to);
        }
        Ev::Reveal => {
            judge_shown(n);
            out = deliver(&mut n.bridge, n.now, &heartbeat_of(n.env));
        }
        Ev::Air(a) => n.env.air = a,
        Ev::Prearm(p) => n.env.prearm = p,
        Ev::Position(p) => n.env.position = p,
        Ev::Ack(result) => {
            let Some(command) = n.bridge.commands.in_flight() else {
                return Ok(());
            };
            out = deliver(&mut n.bridge, n.now, &ack(command, result));
            if command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM
                && n.ghost.last_was_arm
                && result != MavResult::MAV_RESULT_ACCEPTED
            {
                n.ghost.asked_arm = false; // refused: PX4 will not arm on it
            }
        }
        Ev::Operator(c) => {
            *seq += 1;
            out = supervisor_heartbeat(&mut n.bridge, n.now, 1);
            out.extend(n.bridge.on_swarm(
                ms(n.now),
                SUPERVISOR,
                &ld::MavMessage::LAEI_MISSION_COMMAND(ld::LAEI_MISSION_COMMAND_DATA {
                    target_uav: 1,
                    term: 1,
                    seq: *seq,
                    command: c,
                    flags: ld::LaeiCommandFlags::LAEI_COMMAND_FLAGS_FORCE,
                }),
            ));
            if Stop::from_command(c).is_some() {
                accepted_stop = Some(command_acks(&out));
            }
        }
        Ev::Tick | Ev::Stall => {
            n.now += if ev == Ev::Tick { TICK_MS } else { STALL_MS };
            out = streams(n);
            out.extend(n.bridge.tick(ms(n.now)));
        }
    }
    let after = n.bridge.phase().clone();
    // A new launch: what the properties remember starts afresh.
    if !launched(&before) && matches!(after, Phase::Priming { .. }) {
        n.ghost = Ghost {
            seen: n.ghost.seen,
            ..Ghost::default()
        };
    }
    let stopped = accepted_stop.as_ref().is_some_and(|acks| {
        launched(&before)
            && !acks.is_empty()
            && acks
                .iter()
                .all(|(_, r)| *r == ld::LaeiAckResult::LAEI_ACK_RESULT_ACCEPTED)
    });
    check(n, &before, &after, &out, accepted_stop)?;
    n.ghost.stopped |= stopped;
    // What the bridge asked PX4 for.
    if !px4_commands(&out).is_empty() {
        n.ghost.vouched = false;
    }
    for (c, p1, p2) in commands(&out) {
        let g = &mut n.ghost;
        match c {
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM if p1 > 0.5 => {
                g.asked_arm = true;
                g.arm_took = false;
                g.last_was_arm = true;
                g.arms += 1;
            }
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                g.asked_disarm = true;
                g.last_was_arm = false;
            }
            MavCmd::MAV_CMD_DO_SET_MODE if p2 == 6.0 => g.asked_offboard = true,
            MavCmd::MAV_CMD_NAV_LAND => g.asked_land = true,
            MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH => g.asked_rtl = true,
            _ => {}
        }
    }
    if n.ghost.arms > n.bridge.cfg.px4.arm_attempts {
        return Err((
            "at most arm_attempts ARMs per launch",
            format!("{} ARMs", n.ghost.arms),
        ));
    }
    Ok(())
}

/// Every PX4 command but the stream muting (SET_MESSAGE_INTERVAL), with its confirmation.
fn px4_commands(out: &[Output]) -> Vec<(MavCmd, f32, f32, u8)> {
    out.iter()
        .filter_map(|o| match o {
            Output::Mavlink(MavMessage::COMMAND_LONG(c))
                if c.command != MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL =>
            {
                Some((c.command, c.param1, c.param2, c.confirmation))
            }
            _ => None,
        })
        .collect()
}

fn check(
    n: &Node,
    before: &Phase,
    after: &Phase,
    out: &[Output],
    stop_acks: Option<Vec<(u32, ld::LaeiAckResult)>>,
) -> Result<(), (&'static str, String)> {
    let cmds = px4_commands(out);
    let arms = cmds
        .iter()
        .any(|c| c.0 == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM && c.1 > 0.5);
    let offboard = cmds
        .iter()
        .any(|c| c.0 == MavCmd::MAV_CMD_DO_SET_MODE && c.2 == 6.0);
    let g = n.ghost;
    if g.outside_disarm && arms {
        return Err((
            "no ARM after an outside disarm within a launch",
            format!("{cmds:?}"),
        ));
    }
    if g.outside_shown && (!cmds.is_empty() || !setpoints(out).is_empty()) {
        return Err((
            "no command or setpoint after an outside change a heartbeat showed",
            format!("{cmds:?}, {} setpoints", setpoints(out).len()),
        ));
    }
    if !g.vouched && cmds.iter().any(|c| c.3 > 0) {
        return Err((
            "a command is repeated only after a heartbeat newer than its last copy",
            format!("{cmds:?}"),
        ));
    }
    if matches!(before, Phase::Yielded { .. }) {
        let sent: Vec<_> = out
            .iter()
            .filter(|o| matches!(o, Output::Mavlink(m) if !matches!(m, MavMessage::HEARTBEAT(_))))
            .collect();
        if !sent.is_empty() {
            return Err(("nothing but heartbeats after a yield", format!("{sent:?}")));
        }
    }
    if g.stopped && (arms || offboard) {
        return Err((
            "no ARM or OFFBOARD request after an operator's stop",
            format!("{cmds:?}"),
        ));
    }
    if let Some(acks) = stop_acks {
        let stoppable = matches!(
            before,
            Phase::Priming { .. }
                | Phase::Arming { .. }
                | Phase::EnteringOffboard { .. }
                | Phase::Disarming { .. }
                | Phase::Climbing { .. }
                | Phase::Mission
        );
        let ok = acks
            .iter()
            .all(|(_, r)| *r == ld::LaeiAckResult::LAEI_ACK_RESULT_ACCEPTED);
        if stoppable && (!ok || acks.is_empty()) {
            return Err((
                "an operator's stop is accepted in every launch phase",
                format!("{acks:?} in {}", before.name()),
            ));
        }
        let acted = matches!(
            after,
            Phase::Ready | Phase::Disarming { .. } | Phase::Landing { .. } | Phase::Returning
        ) || n.bridge.holding;
        if stoppable && !acted {
            return Err((
                "an operator's stop is acted on",
                format!("{} -> {}", before.name(), after.name()),
            ));
        }
    }
    Ok(())
}

/// What the state machine keeps, with every time relative to now and cut at the largest value
/// any rule compares it with: two nodes with the same key behave the same from here. A yielded
/// bridge is one state (it sends PX4 nothing but heartbeats, whatever happens), and outside a
/// launch the properties remember only what PX4 last showed.
fn key(n: &Node) -> u64 {
    use std::hash::{Hash, Hasher};
    let mut h = std::collections::hash_map::DefaultHasher::new();
    let b = &n.bridge;
    if let Phase::Yielded { reason } = &b.phase {
        (0xdead_u32, reason.wire() as u32).hash(&mut h);
        return h.finish();
    }
    let now = ms(n.now);
    let rel = |t: Duration, cap: u64| now.saturating_sub(t).min(ms(cap)).as_millis() as u32;
    let ahead = |t: Duration| t.saturating_sub(now).min(ms(3000)).as_millis() as u32;
    let launch = |l: &Launch, h: &mut std::collections::hash_map::DefaultHasher| {
        (
            l.mode,
            l.arms,
            l.offboards,
            l.seen_offboard,
            l.retry_at.map(ahead),
        )
            .hash(h);
    };
    let proof = |p: &ArmProof| match p {
        ArmProof::Acked { at } => 1 + rel(*at, 300),
        ArmProof::Seen => 0,
        ArmProof::Unknown => u32::MAX,
    };
    let confirm = 3500;
    b.phase.name().hash(&mut h);
    match &b.phase {
        Phase::Priming { since, launch: l } | Phase::Arming { since, launch: l } => {
            rel(*since, 12_000).hash(&mut h);
            launch(l, &mut h);
        }
        Phase::EnteringOffboard {
            since,
            launch: l,
            proof: p,
        } => {
            (rel(*since, confirm), proof(p)).hash(&mut h);
            launch(l, &mut h);
        }
        Phase::Disarming {
            since,
            launch: l,
            proof: p,
            disarms,
            ..
        } => {
            (rel(*since, confirm), proof(p), disarms).hash(&mut h);
            launch(l, &mut h);
        }
        Phase::Landing { retry_at, from } => (retry_at.map(ahead), mode_class(*from)).hash(&mut h),
        Phase::Landed { since } => rel(*since, 2500).hash(&mut h),
        _ => {}
    }
    let px4 = &b.px4;
    (
        mode_class(px4.mode),
        px4.armed,
        px4.system_status.map(|s| s as u32),
        px4.landed.map(|l| l as u32),
        px4.position.map(|(t, _, _)| rel(t, 600)),
        px4.prearm.map(|(t, ok)| (rel(t, 3500), ok)),
    )
        .hash(&mut h);
    let sent = b.commands.timing(now).map(|(age, _)| age);
    (
        b.commands.in_flight().map(|c| c as u32),
        b.commands.copies(),
        sent.map(|a| a.min(ms(3000)).as_millis() as u32),
        // Whether the last heartbeat is newer than the last copy, and how old it is.
        b.heard_at
            .map(|h| (sent.is_none_or(|a| now.saturating_sub(a) < h), rel(h, 3500))),
        b.monitor.alive(),
    )
        .hash(&mut h);
    (
        b.command
            .map(|(t, c)| (rel(t, 600), matches!(c, Command::HoldAt(_)))),
        b.hold_at.is_some(),
        b.holding,
        b.auto_launch_used,
        b.counters.sorties > 0,
        b.last_tick.map(|t| rel(t, 1000)),
        b.last_setpoint.map(|t| rel(t, 1000)),
    )
        .hash(&mut h);
    let ghost = if launched(&b.phase) {
        n.ghost
    } else {
        Ghost {
            seen: n.ghost.seen,
            ..Ghost::default()
        }
    };
    let ghost = Ghost {
        seen: ghost
            .seen
            .map(|(a, m)| (a, mode_class(Some(m)).unwrap_or(m))),
        ..ghost
    };
    (env_key(n.env), ghost).hash(&mut h);
    h.finish()
}

/// The bridge brought to `Ready` on the ground, and the seeds reached from there by the
/// mission's own path: each phase from Ready to Landing, with PX4's state to match.
fn seeds(legacy: bool) -> Vec<Node> {
    let mut b = bridge();
    b.knobs.no_controller = true;
    b.knobs.legacy_rearm_after_unanswered = legacy;
    let mut n = Node {
        bridge: b,
        now: 0,
        env: Env {
            armed: false,
            mode: Px4Mode::LOITER,
            air: false,
            prearm: true,
            position: true,
        },
        ghost: Ghost::default(),
        budget: ENV_CHANGES,
        commands: OPERATOR_COMMANDS,
    };
    let mut seq = 0;
    let mut run = |n: &mut Node, evs: &[Ev]| {
        for ev in evs {
            step(n, *ev, &mut seq).expect("the seed path keeps every property");
        }
    };
    use ld::LaeiCommand::*;
    run(&mut n, &[Ev::Reveal, Ev::Tick, Ev::Tick]);
    assert_eq!(n.bridge.phase(), &Phase::Ready);
    let mut v = vec![n.clone()];
    let path: [(&str, &[Ev]); 6] = [
        ("priming", &[Ev::Reveal, Ev::Operator(LAEI_COMMAND_LAUNCH)]),
        ("arming", &[Ev::Tick, Ev::Reveal, Ev::Tick, Ev::Tick]),
        (
            "entering_offboard",
            &[Ev::Ack(MavResult::MAV_RESULT_ACCEPTED)],
        ),
        (
            "climbing",
            &[
                Ev::Ack(MavResult::MAV_RESULT_ACCEPTED),
                Ev::Heartbeat {
                    armed: true,
                    mode: Px4Mode::OFFBOARD,
                },
                Ev::Tick,
            ],
        ),
        ("mission", &[Ev::Air(true), Ev::Tick]),
        ("landing", &[Ev::Operator(LAEI_COMMAND_LAND)]),
    ];
    for (name, evs) in path {
        run(&mut n, evs);
        assert_eq!(n.bridge.phase().name(), name, "seed path");
        v.push(n.clone());
    }
    v
}

/// The key's view of the environment: modes by class.
fn env_key(e: Env) -> Env {
    Env {
        mode: mode_class(Some(e.mode)).unwrap_or(e.mode),
        ..e
    }
}

/// Explores `DEPTH` events from every seed, depth first; a state is explored again only when
/// reached with more events (or more PX4 changes) left than before. The states explored, or the
/// first violation.
fn explore(legacy: bool) -> Result<usize, Violation> {
    let depth = std::env::var("LAEI_MODEL_DEPTH")
        .ok()
        .and_then(|d| d.parse().ok())
        .unwrap_or(DEPTH as u8);
    let mut seen: HashMap<u64, (u8, u8, u8)> = HashMap::new();
    let mut seq = 1_000;
    let mut trace = Vec::new();
    let t = std::time::Instant::now();
    for s in seeds(legacy) {
        dfs(&s, depth, &mut seen, &mut trace, &mut seq)?;
    }
    eprintln!(
        "depth {depth}: {} states, {} transitions, {:?}",
        seen.len(),
        seq - 1_000,
        t.elapsed()
    );
    Ok(seen.len())
}

fn dfs(
    node: &Node,
    left: u8,
    seen: &mut HashMap<u64, (u8, u8, u8)>,
    trace: &mut Vec<(Ev, &'static str)>,
    seq: &mut u32,
) -> Result<(), Violation> {
    let budgets = (left, node.budget, node.commands);
    match seen.get(&key(node)) {
        Some(&(l, b, c)) if l >= budgets.0 && b >= budgets.1 && c >= budgets.2 => return Ok(()),
        _ => {}
    }
    seen.insert(key(node), budgets);
    if left == 0 {
        return Ok(());
    }
    for ev in events(node) {
        let change = changes_env(node, ev);
        let operator = matches!(ev, Ev::Operator(_));
        if (change && node.budget == 0) || (operator && node.commands == 0) {
            continue;
        }
        let mut next = node.clone();
        next.budget -= u8::from(change);
        next.commands -= u8::from(operator);
        *seq += 1;
        let r = step(&mut next, ev, seq);
        trace.push((ev, next.bridge.phase().name()));
        if let Err((property, detail)) = r {
            return Err(Violation {
                property,
                trace: trace.clone(),
                detail,
            });
        }
        dfs(&next, left - 1, seen, trace, seq)?;
        trace.pop();
    }
    Ok(())
}

#[test]
fn every_interleaving_keeps_the_authority_rules() {
    match explore(false) {
        Ok(states) => println!(
            "model check: {states} states explored, {DEPTH} events deep from each of 7 phases; every authority property holds"
        ),
        Err(v) => panic!("{} broken after {:?}: {}", v.property, v.trace, v.detail),
    }
}

#[test]
fn the_model_check_finds_the_old_re_arm_race() {
    // Issue 29, item 1, as the code had it: an unanswered ARM went back to priming and ARMed
    // again 2 s later, though PX4 may have armed on it and been disarmed from outside since.
    let v = explore(true).expect_err("the old rule breaks a property");
    assert_eq!(
        v.property, "no ARM after an outside disarm within a launch",
        "{v:?}"
    );
    println!(
        "model check, old re-arm rule: {} after {:?}",
        v.property, v.trace
    );
}

/// One input of the state table in docs/architecture.md.
fn table_input(word: &str) -> Ev {
    use ld::LaeiCommand::*;
    let mode = |name: &str| match name {
        "OFFBOARD" => Px4Mode::OFFBOARD,
        "POSCTL" => Px4Mode::POSCTL,
        "ALTCTL" => Px4Mode::ALTCTL,
        "LOITER" => Px4Mode::LOITER,
        "RTL" => Px4Mode::RTL,
        "LAND" => Px4Mode::LAND,
        "TAKEOFF" => Px4Mode::TAKEOFF,
        other => panic!("state table: unknown mode {other}"),
    };
    let w: Vec<&str> = word.split_whitespace().collect();
    match w.as_slice() {
        ["launch"] => Ev::Operator(LAEI_COMMAND_LAUNCH),
        ["start"] => Ev::Operator(LAEI_COMMAND_START),
        ["hold"] => Ev::Operator(LAEI_COMMAND_HOLD),
        ["land"] => Ev::Operator(LAEI_COMMAND_LAND),
        ["rtl"] => Ev::Operator(LAEI_COMMAND_RTL),
        ["tick"] => Ev::Tick,
        ["stall"] => Ev::Stall,
        ["air"] => Ev::Air(true),
        ["ground"] => Ev::Air(false),
        ["position", "lost"] => Ev::Position(false),
        ["ack", "accepted"] => Ev::Ack(MavResult::MAV_RESULT_ACCEPTED),
        ["ack", "denied"] => Ev::Ack(MavResult::MAV_RESULT_DENIED),
        ["ack", "rejected"] => Ev::Ack(MavResult::MAV_RESULT_TEMPORARILY_REJECTED),
        ["heartbeat", a, m] => Ev::Heartbeat {
            armed: *a == "armed",
            mode: mode(m),
        },
        _ => panic!("state table: unknown input {word:?}"),
    }
}

#[test]
fn the_state_table_in_the_architecture_doc_is_what_the_core_does() {
    let doc = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/architecture.md"),
    )
    .expect("docs/architecture.md");
    let table = doc
        .split("<!-- state-table: begin -->")
        .nth(1)
        .and_then(|t| t.split("<!-- state-table: end -->").next())
        .expect("the state table's markers");
    let seeds = seeds(false);
    let seed = |name: &str| -> Node {
        let derived = |base: &str, ev: Ev| {
            let mut seq = 50_000;
            let mut n = seeds
                .iter()
                .find(|s| s.bridge.phase().name() == base)
                .expect("seed")
                .clone();
            step(&mut n, ev, &mut seq).expect("derived seed");
            n
        };
        match name {
            "disarming" => derived("arming", table_input("hold")),
            "returning" => derived("mission", table_input("rtl")),
            _ => seeds
                .iter()
                .find(|s| s.bridge.phase().name() == name)
                .unwrap_or_else(|| panic!("no seed for phase {name}"))
                .clone(),
        }
    };
    let mut rows = 0;
    for line in table
        .lines()
        .filter(|l| l.starts_with("| ") && !l.contains("---"))
    {
        let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
        let [from, input, next] = cells[..] else {
            panic!("state table row {line:?}");
        };
        if from == "phase" {
            continue;
        }
        let mut n = seed(from);
        assert_eq!(n.bridge.phase().name(), from, "{line}");
        let mut seq = 10_000;
        for word in input.split(',') {
            if let Err((property, detail)) = step(&mut n, table_input(word.trim()), &mut seq) {
                panic!("{line}: {property}: {detail}");
            }
        }
        assert_eq!(n.bridge.phase().name(), next, "state table row {line}");
        rows += 1;
    }
    assert!(rows >= 30, "the table has {rows} rows");
}

#[test]
fn modes_of_one_class_are_judged_alike() {
    // The exploration sends POSCTL for ALTCTL and TAKEOFF: the authority rule must not tell
    // them apart in any phase, armed or not, on the ground or in the air.
    let mut phases: Vec<Node> = seeds(false);
    let mut seq = 50_000;
    for (base, ev) in [("arming", "hold"), ("mission", "rtl")] {
        let mut n = phases
            .iter()
            .find(|s| s.bridge.phase().name() == base)
            .expect("seed")
            .clone();
        step(&mut n, table_input(ev), &mut seq).expect("derived");
        phases.push(n);
    }
    for n in &phases {
        for armed in [false, true] {
            for landed in [
                MavLandedState::MAV_LANDED_STATE_ON_GROUND,
                MavLandedState::MAV_LANDED_STATE_IN_AIR,
            ] {
                let judge = |mode: Px4Mode| {
                    let px4 = Px4State {
                        mode: Some(mode),
                        armed,
                        landed: Some(landed),
                        ..n.bridge.px4.clone()
                    };
                    match verdict(n.bridge.phase(), &px4, ms(n.now)) {
                        Verdict::Yield(YieldReason::ModeChanged { .. }) => "mode changed".into(),
                        Verdict::Abandon(_) => "abandon".into(),
                        other => format!("{other:?}"),
                    }
                };
                let posctl = judge(Px4Mode::POSCTL);
                for m in [Px4Mode::ALTCTL, Px4Mode::TAKEOFF] {
                    assert_eq!(judge(m), posctl, "{} {m}", n.bridge.phase().name());
                }
            }
        }
    }
}
