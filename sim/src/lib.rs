//! In-process missions: the same sans-IO cores the daemons run — one [`Bridge`] per UAV and the
//! mock PX4 [`World`] — wired together on a virtual clock, without sockets. A mission that takes
//! 40 s on loopback takes well under a second here, deterministically, so tuning and many-seed
//! evaluation use this path; the loopback demo then checks the real processes agree.
//!
//! The wiring mirrors the daemons: PX4 streams go to the bridge of their vehicle, the bridge's
//! MAVLink goes to its vehicle (answers come back at once), and swarm states reach every other
//! bridge one setpoint period later, as through the relay.

pub mod compare;
pub mod coverage_raster;
pub mod episode;
pub mod methods;
pub mod random_fleet;
pub mod scenario;
pub mod table2;
pub mod transfer;

use laei_bridge::offboard::{ONBOARD_COMPONENT, Output};
use laei_bridge::{Bridge, BridgeConfig, BridgeError};
use laei_config::Fleet;
use laei_mock_px4::vehicle::VehicleParams;
use laei_mock_px4::{MockError, World, WorldReport};
use laei_mothership::supervisor::{self, Role, Supervisor, SupervisorConfig};
use laei_policy::{Model, PolicyError};
use laei_proto::dialect::MavMessage as SwarmMessage;
use mavlink::MavHeader;
use std::time::Duration;

