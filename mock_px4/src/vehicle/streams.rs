//! What PX4 sends on its onboard link unasked, at its rates, and how each message is filled in
//! (values as the SITL recording showed them).

use super::{Link, Vehicle, dynamics};
use mavlink::dialects::common::*;
use rand::Rng;
use std::time::Duration;

/// MAVLink ids of the streamed messages.
pub mod stream_ids {
    pub const HEARTBEAT: u32 = 0;
    pub const SYS_STATUS: u32 = 1;
    pub const ATTITUDE: u32 = 30;
    pub const LOCAL_POSITION_NED: u32 = 32;
    pub const GLOBAL_POSITION_INT: u32 = 33;
    pub const TIMESYNC: u32 = 111;
    pub const ALTITUDE: u32 = 141;
    /// Not streamed: sent when asked (REQUEST_MESSAGE, REQUEST_AUTOPILOT_CAPABILITIES).
    pub const AUTOPILOT_VERSION: u32 = 148;
    pub const BATTERY_STATUS: u32 = 147;
    pub const HOME_POSITION: u32 = 242;
    pub const EXTENDED_SYS_STATE: u32 = 245;
}

/// (message id, default rate Hz) of every stream; ATTITUDE's rate comes from
/// [`super::VehicleParams::attitude_hz`].
pub const DEFAULT_STREAMS: [(u32, f64); 10] = {
    use stream_ids::*;
    [
        (HEARTBEAT, 1.0),
        (ATTITUDE, 100.0),
        (LOCAL_POSITION_NED, 30.0),
        (GLOBAL_POSITION_INT, 50.0),
        (EXTENDED_SYS_STATE, 5.0),
        (SYS_STATUS, 5.0),
        (BATTERY_STATUS, 0.5),
        (HOME_POSITION, 0.5),
        (TIMESYNC, 10.0),
        (ALTITUDE, 10.0),
    ]
};

/// The GCS link's streams as PX4 SITL sets them up (`px4-rc.mavlink`: `mavlink start -x -u
/// 18570+i -r 4000000 -f`, PX4's "normal" mode, then `mavlink stream -r 50` for
/// LOCAL_POSITION_NED, GLOBAL_POSITION_INT and ATTITUDE among others), for the messages the
/// mock makes; the rest at the normal mode's rates (`mavlink_main.cpp`, `MAVLINK_MODE_NORMAL`).
pub const GCS_STREAMS: [(u32, f64); 9] = {
    use stream_ids::*;
    [
        (HEARTBEAT, 1.0),
        (ATTITUDE, 50.0),
        (LOCAL_POSITION_NED, 50.0),
        (GLOBAL_POSITION_INT, 50.0),
        (EXTENDED_SYS_STATE, 1.0),
        (SYS_STATUS, 1.0),
        (BATTERY_STATUS, 0.5),
        (HOME_POSITION, 0.5),
        (ALTITUDE, 1.0),
    ]
};

const EARTH_RADIUS_M: f64 = 6_378_137.0;
/// AUTOPILOT_VERSION `capabilities` as PX4's `send_autopilot_capabilities()` sets them:
/// MISSION_FLOAT, PARAM_FLOAT, MISSION_INT, COMMAND_INT, PARAM_ENCODE_BYTEWISE, FTP,
/// SET_ATTITUDE_TARGET, SET_POSITION_TARGET_LOCAL_NED, SET_ACTUATOR_TARGET (now RESERVED3),
/// FLIGHT_TERMINATION, MAVLINK2, MISSION_FENCE, MISSION_RALLY.
const PX4_CAPABILITIES: u64 = 0xecff;
/// `flight_sw_version`: PX4 v1.17.0, development build (major, minor, patch, type 0 = dev).
const PX4_VERSION: u32 = 0x0111_0000;

#[derive(Debug, Clone)]
struct Stream {
    id: u32,
    default: Option<Duration>,
    interval: Option<Duration>,
    next: Duration,
}

