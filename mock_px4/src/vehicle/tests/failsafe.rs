//! The offboard-loss failsafe and what ends it: setpoints again (back to OFFBOARD by itself, as
//! `bridge-stall-real-px4.tlog` shows), or a mode the user sets (which stays).

use super::*;

/// Airborne in OFFBOARD, then no setpoints until the failsafe has flown RTL for a while.
fn in_offboard_loss_rtl() -> Sim {
    let mut s = airborne();
    s.run(1.0, Some(&vel_sp(0.0, 0.0, 0.0)), never);
    assert!(s.run(3.0, None, |v| v.in_failsafe()), "no failsafe");
    assert_eq!(s.v.mode(), Px4Mode::RTL);
    s.run(2.0, None, never);
    assert_eq!(s.v.mode(), Px4Mode::RTL);
    assert_eq!(s.v.system_status(s.t), MavState::MAV_STATE_CRITICAL);
    s
}

#[test]
fn setpoints_resuming_after_an_offboard_loss_rtl_put_it_back_in_offboard_by_itself() {
    let mut s = in_offboard_loss_rtl();
    let resumed = s.t;
    let sp = vel_sp(1.0, 0.0, 0.0);
    // No mode command: only setpoints. Back within PX4's ~60 ms.
    assert!(
        s.run(0.06, Some(&sp), |v| v.mode() == Px4Mode::OFFBOARD),
        "still {:?}",
        s.v.mode()
    );
    assert!((s.t - resumed) <= Duration::from_millis(60));
    assert!(!s.v.in_failsafe());
    assert_eq!(s.v.system_status(s.t), MavState::MAV_STATE_ACTIVE);
    // It flies the setpoints again, and the heartbeat says so.
    s.run(3.0, Some(&sp), never);
    assert!(s.v.velocity().north > 0.5, "vx {}", s.v.velocity().north);
    let hb = s.last_heartbeat();
    assert_eq!(
        (hb.base_mode.bits(), hb.custom_mode, hb.system_status),
        (0x91, 0x0006_0000, MavState::MAV_STATE_ACTIVE)
    );
    // Losing them again fails safe again.
    assert!(s.run(3.0, None, |v| v.in_failsafe()));
    assert_eq!(s.v.mode(), Px4Mode::RTL);
}

#[test]
fn a_user_rtl_is_not_left_when_setpoints_resume() {
    let sp = vel_sp(1.0, 0.0, 0.0);
    // NAV_RETURN_TO_LAUNCH during the failsafe: now the user's mode.
    let mut s = in_offboard_loss_rtl();
    let out = s.cmd(MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, [0.0; 7]);
    assert_eq!(acks(&out)[0].1, MavResult::MAV_RESULT_ACCEPTED);
    assert!(!s.v.in_failsafe());
    s.run(2.0, Some(&sp), never);
    assert_eq!(s.v.mode(), Px4Mode::RTL);

    // DO_SET_MODE AUTO.RTL from OFFBOARD with setpoints streaming.
    let mut s = airborne();
    s.run(0.5, Some(&sp), never);
    assert_eq!(acks(&s.set_mode(4, 5)).len(), 2);
    s.run(2.0, Some(&sp), never);
    assert_eq!(s.v.mode(), Px4Mode::RTL);
    assert_eq!(s.v.system_status(s.t), MavState::MAV_STATE_ACTIVE);

    // And a user LAND after the failsafe.
    let mut s = in_offboard_loss_rtl();
    s.cmd(
        MavCmd::MAV_CMD_NAV_LAND,
        [0.0, 0.0, 0.0, f32::NAN, f32::NAN, f32::NAN, f32::NAN],
    );
    s.run(2.0, Some(&sp), never);
    assert_eq!(s.v.mode(), Px4Mode::LAND);
}
