//! The ONNX actor through tract: loaded and optimised once, checked against its metadata, run
//! for one agent (a plan with the batch fixed at 1) or for many (a plan with a symbolic batch).

use crate::PolicyError;
use crate::metadata::Metadata;
use crate::observation::{OBS_DIM, normalise};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use tract_onnx::prelude::*;
use tract_onnx::tract_hir::infer::Factoid;

type Plan = Arc<TypedRunnableModel>;

/// One agent's action: the network's raw output and the force it means.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Action {
    /// The actor's deterministic mean, before clipping.
    pub raw: [f32; 2],
    /// `clip(raw, −action_clip, action_clip) · u_range · u_multiplier` (VMAS force units).
    pub force: [f64; 2],
}

/// The loaded, optimised model: cheap to clone and shareable between threads. Each UAV flies
/// its own [`Policy`] made from it.
#[derive(Clone)]
pub struct Model {
    meta: Metadata,
    path: PathBuf,
    single_plan: Plan,
    batch: Plan,
    /// The parsed model, to make plans for a concrete batch size on demand.
    source: Arc<InferenceModel>,
}

impl std::fmt::Debug for Model {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Model")
            .field("name", &self.meta.name)
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

impl Model {
    pub fn load_dir(dir: &Path) -> Result<Self, PolicyError> {
        Ok(Policy::load_dir(dir)?.model())
    }

    pub fn metadata(&self) -> &Metadata {
        &self.meta
    }

    /// An optimised plan for exactly `n` observations.
    fn plan_for(&self, n: usize) -> Result<Plan, PolicyError> {
        optimised(&self.source, n.to_dim(), self.meta.obs_dim)
            .and_then(|m| m.into_runnable())
            .map_err(|source| PolicyError::Inference { source })
    }

    /// A policy with its own inference state on this model's plans.
    pub fn instance(&self) -> Result<Policy, PolicyError> {
        Ok(Policy {
            single: self
                .single_plan
                .spawn()
                .map_err(|source| PolicyError::Inference { source })?,
            model: self.clone(),
            input: vec![0.0; OBS_DIM],
            batches: Vec::new(),
        })
    }
}

/// Concrete-batch plans kept per policy (tract optimises a fixed shape better than a symbolic one).
const BATCH_PLANS: usize = 8;

pub struct Policy {
    model: Model,
    single: TypedSimpleState,
    input: Vec<f32>,
    batches: Vec<(usize, TypedSimpleState)>,
}

impl std::fmt::Debug for Policy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Policy")
            .field("name", &self.model.meta.name)
            .field("path", &self.model.path)
            .finish_non_exhaustive()
    }
}

/// The parsed model with its input fixed at `[batch, obs_dim]`, optimised.
fn optimised(source: &InferenceModel, batch: TDim, obs_dim: usize) -> TractResult<TypedModel> {
    source
        .clone()
        .with_input_fact(0, f32::fact([batch, obs_dim.to_dim()]).into())?
        .into_optimized()
}

fn onnx_err(path: &Path) -> impl FnOnce(TractError) -> PolicyError + '_ {
    move |source| PolicyError::Onnx {
        path: path.to_path_buf(),
        source,
    }
}

impl Policy {
    /// Loads `dir/policy.onnx` with `dir/metadata.json`.
    pub fn load_dir(dir: &Path) -> Result<Self, PolicyError> {
        Self::load(&dir.join("policy.onnx"), &dir.join("metadata.json"))
    }

    /// [`Policy::load_dir`] for a command about to fly it: a failure also says how to fly
    /// without it ([`PolicyError::NotFlyable`]).
    pub fn load_for_flight(dir: &Path) -> Result<Self, PolicyError> {
        Self::load_dir(dir).map_err(|source| PolicyError::NotFlyable {
            dir: dir.to_path_buf(),
            source: Box::new(source),
        })
    }

