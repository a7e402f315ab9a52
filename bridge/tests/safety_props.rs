//! Property tests of the safety filter against its definition.

use laei_bridge::controller::{CircleObstacle, Neighbor};
use laei_bridge::safety::{SafetyLimits, brakeable_speed, filter, filter_tracking};
use laei_transforms::{VmasPos, VmasVel};
use proptest::prelude::*;

const LIM: SafetyLimits = SafetyLimits {
    v_max: 0.3,
    alpha_safe: 0.15,
    bounds: [-1.5, -1.5, 1.5, 1.5],
    uav_radius: 0.05,
    brake_accel: 0.15,
    reaction: 0.3,
    lag: 0.4,
};

fn pos() -> impl Strategy<Value = VmasPos> {
    (-1.6f64..1.6, -1.6f64..1.6).prop_map(|(x, y)| VmasPos::new(x, y))
}
fn vel() -> impl Strategy<Value = VmasVel> {
    (-2.0f64..2.0, -2.0f64..2.0).prop_map(|(x, y)| VmasVel::new(x, y))
}

/// `out` closes on nothing (neighbour centre or obstacle surface) nearer than α_safe to `p`.
fn no_closing_within_alpha_safe(
    p: VmasPos,
    out: VmasVel,
    neighbors: &[Neighbor],
    obstacles: &[CircleObstacle],
) -> Result<(), TestCaseError> {
    for n in neighbors {
        if n.pos.distance(p) < LIM.alpha_safe && n.pos.distance(p) > 1e-9 {
            prop_assert!(n.pos.to(p).dot(out) >= -1e-9, "closing on a neighbour");
        }
    }
    for o in obstacles {
        if o.center.distance(p) - o.radius < LIM.alpha_safe && o.center.distance(p) > 1e-9 {
            prop_assert!(o.center.to(p).dot(out) >= -1e-9, "closing on an obstacle");
        }
    }
    Ok(())
}

proptest! {
    #[test]
    fn never_faster_than_v_max_or_the_command(p in pos(), v in vel(),
        ns in proptest::collection::vec((pos(), vel()), 0..6),
        os in proptest::collection::vec((pos(), 0.02f64..0.3), 0..8)) {
        let neighbors: Vec<Neighbor> = ns.iter().map(|(p, v)| Neighbor { pos: *p, vel: *v }).collect();
        let obstacles: Vec<CircleObstacle> = os.iter().map(|(c, r)| CircleObstacle { center: *c, radius: *r }).collect();
        let (out, _) = filter(p, v, &neighbors, &obstacles, &LIM);
        prop_assert!(out.is_finite());
        prop_assert!(out.norm() <= LIM.v_max + 1e-12);
        prop_assert!(out.norm() <= v.norm() + 1e-12);
    }

    #[test]
    fn never_closes_on_anything_within_alpha_safe(p in pos(), v in vel(),
        ns in proptest::collection::vec((pos(), vel()), 0..6),
        os in proptest::collection::vec((pos(), 0.02f64..0.3), 0..8)) {
        let neighbors: Vec<Neighbor> = ns.iter().map(|(p, v)| Neighbor { pos: *p, vel: *v }).collect();
        let obstacles: Vec<CircleObstacle> = os.iter().map(|(c, r)| CircleObstacle { center: *c, radius: *r }).collect();
        let (out, _) = filter(p, v, &neighbors, &obstacles, &LIM);
        no_closing_within_alpha_safe(p, out, &neighbors, &obstacles)?;
    }

    #[test]
    fn leaves_a_clear_command_alone(p in (-1.0f64..1.0, -1.0f64..1.0), v in (-0.2f64..0.2, -0.2f64..0.2)) {
        let (p, v) = (VmasPos::new(p.0, p.1), VmasVel::new(v.0, v.1));
        prop_assume!(v.norm() <= LIM.v_max);
        let (out, iv) = filter(p, v, &[], &[], &LIM);
        prop_assert_eq!(out, v);
        prop_assert_eq!(iv, Default::default());
        // A neighbour farther than the braking distance changes nothing either.
        let far = p.advanced(VmasVel::new(1.0, 0.0), LIM.alpha_safe + LIM.v_max * LIM.reaction + LIM.v_max * LIM.v_max / (2.0 * LIM.brake_accel) + 0.01);
        let (out, iv) = filter(p, v, &[Neighbor { pos: far, vel: VmasVel::ZERO }], &[], &LIM);
        prop_assert_eq!(out, v);
        prop_assert_eq!(iv, Default::default());
    }

    #[test]
    fn tracking_never_adds_speed_and_never_closes_within_alpha_safe(p in pos(), v in vel(), u in vel(),
        ns in proptest::collection::vec((pos(), vel()), 0..6),
        os in proptest::collection::vec((pos(), 0.02f64..0.3), 0..8)) {
        let neighbors: Vec<Neighbor> = ns.iter().map(|(p, v)| Neighbor { pos: *p, vel: *v }).collect();
        let obstacles: Vec<CircleObstacle> = os.iter().map(|(c, r)| CircleObstacle { center: *c, radius: *r }).collect();
        let (out, _) = filter_tracking(p, u, v, &neighbors, &obstacles, &LIM);
        prop_assert!(out.is_finite());
        prop_assert!(out.norm() <= LIM.v_max + 1e-12);
        prop_assert!(out.norm() <= v.norm() + 1e-12);
        no_closing_within_alpha_safe(p, out, &neighbors, &obstacles)?;
    }

    #[test]
    fn tracking_a_still_vehicle_among_still_things_is_the_plain_filter(p in pos(), v in vel(),
        ns in proptest::collection::vec(pos(), 0..6),
        os in proptest::collection::vec((pos(), 0.02f64..0.3), 0..8)) {
        let neighbors: Vec<Neighbor> = ns.iter().map(|p| Neighbor { pos: *p, vel: VmasVel::ZERO }).collect();
        let obstacles: Vec<CircleObstacle> = os.iter().map(|(c, r)| CircleObstacle { center: *c, radius: *r }).collect();
        prop_assert_eq!(
            filter_tracking(p, VmasVel::ZERO, v, &neighbors, &obstacles, &LIM),
            filter(p, v, &neighbors, &obstacles, &LIM)
        );
        // An unknown (non-finite) measurement is no measurement.
        prop_assert_eq!(
            filter_tracking(p, VmasVel::new(f64::NAN, 0.0), v, &neighbors, &obstacles, &LIM),
            filter(p, v, &neighbors, &obstacles, &LIM)
        );
    }

    #[test]
    fn non_finite_becomes_hold(p in pos(), which in 0usize..3) {
        let bad = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY][which];
        let (out, iv) = filter(p, VmasVel::new(bad, 0.1), &[], &[], &LIM);
        prop_assert_eq!(out, VmasVel::ZERO);
        prop_assert!(iv.non_finite);
    }
}

