//! `gcpose calibrate --temporal` (the temporal filter after the motion pass) and `gcpose
//! train ter`, end to end on the Pose2Sim demo.

mod common;

use common::{calibrate_demo as calibrate, stderr, trc_roughness};
use std::path::Path;

#[test]
fn butterworth_filters_the_joints_and_leaves_the_rig() {
    let (plain, filtered) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let o = calibrate(plain.path(), &["--fps", "60"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = calibrate(
        filtered.path(),
        &["--fps", "60", "--temporal", "butterworth"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let rep: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(filtered.path().join("report.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(rep["temporal"]["method"], "butterworth");
    let shift = rep["temporal"]["mean_shift_m"].as_f64().unwrap();
    // The demo's joints move by millimetres, not by nothing and not by decimetres.
    assert!(shift > 1e-4 && shift < 0.05, "{shift}");
    let read = |d: &Path, n: &str| std::fs::read_to_string(d.join(n)).unwrap();
    assert_eq!(
        read(plain.path(), "calibration.toml"),
        read(filtered.path(), "calibration.toml"),
        "the rig moved"
    );
    let (s, r) = (
        trc_roughness(&filtered.path().join("points3d.trc")),
        trc_roughness(&plain.path().join("points3d.trc")),
    );
    assert!(s < 0.8 * r, "roughness {s} with the filter, {r} without");
}

#[test]
fn a_bad_temporal_filter_is_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let o = calibrate(dir.path(), &["--temporal", "kalman"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--temporal kalman"), "{}", stderr(&o));
    // A cut-off above half the frame rate (6 Hz at 10 Hz), named.
    let o = calibrate(dir.path(), &["--fps", "10", "--temporal", "butterworth"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("half the frame rate"), "{}", stderr(&o));
    assert!(!dir.path().join("calibration.toml").exists());
}

#[cfg(not(feature = "learned"))]
#[test]
fn without_the_feature_ter_exits_2_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let o = calibrate(dir.path(), &["--temporal", "ter"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("feature `learned`"), "{}", stderr(&o));
    let out = dir.path().join("ter.safetensors");
    let o = common::gcpose(&["train", "ter", "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("feature `learned`"), "{}", stderr(&o));
    assert!(!out.exists());
}

#[cfg(feature = "learned")]
#[test]
fn ter_weights_for_another_layout_are_refused_before_the_run() {
    // The shipped TER reads Human3.6M-17 joints; the demo has BODY_25B.
    let dir = tempfile::tempdir().unwrap();
    let o = calibrate(dir.path(), &["--temporal", "ter"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("25"), "{}", stderr(&o));
    let o = calibrate(
        dir.path(),
        &[
            "--temporal",
            "ter",
            "--ter-weights",
            "/nonexistent.safetensors",
        ],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("/nonexistent.safetensors"),
        "{}",
        stderr(&o)
    );
}
