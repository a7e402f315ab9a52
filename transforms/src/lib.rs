//! The VMAS 2-D training frame and PX4's local NED frame, and the explicit mapping between them.
//!
//! * VMAS world: 2-D, `x` to the right, `y` up as seen from above, read as East (`x`) and
//!   North (`y`), in VMAS units; time in VMAS seconds.
//! * PX4 local frame: North-East-Down, metres, seconds; its origin is wherever the vehicle's EKF put
//!   it (PX4 puts it where the vehicle booted).
//!
//! The mapping, for one vehicle:
//!
//! ```text
//! north = s·(R·p)_y + n0      east = s·(R·p)_x + e0      down = −altitude
//! v_ned = (s / time_scale)·R·v_vmas
//! ```
//!
//! `R` is a proper rotation by the configured heading: `heading_deg` is the compass bearing
//! (clockwise from north, as PX4 measures yaw) of the VMAS `+y` axis, so with heading 0 VMAS `+y`
//! is north and `+x` east, and with heading 90° VMAS `+y` points east and `+x` south. `R` is
//! never a mirror: a counter-clockwise VMAS path is a counter-clockwise path on the map.
//!
//! Positions and velocities in the two frames are distinct types; the only way between them is a
//! [`Transform`].

use serde::{Deserialize, Serialize};
use std::ops::{Add, Mul, Sub};

/// A position in the VMAS world (VMAS units; `x` east, `y` north).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct VmasPos {
    pub x: f64,
    pub y: f64,
}

/// A velocity in the VMAS world (VMAS units per VMAS second).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct VmasVel {
    pub x: f64,
    pub y: f64,
}

/// A position in a vehicle's PX4 local NED frame (metres).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct NedPos {
    pub north: f64,
    pub east: f64,
    pub down: f64,
}

/// A velocity in a vehicle's PX4 local NED frame (metres per second).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct NedVel {
    pub north: f64,
    pub east: f64,
    pub down: f64,
}

macro_rules! vec2_ops {
    ($t:ident) => {
        impl $t {
            pub const ZERO: $t = $t { x: 0.0, y: 0.0 };
            pub const fn new(x: f64, y: f64) -> Self {
                Self { x, y }
            }
            pub fn norm(self) -> f64 {
                self.x.hypot(self.y)
            }
            pub fn dot(self, o: Self) -> f64 {
                self.x * o.x + self.y * o.y
            }
            pub fn is_finite(self) -> bool {
                self.x.is_finite() && self.y.is_finite()
            }
            /// This vector scaled down so its norm is at most `max` (unchanged when shorter).
            pub fn clamp_norm(self, max: f64) -> Self {
                let n = self.norm();
                if n > max && n > 0.0 {
                    self * (max / n)
                } else {
                    self
                }
            }
        }
        impl Add for $t {
            type Output = $t;
            fn add(self, o: $t) -> $t {
                $t::new(self.x + o.x, self.y + o.y)
            }
        }
        impl Sub for $t {
            type Output = $t;
            fn sub(self, o: $t) -> $t {
                $t::new(self.x - o.x, self.y - o.y)
            }
        }
        impl Mul<f64> for $t {
            type Output = $t;
            fn mul(self, k: f64) -> $t {
                $t::new(self.x * k, self.y * k)
            }
        }
    };
}
vec2_ops!(VmasPos);
vec2_ops!(VmasVel);

impl VmasPos {
    /// The displacement from `self` to `to`, as a plain 2-D vector in VMAS units.
    pub fn to(self, to: VmasPos) -> VmasVel {
        VmasVel::new(to.x - self.x, to.y - self.y)
    }
    pub fn distance(self, o: VmasPos) -> f64 {
        (self - o).norm()
    }
    /// `self` moved by `v` for `dt` VMAS seconds.
    pub fn advanced(self, v: VmasVel, dt: f64) -> VmasPos {
        VmasPos::new(self.x + v.x * dt, self.y + v.y * dt)
    }
}

