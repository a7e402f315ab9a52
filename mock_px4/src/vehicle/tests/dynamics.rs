//! The flight model against PX4 SITL (SIH quadrotor): the velocity loop, the take-off, the land
//! profile and detector, the EKF's ground offset. The numbers and the recordings they come from:
//! `docs/px4-sitl-observed.md` § 7.

use super::*;

/// Position + yaw setpoint (0x09f8).
fn pos_sp(n: f32, e: f32, d: f32) -> MavMessage {
    sp(0x09f8, MavFrame::MAV_FRAME_LOCAL_NED, [n, e, d], [0.0; 3])
}

/// (t, reported z, true down) of every LOCAL_POSITION_NED since `from`.
fn reported_z(s: &Sim, from: Duration) -> Vec<(Duration, f64)> {
    s.out
        .iter()
        .filter(|(t, _)| *t >= from)
        .filter_map(|(t, m)| match m {
            MavMessage::LOCAL_POSITION_NED(p) => Some((*t, f64::from(p.z))),
            _ => None,
        })
        .collect()
}

/// Hovering at 5 m over the start in OFFBOARD.
fn at_five_metres() -> Sim {
    let mut s = airborne();
    s.run(5.0, Some(&pos_sp(0.0, 0.0, -5.0)), never);
    assert!((s.v.position().down + 5.0).abs() < 0.05);
    assert!(s.v.velocity().horizontal_speed() < 0.05);
    s
}

#[test]
fn a_velocity_step_lags_first_order_after_the_delay_and_settles_short_of_the_setpoint() {
    let mut s = at_five_metres();
    let step = vel_sp(2.0, 0.0, 0.0);
    // The reaction delay: nothing yet 0.09 s after the first setpoint.
    s.run(0.09, Some(&step), never);
    assert!(s.v.velocity().north.abs() < 0.01);
    // One time constant after the delay: 1 − 1/e of the 0.875 × 2 m/s it settles at.
    s.run(0.61, Some(&step), never);
    let v = s.v.velocity().north;
    assert!((v - 0.632 * 1.75).abs() < 0.1, "vx {v} at 0.7 s");
    let mut worst = 0.0f64;
    let mut last = s.v.velocity().north;
    for _ in 0..40 {
        s.run(0.1, Some(&step), never);
        worst = worst.max((s.v.velocity().north - last) / 0.1);
        last = s.v.velocity().north;
    }
    assert!((s.v.velocity().north - 1.75).abs() < 0.02);
    assert!(worst <= 4.0 + 1e-6, "{worst} m/s²");
    // A 3 m/s setpoint, the bridge's v_max: 2.6 m/s (real PX4 on the mission: at most 2.4).
    s.run(6.0, Some(&vel_sp(3.0, 0.0, 0.0)), never);
    assert!((s.v.velocity().north - 2.625).abs() < 0.02);
    // A large step is acceleration-limited: 4 m/s² (fit).
    s.run(0.5, Some(&vel_sp(-3.0, 0.0, 0.0)), never);
    assert!((2.625 - s.v.velocity().north) <= 4.0 * 0.5 + 0.05);
}

#[test]
fn takeoff_spools_up_ramps_then_climbs_at_the_rate_sitl_flies() {
    let mut s = Sim::new();
    let climb = vel_sp(0.0, 0.0, -1.5);
    s.run(1.2, Some(&climb), never);
    assert_eq!(acks(&s.set_mode(6, 0)).len(), 2);
    assert_eq!(acks(&s.arm())[0].1, MavResult::MAV_RESULT_ACCEPTED);
    let armed = s.t;
    let since = |s: &Sim| (s.t - armed).as_secs_f64();
    // Spool-up (MPC_SPOOLUP_TIME 1 s), then the ramp has to pass hover thrust first.
    s.run(2.2, Some(&climb), never);
    assert_eq!(s.v.position().down, 0.0, "lifted at {}", since(&s));
    assert!(s.run(2.0, Some(&climb), |v| v.position().down < -0.1));
    let rise = since(&s);
    assert!((2.6..3.4).contains(&rise), "first 0.1 m at {rise} s");
    let mut fastest = 0.0f64;
    assert!(s.run(10.0, Some(&climb), |v| v.position().down < -4.0));
    let four = since(&s);
    s.run(1.0, Some(&climb), never);
    fastest = fastest.max(-s.v.velocity().down);
    // ~1.2 m/s up (0.8 of 1.5), 4 m 6.8 s after ARM on real PX4.
    assert!((1.15..1.25).contains(&fastest), "climbs at {fastest} m/s");
    assert!((6.0..7.4).contains(&four), "4 m at {four} s");
}

