//! Control the bridge was not given, or has lost: outside disarms and mode changes in every
//! phase, PX4's failsafe, its own stalls, the PX4 link. Each ends in `Yielded`, for good.

use super::*;

/// Runs `after` for 20 s and checks the bridge sends PX4 nothing that takes control.
fn sends_nothing_after(b: &mut Bridge, after: &Script, t: u64) {
    let out = after.run(b, t, t + 20_000);
    assert!(
        matches!(b.phase(), Phase::Yielded { .. }),
        "still yielded: {:?}",
        b.phase()
    );
    assert!(setpoints(&out).is_empty(), "no setpoint after yielding");
    assert!(commands(&out).is_empty(), "no command after yielding");
}

/// The phases from the first ARM on, each reached by an auto-launching bridge: the time, and
/// what PX4 reports there.
fn phases() -> Vec<(&'static str, Bridge, u64, Script)> {
    let ground = Script::ground();
    let mut v = Vec::new();
    let mut b = auto_bridge();
    let t = into_arming(&mut b, &ground);
    v.push(("arming", b, t, ground.clone()));
    let mut b = auto_bridge();
    let t = into_entering_offboard(&mut b, &ground);
    // PX4 shows it armed, still in its launch mode (OFFBOARD not yet in a heartbeat).
    let armed = Script {
        armed: true,
        status: MavState::MAV_STATE_ACTIVE,
        ..ground.clone()
    };
    let _ = armed.report(&mut b, t);
    v.push(("entering_offboard", b, t, armed));
    let mut b = auto_bridge();
    let t = into_entering_offboard(&mut b, &ground);
    let climbing = ground.flying().mode(Px4Mode::OFFBOARD);
    let climbing = Script {
        z: -1.0,
        ..climbing
    };
    climbing.run(&mut b, t, 2600);
    assert!(
        matches!(b.phase(), Phase::Climbing { .. }),
        "{:?}",
        b.phase()
    );
    v.push(("climbing", b, 2600, climbing));
    let mut b = auto_bridge();
    let t = into_mission(&mut b);
    v.push(("mission", b, t, ground.flying()));
    let mut b = auto_bridge();
    let t = into_mission(&mut b);
    let _ = mission_command(
        &mut b,
        t,
        1,
        ld::LaeiCommand::LAEI_COMMAND_HOLD,
        ld::LaeiCommandFlags::empty(),
    );
    v.push(("holding", b, t, ground.flying()));
    let mut b = auto_bridge();
    let t = into_mission(&mut b);
    let out = mission_command(
        &mut b,
        t,
        1,
        ld::LaeiCommand::LAEI_COMMAND_LAND,
        ld::LaeiCommandFlags::empty(),
    );
    assert!(commands(&out).contains(&(MavCmd::MAV_CMD_NAV_LAND, 0.0, 0.0)));
    let _ = b.on_mavlink(
        ms(t),
        &PX4,
        &ack(MavCmd::MAV_CMD_NAV_LAND, MavResult::MAV_RESULT_ACCEPTED),
    );
    let landing = ground.flying().mode(Px4Mode::LAND);
    landing.run(&mut b, t, t + 2000);
    assert!(
        matches!(b.phase(), Phase::Landing { .. }),
        "{:?}",
        b.phase()
    );
    v.push(("landing", b, t + 2000, landing));
    v
}

#[test]
fn an_outside_disarm_in_any_phase_ends_control_for_good() {
    for (name, mut b, t, px4) in phases() {
        let disarmed = Script {
            landed: if name == "landing" {
                MavLandedState::MAV_LANDED_STATE_IN_AIR // disarmed in the air: not PX4's landing
            } else {
                px4.landed
            },
            ..px4.disarmed()
        };
        if name == "arming" {
            // ARM accepted and seen armed, then disarmed before OFFBOARD took.
            let _ = b.on_mavlink(
                ms(t),
                &PX4,
                &ack(
                    MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                    MavResult::MAV_RESULT_ACCEPTED,
                ),
            );
            let armed = Script {
                armed: true,
                ..px4.clone()
            };
            let _ = armed.report(&mut b, t + 20);
        }
        let out = disarmed.report(&mut b, t + 40);
        assert_eq!(
            b.yield_reason(),
            Some(YieldReason::OutsideDisarm),
            "{name}: {:?}",
            b.phase()
        );
        assert!(control_commands(&out).is_empty(), "{name}");
        // Even with PX4 ready and a launch from the operator, it never re-arms.
        let ready = Script::ground().with_supervisor();
        let out = launch(&mut b, t + 60, 99);
        assert!(
            command_acks(&out)
                .iter()
                .all(|(_, r)| *r != ld::LaeiAckResult::LAEI_ACK_RESULT_ACCEPTED),
            "{name}"
        );
        sends_nothing_after(&mut b, &ready, t + 100);
    }
}

