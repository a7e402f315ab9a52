//! The learned methods, flown as the bridge flies them: per UAV the bridge's
//! [`laei_bridge::learned::Learned`] (the training scenario's observation, the ONNX policy through
//! tract, one dynamics step from the measured velocity to a velocity setpoint).
//!
//! * **PPO** (`models/ppo`, trained with fixed η): the fleet's goals and `[guidance]` η, no
//!   supervisor, no safety filter: the policy alone, as the paper's unsupervised baseline.
//! * **LAEI** (`models/laei`, η-conditioned): the supervisor core in the loop
//!   ([`super::supervised`]: reassignment, η rules, failure detection and recovery, over the swarm
//!   link's messages), then the bridge's own step after the policy
//!   ([`laei_bridge::pipeline::learned_setpoint`]: the terminal approach and the tracking safety
//!   filter). The pipeline is told about the vehicle it flies: on the bridge PX4 as `[control]`
//!   describes it (velocity-loop lag, braking); here the evaluation world's point mass, which
//!   reaches a setpoint in one step ([`Plant::point_mass`] from the scenario's physics). So the
//!   filter keeps the reserves of the plant it commands, and no reserve for a lag this world
//!   does not have. A stalled policy is taken over by the navigator until it is out, as on the
//!   bridge ([`laei_bridge::escape`], which plans round every slow neighbour).

use super::remote::{RemotePolicy, RemoteStats};
use super::supervised::SupervisedLoop;
use super::{Method, View};
use crate::SimError;
use crate::scenario::Scenario;
use laei_bridge::controller::{ControlParams, Gains};
use laei_bridge::escape::{self, Pilot, StallEscape};
use laei_bridge::learned::Learned as Onboard;
use laei_bridge::navigator::{Navigator, NeighborInfo};
use laei_bridge::pipeline::{self, Plant, StepLimits};
use laei_config::Guidance;
use laei_policy::observation::Body;
use laei_policy::{Model, dynamics};
use laei_transforms::{VmasPos, VmasVel};
use std::time::Duration;

#[derive(Debug)]
pub struct Learned {
    name: &'static str,
    model: Model,
    supervised: bool,
    onboard: Vec<Onboard>,
    /// LAEI's per-UAV stall escape and the navigator that flies it.
    escape: Vec<(StallEscape, Navigator)>,
    escape_steps: u64,
    goal_radius: f64,
    uav_radius: f64,
    bounds: [f64; 4],
    goals: Vec<VmasPos>,
    eta: Guidance,
    /// LAEI's step limits under the scenario's η (each step puts the η in force on them).
    limits: Option<StepLimits>,
    sup: Option<SupervisedLoop>,
    failures: u64,
    notes: Vec<String>,
    remote_addr: Option<std::net::SocketAddr>,
    remote: Option<RemotePolicy>,
}

impl Learned {
    /// The unsupervised baseline.
    pub fn ppo(model: Model) -> Self {
        Self::with("PPO", model, false)
    }

    /// The whole LAEI stack.
    pub fn laei(model: Model) -> Self {
        Self::with("LAEI", model, true)
    }

    fn with(name: &'static str, model: Model, supervised: bool) -> Self {
        Self {
            name,
            model,
            supervised,
            onboard: Vec::new(),
            escape: Vec::new(),
            escape_steps: 0,
            goal_radius: 0.0,
            uav_radius: 0.0,
            bounds: [0.0; 4],
            goals: Vec::new(),
            eta: Guidance::default(),
            limits: None,
            sup: None,
            failures: 0,
            notes: Vec::new(),
            remote_addr: None,
            remote: None,
        }
    }

    /// Every inference also goes to the `laei policy-serve` at `addr`, whose action is flown
    /// (the edge device in the loop); local inference checks it.
    pub fn with_remote(mut self, addr: std::net::SocketAddr) -> Self {
        self.remote_addr = Some(addr);
        self
    }
}

impl Method for Learned {
    fn name(&self) -> &str {
        self.name
    }

    fn reset(&mut self, scn: &Scenario) -> Result<(), SimError> {
        let n = scn.fleet.uavs.len();
        self.onboard.clear();
        for _ in 0..n {
            self.onboard.push(Onboard::new(self.model.instance()?));
        }
        self.escape = (0..n)
            .map(|_| (StallEscape::new(), Navigator::new(Gains::default())))
            .collect();
        self.escape_steps = 0;
        self.goal_radius = scn.goal_radius();
        self.uav_radius = scn.uav_radius();
        self.bounds = scn.bounds();
        self.goals = scn.goals();
        self.eta = scn.eta();
        self.failures = 0;
        self.notes.clear();
        self.sup = self.supervised.then(|| SupervisedLoop::new(&scn.fleet));
        self.remote = match self.remote_addr {
            Some(a) => Some(RemotePolicy::connect(a)?),
            None => None,
        };
        self.limits = self.supervised.then(|| {
            let plant = Plant::point_mass(&scn.physics);
            StepLimits::for_plant(&plant, scn.bounds(), scn.uav_radius(), &self.eta)
        });
        Ok(())
    }