    pub fn load(onnx: &Path, metadata: &Path) -> Result<Self, PolicyError> {
        let meta = Metadata::load(metadata)?;
        let bytes = std::fs::read(onnx).map_err(|source| PolicyError::Read {
            path: onnx.to_path_buf(),
            source,
        })?;
        Self::from_bytes(&bytes, onnx, meta)
    }

    /// Loads a model from memory; `path` names it in errors.
    pub fn from_bytes(bytes: &[u8], path: &Path, meta: Metadata) -> Result<Self, PolicyError> {
        let mismatch = |what: String| PolicyError::ShapeMismatch {
            path: path.to_path_buf(),
            what,
        };
        let model = tract_onnx::onnx()
            .model_for_read(&mut std::io::Cursor::new(bytes))
            .map_err(onnx_err(path))?;
        let inputs = model.input_outlets().map_err(onnx_err(path))?.len();
        let outputs = model.output_outlets().map_err(onnx_err(path))?.len();
        if inputs != 1 || outputs != 1 {
            return Err(mismatch(format!(
                "the model has {inputs} inputs and {outputs} outputs, the metadata describes 1 and 1"
            )));
        }
        let in_name = model
            .node(model.input_outlets().map_err(onnx_err(path))?[0].node)
            .name
            .clone();
        if in_name != meta.input_name {
            return Err(mismatch(format!(
                "the model's input is named {in_name:?}, the metadata says {:?}",
                meta.input_name
            )));
        }
        // The declared input shape: [batch, obs_dim].
        let declared = model.input_fact(0).map_err(onnx_err(path))?.clone();
        let dims: Vec<String> = declared.shape.dims().map(|d| format!("{d:?}")).collect();
        let last = declared
            .shape
            .dims()
            .last()
            .and_then(|d| d.concretize())
            .and_then(|d| d.as_i64())
            .and_then(|d| usize::try_from(d).ok());
        if declared.shape.rank().concretize() != Some(2) || last != Some(meta.obs_dim) {
            return Err(mismatch(format!(
                "the model's input {in_name:?} has shape [{}], the metadata says [batch, {}]",
                dims.join(", "),
                meta.obs_dim
            )));
        }
        let typed = |batch: TDim| optimised(&model, batch, meta.obs_dim).map_err(onnx_err(path));
        let one = typed(1.to_dim())?;
        let out = one.output_fact(0).map_err(onnx_err(path))?;
        let out_shape: Vec<String> = out.shape.iter().map(|d| d.to_string()).collect();
        if out.shape.as_concrete() != Some(&[1, meta.act_dim][..]) {
            return Err(mismatch(format!(
                "the model's output has shape [{}] for one observation, the metadata says [1, {}]",
                out_shape.join(", "),
                meta.act_dim
            )));
        }
        let n = model.sym("N");
        let many = typed(n.to_dim())?;
        let single_plan = one.into_runnable().map_err(onnx_err(path))?;
        let single = single_plan.spawn().map_err(onnx_err(path))?;
        let batch = many.into_runnable().map_err(onnx_err(path))?;
        Ok(Self {
            model: Model {
                meta,
                path: path.to_path_buf(),
                single_plan,
                batch,
                source: Arc::new(model),
            },
            single,
            input: vec![0.0; OBS_DIM],
            batches: Vec::new(),
        })
    }

    /// The shareable model behind this policy.
    pub fn model(&self) -> Model {
        self.model.clone()
    }

    /// Another handle on the same optimised plans, with its own state (one per UAV).
    pub fn try_clone(&self) -> Result<Self, PolicyError> {
        self.model.instance()
    }

    pub fn path(&self) -> &Path {
        &self.model.path
    }

    pub fn metadata(&self) -> &Metadata {
        &self.model.meta
    }

