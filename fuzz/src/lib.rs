//! Shared pieces of the fuzz targets (`fuzz_targets/*.rs`, see `docs/fuzzing.md`): a byte
//! reader, the bridge built from the example fleet, and a scripted PX4 that flies the bridge
//! into its mission so the fuzzed input also reaches the flying phases.

use laei_bridge::offboard::Output;
use laei_bridge::{Bridge, BridgeConfig, Phase};
use laei_link::MavMessage;
use laei_link::px4::Px4Mode;
use laei_proto::SigningKey;
use laei_transforms::NedVel;
use std::sync::OnceLock;
use std::time::Duration;

pub use laei_link::MavHeader;
pub use mavlink::dialects::common;

/// The example fleet (`fleet.toml`): the bridges fuzzed are its UAV 1.
pub const FLEET_TOML: &str = include_str!("../../fleet.toml");
/// The UAV whose bridge is fuzzed.
pub const UAV: u32 = 1;
/// PX4's system and component as UAV 1's bridge expects them.
pub const PX4: MavHeader = MavHeader {
    system_id: 1,
    component_id: 1,
    sequence: 0,
};
/// The signing clock at virtual time zero (10 µs units since 2015; any fixed value works).
pub const SIGNING_T0: u64 = 30_000_000_000_000;

/// The bridge configuration of [`UAV`], parsed once.
pub fn bridge_config() -> BridgeConfig {
    static CFG: OnceLock<BridgeConfig> = OnceLock::new();
    CFG.get_or_init(|| {
        let fleet = laei_config::Fleet::from_toml(FLEET_TOML, "fleet.toml")
            .expect("the example fleet is valid");
        let mut cfg = BridgeConfig::from_fleet(&fleet, UAV).expect("the example fleet has UAV 1");
        // The scripted PX4 has no operator: the core launches itself once go.
        cfg.auto_launch = true;
        cfg
    })
    .clone()
}

/// The swarm key the signed targets use.
pub fn swarm_key() -> SigningKey {
    let mut k = [0u8; 32];
    for (i, b) in k.iter_mut().enumerate() {
        *b = (i as u8).wrapping_mul(7).wrapping_add(1);
    }
    SigningKey::from_bytes(k)
}

/// The signing timestamp at virtual time `now`.
pub fn signing_ts(now: Duration) -> u64 {
    SIGNING_T0 + (now.as_micros() / 10) as u64
}

/// Reads a fuzz input front to back; every read succeeds (short reads at the end).
#[derive(Debug)]
pub struct Bytes<'a> {
    data: &'a [u8],
}

impl<'a> Bytes<'a> {
    pub fn new(data: &'a [u8]) -> Self {
        Self { data }
    }
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
    pub fn u8(&mut self) -> u8 {
        let (b, rest) = self
            .data
            .split_first()
            .map_or((0, &[][..]), |(b, r)| (*b, r));
        self.data = rest;
        b
    }
    pub fn u16(&mut self) -> u16 {
        u16::from_le_bytes([self.u8(), self.u8()])
    }
    pub fn take(&mut self, n: usize) -> &'a [u8] {
        let (a, b) = self.data.split_at(n.min(self.data.len()));
        self.data = b;
        a
    }
    /// One record: a time step (in 20 ms, the setpoint period) and a length-prefixed payload.
    pub fn record(&mut self) -> Option<(Duration, &'a [u8])> {
        if self.is_empty() {
            return None;
        }
        let dt = Duration::from_millis(20 * u64::from(self.u8()));
        let len = usize::from(self.u16());
        Some((dt, self.take(len)))
    }
}

/// PX4 as the bridge needs it to fly: heartbeats in `mode`, positions at `z`, every command
/// accepted.
#[derive(Debug)]
pub struct ScriptedPx4 {
    pub mode: Px4Mode,
    pub armed: bool,
    pub z: f32,
    next_heartbeat: Duration,
}

impl Default for ScriptedPx4 {
    fn default() -> Self {
        Self {
            mode: Px4Mode::LOITER,
            armed: false,
            z: 0.0,
            next_heartbeat: Duration::ZERO,
        }
    }
}

