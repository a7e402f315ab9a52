//! Pre-arm checks at boot, "can arm in this mode" in the heartbeat and ARM, and the SYS_STATUS
//! sensor and PREARM_CHECK bits as the three bridge recordings show them.

use super::*;

fn sys_status(s: &Sim) -> (u32, u32, u32) {
    s.out
        .iter()
        .rev()
        .find_map(|(_, m)| match m {
            MavMessage::SYS_STATUS(x) => Some((
                x.onboard_control_sensors_present.bits(),
                x.onboard_control_sensors_enabled.bits(),
                x.onboard_control_sensors_health.bits(),
            )),
            _ => None,
        })
        .expect("a SYS_STATUS")
}

fn arm_result(s: &mut Sim) -> (MavResult, Vec<String>) {
    let out = s.arm();
    (acks(&out)[0].1, texts(&out))
}

#[test]
fn boot_uninit_then_standby_arm_refused_until_the_checks_pass_sys_status_two_seconds_later() {
    let mut s = Sim::booting();
    // Before the first health report: the sensors the recordings show at boot.
    assert_eq!(sys_status(&s), (0x0200_000f, 0x0221_480f, 0x0300_803f));
    assert_eq!(s.last_heartbeat().system_status, MavState::MAV_STATE_UNINIT);
    s.run(1.05, None, never);
    assert_eq!(s.last_heartbeat().system_status, MavState::MAV_STATE_UNINIT);
    assert_eq!(sys_status(&s), (0x0300_402f, 0x0301_402f, 0x0320_883f));
    // ARM before the checks pass.
    s.run(0.45, None, never);
    assert_eq!(
        arm_result(&mut s),
        (
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
            vec!["Arming denied: Resolve system health failures first".to_string()]
        )
    );
    assert!(!s.v.armed());
    // STANDBY in the 2 s heartbeat; SYS_STATUS still without PREARM_CHECK (2 s between
    // health reports) until 3 s.
    s.run(0.55, None, never);
    assert_eq!(
        s.last_heartbeat().system_status,
        MavState::MAV_STATE_STANDBY
    );
    assert_eq!(sys_status(&s).2, 0x0320_883f);
    s.run(0.9, None, never);
    assert_eq!(sys_status(&s).2, 0x0320_883f);
    s.run(0.1, None, never);
    assert_eq!(sys_status(&s).2, 0x1320_c83f);
}

#[test]
fn arm_is_accepted_once_the_checks_pass_even_before_sys_status_shows_it() {
    // The bridge recordings: ARM at 2.2 s accepted, PREARM_CHECK first at 3.0 s.
    let mut s = Sim::booting();
    s.run(2.2, None, never);
    assert_eq!(
        arm_result(&mut s),
        (
            MavResult::MAV_RESULT_ACCEPTED,
            vec!["Armed by external command".to_string()]
        )
    );
    assert_eq!(sys_status(&s).2 & 0x1000_0000, 0);
    s.run(1.0, None, never);
    assert_eq!(sys_status(&s).2, 0x1320_c83f);
    assert_eq!(s.last_heartbeat().system_status, MavState::MAV_STATE_ACTIVE);
}

#[test]
fn prearm_bit_is_can_arm_in_the_current_mode() {
    let mut s = Sim::new();
    assert_eq!(sys_status(&s).2, 0x1320_c83f);
    // OFFBOARD, disarmed, no setpoints: cannot arm there (px4-sitl-sih-offboard.tlog 5.49 s).
    s.set_mode(6, 0);
    s.run(0.25, None, never);
    assert_eq!(sys_status(&s).2, 0x0320_c83f);
    assert_eq!(
        s.last_heartbeat().system_status,
        MavState::MAV_STATE_STANDBY
    );
    s.run(1.0, None, never);
    assert_eq!(s.last_heartbeat().system_status, MavState::MAV_STATE_UNINIT);
    // Back in LOITER: can arm.
    s.set_mode(4, 3);
    s.run(0.25, None, never);
    assert_eq!(sys_status(&s).2, 0x1320_c83f);
    // OFFBOARD with a primed setpoint stream: can arm; armed it stays set, also through the
    // offboard-loss failsafe.
    s.set_mode(6, 0);
    let hover = vel_sp(0.0, 0.0, 0.0);
    s.run(1.2, Some(&hover), never);
    assert_eq!(sys_status(&s).2, 0x1320_c83f);
    assert_eq!(arm_result(&mut s).0, MavResult::MAV_RESULT_ACCEPTED);
    s.run(0.5, Some(&vel_sp(0.0, 0.0, -1.5)), never);
    assert!(s.run(3.0, None, |v| v.in_failsafe()));
    s.run(0.5, None, never);
    assert_eq!(sys_status(&s).2, 0x1320_c83f);
}

#[test]
fn prearm_delay_zero_is_ready_at_boot() {
    let mut s = Sim::booting_with(VehicleParams {
        prearm_s: 0.0,
        ..VehicleParams::default()
    });
    assert_eq!(
        s.last_heartbeat().system_status,
        MavState::MAV_STATE_STANDBY
    );
    assert_eq!(sys_status(&s), (0x0300_402f, 0x0301_402f, 0x1320_c83f));
    assert_eq!(arm_result(&mut s).0, MavResult::MAV_RESULT_ACCEPTED);
}

#[test]
fn a_longer_prearm_delay_shows_in_the_next_health_report() {
    let mut s = Sim::booting_with(VehicleParams {
        prearm_s: 4.0,
        ..VehicleParams::default()
    });
    s.run(3.9, None, never);
    assert_eq!(
        arm_result(&mut s).0,
        MavResult::MAV_RESULT_TEMPORARILY_REJECTED
    );
    assert_eq!(s.last_heartbeat().system_status, MavState::MAV_STATE_UNINIT);
    s.run(0.2, None, never);
    assert_eq!(
        s.last_heartbeat().system_status,
        MavState::MAV_STATE_STANDBY
    );
    assert_eq!(sys_status(&s).2, 0x0320_883f);
    // Reports at 1, 3, 5 s: the one with the checks passed is at 5 s.
    s.run(0.85, None, never);
    assert_eq!(sys_status(&s).2, 0x0320_883f);
    s.run(0.1, None, never);
    assert_eq!(sys_status(&s).2, 0x1320_c83f);
}
