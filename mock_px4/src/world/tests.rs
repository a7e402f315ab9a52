use super::*;
use mavlink::MavHeader;
use mavlink::dialects::common::*;

const DT: Duration = Duration::from_millis(10);

fn cfg(obstacles: Vec<ObstacleM>, trajectory_hz: f64) -> WorldConfig {
    WorldConfig {
        uav_radius_m: 0.5,
        obstacles,
        frame: Transform::new(10.0, 0.0, 0.0, 0.0, 5.0, 1.0).expect("transform"),
        trajectory_hz,
        max_trajectory: MAX_TRAJECTORY,
    }
}

fn world(offsets: &[(f64, f64)], obstacles: Vec<ObstacleM>, trajectory_hz: f64) -> World {
    let mut w = World::new(cfg(obstacles, trajectory_hz));
    for (i, (n, e)) in offsets.iter().enumerate() {
        let sysid = i as u8 + 1;
        w.add_vehicle(
            u32::from(sysid),
            Vehicle::new(sysid, VehicleParams::default()),
            NedPos::new(*n, *e, 0.0),
        );
    }
    w
}

fn gcs() -> MavHeader {
    MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    }
}

fn pos_sp(sysid: u8, p: [f32; 3]) -> MavMessage {
    MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        x: p[0],
        y: p[1],
        z: p[2],
        type_mask: PositionTargetTypemask::from_bits_retain(0x09f8),
        target_system: sysid,
        target_component: 1,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        ..Default::default()
    })
}

fn cmd(sysid: u8, command: MavCmd, p1: f32, p2: f32) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p1,
        param2: p2,
        command,
        target_system: sysid,
        target_component: 1,
        ..Default::default()
    })
}

/// Steps the world, sending every live vehicle its local position target at 20 Hz.
struct Pilot {
    t: Duration,
    targets: Vec<[f32; 3]>,
}

impl Pilot {
    fn run(&mut self, w: &mut World, secs: f64) {
        let end = self.t + Duration::from_secs_f64(secs);
        let mut n = 0;
        while self.t < end {
            if n % 5 == 0 {
                for i in 0..w.len() {
                    let v = w.vehicle_mut(i).expect("vehicle");
                    let m = pos_sp(v.sysid(), self.targets[i]);
                    let _ = v.handle(self.t, gcs(), &m);
                }
            }
            n += 1;
            self.t += DT;
            w.step(self.t, DT);
        }
    }

    /// Primes, arms, switches to OFFBOARD and climbs every vehicle to 5 m over its start.
    fn launch(w: &mut World) -> Pilot {
        let mut p = Pilot {
            t: Duration::ZERO,
            targets: vec![[0.0, 0.0, -5.0]; w.len()],
        };
        // Past PX4's pre-arm checks (2 s after boot) with a primed setpoint stream.
        p.run(w, 2.2);
        for i in 0..w.len() {
            let t = p.t;
            let v = w.vehicle_mut(i).expect("vehicle");
            let s = v.sysid();
            let _ = v.handle(
                t,
                gcs(),
                &cmd(s, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0),
            );
            let _ = v.handle(t, gcs(), &cmd(s, MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 6.0));
            assert!(v.armed());
        }
        p.run(w, 12.0);
        for i in 0..w.len() {
            let z = w.world_position(i).expect("pos").down;
            assert!((z + 5.0).abs() < 0.2, "vehicle {i} at down {z}");
        }
        p
    }
}

#[test]
fn uav_collision_is_counted_once_per_onset() {
    let mut w = world(&[(0.0, 0.0), (0.0, 10.0)], vec![], 5.0);
    let mut p = Pilot::launch(&mut w);
    assert_eq!(w.collisions(), 0);
    // Swap places along the same line: they fly through each other.
    p.targets = vec![[0.0, 10.0, -5.0], [0.0, -10.0, -5.0]];
    p.run(&mut w, 15.0);
    let r = w.report();
    assert_eq!(r.totals.collisions, 1);
    assert_eq!(
        (r.vehicles[0].collisions_uav, r.vehicles[1].collisions_uav),
        (1, 1)
    );
    assert!(r.totals.min_separation_m.is_some_and(|d| d < 0.1));
    let a = w.world_position(0).expect("pos");
    assert!((a.east - 10.0).abs() < 0.2, "{a:?}");
    // Path length: 5 m up and 10 m across, give or take the overshoot.
    assert!(
        (14.9..16.5).contains(&r.vehicles[0].path_length_m),
        "{}",
        r.vehicles[0].path_length_m
    );
}

#[test]
fn obstacle_collision_and_clearance() {
    let obstacle = ObstacleM {
        north: 0.0,
        east: 5.0,
        radius_m: 1.0,
    };
    let mut w = world(&[(0.0, 0.0)], vec![obstacle], 5.0);
    let mut p = Pilot::launch(&mut w);
    let before = w.report().vehicles[0]
        .min_obstacle_clearance_m
        .expect("airborne");
    assert!((before - 4.0).abs() < 0.1, "{before}");
    p.targets = vec![[0.0, 10.0, -5.0]];
    p.run(&mut w, 10.0);
    let r = w.report();
    assert_eq!(r.vehicles[0].collisions_obstacle, 1);
    assert_eq!(r.totals.collisions, 1);
    assert!(
        r.vehicles[0]
            .min_obstacle_clearance_m
            .is_some_and(|c| c < -0.9)
    );
    assert_eq!(r.vehicles[0].min_separation_m, None);
}

