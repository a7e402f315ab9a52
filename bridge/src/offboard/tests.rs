//! The state machine driven by a scripted PX4 on a virtual clock.

use super::*;
use laei_config::Fleet;

const PX4: MavHeader = MavHeader {
    system_id: 1,
    component_id: 1,
    sequence: 0,
};

fn bridge() -> Bridge {
    let fleet =
        Fleet::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../fleet.toml"))
            .expect("fleet");
    Bridge::new(BridgeConfig::from_fleet(&fleet, 1).expect("uav 1"))
}

fn heartbeat(mode: Px4Mode, armed: bool, status: MavState) -> MavMessage {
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

fn position(z: f32) -> MavMessage {
    MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
        z,
        ..Default::default()
    })
}

fn ack(command: MavCmd, result: MavResult) -> MavMessage {
    MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
        command,
        result,
        target_system: 1,
        target_component: 191,
        ..Default::default()
    })
}

fn ms(t: u64) -> Duration {
    Duration::from_millis(t)
}

fn commands(out: &[Output]) -> Vec<(MavCmd, f32, f32)> {
    out.iter()
        .filter_map(|o| match o {
            Output::Mavlink(MavMessage::COMMAND_LONG(c)) => Some((c.command, c.param1, c.param2)),
            _ => None,
        })
        .collect()
}

fn setpoints(out: &[Output]) -> Vec<SET_POSITION_TARGET_LOCAL_NED_DATA> {
    out.iter()
        .filter_map(|o| match o {
            Output::Mavlink(MavMessage::SET_POSITION_TARGET_LOCAL_NED(s)) => Some(s.clone()),
            _ => None,
        })
        .collect()
}

/// Runs the bridge at 50 Hz from `from` to `to` (ms) with PX4 in `mode`, feeding positions at
/// `z`; returns everything it emitted.
fn run(b: &mut Bridge, from: u64, to: u64, mode: Px4Mode, armed: bool, z: f32) -> Vec<Output> {
    let mut out = Vec::new();
    let mut t = from;
    while t < to {
        if t.is_multiple_of(1000) {
            out.extend(b.on_mavlink(
                ms(t),
                &PX4,
                &heartbeat(
                    mode,
                    armed,
                    if armed {
                        MavState::MAV_STATE_ACTIVE
                    } else {
                        MavState::MAV_STATE_STANDBY
                    },
                ),
            ));
        }
        out.extend(b.on_mavlink(ms(t), &PX4, &position(z)));
        out.extend(b.tick(ms(t)));
        t += 20;
    }
    out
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
    let mut b = bridge();
    let out = run(&mut b, 0, 1500, Px4Mode::LOITER, false, 0.0);
    assert!(matches!(b.phase(), Phase::Arming), "{:?}", b.phase());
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
    assert_eq!(
        commands(&out),
        vec![(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0)]
    );
    let out = b.on_mavlink(
        ms(1500),
        &PX4,
        &ack(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            MavResult::MAV_RESULT_ACCEPTED,
        ),
    );
    assert_eq!(
        commands(&out),
        vec![(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 6.0)]
    );
    // PX4 acks DO_SET_MODE twice; the second is a harmless duplicate.
    b.on_mavlink(
        ms(1510),
        &PX4,
        &ack(MavCmd::MAV_CMD_DO_SET_MODE, MavResult::MAV_RESULT_ACCEPTED),
    );
    b.on_mavlink(
        ms(1515),
        &PX4,
        &ack(MavCmd::MAV_CMD_DO_SET_MODE, MavResult::MAV_RESULT_ACCEPTED),
    );
    let out = run(&mut b, 2000, 2600, Px4Mode::OFFBOARD, true, 0.0);
    assert_eq!(b.phase(), &Phase::Climbing);
    let sp = setpoints(&out);
    assert!(
        sp.last().expect("climb setpoints").vz < -1.0,
        "climbing (NED down negative)"
    );
    assert!(
        commands(&out).is_empty(),
        "no more commands once in OFFBOARD"
    );
    run(&mut b, 2600, 3000, Px4Mode::OFFBOARD, true, -5.0);
    assert_eq!(b.phase(), &Phase::Mission);
}

