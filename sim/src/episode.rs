//! The paper's evaluation world: the training scenario's 2-D physics (VMAS 1.5.2 point masses,
//! ported in [`laei_policy::dynamics`]), one scenario, one [`Method`] commanding every UAV, and
//! the four Table 2 metrics measured on ground truth.
//!
//! Every method commands a **velocity setpoint** per UAV per step (`dt` = 0.1 s), as the bridge
//! sends PX4. The vehicles' speed limit is the scenario's `[guidance] v_max` for every method
//! (as PX4's `MPC_XY_VEL_MAX` caps any setpoint; a non-finite one becomes a hover), and the
//! world turns the setpoint into the force that reaches it after one step, clamped to the
//! action range (`u = (v_cmd − v·(1 − drag))·m/dt`, `|u_x|, |u_y| ≤ u_range`), so every method
//! flies the same actuator the policy was trained with. A policy's own action maps back to
//! exactly its force.
//!
//! Metrics (BRIEF.md "Metrics"):
//! * **collisions**: contact onsets, centre distance below the sum of radii, counted once per
//!   onset per pair, UAV–UAV (a failed UAV included) and UAV–obstacle;
//! * **completion**: steps until every operational UAV is within `goal_radius` of the goal its
//!   method assigns it at that step; a run that never gets there counts `max_steps`
//!   (`completed = false`);
//! * **coverage**: area (units²) of the union of the sensing discs (radius `sensing_r`) swept
//!   along every trajectory until completion, rasterised at 5 mm;
//! * **efficiency**: coverage / completion steps.

use crate::SimError;
use crate::coverage_raster::SweptArea;
use crate::methods::{Method, View};
pub use crate::scenario::Scenario;
use laei_mothership::supervisor::SupervisorEvent;
use laei_policy::dynamics::World;
use laei_policy::metadata::Physics;
use laei_policy::observation::{Body, Disc};
use laei_transforms::{VmasPos, VmasVel};
use serde::Serialize;

/// Knobs of one episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeOptions {
    /// Give up after this many steps (the run then counts this many).
    pub max_steps: u32,
    /// Radius of the sensing disc the coverage metric sweeps (units).
    pub sensing_r: f64,
    /// UAV `index` (fleet order) fails at `step`: it stops where it is and says nothing more.
    pub failure: Option<(usize, u32)>,
}

impl Default for EpisodeOptions {
    fn default() -> Self {
        Self {
            max_steps: 400,
            sensing_r: 0.1,
            failure: None,
        }
    }
}

/// One UAV's record.
#[derive(Debug, Clone, Serialize)]
pub struct Track {
    pub id: u32,
    /// Position at step 0, 1, … (the last is where the episode ended).
    pub positions: Vec<[f64; 2]>,
    pub goal: [f64; 2],
    pub failed_at: Option<u32>,
    pub path_length: f64,
}

/// What one method did on one scenario.
#[derive(Debug, Clone, Serialize)]
pub struct Episode {
    pub method: String,
    pub scenario: String,
    pub seed: Option<u64>,
    pub completed: bool,
    /// Steps until completion, `max_steps` if it never completed.
    pub steps: u32,
    pub collisions_uav: u32,
    pub collisions_obstacle: u32,
    pub coverage: f64,
    pub efficiency: f64,
    pub min_separation: f64,
    pub min_obstacle_clearance: f64,
    pub mean_path_length: f64,
    /// Goal changes the method made (supervisor reassignments and recoveries for LAEI).
    pub goal_changes: u32,
    pub notes: Vec<String>,
    /// The supervisor's events with their times (s), for methods that fly with one.
    pub supervisor_events: Vec<(f64, SupervisorEvent)>,
    /// Round trips to the remote policy (`laei eval --remote-policy`).
    pub remote: Option<crate::methods::remote::RemoteStats>,
    pub tracks: Vec<Track>,
}

impl Episode {
    pub fn collisions(&self) -> u32 {
        self.collisions_uav + self.collisions_obstacle
    }
}

/// Tracks contact onsets between pairs.
#[derive(Debug)]
struct Contacts {
    n: usize,
    m: usize,
    touching: Vec<bool>,
}