/// Per-stream intervals and due times; streams start at boot (t = 0).
#[derive(Debug, Clone)]
pub(crate) struct Scheduler {
    streams: Vec<Stream>,
}

fn period(hz: f64) -> Option<Duration> {
    (hz.is_finite() && hz > 0.0).then(|| Duration::from_secs_f64(1.0 / hz))
}

impl Scheduler {
    /// The onboard link's streams ([`DEFAULT_STREAMS`]) with ATTITUDE at `attitude_hz`.
    pub fn new(attitude_hz: f64) -> Self {
        let rates: Vec<(u32, f64)> = DEFAULT_STREAMS
            .iter()
            .map(|&(id, hz)| {
                if id == stream_ids::ATTITUDE {
                    (id, attitude_hz)
                } else {
                    (id, hz)
                }
            })
            .collect();
        Self::from_rates(&rates)
    }

    /// (message id, Hz) per stream.
    pub fn from_rates(rates: &[(u32, f64)]) -> Self {
        let streams = rates
            .iter()
            .map(|&(id, hz)| Stream {
                id,
                default: period(hz),
                interval: period(hz),
                next: Duration::ZERO,
            })
            .collect();
        Self { streams }
    }

    /// Ids due at `now`, each at most once; a stream more than a period behind skips ahead.
    pub fn due(&mut self, now: Duration) -> Vec<u32> {
        let mut out = Vec::new();
        for s in &mut self.streams {
            let Some(iv) = s.interval else { continue };
            if s.next <= now {
                out.push(s.id);
                s.next += iv;
                if s.next + iv <= now {
                    s.next = now + iv;
                }
            }
        }
        out
    }

    /// SET_MESSAGE_INTERVAL: `us` < 0 disables, 0 restores the default, > 0 sets the period.
    /// False for a message that is not streamed.
    pub fn set_interval(&mut self, id: u32, us: f64, now: Duration) -> bool {
        let Some(s) = self.streams.iter_mut().find(|s| s.id == id) else {
            return false;
        };
        s.interval = if us < 0.0 {
            None
        } else if us == 0.0 {
            s.default
        } else {
            Some(Duration::from_secs_f64(us / 1e6))
        };
        s.next = now;
        true
    }

    pub fn interval(&self, id: u32) -> Option<Duration> {
        self.streams
            .iter()
            .find(|s| s.id == id)
            .and_then(|s| s.interval)
    }
}

impl Vehicle {
    /// Everything due on the onboard link at `now`: queued STATUSTEXTs first, then the streams.
    #[must_use = "the streams are what the vehicle sends on its link: deliver every one"]
    pub fn streams(&mut self, now: Duration) -> Vec<MavMessage> {
        self.streams_on(now, Link::Onboard)
    }

    /// Everything due on `link` at `now`: its queued STATUSTEXTs first, then its streams.
    #[must_use = "the streams are what the vehicle sends on its link: deliver every one"]
    pub fn streams_on(&mut self, now: Duration, link: Link) -> Vec<MavMessage> {
        let l = &mut self.links[link.index()];
        let mut out = std::mem::take(&mut l.outbox);
        let due = l.sched.due(now);
        self.gate_statustext(now, link, &mut out);
        for id in due {
            if let Some(m) = self.message(id, now) {
                out.push(m);
            }
        }
        out
    }

    /// The current interval of an onboard-link stream (`None`: disabled or not a stream).
    pub fn stream_interval(&self, id: u32) -> Option<Duration> {
        self.stream_interval_on(Link::Onboard, id)
    }

    /// The current interval of a stream on `link`.
    pub fn stream_interval_on(&self, link: Link, id: u32) -> Option<Duration> {
        self.links[link.index()].sched.interval(id)
    }

    /// SET_MESSAGE_INTERVAL on the link the request came in on.
    pub(crate) fn set_stream_interval(&mut self, id: u32, us: f64, now: Duration) -> bool {
        self.links[self.asking.index()]
            .sched
            .set_interval(id, us, now)
    }

