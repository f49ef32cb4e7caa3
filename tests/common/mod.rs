//! Helpers shared by the end-to-end tests of the `gcpose` binary.
// Each test binary uses a subset of these.
#![allow(dead_code)]

use serde_json::Value;
use std::path::PathBuf;
use std::process::{Command, Output};

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The demo's reference calibration (Qualisys).
pub fn demo_calibration() -> PathBuf {
    root().join("data/pose2sim-demo/calibration/Calib_qualisys.toml")
}

/// The demo's OpenPose detections.
pub fn demo_keypoints() -> PathBuf {
    root().join("data/pose2sim-demo/pose")
}

/// Runs the `gcpose` binary with `args`.
pub fn gcpose(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gcpose"))
        .args(args)
        .output()
        .expect("the gcpose binary runs")
}

/// A run's standard error, as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A successful run's standard output, parsed as one JSON object.
pub fn json(o: &Output) -> Value {
    assert!(o.status.success(), "gcpose failed: {}", stderr(o));
    serde_json::from_slice(&o.stdout).expect("stdout is one JSON object")
}
