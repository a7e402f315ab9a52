//! PX4's parameters and its parameter protocol (`mavlink_parameters.cpp`), on every link.
//!
//! * PARAM_REQUEST_LIST: PX4 first sends `_HASH_CHECK` (UINT32, `param_index` −1 = 65535, the
//!   CRC-32 of every name and value, so QGroundControl can load its cache), then every parameter
//!   in name order with `param_count` and `param_index`.
//! * PARAM_VALUE carries INT32 values bytewise: the int32's bits in the float field
//!   (`memcpy(&msg.param_value, &val, 4)`; PX4 advertises MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE).
//! * PARAM_REQUEST_READ: by index when `param_index` ≥ 0 (unknown: STATUSTEXT "[pm] unknown param
//!   ID: N"), else by name (unknown: nothing; `_HASH_CHECK`: the hash).
//! * PARAM_SET: unknown name → STATUSTEXT "[pm] unknown param: NAME"; a `param_type` other than
//!   the parameter's → "[pm] param types mismatch param: NAME"; else set, and PARAM_VALUE with the
//!   new value. `_HASH_CHECK` stops a list transfer (here: nothing to stop, ignored). PX4 stores
//!   any value; the mock also refuses non-finite and out-of-range values (PX4's min/max): the
//!   value stays, PARAM_VALUE shows it, STATUSTEXT "[pm] value out of range: NAME".
//!
//! Live parameters (a set changes what the vehicle does): see [`ParamTable::px4_defaults`]; the
//! others are stored and read back only.

use super::{Vehicle, VehicleParams};
use mavlink::MavHeader;
use mavlink::dialects::common::*;
use mavlink::types::CharArray;

/// SIH flies AUTO.LAND at 0.65 m/s under PX4's `MPC_LAND_SPEED` 0.7 (three recordings): the mock
/// flies this fraction of the parameter.
const LAND_SPEED_FIT: f64 = 0.65 / 0.7;
/// The name PX4 answers the parameter hash under.
pub const HASH_CHECK: &str = "_HASH_CHECK";

/// A parameter's MAVLink type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamKind {
    Real32,
    Int32,
}

impl ParamKind {
    pub fn mav_type(self) -> MavParamType {
        match self {
            ParamKind::Real32 => MavParamType::MAV_PARAM_TYPE_REAL32,
            ParamKind::Int32 => MavParamType::MAV_PARAM_TYPE_INT32,
        }
    }
}

/// A parameter's value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParamValue {
    Real32(f32),
    Int32(i32),
}

impl ParamValue {
    pub fn kind(self) -> ParamKind {
        match self {
            ParamValue::Real32(_) => ParamKind::Real32,
            ParamValue::Int32(_) => ParamKind::Int32,
        }
    }

    /// The PARAM_VALUE / PARAM_SET float field: REAL32 as is, INT32 bytewise as PX4 sends it.
    pub fn to_wire(self) -> f32 {
        match self {
            ParamValue::Real32(v) => v,
            ParamValue::Int32(i) => f32::from_bits(i as u32),
        }
    }

    /// Reads the float field of a PARAM_SET as `kind`.
    pub fn from_wire(kind: ParamKind, v: f32) -> Self {
        match kind {
            ParamKind::Real32 => ParamValue::Real32(v),
            ParamKind::Int32 => ParamValue::Int32(v.to_bits() as i32),
        }
    }

    pub fn as_f64(self) -> f64 {
        match self {
            ParamValue::Real32(v) => f64::from(v),
            ParamValue::Int32(i) => f64::from(i),
        }
    }

    /// The four little-endian bytes PX4 stores (and hashes).
    fn bytes(self) -> [u8; 4] {
        match self {
            ParamValue::Real32(v) => v.to_le_bytes(),
            ParamValue::Int32(i) => i.to_le_bytes(),
        }
    }
}

/// One parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct Param {
    pub name: &'static str,
    pub value: ParamValue,
    /// PX4's `@min` / `@max`.
    pub min: f64,
    pub max: f64,
    /// Whether setting it changes the mock's behaviour.
    pub live: bool,
}

/// Why a PARAM_SET was not applied.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    #[error("[pm] unknown param: {0}")]
    Unknown(String),
    #[error("[pm] param types mismatch param: {0}")]
    TypeMismatch(String),
    #[error("[pm] value out of range: {0}")]
    OutOfRange(String),
}