#[test]
fn arm_rejection_is_reported_and_retried() {
    let mut b = bridge();
    run(&mut b, 0, 1500, Px4Mode::LOITER, false, 0.0);
    let out = b.on_mavlink(
        ms(1500),
        &PX4,
        &ack(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
        ),
    );
    assert!(out.iter().any(|o| matches!(o, Output::Event(Event::CommandRejected { result, .. }) if result == "TEMPORARILY_REJECTED")));
    let out = run(&mut b, 1520, 4000, Px4Mode::LOITER, false, 0.0);
    assert!(
        setpoints(&out).len() > 100,
        "keeps streaming while waiting to retry"
    );
    assert_eq!(
        commands(&out),
        vec![(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0)],
        "one retry after the back-off"
    );
}

fn into_mission(b: &mut Bridge) -> u64 {
    run(b, 0, 1500, Px4Mode::LOITER, false, 0.0);
    b.on_mavlink(
        ms(1500),
        &PX4,
        &ack(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            MavResult::MAV_RESULT_ACCEPTED,
        ),
    );
    b.on_mavlink(
        ms(1510),
        &PX4,
        &ack(MavCmd::MAV_CMD_DO_SET_MODE, MavResult::MAV_RESULT_ACCEPTED),
    );
    run(b, 2000, 3000, Px4Mode::OFFBOARD, true, -5.0);
    assert_eq!(b.phase(), &Phase::Mission);
    3000
}

#[test]
fn failsafe_mode_change_makes_it_yield_and_stop_commanding() {
    let mut b = bridge();
    let t = into_mission(&mut b);
    let out = run(&mut b, t, t + 2000, Px4Mode::RTL, true, -5.0);
    assert!(
        matches!(b.phase(), Phase::Yielded { reason } if reason.contains("failsafe")),
        "{:?}",
        b.phase()
    );
    assert!(setpoints(&out).len() <= 1, "stops streaming at once");
    assert!(commands(&out).is_empty(), "does not fight for control");
    let out = run(&mut b, t + 2000, t + 10_000, Px4Mode::POSCTL, true, -5.0);
    assert!(setpoints(&out).is_empty() && commands(&out).is_empty());
}

#[test]
fn pilot_mode_change_is_reported_as_such() {
    let mut b = bridge();
    let t = into_mission(&mut b);
    run(&mut b, t, t + 1100, Px4Mode::POSCTL, true, -5.0);
    assert!(
        matches!(b.phase(), Phase::Yielded { reason } if reason.contains("POSCTL") && reason.contains("pilot")),
        "{:?}",
        b.phase()
    );
}

#[test]
fn stale_position_stops_the_setpoint_stream() {
    let mut b = bridge();
    let t = into_mission(&mut b);
    // PX4 keeps its heartbeat but LOCAL_POSITION_NED stops: the loop cannot run.
    let mut last_setpoint = None;
    for k in 0..150u64 {
        let now = t + k * 20;
        if now.is_multiple_of(1000) {
            b.on_mavlink(
                ms(now),
                &PX4,
                &heartbeat(Px4Mode::OFFBOARD, true, MavState::MAV_STATE_ACTIVE),
            );
        }
        if !setpoints(&b.tick(ms(now))).is_empty() {
            last_setpoint = Some(now - t);
        }
    }
    let last = last_setpoint.expect("streams at first");
    assert!(
        last <= 1100,
        "stream stops within position_timeout_s + stall_s; last setpoint {last} ms after the last position"
    );
}

#[test]
fn link_loss_before_arming_returns_to_waiting() {
    let mut b = bridge();
    run(&mut b, 0, 600, Px4Mode::LOITER, false, 0.0);
    assert!(matches!(b.phase(), Phase::Priming { .. }));
    let mut out = Vec::new();
    for t in (600..5000).step_by(20) {
        out.extend(b.tick(ms(t)));
    }
    assert_eq!(b.phase(), &Phase::WaitPx4);
    assert!(
        out.iter()
            .any(|o| matches!(o, Output::Event(Event::Px4Link(LinkEvent::Lost { .. }))))
    );
    // …and recovers without a restart.
    run(&mut b, 5000, 5400, Px4Mode::LOITER, false, 0.0);
    assert!(
        matches!(b.phase(), Phase::Priming { .. }),
        "{:?}",
        b.phase()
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
    b.on_mavlink(
        ms(0),
        &gcs,
        &heartbeat(Px4Mode::OFFBOARD, true, MavState::MAV_STATE_ACTIVE),
    );
    b.tick(ms(20));
    assert_eq!(b.phase(), &Phase::WaitPx4);
    assert_eq!(b.counters().foreign_messages, 1);
}

#[test]
fn an_already_flying_vehicle_is_left_alone() {
    let mut b = bridge();
    b.on_mavlink(
        ms(0),
        &PX4,
        &MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
            landed_state: MavLandedState::MAV_LANDED_STATE_IN_AIR,
            ..Default::default()
        }),
    );
    let out = run(&mut b, 0, 3000, Px4Mode::POSCTL, true, -5.0);
    assert!(matches!(b.phase(), Phase::Yielded { .. }));
    assert!(commands(&out).is_empty());
}