    /// The network on one normalised observation.
    pub fn infer_normalised(&mut self, x: &[f32]) -> Result<[f32; 2], PolicyError> {
        let want = self.model.meta.obs_dim;
        if x.len() != want {
            return Err(PolicyError::ObservationLength { got: x.len(), want });
        }
        let t = Tensor::from_shape(&[1, want], x)
            .map_err(|source| PolicyError::Inference { source })?;
        let out = self
            .single
            .run(tvec!(t.into()))
            .map_err(|source| PolicyError::Inference { source })?;
        let view = out[0]
            .to_plain_array_view::<f32>()
            .map_err(|source| PolicyError::Inference { source })?;
        let v: Vec<f32> = view.iter().copied().collect();
        match v.as_slice() {
            [a, b] if a.is_finite() && b.is_finite() => Ok([*a, *b]),
            _ => Err(PolicyError::NonFinite(v)),
        }
    }

    /// The network on `n` normalised observations, row after row; returns `n × 2` values.
    pub fn infer_batch(&mut self, x: &[f32]) -> Result<Vec<f32>, PolicyError> {
        let dim = self.model.meta.obs_dim;
        if x.is_empty() || !x.len().is_multiple_of(dim) {
            return Err(PolicyError::ObservationLength {
                got: x.len(),
                want: dim,
            });
        }
        let n = x.len() / dim;
        let err = |source| PolicyError::Inference { source };
        let t = Tensor::from_shape(&[n, dim], x).map_err(err)?;
        if !self.batches.iter().any(|(m, _)| *m == n) && self.batches.len() < BATCH_PLANS {
            let state = self.model.plan_for(n)?.spawn().map_err(err)?;
            self.batches.push((n, state));
        }
        let out = match self.batches.iter_mut().find(|(m, _)| *m == n) {
            Some((_, state)) => state.run(tvec!(t.into())).map_err(err)?,
            None => self.model.batch.run(tvec!(t.into())).map_err(err)?,
        };
        let view = out[0]
            .to_plain_array_view::<f32>()
            .map_err(|source| PolicyError::Inference { source })?;
        let v: Vec<f32> = view.iter().copied().collect();
        if v.len() != n * self.model.meta.act_dim || v.iter().any(|a| !a.is_finite()) {
            return Err(PolicyError::NonFinite(v));
        }
        Ok(v)
    }

    /// Normalises a raw observation into the network's input.
    pub fn normalise(&self, obs: &[f64], out: &mut [f32]) {
        normalise(
            obs,
            &self.model.meta.obs_mean,
            &self.model.meta.obs_std,
            self.model.meta.obs_clip,
            out,
        );
    }

    /// The force for a network output.
    pub fn force(&self, raw: [f32; 2]) -> [f64; 2] {
        let c = self.model.meta.action_clip;
        let k = self.model.meta.physics.u_range * self.model.meta.physics.u_multiplier;
        raw.map(|a| f64::from(a).clamp(-c, c) * k)
    }

    /// A raw observation in, an action out.
    pub fn act(&mut self, obs: &[f64]) -> Result<Action, PolicyError> {
        if obs.len() != self.model.meta.obs_dim {
            return Err(PolicyError::ObservationLength {
                got: obs.len(),
                want: self.model.meta.obs_dim,
            });
        }
        // tract's kernels can turn a NaN input into a finite output (min/max clamps inside its
        // activations), so a bad observation is refused before it reaches the network.
        if let Some(k) = obs.iter().position(|v| !v.is_finite()) {
            return Err(PolicyError::NonFiniteObservation {
                index: k,
                value: obs[k],
            });
        }
        let mut input = std::mem::take(&mut self.input);
        normalise(
            obs,
            &self.model.meta.obs_mean,
            &self.model.meta.obs_std,
            self.model.meta.obs_clip,
            &mut input,
        );
        let raw = self.infer_normalised(&input);
        self.input = input;
        let raw = raw?;
        Ok(Action {
            raw,
            force: self.force(raw),
        })
    }
}