/// PX4's parameters, in PX4's (name) order.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamTable {
    params: Vec<Param>,
}

fn real(name: &'static str, v: f64, min: f64, max: f64, live: bool) -> Param {
    Param {
        name,
        value: ParamValue::Real32(v as f32),
        min,
        max,
        live,
    }
}

fn int(name: &'static str, v: i32, min: i32, max: i32) -> Param {
    Param {
        name,
        value: ParamValue::Int32(v),
        min: f64::from(min),
        max: f64::from(max),
        live: false,
    }
}

/// PX4's CRC-32 (`crc32part`: table-driven, reflected 0xEDB88320, no pre- or post-inversion).
fn crc32part(bytes: &[u8], mut crc: u32) -> u32 {
    for &b in bytes {
        let mut c = (crc ^ u32::from(b)) & 0xff;
        for _ in 0..8 {
            c = if c & 1 != 0 {
                0xedb8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
        }
        crc = c ^ (crc >> 8);
    }
    crc
}

impl ParamTable {
    /// PX4 main's defaults (the `commander`, `mc_pos_control`, `navigator`, `land_detector` and
    /// `mavlink` parameter files) for a SIH quadrotor with system id `sysid`; where a parameter
    /// drives the mock its value is the mock's (`p`), which equals PX4's default unless
    /// `p` was changed.
    ///
    /// Live: COM_OF_LOSS_T, COM_DISARM_LAND, COM_DISARM_PRELAND, MIS_TAKEOFF_ALT,
    /// MPC_ACC_DOWN_MAX, MPC_LAND_ALT1, MPC_LAND_ALT2, MPC_LAND_CRWL, MPC_LAND_SPEED (flown at
    /// 0.65/0.7 of it, SIH's fit), MPC_SPOOLUP_TIME, MPC_TKO_RAMP_T, MPC_TKO_SPEED, MPC_XY_CRUISE
    /// (RTL speed), MPC_XY_VEL_MAX, MPC_Z_VEL_MAX_DN, MPC_Z_VEL_MAX_UP. The rest are stored.
    pub fn px4_defaults(sysid: u8, p: &VehicleParams) -> Self {
        let mut params = vec![
            real("COM_DISARM_LAND", p.disarm_land_s, -1.0, 20.0, true),
            real("COM_DISARM_PRELAND", p.disarm_preland_s, -1.0, 30.0, true),
            int("COM_OBL_RC_ACT", 0, 0, 7),
            real("COM_OF_LOSS_T", p.of_loss_t_s, 0.0, 60.0, true),
            real("COM_RC_LOSS_T", 0.5, 0.0, 35.0, false),
            real("LNDMC_TRIG_TIME", 1.0, 0.1, 10.0, false),
            int("MAV_COMP_ID", 1, 1, 250),
            int("MAV_SYS_ID", i32::from(sysid), 1, 250),
            int("MAV_TYPE", 2, 0, 43),
            real("MIS_TAKEOFF_ALT", p.takeoff_alt_m, 0.0, 1000.0, true),
            real("MPC_ACC_DOWN_MAX", p.acc_z, 2.0, 15.0, true),
            real("MPC_ACC_HOR", 3.0, 2.0, 15.0, false),
            real("MPC_ACC_UP_MAX", 4.0, 2.0, 15.0, false),
            real("MPC_JERK_AUTO", 4.0, 1.0, 80.0, false),
            real("MPC_LAND_ALT1", p.land_alt1_m, 0.0, 122.0, true),
            real("MPC_LAND_ALT2", p.land_alt2_m, 0.0, 122.0, true),
            real("MPC_LAND_ALT3", 1.0, 0.0, 122.0, false),
            real("MPC_LAND_CRWL", p.land_crawl_speed, 0.1, 10.0, true),
            real(
                "MPC_LAND_SPEED",
                p.land_speed / LAND_SPEED_FIT,
                0.6,
                10.0,
                true,
            ),
            real("MPC_SPOOLUP_TIME", p.spoolup_s, 0.0, 10.0, true),
            real("MPC_TILTMAX_AIR", 45.0, 20.0, 89.0, false),
            real("MPC_TKO_RAMP_T", p.takeoff_ramp_s, 0.0, 5.0, true),
            real("MPC_TKO_SPEED", p.takeoff_speed, 1.0, 5.0, true),
            real("MPC_XY_CRUISE", p.rtl_speed, 3.0, 20.0, true),
            real("MPC_XY_P", 0.95, 0.0, 2.0, false),
            real("MPC_XY_VEL_MAX", p.vel_xy_max, 0.0, 20.0, true),
            real("MPC_XY_VEL_P_ACC", 1.8, 1.2, 5.0, false),
            real("MPC_Z_P", 1.0, 0.0, 1.5, false),
            real("MPC_Z_VEL_MAX_DN", p.vel_down_max, 0.5, 4.0, true),
            real("MPC_Z_VEL_MAX_UP", p.vel_up_max, 0.5, 8.0, true),
            real("MPC_Z_VEL_P_ACC", 4.0, 2.0, 15.0, false),
            int("NAV_DLL_ACT", 0, 0, 6),
            int("NAV_RCL_ACT", 2, 0, 6),
            int("SYS_AUTOSTART", 10040, 0, 9_999_999),
        ];
        params.sort_by(|a, b| a.name.cmp(b.name));
        Self { params }
    }

    pub fn len(&self) -> usize {
        self.params.len()
    }

    pub fn is_empty(&self) -> bool {
        self.params.is_empty()
    }

    pub fn iter(&self) -> impl Iterator<Item = &Param> {
        self.params.iter()
    }

    /// (index, parameter) by name.
    pub fn find(&self, name: &str) -> Option<(usize, &Param)> {
        self.params.iter().enumerate().find(|(_, p)| p.name == name)
    }

    pub fn get(&self, name: &str) -> Option<ParamValue> {
        self.find(name).map(|(_, p)| p.value)
    }

    /// PX4's `param_hash_check()`: CRC-32 over each name and its value's four bytes.
    pub fn hash(&self) -> u32 {
        self.params.iter().fold(0, |crc, p| {
            crc32part(&p.value.bytes(), crc32part(p.name.as_bytes(), crc))
        })
    }

    /// Sets `name` from a PARAM_SET's float field and type; returns its index.
    pub fn set(&mut self, name: &str, kind: ParamKind, wire: f32) -> Result<usize, ParamError> {
        let (i, p) = self
            .find(name)
            .ok_or_else(|| ParamError::Unknown(name.to_string()))?;
        if p.value.kind() != kind {
            return Err(ParamError::TypeMismatch(name.to_string()));
        }
        let v = ParamValue::from_wire(kind, wire);
        let x = v.as_f64();
        if !(x.is_finite() && x >= p.min && x <= p.max) {
            return Err(ParamError::OutOfRange(name.to_string()));
        }
        if let Some(p) = self.params.get_mut(i) {
            p.value = v;
        }
        Ok(i)
    }

    /// PARAM_VALUE of parameter `i`.
    pub fn value_message(&self, i: usize) -> Option<MavMessage> {
        let p = self.params.get(i)?;
        Some(MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
            param_value: p.value.to_wire(),
            param_count: self.count(),
            param_index: i as u16,
            param_id: name_field(p.name),
            param_type: p.value.kind().mav_type(),
        }))
    }

    /// The `_HASH_CHECK` PARAM_VALUE PX4 sends before a list and to a read by that name.
    pub fn hash_message(&self) -> MavMessage {
        MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
            param_value: f32::from_bits(self.hash()),
            param_count: self.count(),
            param_index: u16::MAX,
            param_id: name_field(HASH_CHECK),
            param_type: MavParamType::MAV_PARAM_TYPE_UINT32,
        })
    }

    fn count(&self) -> u16 {
        u16::try_from(self.params.len()).unwrap_or(u16::MAX)
    }
}

