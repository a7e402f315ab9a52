//! STATUSTEXT only to a ground station, manual control (a GCS's virtual joystick) and Position
//! mode with and without it, as `bridge-pilot-takeover-real-px4.tlog` and its README show.

use super::*;

/// Centred sticks (throttle 500), as the recorded ground station streamed them.
fn sticks(x: i16, y: i16, z: i16) -> MavMessage {
    MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA {
        x,
        y,
        z,
        r: 0,
        buttons: 0,
        target: 1,
        ..Default::default()
    })
}

#[test]
fn statustext_goes_only_to_a_link_where_a_gcs_heartbeat_was_heard() {
    // The bridge's heartbeat is an onboard controller's: no STATUSTEXT on its link.
    let mut s = Sim::booting();
    s.peer = MavType::MAV_TYPE_ONBOARD_CONTROLLER;
    s.run(3.0, Some(&vel_sp(0.0, 0.0, 0.0)), never);
    assert!(!s.v.gcs_connected(s.t));
    let out = s.arm();
    assert_eq!(acks(&out)[0].1, MavResult::MAV_RESULT_ACCEPTED);
    assert!(texts(&out).is_empty(), "{:?}", texts(&out));
    assert_eq!(acks(&s.set_mode(6, 0)).len(), 2);
    s.run(2.0, Some(&vel_sp(0.0, 0.0, -1.5)), never);
    let from = s.t;
    assert!(s.run(3.0, None, |v| v.in_failsafe()));
    s.run(1.0, None, never);
    assert!(s.texts_since(Duration::ZERO).is_empty());

    // A ground station says hello on the same link: from now on it gets the texts.
    s.peer = MavType::MAV_TYPE_GCS;
    s.beat();
    assert!(s.v.gcs_connected(s.t));
    let out = s.cmd(
        MavCmd::MAV_CMD_NAV_LAND,
        [0.0, 0.0, 0.0, f32::NAN, f32::NAN, f32::NAN, f32::NAN],
    );
    assert_eq!(texts(&out), ["Landing at current position"]);
    assert!(s.texts_since(from).is_empty());

    // It goes quiet: after PX4's heartbeat timeout no more texts.
    s.peer = MavType::MAV_TYPE_ONBOARD_CONTROLLER;
    s.run(2.0, None, never);
    assert!(!s.v.gcs_connected(s.t));
    let out = s.cmd(MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, [0.0; 7]);
    assert_eq!(acks(&out)[0].1, MavResult::MAV_RESULT_ACCEPTED);
    assert!(texts(&out).is_empty());
}

#[test]
fn position_mode_without_manual_control_is_accepted_then_rejected_and_the_mode_stays() {
    let mut s = airborne();
    let out = s.set_mode(3, 0);
    assert_eq!(
        acks(&out),
        [
            (MavCmd::MAV_CMD_DO_SET_MODE, MavResult::MAV_RESULT_ACCEPTED),
            (
                MavCmd::MAV_CMD_DO_SET_MODE,
                MavResult::MAV_RESULT_TEMPORARILY_REJECTED
            )
        ]
    );
    assert_eq!(
        texts(&out),
        ["Switching to Position is currently not available"]
    );
    s.run(1.5, Some(&vel_sp(0.0, 0.0, 0.0)), never);
    assert_eq!(s.v.mode(), Px4Mode::OFFBOARD);
    assert_eq!(s.last_heartbeat().custom_mode, 0x0006_0000);
}

#[test]
fn position_mode_with_manual_control_switches_holds_flies_the_sticks_and_fails_safe_without_them() {
    let mut s = airborne();
    let hover = vel_sp(0.0, 0.0, 0.0);
    let centred = sticks(0, 0, 500);
    s.run_many(1.0, &[&hover, &centred], never);
    let out = s.set_mode(3, 0);
    assert_eq!(
        acks(&out),
        [(MavCmd::MAV_CMD_DO_SET_MODE, MavResult::MAV_RESULT_ACCEPTED); 2]
    );
    assert_eq!(s.v.mode(), Px4Mode::POSCTL);
    // The pilot has it: the setpoints no longer matter, centred sticks hold.
    let at = s.v.position();
    s.run_many(3.0, &[&vel_sp(3.0, 0.0, 0.0), &centred], never);
    assert!(s.v.position().horizontal_distance(at) < 0.5);
    assert!((s.v.position().down - at.down).abs() < 0.3);
    let hb = s.last_heartbeat();
    assert_eq!(
        (hb.base_mode.bits(), hb.custom_mode, hb.system_status),
        (0xd1, 0x0003_0000, MavState::MAV_STATE_ACTIVE)
    );
    // Half stick forward: north.
    s.run_many(3.0, &[&sticks(500, 0, 500)], never);
    assert!(s.v.velocity().north > 2.0, "vn {}", s.v.velocity().north);
    // The joystick goes away: RTL after COM_RC_LOSS_T, back to Position when it returns.
    assert!(s.run(1.0, None, |v| v.in_failsafe()));
    assert_eq!(s.v.mode(), Px4Mode::RTL);
    assert_eq!(s.v.system_status(s.t), MavState::MAV_STATE_CRITICAL);
    assert!(s.run_many(0.1, &[&centred], |v| v.mode() == Px4Mode::POSCTL));
}

#[test]
fn offboard_loss_with_manual_control_falls_back_to_position_then_back_to_offboard() {
    let mut s = airborne();
    let centred = sticks(0, 0, 500);
    assert!(s.run_many(2.0, &[&centred], |v| v.in_failsafe()));
    assert_eq!(s.v.mode(), Px4Mode::POSCTL);
    s.run_many(1.0, &[&centred], never);
    assert_eq!(s.v.mode(), Px4Mode::POSCTL);
    assert!(
        s.run_many(0.1, &[&centred, &vel_sp(0.0, 0.0, 0.0)], |v| v.mode()
            == Px4Mode::OFFBOARD)
    );
}

#[test]
fn arming_in_position_mode_needs_manual_control() {
    let mut s = Sim::new();
    let centred = sticks(0, 0, 500);
    s.run_many(0.5, &[&centred], never);
    assert_eq!(acks(&s.set_mode(3, 0)).len(), 2);
    s.run(1.1, None, never);
    assert_eq!(s.last_heartbeat().system_status, MavState::MAV_STATE_UNINIT);
    assert_eq!(
        acks(&s.arm())[0].1,
        MavResult::MAV_RESULT_TEMPORARILY_REJECTED
    );
    s.run_many(1.1, &[&centred], never);
    assert_eq!(
        s.last_heartbeat().system_status,
        MavState::MAV_STATE_STANDBY
    );
    assert_eq!(acks(&s.arm())[0].1, MavResult::MAV_RESULT_ACCEPTED);
    // Disarmed again, it stays in the user's Position mode (the pilot recording ends so).
    s.cmd(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    assert_eq!(s.v.mode(), Px4Mode::POSCTL);
}
