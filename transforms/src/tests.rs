use super::*;
use proptest::prelude::*;

fn transform() -> impl Strategy<Value = Transform> {
    (
        0.1f64..100.0,
        -720.0f64..720.0,
        -1e4f64..1e4,
        -1e4f64..1e4,
        0.5f64..200.0,
        0.1f64..10.0,
    )
        .prop_map(|(s, h, n0, e0, alt, ts)| {
            Transform::new(s, h, n0, e0, alt, ts).expect("strategy yields valid parameters")
        })
}

fn pos() -> impl Strategy<Value = VmasPos> {
    (-100.0f64..100.0, -100.0f64..100.0).prop_map(|(x, y)| VmasPos::new(x, y))
}

/// Twice the signed area of a polygon given as (east, north) points: positive when
/// counter-clockwise seen from above with north up and east right.
fn signed_area(points: &[(f64, f64)]) -> f64 {
    let n = points.len();
    (0..n)
        .map(|i| {
            let (x0, y0) = points[i];
            let (x1, y1) = points[(i + 1) % n];
            x0 * y1 - x1 * y0
        })
        .sum()
}

proptest! {
    #[test]
    fn position_round_trip(t in transform(), p in pos()) {
        let back = t.to_vmas(t.to_ned(p));
        prop_assert!((back.x - p.x).abs() < 1e-9 * (1.0 + p.x.abs()) + 1e-9);
        prop_assert!((back.y - p.y).abs() < 1e-9 * (1.0 + p.y.abs()) + 1e-9);
        prop_assert!((t.to_ned(p).down + t.altitude()).abs() < 1e-12);
    }

    #[test]
    fn velocity_round_trip(t in transform(), v in pos()) {
        let v = VmasVel::new(v.x, v.y);
        let back = t.vel_to_vmas(t.vel_to_ned(v));
        prop_assert!((back.x - v.x).abs() < 1e-9 * (1.0 + v.x.abs()));
        prop_assert!((back.y - v.y).abs() < 1e-9 * (1.0 + v.y.abs()));
    }

    #[test]
    fn distances_scale_by_s(t in transform(), a in pos(), b in pos()) {
        let d_vmas = a.distance(b);
        let d_ned = t.to_ned(a).horizontal_distance(t.to_ned(b));
        prop_assert!((d_ned - t.scale() * d_vmas).abs() < 1e-7 * (1.0 + d_ned));
    }

    #[test]
    fn speeds_scale_by_s_over_time_scale(t in transform(), v in pos()) {
        let v = VmasVel::new(v.x, v.y);
        let ned = t.vel_to_ned(v);
        prop_assert!((ned.horizontal_speed() - t.speed_to_mps(v.norm())).abs() < 1e-7 * (1.0 + ned.horizontal_speed()));
        prop_assert_eq!(ned.down, 0.0);
    }

    #[test]
    fn counter_clockwise_stays_counter_clockwise(t in transform(), a in pos(), b in pos(), c in pos()) {
        let vmas = [(a.x, a.y), (b.x, b.y), (c.x, c.y)];
        let area = signed_area(&vmas);
        prop_assume!(area.abs() > 1e-3);
        let map: Vec<(f64, f64)> = [a, b, c].iter().map(|p| { let n = t.to_ned(*p); (n.east, n.north) }).collect();
        let mapped = signed_area(&map);
        prop_assert_eq!(area.signum(), mapped.signum(), "orientation flipped: {} vs {}", area, mapped);
        prop_assert!((mapped - area * t.scale() * t.scale()).abs() < 1e-6 * (1.0 + mapped.abs()));
    }

    #[test]
    fn heading_rotates_vmas_north_clockwise(h in -360.0f64..360.0, len in 0.1f64..10.0) {
        // VMAS +y maps to compass bearing `h`.
        let t = Transform::new(1.0, h, 0.0, 0.0, 5.0, 1.0).expect("valid");
        let ned = t.to_ned(VmasPos::new(0.0, len));
        let bearing = ned.east.atan2(ned.north).to_degrees();
        let diff = (bearing - h).rem_euclid(360.0);
        prop_assert!(diff < 1e-6 || (360.0 - diff) < 1e-6, "bearing {} for heading {}", bearing, h);
        // VMAS +x is 90° clockwise of VMAS +y.
        let ned_x = t.to_ned(VmasPos::new(len, 0.0));
        let bearing_x = ned_x.east.atan2(ned_x.north).to_degrees();
        let diff_x = (bearing_x - h - 90.0).rem_euclid(360.0);
        prop_assert!(diff_x < 1e-6 || (360.0 - diff_x) < 1e-6);
    }

    #[test]
    fn vehicle_home_is_its_local_origin(s in 0.5f64..50.0, h in -180.0f64..180.0, home in pos(), idx in 0usize..10) {
        let params = FrameParams { scale_m: s, heading_deg: h, altitude_m: 5.0, layer_step_m: 1.5, time_scale: 1.0 };
        let t = Transform::for_vehicle(&params, idx, home).expect("valid");
        let at_home = t.to_ned(home);
        prop_assert!(at_home.north.abs() < 1e-9 && at_home.east.abs() < 1e-9);
        prop_assert!((t.altitude() - (5.0 + 1.5 * idx as f64)).abs() < 1e-12);
    }
}

#[test]
fn heading_zero_is_east_north_identity() {
    let t = Transform::new(10.0, 0.0, 3.0, -2.0, 5.0, 2.0).expect("valid");
    let p = t.to_ned(VmasPos::new(1.0, 2.0));
    assert_eq!((p.north, p.east, p.down), (23.0, 8.0, -5.0));
    let v = t.vel_to_ned(VmasVel::new(1.0, 0.0));
    assert_eq!((v.north, v.east), (0.0, 5.0));
}

#[test]
fn heading_ninety_points_vmas_y_east() {
    let t = Transform::new(1.0, 90.0, 0.0, 0.0, 5.0, 1.0).expect("valid");
    let p = t.to_ned(VmasPos::new(0.0, 1.0));
    assert!((p.north).abs() < 1e-12 && (p.east - 1.0).abs() < 1e-12);
    let q = t.to_ned(VmasPos::new(1.0, 0.0));
    assert!(
        (q.north + 1.0).abs() < 1e-12 && q.east.abs() < 1e-12,
        "VMAS +x is south"
    );
}

#[test]
fn invalid_parameters_name_the_field() {
    let err = Transform::new(f64::NAN, 0.0, 0.0, 0.0, 5.0, 1.0).expect_err("NaN scale");
    assert!(err.to_string().contains("scale_m"), "{err}");
    let err = Transform::new(1.0, 0.0, 0.0, 0.0, 5.0, 0.0).expect_err("zero time scale");
    assert!(err.to_string().contains("time_scale"), "{err}");
    let err = Transform::new(1.0, 0.0, f64::INFINITY, 0.0, 5.0, 1.0).expect_err("inf origin");
    assert!(err.to_string().contains("origin_n"), "{err}");
}