fn name_field(name: &str) -> CharArray<16> {
    let mut b = [0u8; 16];
    let n = name.len().min(16);
    b[..n].copy_from_slice(&name.as_bytes()[..n]);
    b.into()
}

/// A 16-byte, maybe unterminated, param_id as text.
fn name_of(id: &CharArray<16>) -> String {
    let b: &[u8] = id.as_ref();
    let end = b.iter().position(|&c| c == 0).unwrap_or(b.len());
    String::from_utf8_lossy(&b[..end]).into_owned()
}

/// Writes a live parameter's value into the model.
fn apply(p: &mut VehicleParams, name: &str, v: f64) {
    let field = match name {
        "COM_OF_LOSS_T" => &mut p.of_loss_t_s,
        "COM_DISARM_LAND" => &mut p.disarm_land_s,
        "COM_DISARM_PRELAND" => &mut p.disarm_preland_s,
        "MIS_TAKEOFF_ALT" => &mut p.takeoff_alt_m,
        "MPC_ACC_DOWN_MAX" => &mut p.acc_z,
        "MPC_LAND_ALT1" => &mut p.land_alt1_m,
        "MPC_LAND_ALT2" => &mut p.land_alt2_m,
        "MPC_LAND_CRWL" => &mut p.land_crawl_speed,
        "MPC_LAND_SPEED" => {
            p.land_speed = v * LAND_SPEED_FIT;
            return;
        }
        "MPC_SPOOLUP_TIME" => &mut p.spoolup_s,
        "MPC_TKO_RAMP_T" => &mut p.takeoff_ramp_s,
        "MPC_TKO_SPEED" => &mut p.takeoff_speed,
        "MPC_XY_CRUISE" => &mut p.rtl_speed,
        "MPC_XY_VEL_MAX" => &mut p.vel_xy_max,
        "MPC_Z_VEL_MAX_DN" => &mut p.vel_down_max,
        "MPC_Z_VEL_MAX_UP" => &mut p.vel_up_max,
        _ => return,
    };
    *field = v;
}