#[test]
fn arm_accepted_but_never_armed_is_an_outside_disarm() {
    let mut b = auto_bridge();
    let ground = Script::ground();
    let t = into_entering_offboard(&mut b, &ground);
    // PX4 accepted ARM and OFFBOARD, but its heartbeats never show the vehicle armed.
    ground.run(&mut b, t, t + 4000);
    assert_eq!(b.yield_reason(), Some(YieldReason::OutsideDisarm));
    sends_nothing_after(&mut b, &ground, t + 4000);
}

#[test]
fn a_pilot_mode_change_in_any_phase_ends_control_for_good() {
    for (name, mut b, t, px4) in phases() {
        let pilot = px4.mode(Px4Mode::POSCTL);
        let out = pilot.report(&mut b, t + 20);
        assert_eq!(
            b.yield_reason(),
            Some(YieldReason::ModeChanged {
                mode: Px4Mode::POSCTL
            }),
            "{name}: {:?}",
            b.phase()
        );
        assert!(control_commands(&out).is_empty(), "{name}");
        // PX4 may go back to OFFBOARD (a GCS, a resumed stream): the bridge stays out of it.
        let back = px4.mode(Px4Mode::OFFBOARD);
        sends_nothing_after(&mut b, &back, t + 40);
    }
}

#[test]
fn failsafe_rtl_makes_it_yield_and_never_take_the_vehicle_back() {
    let mut b = auto_bridge();
    let t = into_mission(&mut b);
    let rtl = Script {
        status: MavState::MAV_STATE_CRITICAL,
        ..Script::ground().flying().mode(Px4Mode::RTL)
    };
    let out = rtl.run(&mut b, t, t + 2000);
    assert_eq!(
        b.yield_reason(),
        Some(YieldReason::Failsafe { mode: Px4Mode::RTL })
    );
    assert!(
        setpoints(&out).len() <= 50,
        "stops streaming within a heartbeat"
    );
    assert!(commands(&out).is_empty(), "does not fight for control");
    sends_nothing_after(&mut b, &Script::ground().flying(), t + 2000);
    let state = last_state(
        &Script::ground()
            .flying()
            .run(&mut b, t + 30_000, t + 31_000),
    )
    .expect("state");
    assert_eq!(
        state.yield_reason,
        ld::LaeiYieldReason::LAEI_YIELD_REASON_FAILSAFE
    );
    assert!(
        state
            .flags
            .contains(ld::LaeiUavFlags::LAEI_UAV_FLAGS_FAILSAFE)
    );
}

#[test]
fn a_stall_of_its_own_loop_shorter_than_px4s_offboard_loss_time_keeps_flying() {
    let mut b = auto_bridge();
    let t = into_mission(&mut b);
    let flying = Script::ground().flying();
    // The loop does not run for 0.8 s (COM_OF_LOSS_T is 1.0 s): PX4 is still in OFFBOARD.
    let out = flying.run(&mut b, t + 800, t + 3000);
    assert_eq!(b.phase(), &Phase::Mission);
    assert!(setpoints(&out).len() > 100);
}

#[test]
fn a_3_s_stall_of_its_own_loop_yields_and_it_never_resumes_though_px4_returns_to_offboard() {
    let mut b = auto_bridge();
    let t = into_mission(&mut b);
    // SIGSTOP for 3 s. Real PX4 failed safe to AUTO.RTL after ~1 s, but the socket's backlog
    // the bridge reads first still says OFFBOARD, and when setpoints resume PX4 would go back
    // to OFFBOARD by itself: the bridge must not send any.
    let stale = Script::ground().flying();
    let out = stale.run(&mut b, t + 3000, t + 3020);
    assert!(
        matches!(b.yield_reason(), Some(YieldReason::OwnStall { silent_for }) if silent_for >= ms(2900)),
        "{:?}",
        b.phase()
    );
    assert!(
        setpoints(&out).is_empty(),
        "not one setpoint after the stall"
    );
    sends_nothing_after(&mut b, &stale, t + 3020);
}

#[test]
fn a_stale_position_stops_the_stream_and_then_ends_control() {
    let mut b = auto_bridge();
    let t = into_mission(&mut b);
    // PX4 keeps its heartbeat but LOCAL_POSITION_NED stops: the loop cannot run.
    let blind = Script {
        no_position: true,
        ..Script::ground().flying()
    };
    let out = blind.run(&mut b, t, t + 3000);
    let sent: Vec<_> = setpoints(&out);
    assert!(
        sent.len() <= 55,
        "stream stops within position_timeout_s + stall_s: {}",
        sent.len()
    );
    assert!(matches!(
        b.yield_reason(),
        Some(YieldReason::NoPosition { .. })
    ));
    // The position comes back with PX4 in OFFBOARD again: still nothing.
    sends_nothing_after(&mut b, &Script::ground().flying(), t + 3000);
}