#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Bridge(#[from] BridgeError),
    #[error(transparent)]
    Mock(#[from] MockError),
    #[error(transparent)]
    Policy(#[from] PolicyError),
    #[error("{what}")]
    Remote {
        what: String,
        #[source]
        source: Option<std::io::Error>,
    },
    #[error("{method} diverged at step {step}: a position is not finite")]
    Diverged { method: String, step: u32 },
}

/// Knobs of an in-process run.
#[derive(Debug, Clone)]
pub struct SimOptions {
    pub physics_hz: f64,
    /// Give up after this much simulated time.
    pub max_time: Duration,
    /// Kill the vehicle with this fleet id at this simulated time.
    pub kill: Option<(u32, Duration)>,
    /// The learned policy every bridge flies (each with its own state); `None` flies the
    /// fallback controller.
    pub policy: Option<Model>,
    /// Fly with a primary supervisor in the loop (failure detection, recovery, reassignment,
    /// η rules), its messages delivered like the bridges' states.
    pub supervisor: bool,
}

impl Default for SimOptions {
    fn default() -> Self {
        Self {
            physics_hz: 100.0,
            max_time: Duration::from_secs(240),
            kill: None,
            policy: None,
            supervisor: false,
        }
    }
}

/// What happened.
#[derive(Debug, Clone)]
pub struct SimOutcome {
    pub report: WorldReport,
    /// Per UAV (fleet order): the bridge's final phase name.
    pub phases: Vec<String>,
    /// Every bridge that was not killed landed.
    pub finished: bool,
    pub sim_time: Duration,
    /// Per UAV (fleet order): the goal its bridge flew to at the end.
    pub final_goals: Vec<laei_transforms::VmasPos>,
    /// Per UAV (fleet order): control steps the navigator flew to get the learned controller out
    /// of a stall (`laei_bridge::escape`).
    pub escape_steps: Vec<u64>,
    /// The supervisor's events (with [`SimOptions::supervisor`]), with their times.
    pub supervisor_events: Vec<(Duration, supervisor::SupervisorEvent)>,
}

/// Carries out everything a bridge core asked for, as the daemon does: MAVLink to its vehicle
/// (whose replies go back into the core, and what the core answers to them, until nothing is
/// left), swarm messages onto the medium. A killed vehicle hears and sends nothing.
fn deliver(
    b: &mut Bridge,
    world: &mut World,
    i: usize,
    now: Duration,
    mut outputs: Vec<Output>,
    in_flight: &mut Vec<(u8, SwarmMessage)>,
) {
    let own = u8::try_from(b.config().id).unwrap_or(0);
    while !outputs.is_empty() && !world.is_killed(i) {
        let mut next = Vec::new();
        for o in outputs.drain(..) {
            match o {
                Output::Mavlink(msg) => {
                    let Some(v) = world.vehicle_mut(i) else {
                        continue;
                    };
                    let from = MavHeader {
                        system_id: u32::from(v.sysid()),
                        component_id: ONBOARD_COMPONENT,
                        sequence: 0,
                    };
                    let to = MavHeader {
                        system_id: u32::from(v.sysid()),
                        component_id: v.compid(),
                        sequence: 0,
                    };
                    for reply in v.handle(now, from, &msg) {
                        next.extend(b.on_mavlink(now, &to, &reply));
                    }
                }
                Output::Swarm(s) => in_flight.push((own, s)),
                Output::Event(_) => {}
            }
        }
        outputs = next;
    }
}

pub fn fly(fleet: &Fleet, opts: &SimOptions) -> Result<SimOutcome, SimError> {
    let mut world = World::from_fleet(fleet, &VehicleParams::default())?;
    let mut bridges = Vec::with_capacity(fleet.uavs.len());
    for u in &fleet.uavs {
        let mut cfg = BridgeConfig::from_fleet(fleet, u.id)?;
        // No operator in the loop: each bridge launches itself once its checklist is go.
        cfg.auto_launch = true;
        bridges.push(match &opts.policy {
            Some(m) => Bridge::with_policy(cfg, m.instance()?),
            None => Bridge::new(cfg),
        });
    }
    let dt = Duration::from_secs_f64(1.0 / opts.physics_hz);
    let tick = Duration::from_secs_f64(1.0 / fleet.control.setpoint_rate_hz);
    let mut next_tick = Duration::ZERO;
    let mut now = Duration::ZERO;
    let mut in_flight: Vec<(u8, SwarmMessage)> = Vec::new();
    let mut sup = opts
        .supervisor
        .then(|| Supervisor::new(SupervisorConfig::from_fleet(fleet, Role::Primary)));
    let mut supervisor_events = Vec::new();
    let kill_index = opts.kill.and_then(|(id, _)| world.index_of(id));
    while now < opts.max_time {
        now += dt;
        world.step(now, dt);
        if let (Some((_, at)), Some(i)) = (opts.kill, kill_index)
            && now >= at
            && !world.is_killed(i)
        {
            world.kill(i);
        }
        for (i, b) in bridges.iter_mut().enumerate() {
            if world.is_killed(i) {
                continue;
            }
            let Some(v) = world.vehicle_mut(i) else {
                continue;
            };
            let header = MavHeader {
                system_id: u32::from(v.sysid()),
                component_id: v.compid(),
                sequence: 0,
            };
            let mut outputs = Vec::new();
            for msg in v.streams(now) {
                outputs.extend(b.on_mavlink(now, &header, &msg));
            }
            deliver(b, &mut world, i, now, outputs, &mut in_flight);
        }
        if now < next_tick {
            continue;
        }
        next_tick += tick;
        let delivered = std::mem::take(&mut in_flight);
        if let Some(sv) = sup.as_mut() {
            let sid = sv.sysid();
            let mut outs = Vec::new();
            for (from, m) in &delivered {
                outs.extend(sv.on_message(now, *from, m));
            }
            outs.extend(sv.tick(now));
            for o in outs {
                match o {
                    supervisor::Output::Send(m) => in_flight.push((sid, m)),
                    supervisor::Output::Event(e) => supervisor_events.push((now, e)),
                    supervisor::Output::Journal(_) => {}
                }
            }
        }
        for (i, b) in bridges.iter_mut().enumerate() {
            let own = u8::try_from(b.config().id).unwrap_or(0);
            let mut outputs = Vec::new();
            if !world.is_killed(i) {
                for (from, m) in &delivered {
                    if *from != own {
                        outputs.extend(b.on_swarm(now, *from, m));
                    }
                }
            }
            outputs.extend(b.tick(now));
            deliver(b, &mut world, i, now, outputs, &mut in_flight);
        }
        let done = bridges
            .iter()
            .enumerate()
            .all(|(i, b)| b.finished() || world.is_killed(i));
        if done {
            break;
        }
    }
    let finished = bridges
        .iter()
        .enumerate()
        .all(|(i, b)| b.finished() || world.is_killed(i));
    Ok(SimOutcome {
        report: world.report(),
        phases: bridges
            .iter()
            .map(|b| b.phase().name().to_string())
            .collect(),
        finished,
        sim_time: now,
        final_goals: bridges.iter().map(|b| b.goal()).collect(),
        escape_steps: bridges.iter().map(|b| b.counters().escape_steps).collect(),
        supervisor_events,
    })
}

/// One UAV's outcome, from the world's ground truth.
#[derive(Debug, Clone, serde::Serialize)]
pub struct UavMetrics {
    pub id: u32,
    /// Came within the goal radius of its goal while airborne.
    pub reached: bool,
    pub collisions: u64,
    /// Seconds from the first take-off in the fleet to reaching the goal.
    pub time_s: Option<f64>,
    pub path_length_m: f64,
    pub min_separation_m: Option<f64>,
    pub min_obstacle_clearance_m: Option<f64>,
    pub killed: bool,
    pub final_mode: String,
}

/// Per-UAV metrics of a mission in fleet order, against the fleet file's goals.
pub fn evaluate(fleet: &Fleet, report: &WorldReport) -> Vec<UavMetrics> {
    let goals: Vec<laei_transforms::VmasPos> = fleet.uavs.iter().map(|u| u.goal()).collect();
    evaluate_against(fleet, report, &goals)
}

/// Per-UAV metrics against the goals each UAV was finally assigned (fleet order).
pub fn evaluate_against(
    fleet: &Fleet,
    report: &WorldReport,
    goals: &[laei_transforms::VmasPos],
) -> Vec<UavMetrics> {
    let airborne = |down: f64| -down > 0.5;
    let first_takeoff = report
        .vehicles
        .iter()
        .filter_map(|v| v.trajectory.iter().find(|s| airborne(s.down)).map(|s| s.t))
        .reduce(f64::min)
        .unwrap_or(0.0);
    fleet
        .uavs
        .iter()
        .enumerate()
        .map(|(i, u)| {
            let goal = goals.get(i).copied().unwrap_or_else(|| u.goal());
            let v = report.vehicles.iter().find(|v| v.id == u.id);
            let reached_at = v.and_then(|v| {
                v.trajectory
                    .iter()
                    .find(|s| {
                        laei_transforms::VmasPos::new(s.x, s.y).distance(goal)
                            < fleet.mission.goal_radius
                            && airborne(s.down)
                    })
                    .map(|s| s.t)
            });
            UavMetrics {
                id: u.id,
                reached: reached_at.is_some(),
                collisions: v.map_or(0, |v| v.collisions_uav + v.collisions_obstacle),
                time_s: reached_at.map(|t| t - first_takeoff),
                path_length_m: v.map_or(0.0, |v| v.path_length_m),
                min_separation_m: v.and_then(|v| v.min_separation_m),
                min_obstacle_clearance_m: v.and_then(|v| v.min_obstacle_clearance_m),
                killed: v.is_some_and(|v| v.killed),
                final_mode: v.map(|v| v.final_state.mode.clone()).unwrap_or_default(),
            }
        })
        .collect()
}