impl Vehicle {
    /// PARAM_REQUEST_LIST, PARAM_REQUEST_READ, PARAM_SET for this vehicle (PX4: the target
    /// system must be its own, the component its own or 0).
    pub(crate) fn param_message(
        &mut self,
        _header: MavHeader,
        msg: &MavMessage,
    ) -> Vec<MavMessage> {
        let for_me = |s: u8, c: u8| s == self.sysid && (c == self.compid || c == 0);
        match msg {
            MavMessage::PARAM_REQUEST_LIST(r) if for_me(r.target_system, r.target_component) => {
                let t = &self.params;
                std::iter::once(t.hash_message())
                    .chain((0..t.len()).filter_map(|i| t.value_message(i)))
                    .collect()
            }
            MavMessage::PARAM_REQUEST_READ(r) if for_me(r.target_system, r.target_component) => {
                if r.param_index >= 0 {
                    let i = r.param_index as usize;
                    match self.params.value_message(i) {
                        Some(m) => vec![m],
                        None => self.statustext(
                            MavSeverity::MAV_SEVERITY_INFO,
                            &format!("[pm] unknown param ID: {}", r.param_index),
                        ),
                    }
                } else {
                    let name = name_of(&r.param_id);
                    if name == HASH_CHECK {
                        return vec![self.params.hash_message()];
                    }
                    self.params
                        .find(&name)
                        .and_then(|(i, _)| self.params.value_message(i))
                        .into_iter()
                        .collect()
                }
            }
            MavMessage::PARAM_SET(s) if for_me(s.target_system, s.target_component) => {
                let name = name_of(&s.param_id);
                if name == HASH_CHECK {
                    return Vec::new();
                }
                let kind = match s.param_type {
                    MavParamType::MAV_PARAM_TYPE_REAL32 => Some(ParamKind::Real32),
                    MavParamType::MAV_PARAM_TYPE_INT32 => Some(ParamKind::Int32),
                    _ => None,
                };
                let result = match kind {
                    Some(kind) => self.params.set(&name, kind, s.param_value),
                    None if self.params.find(&name).is_some() => {
                        Err(ParamError::TypeMismatch(name.clone()))
                    }
                    None => Err(ParamError::Unknown(name.clone())),
                };
                match result {
                    Ok(i) => {
                        if let Some(p) = self.params.iter().nth(i)
                            && p.live
                        {
                            let v = p.value.as_f64();
                            apply(&mut self.p, p.name, v);
                        }
                        tracing::info!(sysid = self.sysid, param = %name, "PARAM_SET");
                        self.params.value_message(i).into_iter().collect()
                    }
                    Err(e) => {
                        tracing::info!(sysid = self.sysid, "PARAM_SET refused: {e}");
                        let mut out = Vec::new();
                        if let ParamError::OutOfRange(_) = e
                            && let Some((i, _)) = self.params.find(&name)
                        {
                            out.extend(self.params.value_message(i));
                        }
                        out.extend(self.statustext(MavSeverity::MAV_SEVERITY_INFO, &e.to_string()));
                        out
                    }
                }
            }
            _ => Vec::new(),
        }
    }
}
