use super::*;
use mavlink::MavHeader;
use mavlink::Message;
use mavlink::dialects::common::*;

const DT: Duration = Duration::from_millis(10);

fn gcs() -> MavHeader {
    MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    }
}

fn long(command: MavCmd, p: [f32; 7], target: u8) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command,
        target_system: target,
        target_component: 1,
        confirmation: 0,
    })
}

fn sp(mask: u16, frame: MavFrame, pos: [f32; 3], vel: [f32; 3]) -> MavMessage {
    MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        x: pos[0],
        y: pos[1],
        z: pos[2],
        vx: vel[0],
        vy: vel[1],
        vz: vel[2],
        type_mask: PositionTargetTypemask::from_bits_retain(mask),
        target_system: 1,
        target_component: 1,
        coordinate_frame: frame,
        ..Default::default()
    })
}

/// Velocity + yaw (the bridge's mask in the recording: 0x09c7).
fn vel_sp(vx: f32, vy: f32, vz: f32) -> MavMessage {
    sp(
        0x09c7,
        MavFrame::MAV_FRAME_LOCAL_NED,
        [0.0; 3],
        [vx, vy, vz],
    )
}

fn acks(out: &[MavMessage]) -> Vec<(MavCmd, MavResult)> {
    out.iter()
        .filter_map(|m| match m {
            MavMessage::COMMAND_ACK(a) => Some((a.command, a.result)),
            _ => None,
        })
        .collect()
}

/// STATUSTEXTs, chunks joined.
fn texts(out: &[MavMessage]) -> Vec<String> {
    let mut v: Vec<String> = Vec::new();
    for m in out {
        if let MavMessage::STATUSTEXT(s) = m {
            let t = s.text.to_str().unwrap_or("");
            match v.last_mut() {
                Some(last) if s.chunk_seq > 0 => last.push_str(t),
                _ => v.push(t.to_string()),
            }
        }
    }
    v
}

fn heartbeat(mavtype: MavType) -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// A vehicle on a virtual clock, stepped at 100 Hz, collecting what it streams. The client is a
/// ground station (a GCS heartbeat every second, so PX4 sends it STATUSTEXT) unless `peer` says
/// otherwise.
struct Sim {
    v: Vehicle,
    t: Duration,
    out: Vec<(Duration, MavMessage)>,
    last_sp: Option<Duration>,
    peer: MavType,
}

impl Sim {
    /// Just booted (t = 0), PX4's default parameters.
    fn booting() -> Self {
        Self::booting_with(VehicleParams::default())
    }
    fn booting_with(p: VehicleParams) -> Self {
        let mut s = Self {
            v: Vehicle::new(1, p),
            t: Duration::ZERO,
            out: Vec::new(),
            last_sp: None,
            peer: MavType::MAV_TYPE_GCS,
        };
        s.beat();
        s.tick();
        s
    }
    fn beat(&mut self) {
        let hb = heartbeat(self.peer);
        assert!(self.send(&hb).is_empty());
    }
    /// Booted and idle until the pre-arm checks have passed and SYS_STATUS shows it (3 s).
    fn new() -> Self {
        let mut s = Self::booting();
        s.run(3.0, None, never);
        assert!(s.v.prearm_checks_passed(s.t));
        s
    }
    fn tick(&mut self) {
        let t = self.t;
        self.out
            .extend(self.v.streams(t).into_iter().map(|m| (t, m)));
    }
    fn send(&mut self, msg: &MavMessage) -> Vec<MavMessage> {
        self.v.handle(self.t, gcs(), msg)
    }
    fn cmd(&mut self, command: MavCmd, p: [f32; 7]) -> Vec<MavMessage> {
        self.send(&long(command, p, 1))
    }
    fn set_mode(&mut self, main: u8, sub: u8) -> Vec<MavMessage> {
        self.cmd(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, f32::from(main), f32::from(sub), 0.0, 0.0, 0.0, 0.0],
        )
    }
    fn arm(&mut self) -> Vec<MavMessage> {
        self.cmd(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
    }
    /// Runs `secs`, sending `setpoint` at 20 Hz when given; stops early when `until` holds.
    fn run(
        &mut self,
        secs: f64,
        setpoint: Option<&MavMessage>,
        until: impl Fn(&Vehicle) -> bool,
    ) -> bool {
        self.run_many(secs, setpoint.as_slice(), until)
    }
    /// Runs `secs`, sending each of `msgs` at 20 Hz; stops early when `until` holds.
    fn run_many(
        &mut self,
        secs: f64,
        msgs: &[&MavMessage],
        until: impl Fn(&Vehicle) -> bool,
    ) -> bool {
        let end = self.t + Duration::from_secs_f64(secs);
        let mut n = 0u32;
        while self.t < end {
            if self.t.as_millis().is_multiple_of(1000) {
                self.beat();
            }
            if n.is_multiple_of(5) {
                for m in msgs {
                    let r = self.send(m);
                    assert!(r.is_empty());
                    if matches!(m, MavMessage::SET_POSITION_TARGET_LOCAL_NED(_)) {
                        self.last_sp = Some(self.t);
                    }
                }
            }
            n += 1;
            self.t += DT;
            self.v.step(self.t, DT);
            self.tick();
            if until(&self.v) {
                return true;
            }
        }
        false
    }
    fn texts_since(&self, t: Duration) -> Vec<(Duration, String)> {
        self.out
            .iter()
            .filter(|(at, _)| *at >= t)
            .filter_map(|(at, m)| match m {
                MavMessage::STATUSTEXT(s) if s.chunk_seq == 0 => {
                    Some((*at, s.text.to_str().unwrap_or("").to_string()))
                }
                _ => None,
            })
            .collect()
    }
    fn last_heartbeat(&self) -> HEARTBEAT_DATA {
        self.out
            .iter()
            .rev()
            .find_map(|(_, m)| match m {
                MavMessage::HEARTBEAT(h) => Some(h.clone()),
                _ => None,
            })
            .expect("a heartbeat")
    }
}

