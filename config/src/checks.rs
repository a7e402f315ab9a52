//! Checks a fleet file once let through and that then failed only in flight (issue 20): η outside
//! the swarm link's bounds, two UAVs sent to one goal, a control rate the bridge's loop cannot
//! run, a control rate the policy was not trained at, and key and token files that are missing.
//!
//! [`Fleet::validate`] calls the pure ones. Two need what a fleet file does not hold and are for
//! the caller: [`check_rate_against_dt`] (or [`Fleet::check_rate_against_policy`]) once the
//! model's `metadata.json` is loaded, and [`Fleet::check_files`] once the fleet file's path is
//! known.

use crate::validate::{positive, uav_field};
use crate::{ConfigError, Control, Fleet, Guidance, Num, invalid};
use std::io::Read;
use std::path::{Path, PathBuf};

/// How far `[control] rate_hz` may be from the policy's training rate `1/dt`, as a fraction of it
/// (1 %): [`check_rate_against_dt`].
pub const RATE_DT_TOLERANCE: f64 = 0.01;

/// Every `[guidance]` entry within the bounds the swarm link carries η with, [`Guidance::MIN`]
/// ..= [`Guidance::MAX`]: the fleet file's η is what the supervisor sends every bridge, and a
/// bridge refuses an η outside them (`Guidance::check_bounds`, which compares at the link's f32
/// precision, so a bound itself, say `alpha_safe = 0.6`, arrives as a value the bridge takes).
pub(crate) fn guidance_within_link_bounds(g: &Guidance) -> Result<(), ConfigError> {
    let (lo, hi) = (Guidance::MIN.to_array(), Guidance::MAX.to_array());
    for (i, v) in g.to_array().into_iter().enumerate() {
        let field = format!("guidance.{}", Guidance::NAMES[i]);
        let range = lo[i]..=hi[i];
        let bounds = format!("[{}, {}]", lo[i], hi[i]);
        if !(v.is_finite() && range.contains(&v)) {
            return Err(invalid(
                field,
                Num(v),
                format!("must be in {bounds} (the swarm link's bounds)"),
            ));
        }
    }
    Ok(())
}

