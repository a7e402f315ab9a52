//! The state machine driven by a scripted PX4 (and a scripted supervisor) on a virtual clock.

use super::*;
use laei_config::Fleet;
use laei_proto::dialect as ld;

mod authority;
mod launch;
mod model_check;

pub(super) const PX4: MavHeader = MavHeader {
    system_id: 1,
    component_id: 1,
    sequence: 0,
};
/// The primary mothership's system id in fleet.toml.
pub(super) const SUPERVISOR: u8 = 250;

fn fleet() -> &'static Fleet {
    static FLEET: std::sync::OnceLock<Fleet> = std::sync::OnceLock::new();
    FLEET.get_or_init(|| {
        Fleet::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../fleet.toml"))
            .expect("fleet")
    })
}

/// UAV 1 of fleet.toml, waiting for an operator's launch.
pub(super) fn bridge() -> Bridge {
    Bridge::new(BridgeConfig::from_fleet(fleet(), 1).expect("uav 1"))
}

/// UAV 1 of fleet.toml, launching itself once go (`--auto-launch`).
pub(super) fn auto_bridge() -> Bridge {
    let mut cfg = BridgeConfig::from_fleet(fleet(), 1).expect("uav 1");
    cfg.auto_launch = true;
    Bridge::new(cfg)
}

pub(super) fn heartbeat(mode: Px4Mode, armed: bool, status: MavState) -> MavMessage {
    let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        | MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED;
    if armed {
        base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: mode.custom_mode(),
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode: base,
        system_status: status,
        mavlink_version: 3,
    })
}

pub(super) fn ack(command: MavCmd, result: MavResult) -> MavMessage {
    MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
        command,
        result,
        target_system: 1,
        target_component: 191,
        ..Default::default()
    })
}

pub(super) fn ms(t: u64) -> Duration {
    Duration::from_millis(t)
}

pub(super) fn commands(out: &[Output]) -> Vec<(MavCmd, f32, f32)> {
    out.iter()
        .filter_map(|o| match o {
            Output::Mavlink(MavMessage::COMMAND_LONG(c)) => Some((c.command, c.param1, c.param2)),
            _ => None,
        })
        .collect()
}

/// ARM (param1 = 1) and DO_SET_MODE requests: what takes control.
pub(super) fn control_commands(out: &[Output]) -> Vec<(MavCmd, f32, f32)> {
    commands(out)
        .into_iter()
        .filter(|(c, p1, _)| {
            *c == MavCmd::MAV_CMD_DO_SET_MODE
                || (*c == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM && *p1 > 0.5)
        })
        .collect()
}

pub(super) fn setpoints(out: &[Output]) -> Vec<SET_POSITION_TARGET_LOCAL_NED_DATA> {
    out.iter()
        .filter_map(|o| match o {
            Output::Mavlink(MavMessage::SET_POSITION_TARGET_LOCAL_NED(s)) => Some(s.clone()),
            _ => None,
        })
        .collect()
}

/// The bridge's answers to mission commands: (sequence, result).
pub(super) fn command_acks(out: &[Output]) -> Vec<(u32, ld::LaeiAckResult)> {
    out.iter()
        .filter_map(|o| match o {
            Output::Swarm(ld::MavMessage::LAEI_ACK(a))
                if a.acked_msgid == laei_proto::ids::MISSION_COMMAND =>
            {
                Some((a.epoch, a.result))
            }
            _ => None,
        })
        .collect()
}

/// The last LAEI_UAV_STATE the bridge published.
pub(super) fn last_state(out: &[Output]) -> Option<ld::LAEI_UAV_STATE_DATA> {
    out.iter().rev().find_map(|o| match o {
        Output::Swarm(ld::MavMessage::LAEI_UAV_STATE(s)) => Some(s.clone()),
        _ => None,
    })
}

/// PX4 as a script: what it reports, at PX4's rates (heartbeat 1 Hz, SYS_STATUS and
/// EXTENDED_SYS_STATE 5 Hz, LOCAL_POSITION_NED every tick), and optionally a supervisor's
/// heartbeat at 5 Hz and the other four UAVs' states at 10 Hz.
#[derive(Debug, Clone)]
pub(super) struct Script {
    pub mode: Px4Mode,
    pub armed: bool,
    pub z: f32,
    pub prearm: bool,
    pub landed: MavLandedState,
    pub status: MavState,
    /// Stop sending LOCAL_POSITION_NED (heartbeats go on).
    pub no_position: bool,
    pub supervisor: bool,
    pub neighbours: bool,
}

