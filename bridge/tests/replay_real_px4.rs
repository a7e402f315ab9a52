//! Real PX4 SITL replayed through the bridge core: `tests/fixtures/px4-sitl/bridge-*.tlog` are
//! recordings of our own bridge flying PX4 (main, SIH quad) in which something outside took the
//! vehicle: the bridge's loop was stopped for 5 s (PX4 failed safe to AUTO.RTL, and went back to
//! OFFBOARD by itself when the recorded bridge resumed its setpoints), or a pilot switched PX4 to
//! POSCTL. The core must yield at that point and send PX4 nothing but its heartbeat after it.
//!
//! The replay plays PX4's side of the recording (system 1, component 1) into a fresh core on the
//! recording's clock. The core makes its own decisions, so the recording is aligned to them at
//! ARM: PX4's stream before the recorded ARM is played as recorded and then held (the last
//! position and heartbeat repeated at PX4's rates) until the core sends its ARM; from there the
//! rest plays shifted by the difference, `time_boot_ms` included, so PX4's ACKs answer the core's
//! ARM and OFFBOARD as they answered the recorded bridge's. One liberty is taken: the recording's
//! SYS_STATUS pre-arm health bit lags PX4's STANDBY (pre-flight checks passed) by about a second
//! and only appeared after the recorded bridge had armed, so the replay sets it from STANDBY on.

use laei_bridge::offboard::Output;
use laei_bridge::{Bridge, BridgeConfig, Phase, YieldReason};
use laei_config::Fleet;
use laei_link::px4::Px4Mode;
use mavlink::MavHeader;
use mavlink::dialects::common::*;
use std::path::Path;
use std::time::Duration;

const STANDBY_PREARM: MavSysStatusSensor = MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK;

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

/// A recording: PX4's frames with their times (s from the first frame), and the recorded
/// bridge's ARM time and setpoint times.
struct Recording {
    px4: Vec<(f64, MavHeader, MavMessage)>,
    arm: f64,
    bridge_setpoints: Vec<f64>,
}

fn load(name: &str) -> Recording {
    let bytes = std::fs::read(root().join("tests/fixtures/px4-sitl").join(name)).expect("tlog");
    let (frames, _) = laei_link::tlog::read_tlog(&bytes);
    let t0 = frames.first().map(|(t, _)| *t).expect("frames");
    let mut rec = Recording {
        px4: Vec::new(),
        arm: f64::NAN,
        bridge_setpoints: Vec::new(),
    };
    for (ts, f) in frames {
        let t = (ts - t0) as f64 / 1e6;
        let (sys, comp) = (f.header.system_id, f.header.component_id);
        if (sys, comp) == (1, 1) {
            rec.px4.push((t, f.header, f.msg));
        } else if comp == 191 {
            match &f.msg {
                MavMessage::COMMAND_LONG(c)
                    if c.command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM
                        && c.param1 > 0.5
                        && rec.arm.is_nan() =>
                {
                    rec.arm = t
                }
                MavMessage::SET_POSITION_TARGET_LOCAL_NED(_) => rec.bridge_setpoints.push(t),
                _ => {}
            }
        }
    }
    assert!(rec.arm.is_finite(), "{name}: the recorded bridge armed");
    rec
}

fn secs(t: f64) -> Duration {
    Duration::from_secs_f64(t.max(0.0))
}

/// What the core sent, split at an instant.
#[derive(Default)]
struct Sent {
    setpoints_after: u64,
    commands_after: Vec<MavCmd>,
}

struct Replayer {
    b: Bridge,
    now: f64,
    next_tick: f64,
    /// The core's ARM time, once sent (core clock).
    armed_at: Option<f64>,
    standby: bool,
    phases: Vec<(f64, String)>,
    after: Option<f64>,
    sent: Sent,
}

impl Replayer {
    fn new() -> Self {
        let fleet = Fleet::load(&root().join("fleet.toml")).expect("fleet");
        let mut cfg = BridgeConfig::from_fleet(&fleet, 1).expect("uav 1");
        cfg.auto_launch = true; // the recorded bridges were launched as SITL runs are
        Self {
            b: Bridge::new(cfg),
            now: 0.0,
            next_tick: 0.0,
            armed_at: None,
            standby: false,
            phases: Vec::new(),
            after: None,
            sent: Sent::default(),
        }
    }