impl NedPos {
    pub const fn new(north: f64, east: f64, down: f64) -> Self {
        Self { north, east, down }
    }
    /// Horizontal (north-east) distance, metres.
    pub fn horizontal_distance(self, o: NedPos) -> f64 {
        (self.north - o.north).hypot(self.east - o.east)
    }
    pub fn distance(self, o: NedPos) -> f64 {
        let dz = self.down - o.down;
        (self.horizontal_distance(o).powi(2) + dz * dz).sqrt()
    }
    pub fn altitude(self) -> f64 {
        -self.down
    }
    pub fn is_finite(self) -> bool {
        self.north.is_finite() && self.east.is_finite() && self.down.is_finite()
    }
}

impl NedVel {
    pub const ZERO: NedVel = NedVel {
        north: 0.0,
        east: 0.0,
        down: 0.0,
    };
    pub const fn new(north: f64, east: f64, down: f64) -> Self {
        Self { north, east, down }
    }
    pub fn horizontal_speed(self) -> f64 {
        self.north.hypot(self.east)
    }
    pub fn is_finite(self) -> bool {
        self.north.is_finite() && self.east.is_finite() && self.down.is_finite()
    }
}

/// Why a transform could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TransformError {
    #[error("transform.{field} = {value}: {why}")]
    Invalid {
        field: &'static str,
        value: f64,
        why: &'static str,
    },
}

/// The fleet-wide part of the mapping, as written in `fleet.toml`'s `[transform]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrameParams {
    /// Metres per VMAS unit (`s`).
    #[serde(default = "default_scale")]
    pub scale_m: f64,
    /// Compass bearing of VMAS `+y`, degrees clockwise from north.
    #[serde(default)]
    pub heading_deg: f64,
    /// Mission altitude above the local origin, metres (positive up).
    #[serde(default = "default_altitude")]
    pub altitude_m: f64,
    /// Altitude added per UAV index (0, 1, 2…) so vehicles fly in layers; 0 flies all at one height.
    #[serde(default)]
    pub layer_step_m: f64,
    /// Real seconds per VMAS second: 2 flies the mission at half the training speed.
    #[serde(default = "default_time_scale")]
    pub time_scale: f64,
}

fn default_scale() -> f64 {
    10.0
}
fn default_altitude() -> f64 {
    5.0
}
fn default_time_scale() -> f64 {
    1.0
}

impl Default for FrameParams {
    fn default() -> Self {
        Self {
            scale_m: default_scale(),
            heading_deg: 0.0,
            altitude_m: default_altitude(),
            layer_step_m: 0.0,
            time_scale: default_time_scale(),
        }
    }
}

impl FrameParams {
    /// Checks every field, naming the first bad one.
    pub fn validate(&self) -> Result<(), TransformError> {
        let bad = |field, value, why| Err(TransformError::Invalid { field, value, why });
        if !(self.scale_m.is_finite() && self.scale_m > 0.0) {
            return bad("scale_m", self.scale_m, "must be a finite number > 0");
        }
        if !self.heading_deg.is_finite() {
            return bad("heading_deg", self.heading_deg, "must be finite");
        }
        if !(self.altitude_m.is_finite() && self.altitude_m > 0.0) {
            return bad("altitude_m", self.altitude_m, "must be a finite number > 0");
        }
        if !self.layer_step_m.is_finite() {
            return bad("layer_step_m", self.layer_step_m, "must be finite");
        }
        if !(self.time_scale.is_finite() && self.time_scale > 0.0) {
            return bad("time_scale", self.time_scale, "must be a finite number > 0");
        }
        Ok(())
    }
}

/// The complete VMAS ↔ local-NED mapping for one vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transform {
    scale: f64,
    cos_h: f64,
    sin_h: f64,
    heading_rad: f64,
    /// Local NED north, east of the VMAS origin.
    origin_n: f64,
    origin_e: f64,
    altitude: f64,
    time_scale: f64,
}

impl Transform {
    /// A transform whose VMAS origin sits at local NED (`origin_n`, `origin_e`) and which flies at
    /// `altitude_m` metres.
    pub fn new(
        scale_m: f64,
        heading_deg: f64,
        origin_n: f64,
        origin_e: f64,
        altitude_m: f64,
        time_scale: f64,
    ) -> Result<Self, TransformError> {
        let params = FrameParams {
            scale_m,
            heading_deg,
            altitude_m,
            layer_step_m: 0.0,
            time_scale,
        };
        params.validate()?;
        for (field, value) in [("origin_n", origin_n), ("origin_e", origin_e)] {
            if !value.is_finite() {
                return Err(TransformError::Invalid {
                    field,
                    value,
                    why: "must be finite",
                });
            }
        }
        let heading_rad = heading_deg.to_radians();
        Ok(Self {
            scale: scale_m,
            cos_h: heading_rad.cos(),
            sin_h: heading_rad.sin(),
            heading_rad,
            origin_n,
            origin_e,
            altitude: altitude_m,
            time_scale,
        })
    }