impl Contacts {
    fn new(n: usize, m: usize) -> Self {
        Self {
            n,
            m,
            touching: vec![false; n * n + n * m],
        }
    }
    /// Counts the onsets this step: (uav–uav, uav–obstacle).
    fn update(&mut self, bodies: &[Body], obstacles: &[Disc], r: f64) -> (u32, u32) {
        let (mut uu, mut uo) = (0, 0);
        for i in 0..self.n {
            for j in i + 1..self.n {
                let now = bodies[i].pos.distance(bodies[j].pos) < 2.0 * r;
                let k = i * self.n + j;
                if now && !self.touching[k] {
                    uu += 1;
                }
                self.touching[k] = now;
            }
            for (o, d) in obstacles.iter().enumerate() {
                let now = bodies[i].pos.distance(d.center) < r + d.radius;
                let k = self.n * self.n + i * self.m + o;
                if now && !self.touching[k] {
                    uo += 1;
                }
                self.touching[k] = now;
            }
        }
        (uu, uo)
    }
}

/// The force that brings `vel` to `cmd` in one step, within the action range.
pub fn force_for(p: &Physics, vel: VmasVel, cmd: VmasVel) -> [f64; 2] {
    let keep = vel * (1.0 - p.drag);
    let k = p.mass / (p.dt * p.u_multiplier.max(1e-12));
    let f = |c: f64, v: f64| {
        let u = (c - v) * k;
        if u.is_finite() {
            u.clamp(-p.u_range, p.u_range)
        } else {
            0.0
        }
    };
    [f(cmd.x, keep.x), f(cmd.y, keep.y)]
}