impl Script {
    /// On the ground, disarmed in AUTO.LOITER, pre-arm checks passing.
    pub fn ground() -> Self {
        Self {
            mode: Px4Mode::LOITER,
            armed: false,
            z: 0.0,
            prearm: true,
            landed: MavLandedState::MAV_LANDED_STATE_ON_GROUND,
            status: MavState::MAV_STATE_STANDBY,
            no_position: false,
            supervisor: false,
            neighbours: false,
        }
    }

    /// Armed in OFFBOARD at 5 m.
    pub fn flying(&self) -> Self {
        Self {
            mode: Px4Mode::OFFBOARD,
            armed: true,
            z: -5.0,
            landed: MavLandedState::MAV_LANDED_STATE_IN_AIR,
            status: MavState::MAV_STATE_ACTIVE,
            ..self.clone()
        }
    }

    pub fn with_supervisor(mut self) -> Self {
        self.supervisor = true;
        self.neighbours = true;
        self
    }

    pub fn mode(&self, mode: Px4Mode) -> Self {
        Self {
            mode,
            ..self.clone()
        }
    }

    pub fn disarmed(&self) -> Self {
        Self {
            armed: false,
            ..self.clone()
        }
    }

    /// Everything PX4 reports once, now (a heartbeat seen at once).
    pub fn report(&self, b: &mut Bridge, t: u64) -> Vec<Output> {
        let mut out = b.on_mavlink(ms(t), &PX4, &heartbeat(self.mode, self.armed, self.status));
        out.extend(self.status_messages(b, t));
        out
    }

    fn status_messages(&self, b: &mut Bridge, t: u64) -> Vec<Output> {
        let health = if self.prearm {
            MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK
        } else {
            MavSysStatusSensor::empty()
        };
        let mut out = b.on_mavlink(
            ms(t),
            &PX4,
            &MavMessage::SYS_STATUS(SYS_STATUS_DATA {
                onboard_control_sensors_health: health,
                battery_remaining: 90,
                ..Default::default()
            }),
        );
        out.extend(b.on_mavlink(
            ms(t),
            &PX4,
            &MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
                landed_state: self.landed,
                ..Default::default()
            }),
        ));
        out
    }

    /// Runs the bridge at 50 Hz from `from` to `to` (ms); returns everything it emitted.
    pub fn run(&self, b: &mut Bridge, from: u64, to: u64) -> Vec<Output> {
        let mut out = Vec::new();
        let mut t = from;
        while t < to {
            if t.is_multiple_of(1000) {
                out.extend(b.on_mavlink(
                    ms(t),
                    &PX4,
                    &heartbeat(self.mode, self.armed, self.status),
                ));
            }
            if t.is_multiple_of(200) {
                out.extend(self.status_messages(b, t));
                if self.supervisor {
                    out.extend(supervisor_heartbeat(b, t, 1));
                }
            }
            if self.neighbours && t.is_multiple_of(100) {
                out.extend(neighbour_states(b, t));
            }
            if !self.no_position {
                out.extend(b.on_mavlink(
                    ms(t),
                    &PX4,
                    &MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                        time_boot_ms: t as u32,
                        z: self.z,
                        ..Default::default()
                    }),
                ));
            }
            out.extend(b.tick(ms(t)));
            t += 20;
        }
        out
    }
}

pub(super) fn supervisor_heartbeat(b: &mut Bridge, t: u64, term: u32) -> Vec<Output> {
    // The supervisor flies fleet.toml (its hash computed once: it serialises the fleet).
    static HASH: std::sync::OnceLock<u32> = std::sync::OnceLock::new();
    let fleet_hash = *HASH.get_or_init(|| fleet().mission_hash());
    b.on_swarm(
        ms(t),
        SUPERVISOR,
        &ld::MavMessage::LAEI_SUPERVISOR_HEARTBEAT(ld::LAEI_SUPERVISOR_HEARTBEAT_DATA {
            term,
            epoch: 0,
            failed: [0; 32],
            supervisor_id: SUPERVISOR,
            role: ld::LaeiSupervisorRole::LAEI_SUPERVISOR_ROLE_PRIMARY,
            state: ld::LaeiSupervisorState::LAEI_SUPERVISOR_STATE_ACTIVE,
            recoveries: 0,
            fleet_hash,
        }),
    )
}

