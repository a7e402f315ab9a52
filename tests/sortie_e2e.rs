//! Sortie after sortie over real processes (issue 29): `laei mock-px4`, a primary `laei
//! mothership` and one `laei bridge`, nothing restarted. Each `laei fleet launch` flies a sortie
//! to a landing; once landed and disarmed the bridge is ready again, though PX4 is left in
//! OFFBOARD on the ground (where it refuses to arm without an offboard signal: the launch's
//! priming stream is that signal), and the next launch flies again.

use std::time::{Duration, Instant};

mod common;
use common::{fleet_at as fleet, mock_vehicle, text};

/// UAV 1 as the mothership reports it.
fn uav1(admin: &str) -> Option<serde_json::Value> {
    let o = fleet(admin, &["--json", "status"]);
    if !o.status.success() {
        return None;
    }
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).ok()?;
    v["uavs"]
        .as_array()
        .and_then(|a| a.iter().find(|u| u["id"] == 1).cloned())
}

fn wait_for(what: &str, within: Duration, mut f: impl FnMut() -> bool) {
    let t = Instant::now();
    while !f() {
        assert!(t.elapsed() < within, "{what}: not within {within:?}");
        std::thread::sleep(Duration::from_millis(300));
    }
}

#[test]
fn three_sorties_in_a_row_without_restarting_anything() {
    let world = common::OneUav::start();
    let (control, admin) = (world.control.clone(), world.admin.clone());
    for sortie in 1..=3 {
        // Ready on the ground, PX4's checks passing or deferred to the launch's stream.
        wait_for(
            &format!("ready for sortie {sortie}"),
            Duration::from_secs(40),
            || {
                uav1(&admin)
                    .is_some_and(|u| u["phase"] == "ready" && u["checks"]["px4_prearm"] != "no-go")
            },
        );
        let launched = fleet(&admin, &["launch", "1", "--force"]);
        assert!(
            launched.status.success(),
            "sortie {sortie}: {}",
            text(&launched)
        );
        wait_for(
            &format!("sortie {sortie} airborne"),
            Duration::from_secs(30),
            || mock_vehicle(&control, 1)["armed"] == true,
        );
        wait_for(
            &format!("sortie {sortie} in the mission"),
            Duration::from_secs(30),
            || uav1(&admin).is_some_and(|u| u["phase"] == "mission"),
        );
        wait_for(
            &format!("sortie {sortie} landed and disarmed"),
            Duration::from_secs(90),
            || {
                let v = mock_vehicle(&control, 1);
                v["armed"] == false
                    && uav1(&admin).is_some_and(|u| u["phase"] == "landed" || u["phase"] == "ready")
            },
        );
    }
    let v = mock_vehicle(&control, 1);
    assert_eq!(v["armed"], false, "{v}");
}