/// Flies `scn` with `method` and measures it.
pub fn run(
    scn: &Scenario,
    method: &mut dyn Method,
    opts: &EpisodeOptions,
) -> Result<Episode, SimError> {
    let starts = scn.starts();
    let n = starts.len();
    let obstacles = scn.obstacles();
    let r = scn.uav_radius();
    let mut world = World::new(
        scn.physics,
        starts
            .iter()
            .map(|p| Body {
                pos: *p,
                vel: VmasVel::ZERO,
            })
            .collect(),
        obstacles.clone(),
    );
    method.reset(scn)?;
    let mut alive = vec![true; n];
    let mut failed_at = vec![None; n];
    let mut contacts = Contacts::new(n, obstacles.len());
    let mut positions: Vec<Vec<[f64; 2]>> = starts.iter().map(|p| vec![[p.x, p.y]]).collect();
    let mut swept = SweptArea::new(scn.bounds(), opts.sensing_r);
    for p in &starts {
        swept.stamp(*p);
    }
    let (mut c_uu, mut c_uo) = (0, 0);
    let mut min_sep = f64::INFINITY;
    let mut min_clear = f64::INFINITY;
    let mut path = vec![0.0; n];
    let mut cmds = vec![VmasVel::ZERO; n];
    let mut forces = vec![[0.0; 2]; n];
    let mut completed_at = None;
    let mut goal_changes = 0;
    let mut last_goals = method.goals();
    let v_limit = scn.eta().v_max;
    for step in 0..opts.max_steps {
        if let Some((i, at)) = opts.failure
            && at == step
            && i < n
        {
            alive[i] = false;
            failed_at[i] = Some(step);
        }
        let view = View {
            step,
            t: f64::from(step) * scn.dt(),
            bodies: &world.agents,
            alive: &alive,
            obstacles: &obstacles,
        };
        cmds.fill(VmasVel::ZERO);
        method.command(&view, &mut cmds)?;
        for i in 0..n {
            forces[i] = if alive[i] {
                let cmd = if cmds[i].is_finite() {
                    cmds[i].clamp_norm(v_limit)
                } else {
                    VmasVel::ZERO
                };
                force_for(&scn.physics, world.agents[i].vel, cmd)
            } else {
                [0.0, 0.0]
            };
        }
        let frozen: Vec<(usize, VmasPos)> = (0..n)
            .filter(|i| !alive[*i])
            .map(|i| (i, world.agents[i].pos))
            .collect();
        let before: Vec<VmasPos> = world.agents.iter().map(|b| b.pos).collect();
        world.step(&forces);
        // A failed UAV hovers where it failed (a disc the others must avoid), as in training.
        for (i, p) in frozen {
            world.agents[i].pos = p;
            world.agents[i].vel = VmasVel::ZERO;
        }
        let (uu, uo) = contacts.update(&world.agents, &obstacles, r);
        c_uu += uu;
        c_uo += uo;
        for i in 0..n {
            let p = world.agents[i].pos;
            if !p.is_finite() {
                return Err(SimError::Diverged {
                    method: method.name().to_string(),
                    step,
                });
            }
            path[i] += before[i].distance(p);
            swept.sweep(before[i], p);
            positions[i].push([p.x, p.y]);
            for j in i + 1..n {
                min_sep = min_sep.min(p.distance(world.agents[j].pos));
            }
            for o in &obstacles {
                min_clear = min_clear.min(p.distance(o.center) - o.radius);
            }
        }
        let goals = method.goals();
        goal_changes += goals
            .iter()
            .zip(&last_goals)
            .filter(|(a, b)| a.distance(**b) > 1e-9)
            .count() as u32;
        last_goals = goals;
        let done = (0..n).all(|i| {
            !alive[i]
                || last_goals
                    .get(i)
                    .is_some_and(|g| world.agents[i].pos.distance(*g) < scn.goal_radius())
        });
        if done {
            completed_at = Some(step + 1);
            break;
        }
    }
    let steps = completed_at.unwrap_or(opts.max_steps);
    let coverage = swept.area();
    let tracks = (0..n)
        .map(|i| Track {
            id: scn.fleet.uavs[i].id,
            positions: std::mem::take(&mut positions[i]),
            goal: last_goals.get(i).map_or([f64::NAN; 2], |g| [g.x, g.y]),
            failed_at: failed_at[i],
            path_length: path[i],
        })
        .collect();
    Ok(Episode {
        method: method.name().to_string(),
        scenario: scn.name.clone(),
        seed: scn.seed,
        completed: completed_at.is_some(),
        steps,
        collisions_uav: c_uu,
        collisions_obstacle: c_uo,
        coverage,
        efficiency: coverage / f64::from(steps.max(1)),
        min_separation: min_sep,
        min_obstacle_clearance: min_clear,
        mean_path_length: path.iter().sum::<f64>() / n.max(1) as f64,
        goal_changes,
        notes: method.notes(),
        supervisor_events: method.supervisor_events(),
        remote: method.remote_stats(),
        tracks,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_contact_counts_once_per_onset() {
        let obstacles = [Disc {
            center: VmasPos::new(5.0, 0.0),
            radius: 0.1,
        }];
        let mut c = Contacts::new(2, 1);
        let at = |x: f64| {
            [
                Body {
                    pos: VmasPos::new(0.0, 0.0),
                    vel: VmasVel::ZERO,
                },
                Body {
                    pos: VmasPos::new(x, 0.0),
                    vel: VmasVel::ZERO,
                },
            ]
        };
        let counts: Vec<(u32, u32)> = [0.2, 0.09, 0.05, 0.09, 0.2, 0.08, 4.88, 4.95, 5.2]
            .iter()
            .map(|x| c.update(&at(*x), &obstacles, 0.05))
            .collect();
        assert_eq!(
            counts,
            [
                (0, 0),
                (1, 0),
                (0, 0),
                (0, 0),
                (0, 0),
                (1, 0),
                (0, 1),
                (0, 0),
                (0, 0)
            ]
        );
    }

    #[test]
    fn the_force_reaches_the_setpoint_when_it_can() {
        let p = Physics::default();
        let v = VmasVel::new(0.2, -0.1);
        let cmd = VmasVel::new(0.25, 0.0);
        let f = force_for(&p, v, cmd);
        let reached = laei_policy::dynamics::velocity_after_step(&p, v, f);
        assert!((reached.x - cmd.x).abs() < 1e-12 && (reached.y - cmd.y).abs() < 1e-12);
        // Beyond the action range: clamped.
        assert_eq!(
            force_for(&p, VmasVel::ZERO, VmasVel::new(10.0, -10.0)),
            [1.0, -1.0]
        );
        assert_eq!(
            force_for(&p, VmasVel::ZERO, VmasVel::new(f64::NAN, 0.0))[0],
            0.0
        );
    }
}
