//! The transfer check's metrics: a mission flown through `mock_px4` by the real processes (the
//! bridges, the motherships, the relay; `laei demo`), measured as [`crate::episode`] measures an
//! in-process run, from the mock's ground truth (`world.json`).
//!
//! * the mission starts when the first airborne UAV has moved `goal_radius` from where it took
//!   off (take-off and the climb to mission altitude are not part of the paper's steps); steps
//!   are VMAS steps of `dt` (0.1 s): real seconds divided by `time_scale·dt`;
//! * **completion**: the first sample at which every UAV that is not lost is airborne and within
//!   `goal_radius` of the goal it was finally assigned;
//! * **collisions**: the mock's contact onsets (UAV–UAV pairs, each counted once, and
//!   UAV–obstacle), over the whole flight;
//! * **coverage**: the sensing discs swept along the airborne trajectories until completion;
//! * **efficiency**: coverage / completion steps.

use crate::coverage_raster::SweptArea;
use crate::episode::{Episode, Track};
use laei_config::Fleet;
use laei_mock_px4::WorldReport;
use laei_transforms::VmasPos;

const AIRBORNE_M: f64 = 0.5;

/// The [`Episode`] of a flown mission. `goals` are the final goals per UAV (fleet order);
/// `lost` the fleet ids killed on purpose.
pub fn episode_from_report(
    method: &str,
    scenario: &str,
    fleet: &Fleet,
    report: &WorldReport,
    goals: &[VmasPos],
    sensing_r: f64,
    dt: f64,
) -> Episode {
    let step_s = fleet.transform.time_scale * dt;
    let airborne = |down: f64| -down > AIRBORNE_M;
    let vehicles: Vec<_> = fleet
        .uavs
        .iter()
        .map(|u| report.vehicles.iter().find(|v| v.id == u.id))
        .collect();
    let start_t = vehicles
        .iter()
        .flatten()
        .filter_map(|v| {
            let lift = v.trajectory.iter().find(|s| airborne(s.down))?;
            let from = VmasPos::new(lift.x, lift.y);
            v.trajectory
                .iter()
                .find(|s| {
                    airborne(s.down)
                        && VmasPos::new(s.x, s.y).distance(from) >= fleet.mission.goal_radius
                })
                .map(|s| s.t)
        })
        .reduce(f64::min)
        .unwrap_or(0.0);
    // Samples are taken for every vehicle at the same instants.
    let samples = vehicles
        .iter()
        .flatten()
        .map(|v| v.trajectory.len())
        .min()
        .unwrap_or(0);
    let goal_of = |i: usize| {
        goals
            .get(i)
            .copied()
            .unwrap_or_else(|| fleet.uavs[i].goal())
    };
    let mut done_at = None;
    for k in 0..samples {
        let t = vehicles.iter().flatten().map(|v| v.trajectory[k].t).next();
        let Some(t) = t else { break };
        if t < start_t {
            continue;
        }
        let all = vehicles.iter().enumerate().all(|(i, v)| match v {
            Some(v) if !v.killed => {
                let s = &v.trajectory[k];
                airborne(s.down)
                    && VmasPos::new(s.x, s.y).distance(goal_of(i)) < fleet.mission.goal_radius
            }
            _ => true,
        });
        if all {
            done_at = Some((k, t));
            break;
        }
    }
    let end_k = done_at.map_or(samples, |(k, _)| k + 1);
    let mut swept = SweptArea::new(fleet.mission.bounds, sensing_r);
    let mut tracks = Vec::new();
    let mut path_total = 0.0;
    for (i, v) in vehicles.iter().enumerate() {
        let mut positions = Vec::new();
        let mut path = 0.0;
        let mut last: Option<VmasPos> = None;
        if let Some(v) = v {
            for s in v.trajectory.iter().take(end_k) {
                if s.t < start_t || !airborne(s.down) {
                    continue;
                }
                let p = VmasPos::new(s.x, s.y);
                match last {
                    Some(q) => {
                        swept.sweep(q, p);
                        path += q.distance(p);
                    }
                    None => swept.stamp(p),
                }
                last = Some(p);
                positions.push([s.x, s.y]);
            }
        }
        path_total += path;
        let g = goal_of(i);
        tracks.push(Track {
            id: fleet.uavs[i].id,
            positions,
            goal: [g.x, g.y],
            failed_at: v.filter(|v| v.killed).map(|_| 0),
            path_length: path,
        });
    }
    let steps = done_at.map(|(_, t)| ((t - start_t) / step_s).round().max(1.0) as u32);
    let coverage = swept.area();
    let uu: u64 = vehicles.iter().flatten().map(|v| v.collisions_uav).sum();
    let uo: u64 = vehicles
        .iter()
        .flatten()
        .map(|v| v.collisions_obstacle)
        .sum();
    let scale = fleet.transform.scale_m;
    let min_sep = vehicles
        .iter()
        .flatten()
        .filter_map(|v| v.min_separation_m)
        .reduce(f64::min)
        .map_or(f64::NAN, |m| m / scale);
    let min_clear = vehicles
        .iter()
        .flatten()
        .filter_map(|v| v.min_obstacle_clearance_m)
        .reduce(f64::min)
        .map_or(f64::NAN, |m| m / scale);
    let flown_steps = steps.unwrap_or_else(|| {
        let last_t = vehicles
            .iter()
            .flatten()
            .filter_map(|v| v.trajectory.last().map(|s| s.t))
            .reduce(f64::max)
            .unwrap_or(start_t);
        ((last_t - start_t) / step_s).round().max(1.0) as u32
    });
    Episode {
        method: method.to_string(),
        scenario: scenario.to_string(),
        seed: None,
        completed: steps.is_some(),
        steps: flown_steps,
        collisions_uav: u32::try_from(uu / 2).unwrap_or(u32::MAX),
        collisions_obstacle: u32::try_from(uo).unwrap_or(u32::MAX),
        coverage,
        efficiency: coverage / f64::from(flown_steps.max(1)),
        min_separation: min_sep,
        min_obstacle_clearance: min_clear,
        mean_path_length: path_total / fleet.uavs.len().max(1) as f64,
        goal_changes: 0,
        notes: Vec::new(),
        supervisor_events: Vec::new(),
        remote: None,
        tracks,
    }
}