#[test]
fn a_5_s_px4_link_cut_ends_in_yielding_to_the_failsafe_and_exiting_once_px4_has_landed() {
    let mut b = bridge();
    let t = into_mission(&mut b);
    // The link is cut both ways for 5 s: nothing arrives; what the bridge sends is lost.
    let mut cut = Vec::new();
    for now in (t..t + 5000).step_by(20) {
        cut.extend(b.tick(ms(now)));
    }
    assert!(
        commands(&cut).is_empty(),
        "no mode or arm command while cut"
    );
    let last_sp = cut
        .iter()
        .enumerate()
        .filter(|(_, o)| {
            matches!(
                o,
                Output::Mavlink(MavMessage::SET_POSITION_TARGET_LOCAL_NED(_))
            )
        })
        .map(|(i, _)| i)
        .next_back();
    let lost = cut
        .iter()
        .position(|o| matches!(o, Output::Event(Event::Px4Link(LinkEvent::Lost { .. }))));
    assert!(lost.is_some(), "the bridge reports the lost link");
    // The stream stops within position_timeout_s + stall_s (1.1 s = 55 ticks at 50 Hz), so PX4's
    // own offboard-loss failsafe decides, as it would with the link cut.
    assert!(setpoints(&cut).len() <= 56, "{}", setpoints(&cut).len());
    assert!(last_sp.is_some());
    // The link returns: PX4 went to its offboard-loss failsafe (AUTO.RTL, CRITICAL).
    let mut back = b.on_mavlink(
        ms(t + 5000),
        &PX4,
        &heartbeat(Px4Mode::RTL, true, MavState::MAV_STATE_CRITICAL),
    );
    back.extend(run(&mut b, t + 5000, t + 9000, Px4Mode::RTL, true, -5.0));
    assert!(
        matches!(b.phase(), Phase::Yielded { reason } if reason.contains("failsafe")),
        "{:?}",
        b.phase()
    );
    assert!(commands(&back).is_empty(), "does not take control back");
    assert!(
        setpoints(&back).is_empty(),
        "streams nothing to a vehicle in RTL"
    );
    assert!(!b.yielded_and_down(), "still flying home");
    // PX4 lands and disarms: the bridge's part of the mission is over.
    b.on_mavlink(
        ms(t + 20_000),
        &PX4,
        &MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
            landed_state: MavLandedState::MAV_LANDED_STATE_ON_GROUND,
            ..Default::default()
        }),
    );
    let out = run(&mut b, t + 20_000, t + 22_000, Px4Mode::RTL, false, 0.0);
    assert!(commands(&out).is_empty() && setpoints(&out).is_empty());
    assert!(b.yielded_and_down());
    assert!(!b.finished(), "landed by PX4, not by the bridge");
}

fn attitude() -> MavMessage {
    MavMessage::ATTITUDE(ATTITUDE_DATA::default())
}

#[test]
fn a_stream_it_never_reads_is_asked_off_on_its_link_once_px4_accepts() {
    let mut b = bridge();
    let other = MavHeader {
        system_id: 7,
        ..PX4
    };
    b.on_mavlink(ms(0), &other, &attitude());
    assert!(
        commands(&b.tick(ms(0))).is_empty(),
        "another system's stream is not ours to mute"
    );
    b.on_mavlink(ms(20), &PX4, &attitude());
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
    assert_eq!(b.commands.duplicate_acks(), 0, "not taken for a stray ACK");
    // The mission goes on as before: the stream request is not the arming sequence's command.
    let t = into_mission(&mut b);
    assert_eq!(b.phase(), &Phase::Mission, "at {t} ms");
}

#[test]
fn a_yielded_bridge_asks_nothing_of_px4_not_even_to_mute_a_stream() {
    let mut b = bridge();
    let t = into_mission(&mut b);
    run(&mut b, t, t + 2000, Px4Mode::RTL, true, -5.0);
    assert!(matches!(b.phase(), Phase::Yielded { .. }));
    b.on_mavlink(ms(t + 2000), &PX4, &attitude());
    let out = run(&mut b, t + 2000, t + 5000, Px4Mode::RTL, true, -5.0);
    assert!(commands(&out).is_empty());
}