#[test]
fn nav_land_from_five_metres_descends_crawls_and_is_detected_and_disarmed_in_sitl_time() {
    let mut s = at_five_metres();
    let out = s.cmd(
        MavCmd::MAV_CMD_NAV_LAND,
        [0.0, 0.0, 0.0, f32::NAN, f32::NAN, f32::NAN, f32::NAN],
    );
    assert_eq!(
        acks(&out),
        [(MavCmd::MAV_CMD_NAV_LAND, MavResult::MAV_RESULT_ACCEPTED)]
    );
    assert_eq!(texts(&out), ["Landing at current position"]);
    let cmd = s.t;
    let since = |s: &Sim| (s.t - cmd).as_secs_f64();
    s.run(2.0, None, never);
    assert_eq!(s.v.landed_state(), MavLandedState::MAV_LANDED_STATE_LANDING);
    assert!(
        (s.v.velocity().down - 0.65).abs() < 0.01,
        "vz {}",
        s.v.velocity().down
    );
    // The crawl over the last 0.6 m at MPC_LAND_CRWL.
    assert!(s.run(30.0, None, |v| v.position().down > -0.25));
    assert!(
        (s.v.velocity().down - 0.3).abs() < 0.03,
        "crawl {}",
        s.v.velocity().down
    );
    assert!(s.run(5.0, None, |v| v.position().down >= 0.0));
    let contact = since(&s);
    // Ground contact → ON_GROUND takes the detector's 3.3 s, LANDING meanwhile.
    s.run(3.2, None, never);
    assert_eq!(s.v.landed_state(), MavLandedState::MAV_LANDED_STATE_LANDING);
    assert!(s.run(0.2, None, |v| v.landed_state()
        == MavLandedState::MAV_LANDED_STATE_ON_GROUND));
    let on_ground = since(&s);
    assert!((contact + 3.25..contact + 3.35).contains(&on_ground));
    assert!(
        s.texts_since(cmd)
            .iter()
            .any(|(_, t)| t == "Landing detected")
    );
    // Real PX4 from 4.9–5.1 m (EKF; ~0.2–0.3 m more above the real ground): 12.7–13.5 s.
    assert!(
        (12.0..13.6).contains(&on_ground),
        "on the ground at {on_ground} s"
    );
    assert!(s.run(3.0, None, |v| !v.armed()));
    let disarmed = since(&s);
    assert!((on_ground + 2.0..on_ground + 2.05).contains(&disarmed));
    // LAND prevents arming: disarmed, PX4 returns to the user's OFFBOARD.
    assert_eq!(s.v.mode(), Px4Mode::OFFBOARD);
}

#[test]
fn the_ekf_ground_offset_wanders_on_the_ground_and_holds_in_the_air() {
    let mut s = Sim::new();
    let from = s.t;
    s.run(30.0, None, never);
    let z = reported_z(&s, from);
    let (lo, hi) = z.iter().fold((f64::MAX, f64::MIN), |(lo, hi), (_, z)| {
        (lo.min(*z), hi.max(*z))
    });
    assert!(lo >= 0.0 && hi <= 0.65 + 1e-6, "{lo}..{hi}");
    assert!(hi - lo > 0.1, "it does not wander: {lo}..{hi}");
    assert_eq!(s.v.position().down, 0.0);
    // In the air the offset keeps its value.
    let mut s = at_five_metres();
    let from = s.t;
    s.run(5.0, Some(&pos_sp(0.0, 0.0, -5.0)), never);
    let offsets: Vec<f64> = reported_z(&s, from).iter().map(|(_, z)| *z).collect();
    let first = offsets[0];
    assert!(offsets.iter().all(|z| (z - first).abs() < 0.02));
    // Off: the ground is z = 0.
    let mut s = Sim::booting_with(VehicleParams {
        ground_z_drift_m: 0.0,
        ..VehicleParams::default()
    });
    s.run(10.0, None, never);
    assert!(
        reported_z(&s, Duration::ZERO)
            .iter()
            .all(|(_, z)| *z == 0.0)
    );
}