impl ScriptedPx4 {
    /// PX4's stream at `now`, fed to the bridge (heartbeat once a second, a position every call).
    pub fn stream(&mut self, b: &mut Bridge, now: Duration) -> Vec<Output> {
        let mut out = Vec::new();
        if now >= self.next_heartbeat {
            self.next_heartbeat = now + Duration::from_secs(1);
            out.extend(b.on_mavlink(now, &PX4, &heartbeat(self.mode, self.armed)));
            // Pre-arm checks passing; on the ground until it climbs.
            out.extend(b.on_mavlink(
                now,
                &PX4,
                &MavMessage::SYS_STATUS(common::SYS_STATUS_DATA {
                    onboard_control_sensors_health:
                        common::MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK,
                    ..Default::default()
                }),
            ));
            let landed_state = if self.z < -0.5 {
                common::MavLandedState::MAV_LANDED_STATE_IN_AIR
            } else {
                common::MavLandedState::MAV_LANDED_STATE_ON_GROUND
            };
            out.extend(b.on_mavlink(
                now,
                &PX4,
                &MavMessage::EXTENDED_SYS_STATE(common::EXTENDED_SYS_STATE_DATA {
                    landed_state,
                    ..Default::default()
                }),
            ));
        }
        out.extend(b.on_mavlink(now, &PX4, &position(self.z)));
        out
    }

    /// Answers the bridge's commands like PX4 would when everything goes to plan.
    pub fn answer(&mut self, b: &mut Bridge, now: Duration, outputs: &[Output]) -> Vec<Output> {
        use common::{MavCmd, MavResult};
        let mut out = Vec::new();
        for o in outputs {
            if let Output::Mavlink(MavMessage::COMMAND_LONG(c)) = o {
                match c.command {
                    MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => self.armed = c.param1 > 0.5,
                    MavCmd::MAV_CMD_DO_SET_MODE => self.mode = Px4Mode::OFFBOARD,
                    _ => {}
                }
                let ack = MavMessage::COMMAND_ACK(common::COMMAND_ACK_DATA {
                    command: c.command,
                    result: MavResult::MAV_RESULT_ACCEPTED,
                    target_system: 1,
                    target_component: 191,
                    ..Default::default()
                });
                out.extend(b.on_mavlink(now, &PX4, &ack));
                self.next_heartbeat = now; // report the new mode at once
            }
        }
        out
    }

    /// Flies `b` from power-on into [`Phase::Mission`] at 50 Hz; returns the time reached.
    pub fn into_mission(&mut self, b: &mut Bridge) -> Duration {
        let mut now = Duration::ZERO;
        while now < Duration::from_secs(20) && b.phase() != &Phase::Mission {
            if matches!(b.phase(), Phase::Climbing { .. }) {
                self.z = -5.0;
            }
            let mut out = self.stream(b, now);
            out.extend(b.tick(now));
            self.answer(b, now, &out);
            now += Duration::from_millis(20);
        }
        assert_eq!(
            b.phase(),
            &Phase::Mission,
            "the scripted PX4 did not fly it in"
        );
        now
    }
}

pub fn heartbeat(mode: Px4Mode, armed: bool) -> MavMessage {
    use common::*;
    let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
    if armed {
        base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: mode.custom_mode(),
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode: base,
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

pub fn position(z: f32) -> MavMessage {
    MavMessage::LOCAL_POSITION_NED(common::LOCAL_POSITION_NED_DATA {
        z,
        ..Default::default()
    })
}

/// What must hold of everything the core emits, whatever it was fed. `before` is the phase
/// before the call that produced `outputs`.
pub fn check_outputs(before: &Phase, outputs: &[Output]) {
    for o in outputs {
        if let Output::Mavlink(MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp)) = o {
            let v = NedVel::new(f64::from(sp.vx), f64::from(sp.vy), f64::from(sp.vz));
            assert!(v.is_finite(), "a setpoint that is not finite: {sp:?}");
        }
        let setpoint = matches!(
            o,
            Output::Mavlink(MavMessage::SET_POSITION_TARGET_LOCAL_NED(_))
        );
        let command = match o {
            Output::Mavlink(MavMessage::COMMAND_LONG(c)) => Some(c.command),
            _ => None,
        };
        match before {
            // "In Yielded the bridge sends PX4 nothing but its heartbeat: no setpoint, no
            // command, not even a retry."
            Phase::Yielded { reason } => {
                assert!(
                    !setpoint && command.is_none(),
                    "a yielded bridge ({reason}) sent {o:?}"
                );
            }
            // On the ground before a launch: heartbeat and stream muting only.
            Phase::WaitPx4 | Phase::WaitPosition | Phase::Ready => assert!(
                !setpoint
                    && !matches!(
                        command,
                        Some(
                            common::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM
                                | common::MavCmd::MAV_CMD_DO_SET_MODE
                        )
                    ),
                "a bridge not launched sent {o:?}"
            ),
            Phase::Landed { .. } => assert!(!setpoint, "a landed bridge sent {o:?}"),
            _ => {}
        }
    }
}
