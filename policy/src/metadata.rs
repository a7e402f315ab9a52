//! `metadata.json` beside `policy.onnx`: everything the Rust side needs to feed the model the
//! observation it was trained on and to read its action.

use crate::PolicyError;
use crate::observation::{LAYOUT, OBS_DIM, ObsSpec};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

pub const FORMAT: &str = "laei-policy/1";

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LayoutEntry {
    pub name: String,
    pub offset: usize,
    pub len: usize,
}

/// The training scenario's physics (VMAS units).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Physics {
    pub dt: f64,
    pub substeps: u32,
    pub drag: f64,
    pub mass: f64,
    pub u_range: f64,
    pub u_multiplier: f64,
    pub agent_radius: f64,
    pub collision_force: f64,
    pub contact_margin: f64,
}

impl Default for Physics {
    fn default() -> Self {
        Self {
            dt: 0.1,
            substeps: 2,
            drag: 0.25,
            mass: 1.0,
            u_range: 1.0,
            u_multiplier: 1.0,
            agent_radius: 0.05,
            collision_force: 500.0,
            contact_margin: 1e-3,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metadata {
    pub format: String,
    pub name: String,
    pub obs_dim: usize,
    pub act_dim: usize,
    pub input_name: String,
    pub output_name: String,
    pub layout: Vec<LayoutEntry>,
    pub k_agents: usize,
    pub k_obstacles: usize,
    pub r_sense: f64,
    pub cav_epsilon: f64,
    pub obs_mean: Vec<f64>,
    pub obs_std: Vec<f64>,
    pub obs_clip: f64,
    pub action_clip: f64,
    pub physics: Physics,
    #[serde(default)]
    pub eta_ranges: BTreeMap<String, [f64; 2]>,
    #[serde(default)]
    pub eta_default: Vec<f64>,
    /// Reward coefficients and terms, for the record.
    #[serde(default)]
    pub reward: serde_json::Value,
    /// How the model was made (command, seed, revision, results), for the record.
    #[serde(default)]
    pub training: serde_json::Value,
}

fn bad(field: &str, reason: impl Into<String>) -> PolicyError {
    PolicyError::MetadataInvalid {
        field: field.to_string(),
        reason: reason.into(),
    }
}

impl Metadata {
    pub fn load(path: &Path) -> Result<Self, PolicyError> {
        let text = std::fs::read_to_string(path).map_err(|source| PolicyError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    pub fn parse(text: &str, path: &Path) -> Result<Self, PolicyError> {
        let m: Metadata =
            serde_json::from_str(text).map_err(|source| PolicyError::MetadataParse {
                path: path.to_path_buf(),
                source,
            })?;
        m.validate()?;
        Ok(m)
    }

    /// The observation parameters the builder needs.
    pub fn obs_spec(&self) -> ObsSpec {
        ObsSpec {
            k_agents: self.k_agents,
            k_obstacles: self.k_obstacles,
            r_sense: self.r_sense,
            cav_epsilon: self.cav_epsilon,
        }
    }

    /// Refuses metadata this build cannot feed: another format, another layout, bad numbers.
    pub fn validate(&self) -> Result<(), PolicyError> {
        if self.format != FORMAT {
            return Err(bad(
                "format",
                format!("{:?}, expected {FORMAT:?}", self.format),
            ));
        }
        if self.obs_dim != OBS_DIM {
            return Err(bad(
                "obs_dim",
                format!("{}, this build builds {OBS_DIM}", self.obs_dim),
            ));
        }
        if self.act_dim != 2 {
            return Err(bad(
                "act_dim",
                format!("{}, expected 2 (a 2-D force)", self.act_dim),
            ));
        }
        let want: Vec<(&str, usize, usize)> = LAYOUT.to_vec();
        let got: Vec<(&str, usize, usize)> = self
            .layout
            .iter()
            .map(|e| (e.name.as_str(), e.offset, e.len))
            .collect();
        if got != want {
            return Err(bad(
                "layout",
                format!("{got:?}, this build builds {want:?}"),
            ));
        }
        if self.k_agents != 4 || self.k_obstacles != 4 {
            return Err(bad(
                "k_agents/k_obstacles",
                format!(
                    "{}/{}, the layout has 4/4 slots",
                    self.k_agents, self.k_obstacles
                ),
            ));
        }
        for (field, v) in [
            ("r_sense", self.r_sense),
            ("cav_epsilon", self.cav_epsilon),
            ("obs_clip", self.obs_clip),
            ("action_clip", self.action_clip),
            ("physics.dt", self.physics.dt),
            ("physics.mass", self.physics.mass),
            ("physics.u_range", self.physics.u_range),
            ("physics.u_multiplier", self.physics.u_multiplier),
            ("physics.agent_radius", self.physics.agent_radius),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(field, format!("{v}, must be finite and > 0")));
            }
        }
        if !(self.physics.drag.is_finite() && (0.0..1.0).contains(&self.physics.drag)) {
            return Err(bad(
                "physics.drag",
                format!("{}, must be in [0, 1)", self.physics.drag),
            ));
        }
        if self.physics.substeps == 0 {
            return Err(bad("physics.substeps", "0, must be ≥ 1"));
        }
        for (field, v) in [("obs_mean", &self.obs_mean), ("obs_std", &self.obs_std)] {
            if v.len() != OBS_DIM {
                return Err(bad(
                    field,
                    format!("{} values, expected {OBS_DIM}", v.len()),
                ));
            }
            if let Some((i, x)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
                return Err(bad(
                    &format!("{field}[{i}]"),
                    format!("{x}, must be finite"),
                ));
            }
        }
        if let Some((i, x)) = self.obs_std.iter().enumerate().find(|(_, x)| **x <= 0.0) {
            return Err(bad(&format!("obs_std[{i}]"), format!("{x}, must be > 0")));
        }
        Ok(())
    }
}