fn never(_: &Vehicle) -> bool {
    false
}

/// Primed, armed, OFFBOARD, climbed to about 5 m.
fn airborne() -> Sim {
    let mut s = Sim::new();
    let hover = vel_sp(0.0, 0.0, 0.0);
    s.run(1.2, Some(&hover), never);
    let out = s.arm();
    assert_eq!(
        acks(&out),
        [(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            MavResult::MAV_RESULT_ACCEPTED
        )]
    );
    assert_eq!(texts(&out), ["Armed by external command"]);
    let out = s.set_mode(6, 0);
    assert_eq!(
        acks(&out),
        [(MavCmd::MAV_CMD_DO_SET_MODE, MavResult::MAV_RESULT_ACCEPTED); 2]
    );
    let climb = vel_sp(0.0, 0.0, -1.5);
    assert!(
        s.run(15.0, Some(&climb), |v| v.position().down < -5.0),
        "never climbed to 5 m"
    );
    assert_eq!(s.v.landed_state(), MavLandedState::MAV_LANDED_STATE_IN_AIR);
    assert!(
        s.texts_since(Duration::ZERO)
            .iter()
            .any(|(_, t)| t == "Takeoff detected")
    );
    s
}

#[test]
fn boots_disarmed_in_loiter_like_px4() {
    let s = Sim::booting();
    let hb = s.last_heartbeat();
    assert_eq!(hb.custom_mode, 0x0304_0000);
    assert_eq!(hb.base_mode.bits(), 0x1d);
    // The pre-arm checks have not passed yet (tests/prearm.rs).
    assert_eq!(hb.system_status, MavState::MAV_STATE_UNINIT);
    assert_eq!(hb.mavtype, MavType::MAV_TYPE_QUADROTOR);
    assert_eq!(hb.autopilot, MavAutopilot::MAV_AUTOPILOT_PX4);
    assert_eq!(hb.mavlink_version, 3);
    assert_eq!(
        s.v.landed_state(),
        MavLandedState::MAV_LANDED_STATE_ON_GROUND
    );
}

#[test]
fn unknown_command_is_unsupported_and_acked_to_the_sender() {
    let mut s = Sim::new();
    let out = s.cmd(MavCmd::MAV_CMD_WAYPOINT_USER_1, [0.0; 7]);
    assert_eq!(out.len(), 1);
    let MavMessage::COMMAND_ACK(a) = &out[0] else {
        panic!("not an ack: {out:?}")
    };
    assert_eq!(a.result, MavResult::MAV_RESULT_UNSUPPORTED);
    assert_eq!(
        (
            a.target_system,
            a.target_component,
            a.progress,
            a.result_param2
        ),
        (255, 190, 0, 0)
    );
}

#[test]
fn commands_for_another_system_are_ignored() {
    let mut s = Sim::new();
    let out = s.send(&long(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        99,
    ));
    assert!(out.is_empty());
    assert!(!s.v.armed());
    // Broadcast (target 0) is for everyone.
    let out = s.send(&long(MavCmd::MAV_CMD_WAYPOINT_USER_1, [0.0; 7], 0));
    assert_eq!(acks(&out).len(), 1);
}