/// No two UAVs sent to goals closer than `[guidance] alpha_safe`.
///
/// `alpha_safe` is the centre-to-centre clearance every UAV keeps from its neighbours, so two
/// UAVs cannot both settle on goals nearer than that to each other: one of them never arrives
/// and the mission runs into its timeout. The existing goal-to-obstacle check uses the same
/// distance. (Supervisors may raise α_safe in flight; the file's own value is the least it is.)
pub(crate) fn goals_apart(fleet: &Fleet) -> Result<(), ConfigError> {
    let alpha = fleet.guidance.alpha_safe;
    for (i, a) in fleet.uavs.iter().enumerate() {
        for b in &fleet.uavs[i + 1..] {
            let d = a.goal().distance(b.goal());
            if d < alpha {
                let how = if d == 0.0 {
                    "is the same goal as".to_string()
                } else {
                    format!("is {d:.3} from")
                };
                return Err(invalid(
                    uav_field(b.id, "goal"),
                    format!("{:?}", b.goal),
                    format!(
                        "{how} uav[id={}].goal {:?}, closer than guidance.alpha_safe ({alpha}): \
                         both UAVs cannot hold goals nearer than the distance they keep apart, \
                         and the mission would time out",
                        a.id, a.goal
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// `[control] rate_hz` is a rate the bridge's loop really runs at, and slow enough not to look
/// stalled to itself. The bridge takes a control step on a setpoint tick (`setpoint_rate_hz`)
/// once `1/rate_hz` has passed since the last, so the rate must be at most `setpoint_rate_hz`
/// and divide it evenly (otherwise the steps fall on every n-th tick at another rate); and the
/// bridge stops the setpoints when its last control output is older than `stall_s`, which one
/// control period plus one tick of lateness must stay below.
pub(crate) fn control_rate_in_loop(c: &Control) -> Result<(), ConfigError> {
    let (hz, sp) = (c.rate_hz, c.setpoint_rate_hz);
    let tick = 1.0 / sp;
    if c.stall_s <= 2.0 * tick {
        return Err(invalid(
            "control.stall_s",
            Num(c.stall_s),
            format!(
                "must be longer than two setpoint ticks ({:.3} s): a control output is up to a \
                 control period (at least one tick) plus one tick old when it is sent",
                2.0 * tick
            ),
        ));
    }
    let slowest = 1.0 / (c.stall_s - tick);
    let allowed = format!("must be in ({slowest:.3}, {}] Hz", Num(sp));
    if hz > sp {
        return Err(invalid(
            "control.rate_hz",
            Num(hz),
            format!(
                "{allowed}: at most control.setpoint_rate_hz, since the bridge takes at most one \
                 control step per setpoint tick; a faster rate would never be flown"
            ),
        ));
    }
    if 1.0 / hz + tick >= c.stall_s {
        return Err(invalid(
            "control.rate_hz",
            Num(hz),
            format!(
                "{allowed}: a control period plus a setpoint tick must be shorter than \
                 control.stall_s ({} s), or the bridge takes its own loop for stalled between two \
                 steps and stops the setpoints",
                Num(c.stall_s)
            ),
        ));
    }
    // The steps fall on every n-th tick: at sp / n Hz.
    // (`16.667` in a 50 Hz loop runs at 16.6667 Hz, close enough; `15` runs at 12.5 Hz.)
    let n = (sp / hz - 1e-9).ceil().max(1.0);
    let runs = sp / n;
    if (runs - hz).abs() > 1e-3 * hz {
        return Err(invalid(
            "control.rate_hz",
            Num(hz),
            format!(
                "{allowed} and divide control.setpoint_rate_hz ({} Hz) evenly: the bridge takes a \
                 control step on every n-th setpoint tick, so this rate would run at {runs:.3} Hz",
                Num(sp)
            ),
        ));
    }
    Ok(())
}

/// `[control] rate_hz` against the step `dt_s` (seconds) the policy was trained with: refused when
/// it differs from `1/dt_s` by more than [`RATE_DT_TOLERANCE`] (1 %), since the policy's
/// observation of velocities and its actions assume that step. `dt_s` is real seconds; the model's
/// `metadata.json` gives `physics.dt` in VMAS seconds, which
/// [`Fleet::check_rate_against_policy`] converts with `[transform] time_scale`.
///
/// The error names `control.rate_hz`, or the metadata's `physics.dt` when `dt_s` is not a finite
/// number > 0.
pub fn check_rate_against_dt(rate_hz: f64, dt_s: f64) -> Result<(), ConfigError> {
    rate_against_dt(rate_hz, dt_s, "")
}

fn rate_against_dt(rate_hz: f64, dt_s: f64, note: &str) -> Result<(), ConfigError> {
    positive("metadata.json physics.dt", dt_s)?;
    positive("control.rate_hz", rate_hz)?;
    let trained = 1.0 / dt_s;
    if (rate_hz - trained).abs() > RATE_DT_TOLERANCE * trained {
        return Err(invalid(
            "control.rate_hz",
            Num(rate_hz),
            format!(
                "must be within 1 % of {} Hz: the policy was trained with a step of dt = {} s{note}",
                Num(trained),
                Num(dt_s)
            ),
        ));
    }
    Ok(())
}

/// `file` as named in a fleet file at `fleet_path`: a relative path is relative to the fleet
/// file's directory, an absolute one stays as it is (what `laei` does with `key_file`,
/// `admin_token_file` and `[policy] model`).
pub fn relative_to(fleet_path: &Path, file: &str) -> PathBuf {
    let p = Path::new(file);
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        fleet_path.parent().unwrap_or(Path::new(".")).join(p)
    }
}

impl Fleet {
    /// [`check_rate_against_dt`] for a policy whose `metadata.json` gives the step `dt_vmas_s` in
    /// VMAS seconds: a control period is `1 / (rate_hz · time_scale)` VMAS seconds, so the rate
    /// must be within 1 % of `1 / (dt · time_scale)`.
    pub fn check_rate_against_policy(&self, dt_vmas_s: f64) -> Result<(), ConfigError> {
        positive("metadata.json physics.dt", dt_vmas_s)?;
        let ts = self.transform.time_scale;
        positive("transform.time_scale", ts)?;
        if ts == 1.0 {
            return rate_against_dt(self.control.rate_hz, dt_vmas_s, "");
        }
        rate_against_dt(
            self.control.rate_hz,
            dt_vmas_s * ts,
            &format!(
                " (the model's {} VMAS s times transform.time_scale = {})",
                Num(dt_vmas_s),
                Num(ts)
            ),
        )
    }

    /// The files the fleet file names exist and can be read: `[swarm] key_file` and
    /// `[mothership] admin_token_file`, each resolved with [`relative_to`] the fleet file at
    /// `fleet_path` (empty names nothing and is not checked). The error names the field, the
    /// value and the resolved path. Reads at most one byte of each; it does not check what the
    /// file holds or its permissions (loading the key does).
    ///
    /// Not part of [`Fleet::validate`], which looks at nothing but the fleet itself.
    pub fn check_files(&self, fleet_path: &Path) -> Result<(), ConfigError> {
        for (field, file) in [
            ("swarm.key_file", &self.swarm.key_file),
            (
                "mothership.admin_token_file",
                &self.mothership.admin_token_file,
            ),
        ] {
            if file.trim().is_empty() {
                continue;
            }
            let path = relative_to(fleet_path, file);
            let err = |problem: &'static str, source| ConfigError::File {
                field: field.to_string(),
                value: file.clone(),
                path: path.display().to_string(),
                problem,
                source,
            };
            let mut f = std::fs::File::open(&path).map_err(|e| {
                if e.kind() == std::io::ErrorKind::NotFound {
                    err("does not exist", e)
                } else {
                    err("cannot be read", e)
                }
            })?;
            // Opening a directory succeeds; reading it does not.
            if let Err(e) = f.read(&mut [0u8; 1]) {
                return Err(err("cannot be read", e));
            }
        }
        Ok(())
    }

    /// The model directory (`policy.onnx` + `metadata.json`) the fleet file at `fleet_path`
    /// names in `[policy] model`, resolved against it; `over` (a `--model`) wins.
    pub fn model_dir(&self, fleet_path: &Path, over: Option<&Path>) -> PathBuf {
        match over {
            Some(p) => p.to_path_buf(),
            None => relative_to(fleet_path, &self.policy.model),
        }
    }

    /// The admin API's bearer token (`[mothership] admin_token_file`, resolved against the fleet
    /// file, surrounding whitespace trimmed), or none when the fleet file names no file.
    pub fn admin_token(&self, fleet_path: &Path) -> Result<Option<String>, ConfigError> {
        let file = &self.mothership.admin_token_file;
        if file.trim().is_empty() {
            return Ok(None);
        }
        let path = relative_to(fleet_path, file);
        let text = std::fs::read_to_string(&path).map_err(|source| ConfigError::File {
            field: "mothership.admin_token_file".into(),
            value: file.clone(),
            path: path.display().to_string(),
            problem: if source.kind() == std::io::ErrorKind::NotFound {
                "does not exist"
            } else {
                "cannot be read"
            },
            source,
        })?;
        Ok(Some(text.trim().to_string()))
    }

    /// The swarm link's key file (`[swarm] key_file`, resolved against the fleet file), or none
    /// when the fleet file says `allow_unsigned = true` and names none. An empty `key_file`
    /// without `allow_unsigned` is refused: anyone who can send to the swarm port could lead the
    /// swarm.
    pub fn swarm_key_path(&self, fleet_path: &Path) -> Result<Option<PathBuf>, ConfigError> {
        if !self.swarm.key_file.trim().is_empty() {
            return Ok(Some(relative_to(fleet_path, &self.swarm.key_file)));
        }
        if self.swarm.allow_unsigned {
            return Ok(None);
        }
        Err(ConfigError::Invalid {
            field: "swarm.key_file".into(),
            value: "\"\"".into(),
            why: format!(
                "{}: the swarm link is unsigned: anyone who can send to the swarm port could lead \
                 the swarm. Set key_file (`laei keygen swarm.key`), or `allow_unsigned = true` \
                 under [swarm] for a lab",
                fleet_path.display()
            ),
        })
    }
}