#[test]
fn a_5_s_px4_link_cut_ends_in_yielding_and_exiting_once_px4_has_landed() {
    let mut b = auto_bridge();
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
    assert!(
        cut.iter()
            .any(|o| matches!(o, Output::Event(Event::Px4Link(LinkEvent::Lost { .. })))),
        "the bridge reports the lost link"
    );
    assert!(setpoints(&cut).len() <= 56, "{}", setpoints(&cut).len());
    assert!(b.yield_reason().is_some());
    // The link returns with PX4 in its offboard-loss failsafe; it lands and disarms.
    let rtl = Script {
        status: MavState::MAV_STATE_CRITICAL,
        ..Script::ground().flying().mode(Px4Mode::RTL)
    };
    let back = rtl.run(&mut b, t + 5000, t + 9000);
    assert!(commands(&back).is_empty() && setpoints(&back).is_empty());
    assert!(!b.yielded_and_down(), "still flying home");
    let down = Script::ground().mode(Px4Mode::RTL);
    let out = down.run(&mut b, t + 20_000, t + 22_000);
    assert!(commands(&out).is_empty() && setpoints(&out).is_empty());
    assert!(b.yielded_and_down());
    assert!(!b.finished(), "landed by PX4, not by the bridge");
}

#[test]
fn the_climb_has_a_timeout() {
    let mut b = auto_bridge();
    let ground = Script::ground();
    let t = into_entering_offboard(&mut b, &ground);
    // OFFBOARD and armed, but the vehicle does not rise.
    let stuck = Script {
        z: 0.0,
        ..ground.flying()
    };
    let out = stuck.run(&mut b, t, t + 35_000);
    assert!(
        out.iter()
            .any(|o| matches!(o, Output::Event(Event::ClimbTimedOut)))
    );
    assert!(commands(&out).contains(&(MavCmd::MAV_CMD_NAV_LAND, 0.0, 0.0)));
    assert!(
        matches!(b.phase(), Phase::Landing { .. }),
        "{:?}",
        b.phase()
    );
}

#[test]
fn an_operator_rtl_hands_over_and_retries_nothing_once_yielded() {
    let mut b = auto_bridge();
    let t = into_mission(&mut b);
    let out = mission_command(
        &mut b,
        t,
        1,
        ld::LaeiCommand::LAEI_COMMAND_RTL,
        ld::LaeiCommandFlags::empty(),
    );
    assert!(commands(&out).contains(&(MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, 0.0, 0.0)));
    assert_eq!(b.phase(), &Phase::Returning);
    let _ = b.on_mavlink(
        ms(t + 10),
        &PX4,
        &ack(
            MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
            MavResult::MAV_RESULT_ACCEPTED,
        ),
    );
    assert_eq!(b.yield_reason(), Some(YieldReason::OperatorRtl));
    sends_nothing_after(
        &mut b,
        &Script::ground().flying().mode(Px4Mode::RTL),
        t + 20,
    );
}

#[test]
fn landing_ends_in_landed_when_px4_disarms_on_the_ground() {
    let mut b = auto_bridge();
    let t = into_mission(&mut b);
    let _ = mission_command(
        &mut b,
        t,
        1,
        ld::LaeiCommand::LAEI_COMMAND_LAND,
        ld::LaeiCommandFlags::empty(),
    );
    let _ = b.on_mavlink(
        ms(t),
        &PX4,
        &ack(MavCmd::MAV_CMD_NAV_LAND, MavResult::MAV_RESULT_ACCEPTED),
    );
    Script::ground()
        .flying()
        .mode(Px4Mode::LAND)
        .run(&mut b, t, t + 3000);
    // Touchdown (the land detector), then PX4 disarms 2 s later; its heartbeat may read
    // OFFBOARD again afterwards.
    let touched = Script {
        armed: true,
        ..Script::ground().mode(Px4Mode::LAND)
    };
    touched.run(&mut b, t + 3000, t + 5000);
    assert!(
        matches!(b.phase(), Phase::Landing { .. }),
        "{:?}",
        b.phase()
    );
    Script::ground()
        .mode(Px4Mode::LAND)
        .run(&mut b, t + 5000, t + 7000);
    assert!(matches!(b.phase(), Phase::Landed { .. }), "{:?}", b.phase());
    let out = Script::ground()
        .mode(Px4Mode::OFFBOARD)
        .run(&mut b, t + 7000, t + 10_000);
    assert!(commands(&out).is_empty() && setpoints(&out).is_empty());
    assert!(b.finished());
    // Landed and settled, the bridge is ready for the next sortie; START has nothing to resume
    // there, LAND nothing to land.
    assert_eq!(b.phase(), &Phase::Ready);
    for (seq, c) in [
        (2, ld::LaeiCommand::LAEI_COMMAND_LAND),
        (3, ld::LaeiCommand::LAEI_COMMAND_RTL),
    ] {
        let out = mission_command(&mut b, t + 10_000, seq, c, ld::LaeiCommandFlags::empty());
        assert_eq!(
            super::command_acks(&out),
            vec![(seq, ld::LaeiAckResult::LAEI_ACK_RESULT_UNSUPPORTED)]
        );
    }
}
