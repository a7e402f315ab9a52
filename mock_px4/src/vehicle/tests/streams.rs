//! Streams, stream control, TIMESYNC, STATUSTEXT chunking, and limits under random setpoints.

use super::*;

fn count_rates(s: &Sim, from: Duration) -> std::collections::HashMap<u32, usize> {
    let mut n = std::collections::HashMap::new();
    for (t, m) in &s.out {
        if *t >= from {
            *n.entry(m.message_id()).or_default() += 1;
        }
    }
    n
}

#[test]
fn streams_run_at_px4_rates() {
    let mut s = Sim::new();
    s.out.clear();
    s.run(10.0, None, never);
    let n = count_rates(&s, Duration::ZERO);
    for (id, hz) in DEFAULT_STREAMS {
        let want = hz * 10.0;
        let got = n.get(&id).copied().unwrap_or(0) as f64;
        assert!(
            (got - want).abs() <= want * 0.05 + 1.0,
            "id {id}: {got} in 10 s, want {want}"
        );
    }
}

#[test]
fn set_message_interval_changes_a_rate() {
    use stream_ids::*;
    let mut s = Sim::new();
    let out = s.cmd(
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        [ATTITUDE as f32, 20_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    assert_eq!(acks(&out)[0].1, MavResult::MAV_RESULT_ACCEPTED);
    let out = s.cmd(
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        [LOCAL_POSITION_NED as f32, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    assert_eq!(acks(&out)[0].1, MavResult::MAV_RESULT_ACCEPTED);
    let out = s.cmd(
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        [74.0, 100_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    assert_eq!(acks(&out)[0].1, MavResult::MAV_RESULT_DENIED);
    let from = s.t;
    s.run(10.0, None, never);
    let n = count_rates(&s, from + DT);
    let att = n.get(&ATTITUDE).copied().unwrap_or(0);
    assert!((475..=525).contains(&att), "ATTITUDE {att} in 10 s");
    assert_eq!(n.get(&LOCAL_POSITION_NED), None);
    // 0 restores the default.
    s.cmd(
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        [ATTITUDE as f32, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    assert_eq!(
        s.v.stream_interval(ATTITUDE),
        Some(Duration::from_millis(10))
    );
}

#[test]
fn request_message_sends_it_once() {
    let mut s = Sim::new();
    let out = s.cmd(
        MavCmd::MAV_CMD_REQUEST_MESSAGE,
        [242.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    assert_eq!(acks(&out)[0].1, MavResult::MAV_RESULT_ACCEPTED);
    assert!(matches!(out.get(1), Some(MavMessage::HOME_POSITION(_))));
    let out = s.cmd(
        MavCmd::MAV_CMD_REQUEST_MESSAGE,
        [9999.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    assert_eq!(
        acks(&out),
        [(
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            MavResult::MAV_RESULT_DENIED
        )]
    );
}

#[test]
fn timesync_requests_are_answered_and_streamed_requests_carry_boot_time() {
    let mut s = Sim::new();
    s.run(1.0, None, never);
    let req = MavMessage::TIMESYNC(TIMESYNC_DATA {
        tc1: 0,
        ts1: 42,
        target_system: 1,
        target_component: 1,
    });
    let out = s.send(&req);
    let MavMessage::TIMESYNC(t) = &out[0] else {
        panic!("{out:?}")
    };
    assert_eq!(
        (t.tc1, t.ts1, t.target_system),
        (s.t.as_nanos() as i64, 42, 255)
    );
    let streamed = s.out.iter().rev().find_map(|(at, m)| match m {
        MavMessage::TIMESYNC(t) => Some((*at, t.clone())),
        _ => None,
    });
    let (at, t) = streamed.expect("a streamed TIMESYNC");
    assert_eq!((t.tc1, t.ts1), (0, at.as_nanos() as i64));
}

#[test]
fn long_statustexts_are_chunked() {
    let mut v = Vehicle::new(1, VehicleParams::default());
    let out = v.statustext(
        MavSeverity::MAV_SEVERITY_CRITICAL,
        "Arming denied: Resolve system health failures first",
    );
    assert_eq!(out.len(), 2);
    assert_eq!(
        texts(&out),
        ["Arming denied: Resolve system health failures first"]
    );
    let out = v.statustext(MavSeverity::MAV_SEVERITY_INFO, &"x".repeat(50));
    assert_eq!(out.len(), 2);
    let out = v.statustext(MavSeverity::MAV_SEVERITY_INFO, "short");
    assert_eq!(out.len(), 1);
}

mod props {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        /// Whatever velocity setpoints arrive, speeds stay within PX4's limits and the vehicle
        /// never goes below the ground.
        #[test]
        fn limits_hold(cmds in proptest::collection::vec((-20f32..20.0, -20f32..20.0, -10f32..10.0), 1..8)) {
            let mut s = airborne();
            for (vx, vy, vz) in cmds {
                s.run(1.0, Some(&vel_sp(vx, vy, vz)), |v| {
                    let vel = v.velocity();
                    assert!(vel.horizontal_speed() <= 12.0 + 1e-9);
                    assert!(vel.down >= -3.0 - 1e-9 && vel.down <= 1.5 + 1e-9);
                    assert!(v.position().down <= 0.0);
                    false
                });
            }
        }
    }
}