proptest! {
    /// Closing speed toward anything is at most what can still be braked away before `α_safe`.
    #[test]
    fn closing_speed_is_brakeable(p in pos(), v in vel(), n in pos()) {
        let (out, _) = filter(p, v, &[Neighbor { pos: n, vel: VmasVel::ZERO }], &[], &LIM);
        let d = n.distance(p);
        prop_assume!(d > 1e-9);
        let closing = -(n.to(p) * (1.0 / d)).dot(out);
        let allowed = brakeable_speed(d - LIM.alpha_safe, LIM.brake_accel, LIM.reaction);
        prop_assert!(closing <= allowed + 1e-9, "closing {} allowed {}", closing, allowed);
    }

    /// From the allowed closing speed, reacting then braking stops the vehicle at `α_safe`.
    #[test]
    fn brakeable_speed_stops_in_the_margin(margin in 0.0f64..2.0, a in 0.01f64..5.0, t in 0.0f64..1.0) {
        let v = brakeable_speed(margin, a, t);
        prop_assert!(v >= 0.0);
        prop_assert!((v * t + v * v / (2.0 * a) - margin).abs() <= 1e-9 * (1.0 + margin));
    }
}

#[test]
fn geofence_removes_the_outward_part() {
    let (out, iv) = filter(
        VmasPos::new(1.46, 0.0),
        VmasVel::new(0.2, 0.1),
        &[],
        &[],
        &LIM,
    );
    assert!(out.x <= 0.0 && (out.y - 0.1).abs() < 1e-12 && iv.geofence);
}

/// The case the tracking filter exists for (docs/scale.md): a vehicle still closing at 2 m/s on a
/// neighbour 2.9 m ahead, whose velocity loop lags its setpoints. The plain filter lets it keep
/// closing at what it could stop from if it followed the command at once; the tracking filter
/// first takes off the 0.8 m it covers before a lower setpoint takes hold.
#[test]
fn a_vehicle_already_closing_fast_is_held_back_harder() {
    let me = VmasPos::new(0.0, 0.0);
    let ahead = [Neighbor {
        pos: VmasPos::new(0.29, 0.0),
        vel: VmasVel::ZERO,
    }];
    let cmd = VmasVel::new(0.3, 0.0);
    let (plain, _) = filter(me, cmd, &ahead, &[], &LIM);
    let (tracked, iv) = filter_tracking(me, VmasVel::new(0.2, 0.0), cmd, &ahead, &[], &LIM);
    let margin = 0.29 - LIM.alpha_safe;
    assert!((plain.x - brakeable_speed(margin, LIM.brake_accel, LIM.reaction)).abs() < 1e-9);
    let expected = brakeable_speed(margin - 0.2 * LIM.lag, LIM.brake_accel, LIM.reaction);
    assert!(
        (tracked.x - expected).abs() < 1e-9,
        "{tracked:?} vs {expected}"
    );
    assert!(tracked.x < plain.x - 0.03, "{tracked:?} vs {plain:?}");
    assert!(iv.separation);
    // Moving away, the measurement changes nothing.
    let (away, _) = filter_tracking(me, VmasVel::new(-0.2, 0.0), cmd, &ahead, &[], &LIM);
    assert_eq!(away, plain);
}
