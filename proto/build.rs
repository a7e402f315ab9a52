//! Generates the LAEI dialect (`message_definitions/laei.xml`, which includes MAVLink's
//! `common.xml`) with `mavlink-bindgen`.
//!
//! `common.xml` and the files it includes are taken from the `mavlink` crate this workspace
//! already depends on (found through `cargo metadata`), so the dialect always matches the common
//! messages the PX4 link uses. `LAEI_MAVLINK_DEFINITIONS=/path/to/message_definitions/v1.0`
//! overrides the lookup (vendored or offline builds).

use std::path::{Path, PathBuf};
use std::process::Command;

fn main() {
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets it"));
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets it"));
    let ours = manifest.join("message_definitions/laei.xml");
    println!("cargo:rerun-if-changed={}", ours.display());
    println!("cargo:rerun-if-env-changed=LAEI_MAVLINK_DEFINITIONS");
    // The generated code has optional serde/arbitrary/ts-rs derives this crate does not offer.
    println!("cargo::rustc-check-cfg=cfg(feature, values(\"serde\", \"arbitrary\", \"ts-rs\"))");

    let upstream = match std::env::var_os("LAEI_MAVLINK_DEFINITIONS") {
        Some(dir) => PathBuf::from(dir),
        None => match find_mavlink_definitions(&manifest) {
            Ok(dir) => dir,
            Err(e) => fail(&format!(
                "cannot find MAVLink's common.xml: {e}; set LAEI_MAVLINK_DEFINITIONS to a \
                 message_definitions/v1.0 directory"
            )),
        },
    };
    let defs = out.join("definitions");
    let _ = std::fs::remove_dir_all(&defs);
    if let Err(e) = std::fs::create_dir_all(&defs) {
        fail(&format!("cannot create {}: {e}", defs.display()));
    }
    for name in ["common.xml", "standard.xml", "minimal.xml"] {
        let from = upstream.join(name);
        if let Err(e) = std::fs::copy(&from, defs.join(name)) {
            fail(&format!("cannot copy {}: {e}", from.display()));
        }
    }
    if let Err(e) = std::fs::copy(&ours, defs.join("laei.xml")) {
        fail(&format!("cannot copy {}: {e}", ours.display()));
    }
    let generated = out.join("generated");
    if let Err(e) = std::fs::create_dir_all(&generated) {
        fail(&format!("cannot create {}: {e}", generated.display()));
    }
    match mavlink_bindgen::generate(
        mavlink_bindgen::XmlDefinitions::Files(vec![defs.join("laei.xml")]),
        &generated,
    ) {
        Ok(bindings) => {
            // The generated `mod.rs` gates each dialect on a `dialect-*` feature; this crate has
            // exactly one dialect and always builds it.
            let text = match std::fs::read_to_string(&bindings.mod_rs) {
                Ok(t) => t,
                Err(e) => fail(&format!("cannot read {}: {e}", bindings.mod_rs.display())),
            };
            let text = text.replace("# [cfg (feature = \"dialect-laei\")]", "");
            if let Err(e) = std::fs::write(&bindings.mod_rs, text) {
                fail(&format!("cannot write {}: {e}", bindings.mod_rs.display()));
            }
        }
        Err(e) => fail(&format!("mavlink-bindgen: {e}")),
    }
}

fn fail(msg: &str) -> ! {
    eprintln!("laei-proto build: {msg}");
    std::process::exit(1)
}

/// The `message_definitions/v1.0` directory of the `mavlink` package in this build's graph.
fn find_mavlink_definitions(manifest: &Path) -> Result<PathBuf, String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    // Only this target's packages: the others need not have been downloaded.
    let target = std::env::var("TARGET").map_err(|e| format!("TARGET: {e}"))?;
    let output = Command::new(cargo)
        .args([
            "metadata",
            "--format-version",
            "1",
            "--offline",
            "--filter-platform",
        ])
        .arg(&target)
        .current_dir(manifest)
        .output()
        .map_err(|e| format!("cargo metadata: {e}"))?;
    if !output.status.success() {
        return Err(format!(
            "cargo metadata failed: {}",
            String::from_utf8_lossy(&output.stderr)
        ));
    }
    let meta: serde_json::Value =
        serde_json::from_slice(&output.stdout).map_err(|e| format!("cargo metadata: {e}"))?;
    let packages = meta["packages"]
        .as_array()
        .ok_or("no packages in cargo metadata")?;
    for p in packages {
        if p["name"] == "mavlink" {
            let manifest_path = p["manifest_path"].as_str().ok_or("no manifest_path")?;
            let dir = Path::new(manifest_path)
                .parent()
                .ok_or("manifest_path has no parent")?
                .join("mavlink/message_definitions/v1.0");
            if dir.join("common.xml").is_file() {
                return Ok(dir);
            }
            return Err(format!("{} has no common.xml", dir.display()));
        }
    }
    Err("the mavlink package is not in this build".into())
}