    fn noise(&mut self) -> f64 {
        if self.p.noise_m > 0.0 {
            // Uniform on ±√3·σ has standard deviation σ.
            let a = self.p.noise_m * 3f64.sqrt();
            self.rng.gen_range(-a..a)
        } else {
            0.0
        }
    }

    /// Latitude, longitude (1e-7 deg) and AMSL altitude (mm) of a local NED point.
    fn geodetic(&self, north: f64, east: f64, down: f64) -> (i32, i32, i32) {
        let lat0 = self.p.origin_lat_deg;
        let lat = lat0 + (north / EARTH_RADIUS_M).to_degrees();
        let lon = self.p.origin_lon_deg
            + (east / (EARTH_RADIUS_M * lat0.to_radians().cos())).to_degrees();
        (
            (lat * 1e7).round() as i32,
            (lon * 1e7).round() as i32,
            ((self.p.origin_alt_m - down) * 1000.0).round() as i32,
        )
    }

    /// The message with MAVLink id `id` as this vehicle would stream it now, if it streams it.
    pub fn message(&mut self, id: u32, now: Duration) -> Option<MavMessage> {
        use stream_ids::*;
        let boot_ms = now.as_millis() as u32;
        let k = self.k;
        Some(match id {
            HEARTBEAT => MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: self.mode.custom_mode(),
                mavtype: MavType::MAV_TYPE_QUADROTOR,
                autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
                base_mode: self.base_mode(),
                system_status: self.system_status(now),
                mavlink_version: 3,
            }),
            ATTITUDE => {
                let (roll, pitch) = dynamics::tilt(k.acc);
                MavMessage::ATTITUDE(ATTITUDE_DATA {
                    time_boot_ms: boot_ms,
                    roll: roll as f32,
                    pitch: pitch as f32,
                    yaw: 0.0,
                    rollspeed: 0.0,
                    pitchspeed: 0.0,
                    yawspeed: 0.0,
                })
            }
            LOCAL_POSITION_NED => {
                let (n, e, d) = (self.noise(), self.noise(), self.noise());
                MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                    time_boot_ms: boot_ms,
                    x: (k.pos.north + n) as f32,
                    y: (k.pos.east + e) as f32,
                    z: (k.pos.down + self.z_drift + d) as f32,
                    vx: k.vel.north as f32,
                    vy: k.vel.east as f32,
                    vz: (k.vel.down + self.z_drift_rate) as f32,
                })
            }
            GLOBAL_POSITION_INT => {
                let (lat, lon, alt) = self.geodetic(k.pos.north, k.pos.east, k.pos.down);
                MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                    time_boot_ms: boot_ms,
                    lat,
                    lon,
                    alt,
                    relative_alt: ((self.home.down - k.pos.down) * 1000.0).round() as i32,
                    vx: (k.vel.north * 100.0).round() as i16,
                    vy: (k.vel.east * 100.0).round() as i16,
                    vz: (k.vel.down * 100.0).round() as i16,
                    hdg: 0,
                })
            }
            EXTENDED_SYS_STATE => MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
                vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
                landed_state: self.landed,
            }),
            SYS_STATUS => {
                let b = self.sensor_bits(now);
                MavMessage::SYS_STATUS(SYS_STATUS_DATA {
                    onboard_control_sensors_present: MavSysStatusSensor::from_bits_retain(
                        b.present,
                    ),
                    onboard_control_sensors_enabled: MavSysStatusSensor::from_bits_retain(
                        b.enabled,
                    ),
                    onboard_control_sensors_health: MavSysStatusSensor::from_bits_retain(b.health),
                    load: 264,
                    voltage_battery: self.battery_mv(),
                    current_battery: -100,
                    battery_remaining: self.battery_pct(),
                    onboard_control_sensors_health_extended:
                        MavSysStatusSensorExtended::from_bits_retain(1),
                    ..Default::default()
                })
            }
            BATTERY_STATUS => {
                let mut voltages = [u16::MAX; 10];
                voltages[0] = self.battery_mv();
                MavMessage::BATTERY_STATUS(BATTERY_STATUS_DATA {
                    current_consumed: -1,
                    energy_consumed: -1,
                    temperature: i16::MAX,
                    voltages,
                    current_battery: -100,
                    id: 0,
                    battery_function: MavBatteryFunction::MAV_BATTERY_FUNCTION_ALL,
                    mavtype: MavBatteryType::MAV_BATTERY_TYPE_LIPO,
                    battery_remaining: self.battery_pct(),
                    time_remaining: 0,
                    charge_state: MavBatteryChargeState::MAV_BATTERY_CHARGE_STATE_OK,
                    voltages_ext: [0; 4],
                    mode: MavBatteryMode::MAV_BATTERY_MODE_UNKNOWN,
                    fault_bitmask: MavBatteryFault::empty(),
                })
            }
            HOME_POSITION => {
                let h = self.home;
                let (latitude, longitude, altitude) = self.geodetic(h.north, h.east, h.down);
                MavMessage::HOME_POSITION(HOME_POSITION_DATA {
                    latitude,
                    longitude,
                    altitude,
                    x: h.north as f32,
                    y: h.east as f32,
                    z: h.down as f32,
                    q: [1.0, 0.0, 0.0, 0.0],
                    approach_x: 0.0,
                    approach_y: 0.0,
                    approach_z: 0.0,
                    time_usec: now.as_micros() as u64,
                })
            }
            AUTOPILOT_VERSION => MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
                capabilities: MavProtocolCapability::from_bits_retain(PX4_CAPABILITIES),
                uid: 0x4c41_4549_0000_0000 | u64::from(self.sysid),
                flight_sw_version: PX4_VERSION,
                middleware_sw_version: PX4_VERSION,
                os_sw_version: 0,
                board_version: 0,
                vendor_id: 0,
                product_id: 0,
                flight_custom_version: [0; 8],
                middleware_custom_version: [0; 8],
                os_custom_version: [0; 8],
                uid2: [0; 18],
            }),
            TIMESYNC => MavMessage::TIMESYNC(TIMESYNC_DATA {
                tc1: 0,
                ts1: now.as_nanos() as i64,
                target_system: 0,
                target_component: 0,
            }),
            ALTITUDE => {
                let local = -k.pos.down;
                let amsl = self.p.origin_alt_m + local;
                MavMessage::ALTITUDE(ALTITUDE_DATA {
                    time_usec: now.as_micros() as u64,
                    altitude_monotonic: amsl as f32,
                    altitude_amsl: amsl as f32,
                    altitude_local: local as f32,
                    altitude_relative: (self.home.down - k.pos.down) as f32,
                    altitude_terrain: local as f32,
                    bottom_clearance: local as f32,
                })
            }
            _ => return None,
        })
    }

    fn battery_mv(&self) -> u16 {
        // The recording: 16 200 mV full, about 18.8 mV per percent used.
        (16_200.0 - (1.0 - self.battery) * 1_880.0).round() as u16
    }

    fn battery_pct(&self) -> i8 {
        (self.battery * 100.0).round() as i8
    }

    /// STATUSTEXT frames for `text`: one per 50 bytes, sharing a (non-zero) id, numbered by
    /// `chunk_seq`; a text of exactly 50·n bytes gets an empty last chunk, as MAVLink asks (PX4
    /// sent its 50-byte RTL text as chunks 0 + 1).
    pub(crate) fn statustext(&mut self, severity: MavSeverity, text: &str) -> Vec<MavMessage> {
        self.text_id = self.text_id.wrapping_add(1).max(1);
        let bytes = text.as_bytes();
        let mut chunks: Vec<&[u8]> = bytes.chunks(50).collect();
        if bytes.len().is_multiple_of(50) {
            chunks.push(&[]);
        }
        chunks
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let mut data = [0u8; 50];
                data[..c.len()].copy_from_slice(c);
                MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                    severity,
                    text: data.into(),
                    id: self.text_id,
                    chunk_seq: i as u8,
                })
            })
            .collect()
    }
}
