//! The observation `o_i = [s_task, s_abs, φ_neighbor, η_i]` of `docs/policy-interface.md`,
//! value for value what the training scenario computes.

use laei_transforms::{VmasPos, VmasVel};

/// Floats per observation.
pub const OBS_DIM: usize = 50;
pub const K_AGENTS: usize = 4;
pub const K_OBSTACLES: usize = 4;
const AGENT_SLOT: usize = 5;
const OBSTACLE_SLOT: usize = 4;

/// `(name, offset, len)` of each part, as the metadata must declare it.
pub const LAYOUT: [(&str, usize, usize); 7] = [
    ("goal_rel", 0, 2),
    ("pos", 2, 2),
    ("vel", 4, 2),
    ("agents", 6, K_AGENTS * AGENT_SLOT),
    ("obstacles", 26, K_OBSTACLES * OBSTACLE_SLOT),
    ("cav", 42, 2),
    ("eta", 44, 6),
];

/// Offsets into the observation, for readers of it.
pub mod offset {
    pub const GOAL_REL: usize = 0;
    pub const POS: usize = 2;
    pub const VEL: usize = 4;
    pub const AGENTS: usize = 6;
    pub const OBSTACLES: usize = 26;
    pub const CAV: usize = 42;
    pub const ETA: usize = 44;
}

/// A moving disc: the UAV itself or another one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    pub pos: VmasPos,
    pub vel: VmasVel,
}

/// A static circular obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Disc {
    pub center: VmasPos,
    pub radius: f64,
}

/// The observation's parameters (from the model metadata).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObsSpec {
    pub k_agents: usize,
    pub k_obstacles: usize,
    pub r_sense: f64,
    pub cav_epsilon: f64,
}

impl Default for ObsSpec {
    fn default() -> Self {
        Self {
            k_agents: K_AGENTS,
            k_obstacles: K_OBSTACLES,
            r_sense: 1.0,
            cav_epsilon: 1e-3,
        }
    }
}

/// `R_ij` of the paper: how fast `j` closes on `i`, over distance cubed, pointing from `j` to `i`.
pub fn cav_term(me: Body, other: Body, epsilon: f64) -> VmasVel {
    let d = me.pos.to(other.pos); // p_j − p_i
    let dist = d.norm();
    if dist <= 0.0 {
        return VmasVel::ZERO;
    }
    let closing = (-(other.vel - me.vel).dot(d)).max(0.0);
    d * (-(closing / (dist.powi(3) + epsilon)) / dist)
}

/// Builds observations without allocating after the first few calls.
#[derive(Debug, Clone, Default)]
pub struct ObservationBuilder {
    spec: ObsSpec,
    order: Vec<(f64, usize)>,
}

impl ObservationBuilder {
    pub fn new(spec: ObsSpec) -> Self {
        Self {
            spec,
            order: Vec::new(),
        }
    }

    pub fn spec(&self) -> &ObsSpec {
        &self.spec
    }

    /// Writes UAV `me`'s observation into `out` (length [`OBS_DIM`]). `others` are the other
    /// UAVs (failed ones with zero velocity), `obstacles` the static discs, `eta` the guidance.
    pub fn build(
        &mut self,
        me: Body,
        goal: VmasPos,
        others: &[Body],
        obstacles: &[Disc],
        eta: [f64; 6],
        out: &mut [f64; OBS_DIM],
    ) {
        out.fill(0.0);
        let rel_goal = me.pos.to(goal);
        out[offset::GOAL_REL] = rel_goal.x;
        out[offset::GOAL_REL + 1] = rel_goal.y;
        out[offset::POS] = me.pos.x;
        out[offset::POS + 1] = me.pos.y;
        out[offset::VEL] = me.vel.x;
        out[offset::VEL + 1] = me.vel.y;

        let k_agents = self.spec.k_agents.min(K_AGENTS);
        self.order.clear();
        self.order.extend(
            others
                .iter()
                .enumerate()
                .map(|(j, o)| (me.pos.distance(o.pos), j))
                .filter(|(d, _)| *d <= self.spec.r_sense),
        );
        sort_nearest(&mut self.order);
        let mut cav = VmasVel::ZERO;
        for (slot, &(_, j)) in self.order.iter().take(k_agents).enumerate() {
            let o = others[j];
            let base = offset::AGENTS + slot * AGENT_SLOT;
            let rp = me.pos.to(o.pos);
            let rv = o.vel - me.vel;
            out[base..base + AGENT_SLOT].copy_from_slice(&[rp.x, rp.y, rv.x, rv.y, 1.0]);
            cav = cav + cav_term(me, o, self.spec.cav_epsilon);
        }

        let k_obstacles = self.spec.k_obstacles.min(K_OBSTACLES);
        self.order.clear();
        self.order.extend(
            obstacles
                .iter()
                .enumerate()
                .map(|(k, o)| (me.pos.distance(o.center) - o.radius, k))
                .filter(|(d, _)| *d <= self.spec.r_sense),
        );
        sort_nearest(&mut self.order);
        for (slot, &(_, k)) in self.order.iter().take(k_obstacles).enumerate() {
            let o = obstacles[k];
            let base = offset::OBSTACLES + slot * OBSTACLE_SLOT;
            let rc = me.pos.to(o.center);
            out[base..base + OBSTACLE_SLOT].copy_from_slice(&[rc.x, rc.y, o.radius, 1.0]);
        }
        out[offset::CAV] = cav.x;
        out[offset::CAV + 1] = cav.y;
        out[offset::ETA..offset::ETA + 6].copy_from_slice(&eta);
    }
}

/// Nearest first, ties by index (a stable order the training scenario shares).
fn sort_nearest(v: &mut [(f64, usize)]) {
    v.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
}

/// `clip((o − mean)/std, −clip, clip)` as the network's float32 input.
pub fn normalise(obs: &[f64], mean: &[f64], std: &[f64], clip: f64, out: &mut [f32]) {
    for (((o, x), m), s) in out.iter_mut().zip(obs).zip(mean).zip(std) {
        // A NaN stays NaN (clamp keeps it) so the model's output check catches it.
        *o = ((x - m) / s).clamp(-clip, clip) as f32;
    }
}
