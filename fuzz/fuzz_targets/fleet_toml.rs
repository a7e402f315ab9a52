//! `fleet.toml` parsing and validation (`Fleet::from_toml`, what `Fleet::load` does with the
//! file's text). Whatever the text, no panic; a fleet that validates must be usable: every UAV's
//! transform exists and maps its start and goal to finite NED positions and back, every bridge
//! configuration builds and its core runs, and the fleet written back (`to_toml`) validates again
//! to the same fleet.
#![no_main]

use laei_bridge::{Bridge, BridgeConfig};
use laei_config::Fleet;
use libfuzzer_sys::fuzz_target;
use std::time::Duration;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(fleet) = Fleet::from_toml(text, "fuzz.toml") else {
        return;
    };
    for (i, u) in fleet.uavs.iter().enumerate() {
        let t = fleet
            .transform_for(i)
            .unwrap_or_else(|e| panic!("uav[{i}] validated but has no transform: {e}"));
        for (what, p) in [("start", u.start()), ("goal", u.goal())] {
            let ned = t.to_ned(p);
            assert!(ned.is_finite(), "uav[{i}].{what} {p:?} maps to {ned:?}");
            assert!(
                t.to_vmas(ned).is_finite(),
                "uav[{i}].{what} does not map back"
            );
        }
        assert!(t.scale().is_finite() && t.altitude().is_finite() && t.time_scale() > 0.0);
        let cfg = BridgeConfig::from_fleet(&fleet, u.id)
            .unwrap_or_else(|e| panic!("uav[{i}] validated but its bridge does not build: {e}"));
        let mut bridge = Bridge::new(cfg);
        for step in 0..3 {
            let _ = bridge.tick(Duration::from_millis(20 * step));
        }
    }
    let written = fleet.to_toml();
    let again = Fleet::from_toml(&written, "written.toml")
        .unwrap_or_else(|e| panic!("a valid fleet written back does not validate: {e}\n{written}"));
    assert_eq!(again.to_toml(), written, "writing the fleet is not stable");
});