    /// The transform for the vehicle with index `index` (0-based) of a fleet, whose PX4 local
    /// origin (where it booted) is the VMAS point `home`: the usual case, since PX4 starts each
    /// vehicle's local frame where it powered up. Its altitude is layered by `index`.
    pub fn for_vehicle(
        params: &FrameParams,
        index: usize,
        home: VmasPos,
    ) -> Result<Self, TransformError> {
        let altitude = params.altitude_m + params.layer_step_m * index as f64;
        if !(altitude.is_finite() && altitude > 0.0) {
            return Err(TransformError::Invalid {
                field: "layer_step_m",
                value: params.layer_step_m,
                why: "puts a vehicle at or below its origin altitude",
            });
        }
        let unit = Self::new(
            params.scale_m,
            params.heading_deg,
            0.0,
            0.0,
            altitude,
            params.time_scale,
        )?;
        let (n, e) = unit.rotate_scale(home.x, home.y);
        Self::new(
            params.scale_m,
            params.heading_deg,
            -n,
            -e,
            altitude,
            params.time_scale,
        )
    }

    /// `s·R·(x, y)` as (north, east).
    fn rotate_scale(&self, x: f64, y: f64) -> (f64, f64) {
        let east = self.scale * (x * self.cos_h + y * self.sin_h);
        let north = self.scale * (-x * self.sin_h + y * self.cos_h);
        (north, east)
    }

    /// `(s·R)⁻¹·(north, east)` as (x, y).
    fn unrotate_unscale(&self, north: f64, east: f64) -> (f64, f64) {
        let (e, n) = (east / self.scale, north / self.scale);
        (
            e * self.cos_h - n * self.sin_h,
            e * self.sin_h + n * self.cos_h,
        )
    }

    pub fn scale(&self) -> f64 {
        self.scale
    }
    pub fn heading_rad(&self) -> f64 {
        self.heading_rad
    }
    pub fn altitude(&self) -> f64 {
        self.altitude
    }
    pub fn time_scale(&self) -> f64 {
        self.time_scale
    }

    /// A VMAS position as a local NED position at the mission altitude.
    pub fn to_ned(&self, p: VmasPos) -> NedPos {
        let (n, e) = self.rotate_scale(p.x, p.y);
        NedPos::new(n + self.origin_n, e + self.origin_e, -self.altitude)
    }

    /// The horizontal part of a local NED position, in VMAS (altitude is dropped).
    pub fn to_vmas(&self, p: NedPos) -> VmasPos {
        let (x, y) = self.unrotate_unscale(p.north - self.origin_n, p.east - self.origin_e);
        VmasPos::new(x, y)
    }

    /// A VMAS velocity as a local NED velocity (no vertical part).
    pub fn vel_to_ned(&self, v: VmasVel) -> NedVel {
        let (n, e) = self.rotate_scale(v.x, v.y);
        NedVel::new(n / self.time_scale, e / self.time_scale, 0.0)
    }

    /// The horizontal part of a local NED velocity, in VMAS units per VMAS second.
    pub fn vel_to_vmas(&self, v: NedVel) -> VmasVel {
        let (x, y) = self.unrotate_unscale(v.north, v.east);
        VmasVel::new(x * self.time_scale, y * self.time_scale)
    }

    /// A VMAS length (a radius, a separation) in metres.
    pub fn len_to_m(&self, d: f64) -> f64 {
        d * self.scale
    }

    /// A length in metres in VMAS units.
    pub fn len_to_vmas(&self, m: f64) -> f64 {
        m / self.scale
    }

    /// A VMAS speed in metres per second.
    pub fn speed_to_mps(&self, v: f64) -> f64 {
        v * self.scale / self.time_scale
    }

    /// A VMAS duration (seconds of VMAS time) in real seconds.
    pub fn time_to_real(&self, t: f64) -> f64 {
        t * self.time_scale
    }
}

#[cfg(test)]
mod tests;
