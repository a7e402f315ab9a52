//! The learned methods, flown as the bridge flies them: per UAV the bridge's
//! [`laei_bridge::learned::Learned`] (the training scenario's observation, the ONNX policy through
//! tract, one dynamics step from the measured velocity to a velocity setpoint).
//!
//! * **PPO** (`models/ppo`, trained with fixed η): the fleet's goals and `[guidance]` η, no
//!   supervisor, no safety filter: the policy alone, as the paper's unsupervised baseline.
//! * **LAEI** (`models/laei`, η-conditioned): the supervisor core in the loop
//!   ([`super::supervised`]: reassignment, η rules, failure detection and recovery, over the swarm
//!   link's messages), the bridge's terminal approach (`laei_bridge::terminal`: the last 0.3
//!   units flown directly when the way is clear) and its safety filter after the policy, with
//!   the limits the bridge derives from `[control]`.

use super::remote::{RemotePolicy, RemoteStats};
use super::supervised::SupervisedLoop;
use super::{Method, View};
use crate::SimError;
use crate::episode::Scenario;
use laei_bridge::learned::Learned as Onboard;
use laei_bridge::safety::{self, SafetyLimits};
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
    goals: Vec<VmasPos>,
    eta: Guidance,
    limits: Option<SafetyLimits>,
    sup: Option<SupervisedLoop>,
    failures: u64,
    notes: Vec<String>,
    remote_addr: Option<std::net::SocketAddr>,
    remote: Option<RemotePolicy>,
    dt: f64,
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
            goals: Vec::new(),
            eta: Guidance::default(),
            limits: None,
            sup: None,
            failures: 0,
            notes: Vec::new(),
            remote_addr: None,
            remote: None,
            dt: 0.1,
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
        self.goals = scn.goals();
        self.eta = scn.eta();
        self.dt = scn.dt();
        self.failures = 0;
        self.notes.clear();
        self.sup = self.supervised.then(|| SupervisedLoop::new(&scn.fleet));
        self.remote = match self.remote_addr {
            Some(a) => Some(RemotePolicy::connect(a)?),
            None => None,
        };
        self.limits = self.supervised.then(|| {
            let t = &scn.fleet.transform;
            let ts = t.time_scale;
            let c = &scn.fleet.control;
            SafetyLimits {
                v_max: self.eta.v_max,
                alpha_safe: self.eta.alpha_safe,
                bounds: scn.bounds(),
                uav_radius: scn.uav_radius(),
                brake_accel: c.brake_mps2 * ts * ts / t.scale_m,
                reaction: c.reaction_s / ts,
                lag: c.velocity_lag_s / ts,
            }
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
            let cmd = match onboard.command(
                me.pos,
                me.vel,
                self.goals[i],
                &others,
                obstacles,
                eta.to_array(),
            ) {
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
            // LAEI's onboard layer flies the last stretch directly when the way is clear, as the
            // bridge does (laei_bridge::terminal); PPO is the policy alone.
            let cmd = match self.supervised.then(|| {
                laei_bridge::terminal::approach(
                    me.pos,
                    self.goals[i],
                    &others,
                    obstacles,
                    eta.alpha_safe,
                    eta.v_max,
                    self.dt,
                )
            }) {
                Some(Some(direct)) => direct,
                _ => cmd,
            };
            let cmd = match self.limits {
                Some(mut lim) => {
                    lim.v_max = eta.v_max;
                    lim.alpha_safe = eta.alpha_safe;
                    safety::filter(me.pos, cmd, &others, obstacles, &lim).0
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
        self.notes.clone()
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