    fn take(&mut self, outs: Vec<Output>) {
        for o in outs {
            let Output::Mavlink(m) = o else { continue };
            match &m {
                MavMessage::COMMAND_LONG(c) => {
                    if c.command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM
                        && c.param1 > 0.5
                        && self.armed_at.is_none()
                    {
                        self.armed_at = Some(self.now);
                    }
                    if self.after.is_some_and(|a| self.now >= a) {
                        self.sent.commands_after.push(c.command);
                    }
                }
                MavMessage::SET_POSITION_TARGET_LOCAL_NED(_)
                    if self.after.is_some_and(|a| self.now >= a) =>
                {
                    self.sent.setpoints_after += 1
                }
                _ => {}
            }
        }
        let name = self.b.phase().name().to_string();
        if self.phases.last().is_none_or(|(_, p)| *p != name) {
            self.phases.push((self.now, name));
        }
    }

    /// Ticks the core at 50 Hz up to `t` (unless `stalled`, when time passes without a tick).
    fn advance_to(&mut self, t: f64, stalled: bool) {
        while self.next_tick <= t {
            self.now = self.next_tick;
            if !stalled {
                let outs = self.b.tick(secs(self.now));
                self.take(outs);
            }
            self.next_tick += 0.02;
        }
        self.now = self.now.max(t);
    }

    fn deliver(&mut self, t: f64, header: &MavHeader, msg: &MavMessage) {
        self.now = t;
        let mut msg = msg.clone();
        if let MavMessage::HEARTBEAT(h) = &msg
            && h.system_status == MavState::MAV_STATE_STANDBY
        {
            self.standby = true;
        }
        if let MavMessage::SYS_STATUS(s) = &mut msg
            && self.standby
        {
            s.onboard_control_sensors_health |= STANDBY_PREARM;
        }
        let outs = self.b.on_mavlink(secs(t), header, &msg);
        self.take(outs);
    }

    fn phase_before(&self, t: f64) -> &str {
        self.phases
            .iter()
            .rev()
            .find(|(at, _)| *at < t)
            .map_or("none", |(_, p)| p.as_str())
    }
}

/// Plays `rec` into a core; `stall` (recorded clock) is a window in which the core does not
/// run and after which it reads only the frames PX4 sent before `dropped_from` (a full socket:
/// the newest datagrams, the RTL heartbeat among them, were lost). Returns the replayer and the
/// offset (core − recorded) from ARM on.
fn replay(rec: &Recording, stall: Option<(f64, f64, f64)>, watch_from_rec: f64) -> (Replayer, f64) {
    let mut r = Replayer::new();
    let pre: Vec<_> = rec.px4.iter().filter(|(t, ..)| *t < rec.arm).collect();
    for (t, h, m) in &pre {
        r.advance_to(*t, false);
        r.deliver(*t, h, m);
    }
    // Hold PX4's last pre-ARM state until the core arms.
    let last = |pick: fn(&MavMessage) -> bool| {
        pre.iter()
            .rev()
            .find(|(_, _, m)| pick(m))
            .map(|(t, h, m)| (*t, *h, m.clone()))
    };
    let hb = last(|m| matches!(m, MavMessage::HEARTBEAT(_))).expect("heartbeat");
    let pos = last(|m| matches!(m, MavMessage::LOCAL_POSITION_NED(_))).expect("position");
    let ess = last(|m| matches!(m, MavMessage::EXTENDED_SYS_STATE(_))).expect("landed state");
    let sys = last(|m| matches!(m, MavMessage::SYS_STATUS(_))).expect("sys status");
    let mut t = rec.arm;
    let mut k = 0u64;
    while r.armed_at.is_none() {
        assert!(t < rec.arm + 30.0, "the core never armed: {:?}", r.phases);
        r.advance_to(t, false);
        let mut p = pos.2.clone();
        if let MavMessage::LOCAL_POSITION_NED(d) = &mut p {
            d.time_boot_ms += ((t - pos.0) * 1000.0) as u32;
        }
        r.deliver(t, &pos.1, &p);
        if k.is_multiple_of(30) {
            r.deliver(t, &hb.1, &hb.2);
        }
        if k.is_multiple_of(6) {
            r.deliver(t, &ess.1, &ess.2);
            r.deliver(t, &sys.1, &sys.2);
        }
        k += 1;
        t += 1.0 / 30.0;
    }
    let offset = r.armed_at.expect("armed") - rec.arm;
    let shift_ms = (offset * 1000.0) as u32;
    r.after = Some(watch_from_rec + offset);
    let mut stalled = false;
    for (t_rec, h, m) in rec.px4.iter().filter(|(t, ..)| *t >= rec.arm) {
        let t = t_rec + offset;
        if let Some((from, to, dropped_from)) = stall {
            if *t_rec >= from && *t_rec < to {
                // PX4 keeps sending into the stopped bridge's socket; the backlog is read at
                // `to`, up to where the buffer filled.
                if !stalled {
                    r.advance_to(from + offset, false);
                    stalled = true;
                }
                if *t_rec < dropped_from {
                    let mut m = m.clone();
                    if let MavMessage::LOCAL_POSITION_NED(d) = &mut m {
                        d.time_boot_ms += shift_ms;
                    }
                    // Read late: handled at the resume.
                    r.advance_to(to + offset, true);
                    r.deliver(to + offset, h, &m);
                }
                continue;
            }
            stalled = false;
        }
        r.advance_to(t, false);
        let mut m = m.clone();
        if let MavMessage::LOCAL_POSITION_NED(d) = &mut m {
            d.time_boot_ms += shift_ms;
        }
        r.deliver(t, h, &m);
    }
    (r, offset)
}

