//! Bad models and bad metadata are refused at load with a message naming what is wrong; a model
//! that outputs NaN never yields an action.

use laei_policy::{Metadata, Policy, PolicyError};
use std::path::{Path, PathBuf};

fn here() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).to_path_buf()
}

fn shipped() -> PathBuf {
    here().join("../models/laei")
}

fn fixture(name: &str) -> PathBuf {
    here().join("tests/fixtures").join(name)
}

fn load_err(onnx: &Path, meta: &Path) -> String {
    match Policy::load(onnx, meta) {
        Ok(_) => panic!("{} loaded", onnx.display()),
        Err(e) => {
            let mut s = e.to_string();
            let mut src = std::error::Error::source(&e);
            while let Some(x) = src {
                s.push_str(&format!(": {x}"));
                src = x.source();
            }
            s
        }
    }
}

#[test]
fn a_model_with_the_wrong_input_shape_is_refused_naming_both() {
    let e = load_err(
        &fixture("wrong-input.onnx"),
        &shipped().join("metadata.json"),
    );
    assert!(e.contains("40") && e.contains("50"), "{e}");
    assert!(e.contains("does not match its metadata"), "{e}");
}

#[test]
fn a_model_with_the_wrong_output_shape_is_refused_naming_both() {
    let e = load_err(
        &fixture("wrong-output.onnx"),
        &shipped().join("metadata.json"),
    );
    assert!(e.contains("[1, 3]") && e.contains("[1, 2]"), "{e}");
}

#[test]
fn a_truncated_model_is_refused() {
    let dir = tempfile::tempdir().expect("tempdir");
    let bytes = std::fs::read(shipped().join("policy.onnx")).expect("model");
    let cut = dir.path().join("policy.onnx");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).expect("write");
    let e = load_err(&cut, &shipped().join("metadata.json"));
    assert!(e.contains("cannot load the ONNX model"), "{e}");
}

#[test]
fn a_missing_model_names_the_path() {
    let e = load_err(
        Path::new("/nonexistent/policy.onnx"),
        &shipped().join("metadata.json"),
    );
    assert!(e.contains("/nonexistent/policy.onnx"), "{e}");
}

#[test]
fn nan_output_never_becomes_an_action() {
    let mut p = Policy::load(
        &fixture("nan-output.onnx"),
        &shipped().join("metadata.json"),
    )
    .expect("shapes are right");
    let obs = vec![0.1; 50];
    assert!(matches!(p.act(&obs), Err(PolicyError::NonFinite(_))));
    assert!(matches!(
        p.infer_batch(&vec![0.0f32; 100]),
        Err(PolicyError::NonFinite(_))
    ));
}

#[test]
fn a_nan_observation_never_becomes_an_action() {
    let mut p = Policy::load_dir(&shipped()).expect("policy");
    let mut obs = vec![0.0; 50];
    obs[3] = f64::NAN;
    assert!(matches!(
        p.act(&obs),
        Err(PolicyError::NonFiniteObservation { index: 3, .. })
    ));
    obs[3] = f64::INFINITY;
    assert!(p.act(&obs).is_err());
    assert!(matches!(
        p.act(&[0.0; 10]),
        Err(PolicyError::ObservationLength { got: 10, want: 50 })
    ));
}

fn meta_text() -> String {
    std::fs::read_to_string(shipped().join("metadata.json")).expect("metadata")
}

fn meta_err(edit: impl FnOnce(&mut serde_json::Value)) -> String {
    let mut v: serde_json::Value = serde_json::from_str(&meta_text()).expect("json");
    edit(&mut v);
    match Metadata::parse(&v.to_string(), Path::new("edited.json")) {
        Ok(_) => panic!("accepted"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn bad_metadata_is_refused_naming_the_field() {
    let e = meta_err(|v| v["obs_dim"] = 40.into());
    assert!(e.contains("obs_dim") && e.contains("40"), "{e}");
    let e = meta_err(|v| v["obs_std"][7] = 0.0.into());
    assert!(e.contains("obs_std[7]"), "{e}");
    let e = meta_err(|v| v["layout"][1]["offset"] = 3.into());
    assert!(e.contains("layout"), "{e}");
    let e = meta_err(|v| v["physics"]["drag"] = 1.5.into());
    assert!(e.contains("physics.drag"), "{e}");
    let e = meta_err(|v| v["format"] = "other/2".into());
    assert!(e.contains("format"), "{e}");
    let e = meta_err(|v| {
        v["obs_mean"].as_array_mut().expect("array").pop();
    });
    assert!(e.contains("obs_mean") && e.contains("49"), "{e}");
}

#[test]
fn truncated_metadata_is_refused() {
    let text = meta_text();
    let e = Metadata::parse(&text[..text.len() / 2], Path::new("cut.json"))
        .expect_err("truncated")
        .to_string();
    assert!(e.contains("cut.json"), "{e}");
}
