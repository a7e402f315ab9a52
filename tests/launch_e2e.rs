//! The launch gate over real processes and sockets: `laei mock-px4`, a primary `laei mothership`,
//! one `laei bridge` started without `--auto-launch`, and the operator's console. The bridge stays
//! on the ground, reporting its checklist, until `laei fleet launch` launches it; a launch that the
//! checklist blocks is refused, naming the check, and `--force` overrides only what an operator may.

use std::time::{Duration, Instant};

mod common;
use common::{fleet_at as fleet, mock_vehicle, text};

#[test]
fn a_bridge_without_auto_launch_stays_on_the_ground_until_the_console_launches_it() {
    let world = common::OneUav::start();
    let (control, admin) = (world.control.clone(), world.admin.clone());

    // Ready on the ground: PX4 ready, the supervisor heard; only the absent neighbours no-go.
    let start_t = Instant::now();
    let status = loop {
        let o = fleet(&admin, &["--json", "status"]);
        if o.status.success() {
            let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
            let u = v["uavs"]
                .as_array()
                .and_then(|a| a.iter().find(|u| u["id"] == 1).cloned());
            if let Some(u) = u
                && u["phase"] == "ready"
                && u["checks"]["px4_prearm"] == "go"
                && u["checks"]["supervisor"] == "go"
            {
                break u;
            }
        }
        assert!(
            start_t.elapsed() < Duration::from_secs(30),
            "the bridge never reported ready"
        );
        std::thread::sleep(Duration::from_millis(300));
    };
    assert_eq!(status["checks"]["neighbors"], "no-go", "{status}");
    assert_eq!(status["checks"]["fleet_match"], "go", "{status}");
    assert_eq!(status["go"], false, "{status}");
    assert_eq!(status["px4_mode"], "AUTO.LOITER", "{status}");
    // Ten seconds on the ground: nothing armed it.
    std::thread::sleep(Duration::from_secs(10));
    let v = mock_vehicle(&control, 1);
    assert_eq!(v["armed"], false, "{v}");
    let table = text(&fleet(&admin, &["status"]));
    assert!(table.contains("no-go: neighbors"), "{table}");

    // A launch the checklist blocks is refused by the mothership, naming the check.
    let refused = fleet(&admin, &["launch", "1"]);
    assert!(!refused.status.success(), "{}", text(&refused));
    assert!(text(&refused).contains("neighbors"), "{}", text(&refused));
    assert_eq!(mock_vehicle(&control, 1)["armed"], false);

    // Forced past the neighbours (an operator's call): the UAV's own answer, then it arms.
    let forced = fleet(&admin, &["launch", "1", "--force"]);
    assert!(forced.status.success(), "{}", text(&forced));
    assert!(
        text(&forced).contains("UAV 1: launched"),
        "{}",
        text(&forced)
    );
    let t = Instant::now();
    while mock_vehicle(&control, 1)["armed"] != true {
        assert!(
            t.elapsed() < Duration::from_secs(20),
            "not armed after the launch"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
}