#[test]
fn offboard_while_disarmed_is_accepted_twice_without_setpoints() {
    let mut s = Sim::new();
    let out = s.set_mode(6, 0);
    assert_eq!(
        acks(&out),
        [(MavCmd::MAV_CMD_DO_SET_MODE, MavResult::MAV_RESULT_ACCEPTED); 2]
    );
    assert_eq!(s.v.mode(), Px4Mode::OFFBOARD);
    assert_eq!(s.v.base_mode().bits(), 0x11);
    // Back to LOITER: also acked twice.
    assert_eq!(acks(&s.set_mode(4, 3)).len(), 2);
    assert_eq!(s.v.mode(), Px4Mode::LOITER);
}

#[test]
fn arming_in_offboard_without_setpoints_is_temporarily_rejected() {
    let mut s = Sim::new();
    s.set_mode(6, 0);
    s.run(0.5, None, never);
    let out = s.arm();
    assert_eq!(
        acks(&out),
        [(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED
        )]
    );
    assert_eq!(
        texts(&out),
        ["Arming denied: Resolve system health failures first"]
    );
    assert!(!s.v.armed());
    // The PREARM_CHECK health bit is clear meanwhile (0x0320c83f in the recording).
    let health = s.out.iter().rev().find_map(|(_, m)| match m {
        MavMessage::SYS_STATUS(x) => Some(x.onboard_control_sensors_health.bits()),
        _ => None,
    });
    assert_eq!(health, Some(0x0320_c83f));
}

#[test]
fn offboard_flight_climb_velocity_failsafe_rtl_land_disarm() {
    let mut s = airborne();
    let hb = s.last_heartbeat();
    assert_eq!(
        (hb.base_mode.bits(), hb.custom_mode, hb.system_status),
        (0x91, 0x0006_0000, MavState::MAV_STATE_ACTIVE)
    );

    // Velocity-only setpoint north at 1 m/s: PX4 SITL reached 0.87 m/s in 4 s, never 1.0
    // (px4-sitl-sih-offboard.tlog; tests/dynamics.rs has the fit).
    let north0 = s.v.position().north;
    s.run(4.0, Some(&vel_sp(1.0, 0.0, 0.0)), never);
    assert!(
        (s.v.velocity().north - 0.875).abs() < 0.02,
        "vx {}",
        s.v.velocity().north
    );
    assert!(s.v.velocity().east.abs() < 0.01 && s.v.velocity().down.abs() < 0.05);
    let moved = s.v.position().north - north0;
    assert!((2.6..3.3).contains(&moved), "moved {moved}");

    // Setpoints stop: failsafe after COM_OF_LOSS_T.
    let last = s.last_sp.expect("setpoints were sent");
    assert!(s.run(3.0, None, |v| v.in_failsafe()));
    let (at, _) = s
        .texts_since(last)
        .into_iter()
        .find(|(_, t)| t == "Failsafe activated")
        .expect("failsafe text");
    let after = (at - last).as_secs_f64();
    assert!(
        (1.0..=1.2).contains(&after),
        "failsafe {after} s after the last setpoint"
    );
    assert_eq!(s.v.mode(), Px4Mode::RTL);
    assert_eq!(s.v.system_status(s.t), MavState::MAV_STATE_CRITICAL);
    s.run(1.1, None, never);
    let hb = s.last_heartbeat();
    assert_eq!(
        (hb.base_mode.bits(), hb.custom_mode, hb.system_status),
        (0x9d, 0x0504_0000, MavState::MAV_STATE_CRITICAL)
    );

    // RTL: home, land, disarm.
    assert!(s.run(60.0, None, |v| !v.armed()), "never disarmed");
    assert!(s.v.position().horizontal_distance(s.v.home()) < 1.0);
    assert!(s.v.position().down > -0.05);
    assert_eq!(
        s.v.landed_state(),
        MavLandedState::MAV_LANDED_STATE_ON_GROUND
    );
    assert!(
        s.texts_since(last)
            .iter()
            .any(|(_, t)| t == "Landing detected")
    );
    // Disarmed, PX4 is back in the mode the user chose, OFFBOARD, and cannot arm there
    // without setpoints: UNINIT (bridge-stall-real-px4.tlog ends so).
    s.run(1.1, None, never);
    let hb = s.last_heartbeat();
    assert_eq!(
        (hb.base_mode.bits(), hb.custom_mode, hb.system_status),
        (0x11, 0x0006_0000, MavState::MAV_STATE_UNINIT)
    );
}

#[test]
fn all_ignored_type_mask_is_no_offboard_signal() {
    let mut s = Sim::new();
    s.run(
        2.0,
        Some(&sp(
            0x01ff | 0x0c00,
            MavFrame::MAV_FRAME_LOCAL_NED,
            [0.0; 3],
            [0.0; 3],
        )),
        never,
    );
    assert!(!s.v.offboard_signal_present(s.t));
    assert_eq!(s.v.setpoint_counts(), (0, 40));
    s.set_mode(6, 0);
    assert_eq!(
        acks(&s.arm())[0].1,
        MavResult::MAV_RESULT_TEMPORARILY_REJECTED
    );
}

