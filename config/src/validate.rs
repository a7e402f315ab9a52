//! [`Fleet::validate`]: every field of a fleet file, the first bad one named with its value.
//!
//! UAVs are named by the `id` the file gives them (`uav[id=3].goal`), never by their position in
//! the file, so the field in an error is the one a user finds by searching for `id = 3`.
//! Obstacles have no id and are named by their position, counted from 0 (`obstacle[2]`).

use crate::checks;
use crate::{ConfigError, Fleet, Num, invalid};
use laei_link::ConnectionSpec;
use std::collections::HashMap;

/// The field path of one field of the UAV with fleet id `id`: `uav[id=3].goal`.
pub(crate) fn uav_field(id: u32, name: &str) -> String {
    format!("uav[id={id}].{name}")
}

/// `n` counted from 1 in words a user reads in file order: "1st", "2nd", "3rd", "4th", "11th".
fn ordinal(n: usize) -> String {
    let suffix = match (n % 10, n % 100) {
        (_, 11..=13) => "th",
        (1, _) => "st",
        (2, _) => "nd",
        (3, _) => "rd",
        _ => "th",
    };
    format!("{n}{suffix}")
}

impl Fleet {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.transform.validate()?;
        self.validate_policy()?;
        self.validate_mission()?;
        checks::guidance_within_link_bounds(&self.guidance)?;
        self.validate_control()?;
        self.validate_swarm_clock()?;
        self.validate_mothership()?;
        self.validate_px4()?;
        self.validate_swarm_endpoints()?;
        self.validate_uavs()?;
        self.validate_obstacles()?;
        checks::goals_apart(self)?;
        self.validate_local_frames()
    }

    /// `[policy]`: the model directory must be named.
    fn validate_policy(&self) -> Result<(), ConfigError> {
        if self.policy.model.trim().is_empty() {
            return Err(invalid(
                "policy.model",
                "\"\"",
                "must name the model directory",
            ));
        }
        Ok(())
    }

    /// `[mission]`: radii, hold and timeout, and well-ordered finite bounds.
    fn validate_mission(&self) -> Result<(), ConfigError> {
        let m = &self.mission;
        positive("mission.goal_radius", m.goal_radius)?;
        positive("mission.uav_radius", m.uav_radius)?;
        seconds("mission.hold_s", m.hold_s, true)?;
        seconds("mission.timeout_s", m.timeout_s, false)?;
        for (i, v) in m.bounds.iter().enumerate() {
            finite(&format!("mission.bounds[{i}]"), *v)?;
        }
        if m.bounds[0] >= m.bounds[2] || m.bounds[1] >= m.bounds[3] {
            return Err(invalid(
                "mission.bounds",
                format!("{:?}", m.bounds),
                "must be [x_min, y_min, x_max, y_max] with min < max",
            ));
        }
        Ok(())
    }

    /// `[control]`: loop and setpoint rates, timeouts, and the braking model.
    fn validate_control(&self) -> Result<(), ConfigError> {
        let c = &self.control;
        rate("control.rate_hz", c.rate_hz)?;
        rate("control.setpoint_rate_hz", c.setpoint_rate_hz)?;
        if c.setpoint_rate_hz < 20.0 {
            return Err(invalid(
                "control.setpoint_rate_hz",
                c.setpoint_rate_hz,
                "must be at least 20 (PX4 offboard needs a steady stream)",
            ));
        }
        seconds("control.prime_s", c.prime_s, false)?;
        positive("control.climb_mps", c.climb_mps)?;
        seconds("control.stall_s", c.stall_s, false)?;
        checks::control_rate_in_loop(c)?;
        seconds("control.neighbor_timeout_s", c.neighbor_timeout_s, false)?;
        positive("control.brake_mps2", c.brake_mps2)?;
        for (field, v) in [
            ("control.reaction_s", c.reaction_s),
            ("control.velocity_lag_s", c.velocity_lag_s),
        ] {
            non_negative(field, v)?;
            seconds(field, v, true)?;
        }
        seconds("control.climb_timeout_s", c.climb_timeout_s, false)?;
        Ok(())
    }

    /// `swarm.clock_window_s`: positive and at most 300 s.
    fn validate_swarm_clock(&self) -> Result<(), ConfigError> {
        seconds("swarm.clock_window_s", self.swarm.clock_window_s, false)?;
        if self.swarm.clock_window_s > 300.0 {
            return Err(invalid(
                "swarm.clock_window_s",
                self.swarm.clock_window_s,
                "must be at most 300 s (a wider window reopens replays of old captures)",
            ));
        }
        Ok(())
    }

    /// `[mothership]`: system ids (none a UAV's), timers, battery floor and admin ports.
    fn validate_mothership(&self) -> Result<(), ConfigError> {
        let ms = &self.mothership;
        if ms.primary_sysid == 0 || ms.backup_sysid == 0 || ms.primary_sysid == ms.backup_sysid {
            return Err(invalid(
                "mothership.backup_sysid",
                ms.backup_sysid,
                "primary and backup need distinct non-zero system ids",
            ));
        }
        for u in &self.uavs {
            for (field, sysid) in [
                ("mothership.primary_sysid", ms.primary_sysid),
                ("mothership.backup_sysid", ms.backup_sysid),
            ] {
                if u.id == u32::from(sysid) {
                    return Err(invalid(
                        field,
                        sysid,
                        format!("uav[id={}] uses the same id on the swarm link", u.id),
                    ));
                }
            }
        }
        rate("mothership.heartbeat_hz", ms.heartbeat_hz)?;
        seconds("mothership.state_timeout_s", ms.state_timeout_s, false)?;
        finite("mothership.critical_battery_pct", ms.critical_battery_pct)?;
        if !(0.0..=100.0).contains(&ms.critical_battery_pct) {
            return Err(invalid(
                "mothership.critical_battery_pct",
                ms.critical_battery_pct,
                "must be in [0, 100]",
            ));
        }
        seconds("mothership.takeover_s", ms.takeover_s, false)?;
        seconds("mothership.reassign_period_s", ms.reassign_period_s, false)?;
        seconds("mothership.resend_s", ms.resend_s, false)?;
        positive("mothership.coverage_r", ms.coverage_r)?;
        for (field, addr) in [
            ("mothership.admin", &ms.admin),
            ("mothership.backup_admin", &ms.backup_admin),
        ] {
            if addr.parse::<std::net::SocketAddr>().is_err() {
                return Err(invalid(field, format!("{addr:?}"), "must be IP:PORT"));
            }
        }
        if ms.admin == ms.backup_admin {
            return Err(invalid(
                "mothership.backup_admin",
                format!("{:?}", ms.backup_admin),
                "must differ from mothership.admin (two supervisors cannot share a port)",
            ));
        }
        Ok(())
    }

    /// `[px4]`: link timeouts against the setpoint period, retry counts and muted streams.
    fn validate_px4(&self) -> Result<(), ConfigError> {
        let p = &self.px4;
        seconds("px4.heartbeat_timeout_s", p.heartbeat_timeout_s, false)?;
        seconds("px4.command_timeout_s", p.command_timeout_s, false)?;
        seconds("px4.position_timeout_s", p.position_timeout_s, false)?;
        // The bridge reads the PX4 link once per setpoint period; a position is up to that much
        // older when it is handled than when it arrived.
        let least = 3.0 / self.control.setpoint_rate_hz;
        if p.position_timeout_s < least {
            return Err(invalid(
                "px4.position_timeout_s",
                p.position_timeout_s,
                format!(
                    "must be at least three setpoint periods ({least:.3} s): the PX4 link is read once per period"
                ),
            ));
        }
        if p.command_attempts == 0 {
            return Err(invalid("px4.command_attempts", 0, "must be at least 1"));
        }
        seconds("px4.offboard_loss_s", p.offboard_loss_s, false)?;
        // A gap of a few setpoint periods is normal scheduling; PX4's own floor is 2 Hz.
        let shortest = 3.0 / self.control.setpoint_rate_hz;
        if p.offboard_loss_s < shortest {
            return Err(invalid(
                "px4.offboard_loss_s",
                p.offboard_loss_s,
                format!(
                    "must be at least three setpoint periods ({shortest:.3} s); PX4's COM_OF_LOSS_T is 1.0 by default"
                ),
            ));
        }
        if !(1..=10).contains(&p.arm_attempts) {
            return Err(invalid(
                "px4.arm_attempts",
                p.arm_attempts,
                "must be 1..=10: a refused ARM is retried only that often per launch",
            ));
        }
        for (i, name) in p.mute_streams.iter().enumerate() {
            let field = format!("px4.mute_streams[{i}]");
            if laei_link::px4::message_id(name).is_none() {
                return Err(invalid(
                    field,
                    format!("{name:?}"),
                    "is not a MAVLink common message name (e.g. \"ATTITUDE\")",
                ));
            }
            if laei_link::px4::BRIDGE_READS.contains(&name.as_str()) {
                return Err(invalid(
                    field,
                    format!("{name:?}"),
                    "the bridge reads this message; it cannot be turned off",
                ));
            }
        }
        Ok(())
    }

    /// `swarm.endpoints`: each one a HOST:PORT.
    fn validate_swarm_endpoints(&self) -> Result<(), ConfigError> {
        for (i, e) in self.swarm.endpoints.iter().enumerate() {
            socket_addr(&format!("swarm.endpoints[{i}]"), e)?;
        }
        Ok(())
    }

    /// Every UAV's own frame exists (layering can put one below its origin) and holds its
    /// start and goal (a huge scale can overflow).
    fn validate_local_frames(&self) -> Result<(), ConfigError> {
        for (i, u) in self.uavs.iter().enumerate() {
            let t = self.transform_for(i)?;
            for (name, p) in [("start", u.start()), ("goal", u.goal())] {
                if !t.to_ned(p).is_finite() {
                    return Err(invalid(
                        uav_field(u.id, name),
                        format!("{:?}", [p.x, p.y]),
                        "is not a finite local position with transform.scale_m",
                    ));
                }
            }
        }
        Ok(())
    }

    /// The `[[uav]]` tables: ids first (every later error names a UAV by its id, so the ids must
    /// be valid and unique before anything else is said), then each UAV's links and positions.
    fn validate_uavs(&self) -> Result<(), ConfigError> {
        let m = &self.mission;
        if self.uavs.is_empty() {
            return Err(invalid("uav", "[]", "the fleet needs at least one [[uav]]"));
        }
        let mut ids = HashMap::new();
        for (i, u) in self.uavs.iter().enumerate() {
            if u.id == 0 || u.id > 255 {
                return Err(invalid(uav_field(u.id, "id"), u.id, "must be 1..=255"));
            }
            if let Some(j) = ids.insert(u.id, i) {
                return Err(invalid(
                    uav_field(u.id, "id"),
                    u.id,
                    format!(
                        "duplicate: the {} and the {} [[uav]] of the file both have id = {}",
                        ordinal(j + 1),
                        ordinal(i + 1),
                        u.id
                    ),
                ));
            }
        }
        let mut sysids = HashMap::new();
        let mut ports = HashMap::new();
        for u in &self.uavs {
            let f = |name: &str| uav_field(u.id, name);
            if u.sysid == Some(0) {
                return Err(invalid(f("sysid"), 0, "must be 1..=255"));
            }
            if let Some(other) = sysids.insert(u.sysid(), u.id) {
                return Err(invalid(
                    f("sysid"),
                    u.sysid(),
                    format!("duplicate: uav[id={other}] has the same MAVLink system id"),
                ));
            }
            let spec = ConnectionSpec::parse(&u.px4).map_err(|source| ConfigError::Link {
                field: f("px4"),
                source,
            })?;
            let key = spec.to_string();
            if spec.port() != Some(0)
                && let Some(other) = ports.insert(key, u.id)
            {
                return Err(invalid(
                    f("px4"),
                    &u.px4,
                    format!("duplicate: uav[id={other}] uses the same link"),
                ));
            }
            let swarm_port = socket_addr(&f("swarm"), &u.swarm)?;
            if swarm_port != 0
                && let Some(other) = ports.insert(format!("swarm:{}", u.swarm), u.id)
            {
                return Err(invalid(
                    f("swarm"),
                    &u.swarm,
                    format!("duplicate: uav[id={other}] uses the same swarm port"),
                ));
            }
            for (name, p) in [("start", u.start), ("goal", u.goal)] {
                for (k, v) in p.iter().enumerate() {
                    finite(&format!("{}[{k}]", f(name)), *v)?;
                }
                if !(m.bounds[0]..=m.bounds[2]).contains(&p[0])
                    || !(m.bounds[1]..=m.bounds[3]).contains(&p[1])
                {
                    return Err(invalid(
                        f(name),
                        format!("{p:?}"),
                        "is outside mission.bounds",
                    ));
                }
            }
        }
        for (i, a) in self.uavs.iter().enumerate() {
            for b in &self.uavs[i + 1..] {
                if a.start().distance(b.start()) < 2.0 * m.uav_radius {
                    return Err(invalid(
                        uav_field(b.id, "start"),
                        format!("{:?}", b.start),
                        format!("overlaps uav[id={}].start", a.id),
                    ));
                }
            }
        }
        Ok(())
    }

    /// The `[[obstacle]]` tables, and every UAV's start and goal against them.
    fn validate_obstacles(&self) -> Result<(), ConfigError> {
        let m = &self.mission;
        for (i, o) in self.obstacles.iter().enumerate() {
            finite(&format!("obstacle[{i}].center[0]"), o.center[0])?;
            finite(&format!("obstacle[{i}].center[1]"), o.center[1])?;
            positive(&format!("obstacle[{i}].radius"), o.radius)?;
            for u in &self.uavs {
                for (name, p) in [("start", u.start()), ("goal", u.goal())] {
                    if p.distance(o.center()) < o.radius + m.uav_radius {
                        return Err(invalid(
                            uav_field(u.id, name),
                            format!("{:?}", [p.x, p.y]),
                            format!("is inside obstacle[{i}]"),
                        ));
                    }
                    if name == "goal"
                        && p.distance(o.center()) - o.radius < self.guidance.alpha_safe
                    {
                        return Err(invalid(
                            uav_field(u.id, "goal"),
                            format!("{:?}", [p.x, p.y]),
                            format!(
                                "is within guidance.alpha_safe of obstacle[{i}]'s surface: the safety filter would never let the UAV arrive"
                            ),
                        ));
                    }
                }
            }
        }
        Ok(())
    }
}

