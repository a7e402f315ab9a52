//! The learned onboard policy, as `docs/policy-interface.md` defines it.
//!
//! * [`metadata`]: the model's metadata file (observation layout, normalisation, action scaling,
//!   the training scenario's physics), checked before anything runs.
//! * [`observation`]: builds the 50-float observation from positions, neighbours, obstacles and
//!   η, exactly as the training scenario does. The bridge and the simulator share it.
//! * [`model`]: the ONNX actor through tract, optimised once, single and batch inference; a
//!   non-finite output is an error, never an action.
//! * [`dynamics`]: the training scenario's VMAS physics in Rust, for in-process evaluation and for
//!   turning a force into a velocity setpoint on the vehicle.

pub mod dynamics;
pub mod metadata;
pub mod model;
pub mod observation;
pub mod serve;

pub use metadata::Metadata;
pub use model::{Action, Model, Policy};
pub use observation::{Body, Disc, ObservationBuilder};

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    #[error("cannot read {path}")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path} is not valid model metadata")]
    MetadataParse {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    #[error("model metadata field `{field}` is invalid: {reason}")]
    MetadataInvalid { field: String, reason: String },
    #[error("cannot load the ONNX model {path}")]
    Onnx {
        path: PathBuf,
        #[source]
        source: tract_onnx::prelude::TractError,
    },
    #[error("the model {path} does not match its metadata: {what}")]
    ShapeMismatch { path: PathBuf, what: String },
    #[error("inference failed")]
    Inference {
        #[source]
        source: tract_onnx::prelude::TractError,
    },
    #[error("observation[{index}] is {value}: not fed to the policy")]
    NonFiniteObservation { index: usize, value: f64 },
    #[error("the policy produced a non-finite action {0:?}")]
    NonFinite(Vec<f32>),
    #[error("observation has {got} values, the model takes {want}")]
    ObservationLength { got: usize, want: usize },
    /// [`Policy::load_for_flight`]: the model a command was to fly does not load; says what to
    /// do instead, the reason is the source.
    #[error(
        "cannot load the policy from {} (train one with training/train.sh, or fly the \
         deterministic controller with --controller fallback)",
        dir.display()
    )]
    NotFlyable {
        dir: PathBuf,
        #[source]
        source: Box<PolicyError>,
    },
}