    fn command(&mut self, view: &View<'_>, out: &mut [VmasVel]) -> Result<(), SimError> {
        if let Some(sup) = self.sup.as_mut() {
            sup.step(Duration::from_secs_f64(view.t), view.bodies, view.alive);
            for i in 0..self.goals.len() {
                if let Some(g) = sup.goal(i) {
                    self.goals[i] = g;
                }
            }
        }
        let obstacles = view.obstacles;
        for (i, onboard) in self.onboard.iter_mut().enumerate() {
            if !view.alive.get(i).copied().unwrap_or(false) {
                continue;
            }
            let Some(me) = view.bodies.get(i).copied() else {
                continue;
            };
            let others: Vec<Body> = view
                .bodies
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .map(|(j, b)| Body {
                    pos: b.pos,
                    vel: if view.alive.get(j).copied().unwrap_or(false) {
                        b.vel
                    } else {
                        VmasVel::ZERO
                    },
                })
                .collect();
            let eta = self.sup.as_ref().and_then(|s| s.eta(i)).unwrap_or(self.eta);
            let goal = self.goals[i];
            // LAEI's stall escape, as the bridge's (laei_bridge::escape): the navigator flies a
            // stalled UAV out, through the same filter.
            if let (Some(lim), Some((escape, nav))) = (self.limits, self.escape.get_mut(i))
                && escape.step(view.t, me.pos, goal, self.goal_radius).0 == Pilot::Navigator
            {
                self.escape_steps += 1;
                let params = ControlParams {
                    v_max: eta.v_max,
                    alpha_safe: eta.alpha_safe,
                    alpha_avoid: eta.alpha_avoid,
                    uav_radius: self.uav_radius,
                    goal_radius: self.goal_radius,
                };
                // The others as the bridge's escape sees them (escape::escape_neighbors: every
                // slow one, a lost one at its last position included, is planned round).
                let seen: Vec<NeighborInfo> = others
                    .iter()
                    .map(|b| NeighborInfo {
                        pos: b.pos,
                        vel: b.vel,
                        stationary: false,
                    })
                    .collect();
                let seen = escape::escape_neighbors(&seen, eta.v_max);
                let cmd = nav.command(
                    view.t,
                    me.pos,
                    me.vel,
                    goal,
                    &seen,
                    obstacles,
                    &params,
                    self.bounds,
                );
                let lim = lim.with_eta(&eta);
                let (v, _) =
                    pipeline::filtered_setpoint(cmd, me.pos, me.vel, &others, obstacles, &lim);
                if let Some(o) = out.get_mut(i) {
                    *o = v;
                }
                continue;
            }
            let cmd =
                match onboard.command(me.pos, me.vel, goal, &others, obstacles, eta.to_array()) {
                    Ok(v) => match (self.remote.as_mut(), onboard.last_action()) {
                        (Some(r), Some(local)) => {
                            let force = r.act(onboard.observation(), local.raw)?;
                            dynamics::velocity_after_step(
                                &onboard.policy().metadata().physics,
                                me.vel,
                                force,
                            )
                        }
                        _ => v,
                    },
                    Err(e) => {
                        // As the bridge: never a setpoint from a bad output; hold this step.
                        self.failures += 1;
                        if self.notes.len() < 3 {
                            self.notes.push(format!("policy failed: {e}"));
                        }
                        VmasVel::ZERO
                    }
                };
            // LAEI's onboard layer after the policy is the bridge's own (laei_bridge::pipeline:
            // terminal approach, tracking safety filter, limits from this world's plant and the η
            // in force); PPO is the policy alone.
            let cmd = match self.limits {
                Some(lim) => {
                    pipeline::learned_setpoint(
                        cmd,
                        me.pos,
                        me.vel,
                        goal,
                        &others,
                        obstacles,
                        &lim.with_eta(&eta),
                    )
                    .0
                }
                None => cmd,
            };
            if let Some(o) = out.get_mut(i) {
                *o = cmd;
            }
        }
        Ok(())
    }

    fn goals(&self) -> Vec<VmasPos> {
        self.goals.clone()
    }

    fn notes(&self) -> Vec<String> {
        let mut notes = self.notes.clone();
        if self.escape_steps > 0 {
            let escapes: u64 = self.escape.iter().map(|(e, _)| e.escapes()).sum();
            notes.push(format!(
                "stall escape: {escapes} escapes, {} UAV-steps flown by the navigator",
                self.escape_steps
            ));
        }
        notes
    }

    fn remote_stats(&self) -> Option<RemoteStats> {
        self.remote.as_ref().map(|r| r.stats().clone())
    }

    fn supervisor_events(&self) -> Vec<(f64, laei_mothership::supervisor::SupervisorEvent)> {
        self.sup
            .as_ref()
            .map_or_else(Vec::new, |s| s.events.clone())
    }
}