/// The longest time a fleet file may give, in seconds (about 11.6 days). Longer is a typo; and
/// the bridge and the mothership turn these numbers into `Duration`s and timer deadlines, which
/// a value like 1e20 would overflow.
pub const MAX_SECONDS: f64 = 1e6;
/// The fastest rate a fleet file may give: a timer period shorter than 1 ms is a typo (and one
/// that rounds to zero stops the daemons' timers).
pub const MAX_RATE_HZ: f64 = 1000.0;

fn seconds(field: &str, v: f64, zero_ok: bool) -> Result<(), ConfigError> {
    if zero_ok && v == 0.0 {
        return Ok(());
    }
    positive(field, v)?;
    if v > MAX_SECONDS {
        return Err(invalid(
            field,
            Num(v),
            format!("must be at most {MAX_SECONDS} s"),
        ));
    }
    Ok(())
}

fn rate(field: &str, hz: f64) -> Result<(), ConfigError> {
    positive(field, hz)?;
    if hz > MAX_RATE_HZ || 1.0 / hz > MAX_SECONDS {
        return Err(invalid(
            field,
            Num(hz),
            format!("must be in [{}, {MAX_RATE_HZ}] Hz", 1.0 / MAX_SECONDS),
        ));
    }
    Ok(())
}

fn finite(field: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(invalid(field, Num(v), "must be a finite number"))
    }
}

pub(crate) fn positive(field: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(field, Num(v), "must be a finite number > 0"))
    }
}

fn non_negative(field: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(invalid(field, Num(v), "must be a finite number ≥ 0"))
    }
}

fn socket_addr(field: &str, s: &str) -> Result<u16, ConfigError> {
    let (host, port) = s
        .rsplit_once(':')
        .ok_or_else(|| invalid(field, s, "expected HOST:PORT"))?;
    if host.is_empty() {
        return Err(invalid(field, s, "empty host"));
    }
    port.parse::<u16>()
        .map_err(|_| invalid(field, s, "port must be a number 0-65535"))
}
