//! What MAVSDK and QGroundControl ask of PX4 first: AUTOPILOT_VERSION; and MAVSDK's plain
//! offboard flow (arm, one setpoint, OFFBOARD at once), which PX4 flies.

use super::*;

fn autopilot_version(out: &[MavMessage]) -> Option<AUTOPILOT_VERSION_DATA> {
    out.iter().find_map(|m| match m {
        MavMessage::AUTOPILOT_VERSION(v) => Some(v.clone()),
        _ => None,
    })
}

#[test]
#[allow(deprecated)] // MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: superseded, still sent.
fn autopilot_version_answers_request_message_and_request_autopilot_capabilities() {
    let mut s = Sim::new();
    let out = s.cmd(
        MavCmd::MAV_CMD_REQUEST_MESSAGE,
        [148.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    assert_eq!(
        acks(&out),
        [(
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            MavResult::MAV_RESULT_ACCEPTED
        )]
    );
    let v = autopilot_version(&out).expect("AUTOPILOT_VERSION");
    let caps = v.capabilities;
    assert!(caps.contains(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2));
    assert!(caps.contains(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT));
    assert!(
        caps.contains(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED)
    );
    assert_eq!(v.flight_sw_version >> 24, 1, "PX4 1.x");
    assert_eq!(v.uid & 0xff, 1);

    let out = s.cmd(
        MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    assert_eq!(
        acks(&out),
        [(
            MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
            MavResult::MAV_RESULT_ACCEPTED
        )]
    );
    assert_eq!(autopilot_version(&out), Some(v));
    // The message is not streamed.
    s.run(5.0, None, never);
    assert!(autopilot_version(&s.out.iter().map(|(_, m)| m.clone()).collect::<Vec<_>>()).is_none());
}

#[test]
fn mavsdk_offboard_flow_arm_one_setpoint_and_offboard_at_once_flies() {
    let mut s = Sim::new();
    // action.arm() in LOITER...
    assert_eq!(acks(&s.arm())[0].1, MavResult::MAV_RESULT_ACCEPTED);
    // ...offboard.set_velocity_ned() sends one setpoint, offboard.start() the mode at once...
    let up = vel_sp(0.0, 0.0, -1.0);
    assert!(s.send(&up).is_empty());
    s.t += Duration::from_millis(5);
    assert_eq!(
        acks(&s.set_mode(6, 0)),
        [(MavCmd::MAV_CMD_DO_SET_MODE, MavResult::MAV_RESULT_ACCEPTED); 2]
    );
    // ...and streams at 20 Hz: it takes off and flies.
    assert!(s.run(10.0, Some(&up), |v| v.position().down < -2.0));
    assert_eq!(s.v.mode(), Px4Mode::OFFBOARD);
    s.run(5.0, Some(&vel_sp(1.0, 0.0, 0.0)), never);
    assert!(s.v.velocity().north > 0.8);
}