/// The recorded bridge's longest setpoint gap: the stall.
fn stall_window(rec: &Recording) -> (f64, f64) {
    rec.bridge_setpoints
        .windows(2)
        .map(|w| (w[0], w[1]))
        .max_by(|a, b| (a.1 - a.0).total_cmp(&(b.1 - b.0)))
        .expect("setpoints")
}

/// When PX4's heartbeat first reads `mode` after `from` (recorded clock).
fn first_heartbeat_in(rec: &Recording, mode: Px4Mode, from: f64) -> f64 {
    rec.px4
        .iter()
        .find(|(t, _, m)| {
            *t > from
                && matches!(m, MavMessage::HEARTBEAT(h)
                    if Px4Mode::from_custom_mode(h.custom_mode) == mode)
        })
        .map(|(t, ..)| *t)
        .expect("heartbeat in that mode")
}

#[test]
fn a_stall_replayed_from_real_px4_ends_in_yielding_and_nothing_is_sent_after_it() {
    let rec = load("bridge-stall-real-px4.tlog");
    let (from, to) = stall_window(&rec);
    assert!(to - from > 4.0, "the recorded stall: {from:.2}..{to:.2} s");
    let rtl = first_heartbeat_in(&rec, Px4Mode::RTL, from);
    let back = first_heartbeat_in(&rec, Px4Mode::OFFBOARD, rtl);
    assert!(
        rtl < to && back > to,
        "PX4: RTL {rtl:.2}, back in OFFBOARD {back:.2}"
    );
    // The worst case the recording shows: the socket filled before the RTL heartbeat came.
    let (r, offset) = replay(&rec, Some((from, to, rtl)), to);
    assert_eq!(
        r.phase_before(from + offset),
        "mission",
        "flying when it stalled: {:?}",
        r.phases
    );
    assert!(
        matches!(r.b.yield_reason(), Some(YieldReason::OwnStall { .. })),
        "{:?}",
        r.b.phase()
    );
    assert_eq!(
        r.sent.setpoints_after, 0,
        "not one setpoint after the stall, though PX4 went back to OFFBOARD for the recorded bridge"
    );
    assert!(
        r.sent.commands_after.is_empty(),
        "{:?}",
        r.sent.commands_after
    );
}

#[test]
fn a_stall_whose_backlog_holds_the_rtl_heartbeat_also_yields() {
    let rec = load("bridge-stall-real-px4.tlog");
    let (from, to) = stall_window(&rec);
    let (r, _) = replay(&rec, Some((from, to, to)), to);
    assert!(matches!(r.b.phase(), Phase::Yielded { .. }));
    assert_eq!(r.sent.setpoints_after, 0);
    assert!(r.sent.commands_after.is_empty());
}

#[test]
fn a_pilot_takeover_replayed_from_real_px4_yields_at_the_posctl_heartbeat() {
    let rec = load("bridge-pilot-takeover-real-px4.tlog");
    let posctl = first_heartbeat_in(&rec, Px4Mode::POSCTL, rec.arm + 5.0);
    let (r, offset) = replay(&rec, None, posctl + 0.001);
    assert_eq!(r.phase_before(posctl + offset), "mission", "{:?}", r.phases);
    assert_eq!(
        r.b.yield_reason(),
        Some(YieldReason::ModeChanged {
            mode: Px4Mode::POSCTL
        })
    );
    let yielded_at = r
        .phases
        .iter()
        .find(|(_, p)| p == "yielded")
        .map(|(t, _)| *t)
        .expect("yielded");
    assert!(
        (yielded_at - (posctl + offset)).abs() < 0.01,
        "at the POSCTL heartbeat: {yielded_at:.3} vs {:.3}",
        posctl + offset
    );
    assert_eq!(r.sent.setpoints_after, 0);
    assert!(r.sent.commands_after.is_empty());
}
