//! The model metadata loader (`Metadata::parse`, what `Metadata::load` and `Policy::load` do
//! with `metadata.json`'s text). Whatever the text, no panic; metadata that validates must feed
//! the observation builder and the normalisation with finite, clipped numbers, and written back
//! as JSON it loads again to the same metadata.
#![no_main]

use laei_policy::Metadata;
use laei_policy::observation::{Body, Disc, OBS_DIM, ObservationBuilder, normalise};
use laei_transforms::{VmasPos, VmasVel};
use libfuzzer_sys::fuzz_target;
use serde_json::Value;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(meta) = Metadata::parse(text, Path::new("fuzz/metadata.json")) else {
        return;
    };
    let mut builder = ObservationBuilder::new(meta.obs_spec());
    let me = Body {
        pos: VmasPos::new(-1.0, 0.5),
        vel: VmasVel::new(0.1, -0.2),
    };
    let other = Body {
        pos: VmasPos::new(-0.9, 0.45),
        vel: VmasVel::new(0.0, 0.1),
    };
    let disc = Disc {
        center: VmasPos::new(0.0, 0.0),
        radius: 0.2,
    };
    let eta = [0.15, 1.0, 0.3, 2.0, 0.05, 0.0];
    let mut obs = [0.0; OBS_DIM];
    builder.build(me, VmasPos::new(1.0, 1.0), &[other], &[disc], eta, &mut obs);
    assert!(obs.iter().all(|x| x.is_finite()), "observation {obs:?}");
    let mut input = [0f32; OBS_DIM];
    normalise(
        &obs,
        &meta.obs_mean,
        &meta.obs_std,
        meta.obs_clip,
        &mut input,
    );
    let clip = meta.obs_clip as f32;
    assert!(
        input.iter().all(|x| x.is_finite() && x.abs() <= clip),
        "normalised input {input:?} (clip {clip})"
    );
    let json = serde_json::to_string(&meta).expect("metadata serialises");
    let again = Metadata::parse(&json, Path::new("written.json"))
        .unwrap_or_else(|e| panic!("valid metadata written back does not load: {e}\n{json}"));
    let (a, b) = (to_value(&meta), to_value(&again));
    assert!(
        same(&a, &b),
        "metadata changed when written and read back:\n{a}\n{b}"
    );
});

fn to_value(m: &Metadata) -> Value {
    serde_json::to_value(m).expect("metadata serialises")
}

/// Equal, numbers up to a few ULP: serde_json (without its `float_roundtrip` feature, which the
/// workspace does not enable) may read a decimal back one ULP off (docs/fuzzing.md). Harmless:
/// the model sees f32.
fn same(a: &Value, b: &Value) -> bool {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => match (x.as_f64(), y.as_f64()) {
            (Some(x), Some(y)) => {
                x == y || (x - y).abs() <= 4.0 * f64::EPSILON * x.abs().max(y.abs())
            }
            _ => x == y,
        },
        (Value::Array(x), Value::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(x, y)| same(x, y))
        }
        (Value::Object(x), Value::Object(y)) => {
            x.len() == y.len() && x.iter().all(|(k, v)| y.get(k).is_some_and(|w| same(v, w)))
        }
        _ => a == b,
    }
}