/// The other UAVs of fleet.toml, on the ground at their starts.
fn neighbour_states(b: &mut Bridge, t: u64) -> Vec<Output> {
    let mut out = Vec::new();
    for u in fleet().uavs.iter().filter(|u| u.id != 1) {
        let id = u8::try_from(u.id).expect("small id");
        let state = ld::MavMessage::LAEI_UAV_STATE(ld::LAEI_UAV_STATE_DATA {
            time_boot_ms: t as u32,
            uav_id: id,
            x: u.start[0] as f32,
            y: u.start[1] as f32,
            goal_x: u.goal[0] as f32,
            goal_y: u.goal[1] as f32,
            flags: ld::LaeiUavFlags::LAEI_UAV_FLAGS_PX4_LINK_OK,
            phase: ld::LaeiPhase::LAEI_PHASE_READY,
            ..Default::default()
        });
        out.extend(b.on_swarm(ms(t), id, &state));
    }
    out
}

/// A mission command from the supervisor (term 1).
pub(super) fn mission_command(
    b: &mut Bridge,
    t: u64,
    seq: u32,
    command: ld::LaeiCommand,
    flags: ld::LaeiCommandFlags,
) -> Vec<Output> {
    // Commands are obeyed from the leader only: it is heard first.
    let mut out = supervisor_heartbeat(b, t, 1);
    out.extend(b.on_swarm(
        ms(t),
        SUPERVISOR,
        &ld::MavMessage::LAEI_MISSION_COMMAND(ld::LAEI_MISSION_COMMAND_DATA {
            target_uav: 1,
            term: 1,
            seq,
            command,
            flags,
        }),
    ));
    out
}

pub(super) fn launch(b: &mut Bridge, t: u64, seq: u32) -> Vec<Output> {
    mission_command(
        b,
        t,
        seq,
        ld::LaeiCommand::LAEI_COMMAND_LAUNCH,
        ld::LaeiCommandFlags::empty(),
    )
}

/// An auto-launching bridge flown into ARM: returns the time ARM went out.
pub(super) fn into_arming(b: &mut Bridge, px4: &Script) -> u64 {
    let out = px4.run(b, 0, 1400);
    assert!(matches!(b.phase(), Phase::Arming { .. }), "{:?}", b.phase());
    assert_eq!(
        control_commands(&out),
        vec![(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0)]
    );
    1400
}

/// ARM accepted, OFFBOARD requested and accepted (PX4's heartbeat not yet showing it).
/// [`into_arming`], then PX4 answers the ARM with `result`: the time, and what the bridge sent.
pub(super) fn arm_answered(b: &mut Bridge, px4: &Script, result: MavResult) -> (u64, Vec<Output>) {
    let t = into_arming(b, px4);
    let out = b.on_mavlink(
        ms(t),
        &PX4,
        &ack(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, result),
    );
    (t, out)
}

pub(super) fn into_entering_offboard(b: &mut Bridge, px4: &Script) -> u64 {
    let (t, out) = arm_answered(b, px4, MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(
        commands(&out),
        vec![(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 6.0)]
    );
    for _ in 0..2 {
        // PX4 acknowledges an accepted DO_SET_MODE twice.
        let _ = b.on_mavlink(
            ms(t + 5),
            &PX4,
            &ack(MavCmd::MAV_CMD_DO_SET_MODE, MavResult::MAV_RESULT_ACCEPTED),
        );
    }
    assert!(matches!(b.phase(), Phase::EnteringOffboard { .. }));
    t + 20
}

/// Flown by an auto-launching bridge into its mission phase; returns the time.
pub(super) fn into_mission(b: &mut Bridge) -> u64 {
    let ground = Script::ground();
    let t = into_entering_offboard(b, &ground);
    ground.flying().run(b, t, 3000);
    assert_eq!(b.phase(), &Phase::Mission);
    3000
}

#[test]
fn waits_for_px4_and_never_streams_without_it() {
    let mut b = bridge();
    let mut out = Vec::new();
    for t in (0..5000).step_by(20) {
        out.extend(b.tick(ms(t)));
    }
    assert_eq!(b.phase(), &Phase::WaitPx4);
    assert!(setpoints(&out).is_empty());
    assert!(commands(&out).is_empty());
    let heartbeats = out
        .iter()
        .filter(|o| matches!(o, Output::Mavlink(MavMessage::HEARTBEAT(_))))
        .count();
    assert_eq!(
        heartbeats, 5,
        "own heartbeat at 1 Hz even while PX4 is silent"
    );
}

#[test]
fn primes_then_arms_then_offboard_then_climbs() {
    let mut b = auto_bridge();
    let ground = Script::ground();
    let out = ground.run(&mut b, 0, 1400);
    assert!(matches!(b.phase(), Phase::Arming { .. }), "{:?}", b.phase());
    let sps = setpoints(&out);
    assert!(
        sps.len() >= 55,
        "≥ 1 s of ≥ 20 Hz setpoints before arming: {}",
        sps.len()
    );
    for s in &sps {
        assert_eq!(s.type_mask.bits(), VELOCITY_ONLY_MASK);
        assert_eq!(s.coordinate_frame, MavFrame::MAV_FRAME_LOCAL_NED);
        assert_eq!(s.target_system, 1);
    }
    let mut b = auto_bridge();
    let t = into_entering_offboard(&mut b, &ground);
    let rising = Script {
        z: -1.0,
        ..ground.flying()
    };
    let out = rising.run(&mut b, t, 2600);
    assert!(
        matches!(b.phase(), Phase::Climbing { .. }),
        "{:?}",
        b.phase()
    );
    let sp = setpoints(&out);
    assert!(
        sp.last().expect("climb setpoints").vz < -1.0,
        "climbing (NED down negative)"
    );
    assert!(
        commands(&out).is_empty(),
        "no more commands once in OFFBOARD"
    );
}

#[test]
fn messages_from_other_systems_are_ignored() {
    let mut b = bridge();
    let gcs = MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    };
    let _ = b.on_mavlink(
        ms(0),
        &gcs,
        &heartbeat(Px4Mode::OFFBOARD, true, MavState::MAV_STATE_ACTIVE),
    );
    let _ = b.tick(ms(20));
    assert_eq!(b.phase(), &Phase::WaitPx4);
    assert_eq!(b.counters().foreign_messages, 1);
}

