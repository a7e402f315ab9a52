//! Property tests of the safety filter against its definition.

use laei_bridge::controller::{CircleObstacle, Neighbor};
use laei_bridge::safety::{
    SafetyLimits, brakeable_speed, coincident_away, filter, filter_tracking,
};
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

/// The filter's braking model along one fence side, stepped through in time: the vehicle covers
/// its measured outward speed `u_out` for one lag, then flies the output's outward speed `s_out`
/// for the reaction time, then brakes at `brake_accel` until it stops. Returns how far outward
/// it went.
fn outward_excursion(u_out: f64, s_out: f64, lim: &SafetyLimits) -> f64 {
    let dt: f64 = 1e-3;
    let (mut x, mut t) = (0.0, 0.0);
    while t < lim.lag {
        let h = dt.min(lim.lag - t);
        x += u_out.max(0.0) * h;
        t += h;
    }
    let mut t = 0.0;
    while t < lim.reaction {
        let h = dt.min(lim.reaction - t);
        x += s_out.max(0.0) * h;
        t += h;
    }
    let mut s = s_out.max(0.0);
    while s > 0.0 {
        let h = dt.min(s / lim.brake_accel);
        x += s * h - 0.5 * lim.brake_accel * h * h;
        s -= lim.brake_accel * h;
    }
    x
}

/// Under that model `out` keeps the vehicle at `p`, measured at `u`, inside the fence on every
/// side, and moves nothing outward on a side it is within the margin (`uav_radius`) of or
/// beyond, or that its lag alone carries it past.
fn stays_inside_the_fence(p: VmasPos, u: VmasVel, out: VmasVel) -> Result<(), TestCaseError> {
    let [x0, y0, x1, y1] = LIM.bounds;
    for (left, outward, u_out) in [
        (p.x - x0, -out.x, -u.x),
        (x1 - p.x, out.x, u.x),
        (p.y - y0, -out.y, -u.y),
        (y1 - p.y, out.y, u.y),
    ] {
        // What the lag alone carries it is beyond any command: then nothing outward at all.
        if left <= LIM.uav_radius || left <= u_out.max(0.0) * LIM.lag {
            prop_assert!(
                outward <= 1e-12,
                "moves out within the margin: {outward} ({left} left)"
            );
        } else {
            let went = outward_excursion(u_out, outward, &LIM);
            prop_assert!(went <= left + 1e-9, "goes {went} outward with {left} left");
        }
    }
    Ok(())
}

fn scene(ns: &[(VmasPos, VmasVel)], os: &[(VmasPos, f64)]) -> (Vec<Neighbor>, Vec<CircleObstacle>) {
    (
        ns.iter()
            .map(|(p, v)| Neighbor { pos: *p, vel: *v })
            .collect(),
        os.iter()
            .map(|(c, r)| CircleObstacle {
                center: *c,
                radius: *r,
            })
            .collect(),
    )
}

