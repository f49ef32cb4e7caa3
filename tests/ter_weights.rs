//! The shipped TER weights (weights/ter.safetensors, manifest weights/ter.json) recompute
//! their held-out metric: MPJPE on the fixed synthetic set of S9/S11 rigs and held-out
//! motions (`ter_train::held_out_set`). Needs the feature `learned`.
#![cfg(feature = "learned")]

use gcpose::learned::scenes::default_motion_dir;
use gcpose::learned::ter_train::{Metrics, evaluate, held_out_set, load_with_manifest};
use std::path::Path;

#[test]
fn shipped_ter_weights_reproduce_their_held_out_metric() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let weights = root.join("weights/ter.safetensors");
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(root.join("weights/ter.json")).unwrap())
            .unwrap();
    let Some(dir) = default_motion_dir() else {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "CI must have the shared mocap folder"
        );
        return;
    };
    let want: Metrics = serde_json::from_value(manifest["metrics"]["held_out"].clone()).unwrap();
    tch::set_num_threads(1);
    let (_vs, ter) = load_with_manifest(&weights).unwrap();
    let got = evaluate(&ter, &held_out_set(&dir).unwrap()).unwrap();
    assert_eq!(got.sequences, want.sequences);
    // The data and the classical baselines are f64 and deterministic; the TER runs in f32.
    assert!(
        (got.per_frame_mm - want.per_frame_mm).abs() < 1e-6,
        "{got:?} vs {want:?}"
    );
    assert!(
        (got.butterworth_mm - want.butterworth_mm).abs() < 1e-6,
        "{got:?} vs {want:?}"
    );
    assert!(
        (got.ter_mm - want.ter_mm).abs() < 0.01,
        "{got:?} vs {want:?}"
    );
    // And the shipped TER does what it is for: it improves on per-frame triangulation.
    assert!(got.ter_mm < got.per_frame_mm, "{got:?}");
    // The weights stay within the size the issue allows for them.
    assert!(std::fs::metadata(&weights).unwrap().len() < 3_000_000);
}
