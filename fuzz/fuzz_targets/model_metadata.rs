//! The model metadata loader (`Metadata::parse`, what `Metadata::load` and `Policy::load` do
//! with `metadata.json`'s text). Whatever the text, no panic; metadata that validates must feed
//! the observation builder and the normalisation with finite, clipped numbers, and written back
//! as JSON it loads again to the same metadata.
#![no_main]

use laei_policy::Metadata;
use laei_policy::observation::{Body, Disc, OBS_DIM, ObservationBuilder, normalise};
use laei_transforms::{VmasPos, VmasVel};
use libfuzzer_sys::fuzz_target;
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
    assert_eq!(again, meta, "metadata changed when written and read back");
});