proptest! {
    /// Whatever the neighbours and obstacles do to the command, the output never takes the
    /// vehicle through the fence under the filter's own braking model.
    #[test]
    fn the_fence_is_never_crossed_under_the_braking_model(p in pos(), v in vel(), u in vel(),
        ns in proptest::collection::vec((pos(), vel()), 0..4),
        os in proptest::collection::vec((pos(), 0.02f64..0.3), 0..4)) {
        let (neighbors, obstacles) = scene(&ns, &os);
        let (out, _) = filter_tracking(p, u, v, &neighbors, &obstacles, &LIM);
        stays_inside_the_fence(p, u, out)?;
        let (out, _) = filter(p, v, &neighbors, &obstacles, &LIM);
        stays_inside_the_fence(p, VmasVel::ZERO, out)?;
    }

    /// Near the fence (within what v_max needs to stop) the outward speed is exactly the
    /// brakeable one after the lag reserve, no less.
    #[test]
    fn the_fence_allows_the_whole_brakeable_speed(x in 1.0f64..1.449, ux in 0.0f64..0.3) {
        let p = VmasPos::new(x, 0.0);
        let (out, _) = filter_tracking(p, VmasVel::new(ux, 0.0), VmasVel::new(0.3, 0.0), &[], &[], &LIM);
        let left = 1.5 - x;
        let expected = brakeable_speed(left - ux * LIM.lag, LIM.brake_accel, LIM.reaction).min(0.3);
        prop_assert!((out.x - expected).abs() < 1e-12, "{} vs {}", out.x, expected);
    }

    /// Neighbours (and obstacle centres) exactly at the vehicle's position: a finite output, no
    /// faster than the command or v_max, that does not close along the documented direction.
    #[test]
    fn coincident_neighbours_give_a_finite_command(p in pos(), v in vel(), u in vel(),
        vs in proptest::collection::vec(prop_oneof![vel(), Just(VmasVel::ZERO)], 1..4),
        same_as_own in any::<bool>(), obstacle in any::<bool>()) {
        let mut neighbors: Vec<Neighbor> = vs.iter().map(|w| Neighbor { pos: p, vel: *w }).collect();
        if same_as_own {
            neighbors.push(Neighbor { pos: p, vel: u });
        }
        let obstacles: Vec<CircleObstacle> = obstacle
            .then_some(CircleObstacle { center: p, radius: 0.1 })
            .into_iter()
            .collect();
        for (own, (out, _)) in [
            (u, filter_tracking(p, u, v, &neighbors, &obstacles, &LIM)),
            (VmasVel::ZERO, filter(p, v, &neighbors, &obstacles, &LIM)),
        ] {
            prop_assert!(out.is_finite(), "{out:?}");
            prop_assert!(out.norm() <= LIM.v_max + 1e-12);
            prop_assert!(out.norm() <= v.norm() + 1e-12);
            for n in &neighbors {
                prop_assert!(out.dot(coincident_away(own, n.vel)) >= -1e-9, "closes on {n:?}: {out:?}");
            }
        }
    }

    /// Two UAVs at one position, each filtering with its own measured velocity and the other's:
    /// with any relative motion they never move toward each other along the line they chose.
    #[test]
    fn two_coincident_uavs_choose_opposite_directions(p in pos(), ua in vel(), ub in vel(),
        ca in vel(), cb in vel()) {
        prop_assume!((ua - ub).norm() > 1e-6);
        let (a, _) = filter_tracking(p, ua, ca, &[Neighbor { pos: p, vel: ub }], &[], &LIM);
        let (b, _) = filter_tracking(p, ub, cb, &[Neighbor { pos: p, vel: ua }], &[], &LIM);
        let n = coincident_away(ua, ub);
        prop_assert!((coincident_away(ub, ua) + n).norm() < 1e-12);
        prop_assert!((a - b).dot(n) >= -1e-9, "a {a:?} b {b:?} along {n:?}");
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

/// The case the fence envelope exists for: a vehicle at full speed toward the fence whose
/// velocity loop lags its setpoints by `lag` (first order, at most 3 m/s² at 10 m per unit),
/// commanded outward every control period. The filter stops it before the fence; the former
/// rule, which removed the outward part only within `uav_radius` of the fence, let it through.
#[test]
fn a_lagging_vehicle_at_full_speed_stops_before_the_fence() {
    let fence = LIM.bounds[2];
    let fly = |rule: &dyn Fn(VmasPos, VmasVel) -> VmasVel| {
        let (dt, period, a_max): (f64, f64, f64) = (0.005, 0.1, 0.3);
        let (mut p, mut u, mut cmd) = (
            VmasPos::new(0.0, 0.0),
            VmasVel::new(0.3, 0.0),
            VmasVel::ZERO,
        );
        let mut farthest = f64::NEG_INFINITY;
        for k in 0..2000 {
            if k % ((period / dt).round() as usize) == 0 {
                cmd = rule(p, u);
            }
            u = u + ((cmd - u) * (1.0 / LIM.lag)).clamp_norm(a_max) * dt;
            p = p.advanced(u, dt);
            farthest = farthest.max(p.x);
        }
        farthest
    };
    let want = VmasVel::new(0.3, 0.0);
    let now = fly(&|p, u| filter_tracking(p, u, want, &[], &[], &LIM).0);
    let before = fly(&|p, _| {
        if p.x >= fence - LIM.uav_radius {
            VmasVel::new(want.x.min(0.0), want.y)
        } else {
            want
        }
    });
    eprintln!("farthest: {now:.3} now, {before:.3} with the former rule (fence at {fence})");
    assert!(now < fence, "went to {now}");
    assert!(
        before > fence,
        "the former rule stopped in time ({before}): the case shows nothing"
    );
}

#[test]
fn a_neighbour_at_the_same_position_is_not_skipped() {
    let me = VmasPos::new(0.0, 0.0);
    // Still, and so is the neighbour: neither may go toward -x, and inside α_safe this one
    // opens toward +x at no more than the command's speed.
    let on_me = [Neighbor {
        pos: me,
        vel: VmasVel::ZERO,
    }];
    let cmd = VmasVel::new(-0.2, 0.1);
    let (out, iv) = filter(me, cmd, &on_me, &[], &LIM);
    assert!(out.x > 0.0 && out.norm() <= cmd.norm() + 1e-12, "{out:?}");
    assert!(iv.separation);
    // The neighbour moving +y: this one, still, keeps out of its way (toward -y).
    let moving = [Neighbor {
        pos: me,
        vel: VmasVel::new(0.0, 0.2),
    }];
    let (out, _) = filter_tracking(
        me,
        VmasVel::ZERO,
        VmasVel::new(0.1, 0.2),
        &moving,
        &[],
        &LIM,
    );
    assert!(
        out.is_finite() && out.y < 0.0 && out.norm() <= VmasVel::new(0.1, 0.2).norm() + 1e-12,
        "{out:?}"
    );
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

/// Two UAVs behind a first-order velocity loop (`LIM.lag`) at 10 Hz, each filtered against what
/// it last heard of the other (one step old) and commanded at its speed toward its own point for
/// `steps`: the closest the centres came, and where they ended.
fn fly_pair(a: (VmasPos, VmasPos, f64), b: (VmasPos, VmasPos, f64), steps: usize) -> (f64, f64) {
    let dt = 0.1f64;
    let cmd = |p: VmasPos, to: VmasPos, s: f64| {
        let d = p.to(to);
        if d.norm() < 1e-6 {
            VmasVel::ZERO
        } else {
            d * (s.min(d.norm()) / d.norm())
        }
    };
    let (mut pa, mut pb) = (a.0, b.0);
    let (mut va, mut vb) = (VmasVel::ZERO, VmasVel::ZERO);
    let mut closest = f64::INFINITY;
    for _ in 0..steps {
        let (heard_a, heard_b) = (Neighbor { pos: pa, vel: va }, Neighbor { pos: pb, vel: vb });
        let (ca, _) = filter_tracking(pa, va, cmd(pa, a.1, a.2), &[heard_b], &[], &LIM);
        let (cb, _) = filter_tracking(pb, vb, cmd(pb, b.1, b.2), &[heard_a], &[], &LIM);
        va = va + (ca - va) * (dt / LIM.lag);
        vb = vb + (cb - vb) * (dt / LIM.lag);
        pa = pa.advanced(va, dt);
        pb = pb.advanced(vb, dt);
        closest = closest.min(pa.distance(pb));
    }
    (closest, pa.distance(pb))
}

#[test]
fn an_overtaking_pair_never_comes_inside_alpha_safe() {
    for (off, fast, slow) in [
        (0.0, 0.3, 0.1),
        (0.05, 0.3, 0.15),
        (0.1, 0.3, 0.2),
        (0.14, 0.25, 0.1),
    ] {
        let (closest, _) = fly_pair(
            (VmasPos::new(-1.4, 0.0), VmasPos::new(1.4, 0.0), fast),
            (VmasPos::new(-0.9, off), VmasPos::new(1.4, 0.0), slow),
            400,
        );
        assert!(closest >= LIM.alpha_safe - 1e-6, "offset {off}: {closest}");
    }
}

/// A pair that finds itself inside α_safe (a position jump, a pilot's nudge, a lagging vehicle
/// carried in) moves apart again while it flies on, instead of only not closing further.
#[test]
fn a_pair_inside_alpha_safe_separates_while_flying_on() {
    for gap in [0.06, 0.1, 0.14] {
        let (_, end) = fly_pair(
            (VmasPos::new(-1.0, 0.0), VmasPos::new(1.4, 0.0), 0.2),
            (VmasPos::new(-1.0, gap), VmasPos::new(1.4, gap), 0.2),
            60,
        );
        assert!(end >= LIM.alpha_safe - 0.005, "from {gap}: {end} after 6 s");
    }
}

proptest! {
    /// With one neighbour inside α_safe and nothing else near, any command with speed opens
    /// the gap (plain filter and tracking alike), at no more than its own speed.
    #[test]
    fn inside_alpha_safe_a_moving_command_opens(d in 0.01f64..0.149, angle in 0.0f64..std::f64::consts::TAU,
        v in vel(), u in vel(), w in vel()) {
        prop_assume!(v.norm() > 1e-3);
        let me = VmasPos::new(0.0, 0.0);
        let other = Neighbor { pos: VmasPos::new(d * angle.cos(), d * angle.sin()), vel: w * 0.15 };
        let n = other.pos.to(me) * (1.0 / d);
        let (out, _) = filter(me, v, &[other], &[], &LIM);
        prop_assert!(out.dot(n) > 0.0, "{out:?}");
        prop_assert!(out.norm() <= v.norm().min(LIM.v_max) + 1e-9);
        let (out, _) = filter_tracking(me, u * 0.15, v, &[other], &[], &LIM);
        prop_assert!(out.dot(n) > 0.0, "{out:?}");
        prop_assert!(out.norm() <= v.norm().min(LIM.v_max) + 1e-9);
    }
}