#[test]
fn min_separation_equals_brute_force_over_samples() {
    // Sample every step so the samples hold every position the ground truth saw.
    let mut w = world(&[(0.0, 0.0), (3.0, 12.0), (-2.0, 6.0)], vec![], 100.0);
    w.cfg.max_trajectory = usize::MAX; // keep every sample: no thinning
    let mut p = Pilot::launch(&mut w);
    p.targets = vec![[0.0, 12.0, -5.0], [-3.0, -12.0, -5.0], [4.0, 0.0, -4.0]];
    p.run(&mut w, 12.0);
    let r = w.report();
    let n = r.vehicles.len();
    let samples = r.vehicles[0].trajectory.len();
    assert!(samples > 2000);
    for i in 0..n {
        let mut best: Option<f64> = None;
        for j in (0..n).filter(|j| *j != i) {
            for k in 0..samples {
                let (a, b) = (&r.vehicles[i].trajectory[k], &r.vehicles[j].trajectory[k]);
                if -a.down > AIRBORNE_M && -b.down > AIRBORNE_M {
                    let d = ((a.north - b.north).powi(2)
                        + (a.east - b.east).powi(2)
                        + (a.down - b.down).powi(2))
                    .sqrt();
                    best = Some(best.map_or(d, |x: f64| x.min(d)));
                }
            }
        }
        let got = r.vehicles[i]
            .min_separation_m
            .expect("airborne with others");
        let want = best.expect("brute force");
        assert!((got - want).abs() < 1e-9, "vehicle {i}: {got} vs {want}");
    }
    assert_eq!(
        r.totals.min_separation_m,
        r.vehicles
            .iter()
            .filter_map(|v| v.min_separation_m)
            .reduce(f64::min)
    );
    // VMAS coordinates of the samples go through the fleet transform (10 m per unit).
    let s = r.vehicles[1].trajectory.last().expect("sample");
    assert!((s.x - s.east / 10.0).abs() < 1e-12 && (s.y - s.north / 10.0).abs() < 1e-12);
}

#[test]
fn killed_vehicle_stays_in_place_and_is_still_hit() {
    let mut w = world(&[(0.0, 0.0), (0.0, 10.0)], vec![], 5.0);
    let mut p = Pilot::launch(&mut w);
    let at = w.world_position(1).expect("pos");
    assert!(w.kill(1));
    assert!(w.is_killed(1));
    assert!(!w.kill(7));
    // Vehicle 0 flies through where vehicle 1 hovers; vehicle 1 hears nothing (Pilot still
    // hands it setpoints here, which the shell would not; the world must not move it anyway).
    p.targets = vec![[0.0, 20.0, -5.0], [0.0, -10.0, -5.0]];
    p.run(&mut w, 15.0);
    assert_eq!(w.world_position(1), Some(at));
    let r = w.report();
    assert!(r.vehicles[1].killed);
    assert_eq!(r.vehicles[1].collisions_uav, 1);
    assert_eq!(r.vehicles[1].final_state.mode, "OFFBOARD");
    assert!(
        r.vehicles[1]
            .trajectory
            .iter()
            .rev()
            .take(50)
            .all(|s| s.east == at.east && s.down == at.down)
    );
}

#[test]
fn world_from_the_example_fleet() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../fleet.toml");
    let fleet = Fleet::load(&path).expect("fleet.toml");
    let w = World::from_fleet(&fleet, &VehicleParams::default()).expect("world");
    assert_eq!(w.len(), 5);
    assert_eq!(w.config().obstacles.len(), 8);
    assert!((w.config().uav_radius_m - 0.5).abs() < 1e-12);
    // uav 1 starts at VMAS (-1.2, -1.0): 10 m south, 12 m west.
    let o = w.offset(0).expect("offset");
    assert!((o.north + 10.0).abs() < 1e-9 && (o.east + 12.0).abs() < 1e-9);
    assert_eq!(w.vehicle(0).map(|v| v.sysid()), Some(1));
    assert!(
        w.vehicle(1).expect("v").params().origin_lat_deg
            > w.vehicle(0).expect("v").params().origin_lat_deg
    );
    let json = serde_json::to_string(&w.report()).expect("json");
    let back: WorldReport = serde_json::from_str(&json).expect("round trip");
    assert_eq!(back.vehicles.len(), 5);
    assert!(json.contains("\"final\""));
}

#[test]
fn a_long_flight_keeps_its_whole_trajectory_in_bounded_memory() {
    // 2 h at 5 Hz would be 36 000 samples; the world thins the record instead of growing it.
    let mut w = world(&[(0.0, 0.0)], vec![], 5.0);
    let mut now = Duration::ZERO;
    let step = Duration::from_millis(100);
    while now < Duration::from_secs(7200) {
        w.step(now, step);
        now += step;
    }
    let t = &w.report().vehicles[0].trajectory;
    assert!(t.len() <= MAX_TRAJECTORY, "{}", t.len());
    assert!(t.len() > MAX_TRAJECTORY / 4, "{}", t.len());
    // It still spans the whole flight, evenly.
    assert!(t[0].t < 1.0, "{}", t[0].t);
    assert!(t[t.len() - 1].t > 7100.0, "{}", t[t.len() - 1].t);
    let gaps: Vec<f64> = t.windows(2).map(|p| p[1].t - p[0].t).collect();
    let max_gap = gaps.iter().copied().fold(0.0, f64::max);
    // At least MAX/2 samples over 7200 s, evenly spaced.
    let bound = 7200.0 / (MAX_TRAJECTORY as f64 / 2.0) + 0.1;
    assert!(max_gap <= bound, "{max_gap} > {bound}");
}