#[test]
fn an_already_flying_vehicle_is_left_alone() {
    let mut b = auto_bridge();
    let pilot = Script {
        landed: MavLandedState::MAV_LANDED_STATE_IN_AIR,
        ..Script::ground().flying().mode(Px4Mode::POSCTL)
    };
    let out = pilot.run(&mut b, 0, 3000);
    assert_eq!(b.yield_reason(), Some(YieldReason::AlreadyFlying));
    assert!(commands(&out).is_empty());
    assert!(setpoints(&out).is_empty());
}

#[test]
fn frames_are_aged_by_px4_time_not_by_when_they_are_read() {
    let mut b = bridge();
    Script::ground().run(&mut b, 0, 2000);
    assert!(b.position_valid(ms(2000)).is_some());
    // A backlog read 3 s late: PX4 stamped these positions before the stall.
    for k in 0..10u32 {
        let _ = b.on_mavlink(
            ms(5000),
            &PX4,
            &MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                time_boot_ms: 2000 + 20 * k,
                ..Default::default()
            }),
        );
    }
    assert!(
        b.position_valid(ms(5000)).is_none(),
        "a 3 s old position is not valid, however recently it was read"
    );
}

fn attitude() -> MavMessage {
    MavMessage::ATTITUDE(ATTITUDE_DATA::default())
}

#[test]
fn a_stream_it_never_reads_is_asked_off_on_its_link_once_px4_accepts() {
    let mut b = auto_bridge();
    let other = MavHeader {
        system_id: 7,
        ..PX4
    };
    let _ = b.on_mavlink(ms(0), &other, &attitude());
    assert!(
        commands(&b.tick(ms(0))).is_empty(),
        "another system's stream is not ours to mute"
    );
    let _ = b.on_mavlink(ms(20), &PX4, &attitude());
    let out = b.tick(ms(20));
    assert_eq!(
        commands(&out),
        [(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, 30.0, -1.0)],
        "ATTITUDE (30) off: interval -1"
    );
    let out = b.on_mavlink(
        ms(30),
        &PX4,
        &ack(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            MavResult::MAV_RESULT_ACCEPTED,
        ),
    );
    assert!(
        out.contains(&Output::Event(Event::Stream(StreamEvent::Muted {
            name: "ATTITUDE"
        })))
    );
    assert_eq!(b.muted_streams(), ["ATTITUDE"]);
    assert_eq!(b.commands.in_flight(), None, "nothing else in flight");
}

#[test]
fn a_yielded_bridge_asks_nothing_of_px4_not_even_to_mute_a_stream() {
    let mut b = auto_bridge();
    let t = into_mission(&mut b);
    let rtl = Script::ground().flying().mode(Px4Mode::RTL);
    rtl.run(&mut b, t, t + 2000);
    assert!(matches!(b.phase(), Phase::Yielded { .. }));
    let _ = b.on_mavlink(ms(t + 2000), &PX4, &attitude());
    let out = rtl.run(&mut b, t + 2000, t + 5000);
    assert!(commands(&out).is_empty());
}