#[test]
fn setpoints_in_other_frames_are_rejected() {
    let mut s = Sim::new();
    let global = sp(0x09c7, MavFrame::MAV_FRAME_GLOBAL, [0.0; 3], [0.0; 3]);
    s.run(2.0, Some(&global), never);
    assert!(!s.v.offboard_signal_present(s.t));
    assert_eq!(s.v.setpoint_counts().0, 0);
    // BODY_NED and LOCAL_NED are accepted; position + yaw (0x09f8) counts too.
    #[allow(deprecated)]
    let body = sp(0x09c7, MavFrame::MAV_FRAME_BODY_NED, [0.0; 3], [0.0; 3]);
    s.run(1.2, Some(&body), never);
    assert!(s.v.offboard_signal_present(s.t));
    s.run(
        1.2,
        Some(&sp(
            0x09f8,
            MavFrame::MAV_FRAME_LOCAL_NED,
            [0.0, 0.0, -5.0],
            [0.0; 3],
        )),
        never,
    );
    assert!(s.v.offboard_signal_present(s.t));
}

#[test]
fn offboard_needs_a_setpoint_within_com_of_loss_t_like_px4() {
    // PX4's offboardCheck: the last setpoint no older than COM_OF_LOSS_T (1 s).
    let mut s = Sim::new();
    assert!(!s.v.offboard_signal_present(s.t));
    assert!(s.send(&vel_sp(0.0, 0.0, 0.0)).is_empty());
    assert!(s.v.offboard_signal_present(s.t));
    s.run(0.99, None, never);
    assert!(s.v.offboard_signal_present(s.t));
    s.run(0.02, None, never);
    assert!(!s.v.offboard_signal_present(s.t));
    // Armed in LOITER without setpoints, OFFBOARD is refused.
    assert_eq!(acks(&s.arm())[0].1, MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(
        acks(&s.set_mode(6, 0)),
        [(
            MavCmd::MAV_CMD_DO_SET_MODE,
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED
        )]
    );
}

#[test]
fn a_stricter_offboard_prime_wants_a_second_of_setpoints_above_two_hz() {
    let mut s = Sim::booting_with(VehicleParams {
        offboard_prime_s: 1.0,
        ..VehicleParams::default()
    });
    s.run(3.0, None, never);
    let m = vel_sp(0.0, 0.0, 0.0);
    s.run(0.8, Some(&m), never);
    assert!(!s.v.offboard_signal_present(s.t));
    s.run(0.3, Some(&m), never);
    assert!(s.v.offboard_signal_present(s.t));
    // A gap above 0.5 s restarts the count.
    s.run(0.6, None, never);
    assert!(!s.v.offboard_signal_present(s.t));
    s.run(0.2, Some(&m), never);
    assert!(!s.v.offboard_signal_present(s.t));
}

#[test]
fn nav_takeoff_climbs_to_takeoff_altitude_then_loiters() {
    let mut s = Sim::new();
    s.arm();
    let out = s.cmd(
        MavCmd::MAV_CMD_NAV_TAKEOFF,
        [0.0, 0.0, 0.0, f32::NAN, f32::NAN, f32::NAN, f32::NAN],
    );
    assert_eq!(acks(&out)[0].1, MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(s.v.mode(), Px4Mode::TAKEOFF);
    assert!(s.run(20.0, None, |v| v.mode() == Px4Mode::LOITER));
    s.run(5.0, None, never);
    assert!(
        (s.v.position().down + 2.5).abs() < 0.1,
        "down {}",
        s.v.position().down
    );
    assert!(s.v.armed());
}

#[test]
fn armed_on_the_ground_without_takeoff_disarms_after_ten_seconds() {
    let mut s = Sim::new();
    s.arm();
    assert!(s.v.armed());
    s.run(9.9, None, never);
    assert!(s.v.armed());
    s.run(0.2, None, never);
    assert!(!s.v.armed());
}

#[test]
fn disarm_in_the_air_needs_force() {
    let mut s = airborne();
    let disarm = |f: f32| {
        long(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [0.0, f, 0.0, 0.0, 0.0, 0.0, 0.0],
            1,
        )
    };
    assert_eq!(
        acks(&s.send(&disarm(0.0)))[0].1,
        MavResult::MAV_RESULT_TEMPORARILY_REJECTED
    );
    assert_eq!(
        acks(&s.send(&disarm(21196.0)))[0].1,
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert!(s.run(5.0, None, |v| v.landed_state()
        == MavLandedState::MAV_LANDED_STATE_ON_GROUND));
    assert_eq!(s.v.position().down, 0.0);
}

mod dynamics;
mod failsafe;
mod gcs;
mod mavsdk;
mod params;
mod prearm;
mod streams;
