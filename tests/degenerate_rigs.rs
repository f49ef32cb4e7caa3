//! Issue 14, section 1: rigs and motions that cannot give a meaningful answer are refused
//! with a message that says why, instead of figures that read as results (`inf`, `NaN`, an
//! unchanged cost, "0.000 %", a dataset no camera sees).

mod common;

use common::{demo_calibration, demo_keypoints, gcpose, root, stderr};
use gcpose::io::calibration;
use std::path::Path;
use std::process::Output;

/// The demo's reference rig with every camera moved to camera 1's pose.
fn identical_cameras(dir: &Path) -> std::path::PathBuf {
    let mut rig = calibration::read(&demo_calibration()).expect("reference");
    let pose = rig.cameras[0].pose;
    for c in rig.cameras.iter_mut() {
        c.pose = pose;
    }
    let path = dir.join("identical.toml");
    std::fs::write(&path, calibration::to_toml_string(&rig).expect("TOML")).expect("write");
    path
}

#[track_caller]
fn assert_refused(o: &Output, needles: &[&str]) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    for n in needles {
        assert!(err.contains(n), "stderr should say {n}:\n{err}");
    }
    assert!(!err.contains("NaN") && !err.contains("inf "), "{err}");
}

#[test]
fn check_on_a_rig_whose_centres_coincide_says_it_is_degenerate() {
    let dir = tempfile::tempdir().expect("temp dir");
    let cal = identical_cameras(dir.path());
    let o = gcpose(&[
        "check",
        "--calibration",
        cal.to_str().expect("utf-8"),
        "--keypoints",
        demo_keypoints().to_str().expect("utf-8"),
        "--layout",
        "body25b",
    ]);
    assert_refused(&o, &["degenerate", "same centre"]);
    assert!(o.stdout.is_empty());
}

#[test]
fn refine_on_a_rig_of_identical_cameras_fails_instead_of_succeeding() {
    let dir = tempfile::tempdir().expect("temp dir");
    let cal = identical_cameras(dir.path());
    let out = dir.path().join("out");
    let o = gcpose(&[
        "refine",
        "--calibration",
        cal.to_str().expect("utf-8"),
        "--keypoints",
        demo_keypoints().to_str().expect("utf-8"),
        "--layout",
        "body25b",
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    assert_refused(&o, &["degenerate", "same centre"]);
    assert!(!out.join("calibration.toml").exists());
}

#[test]
fn eval_against_a_reference_of_zero_diameter_is_refused() {
    let dir = tempfile::tempdir().expect("temp dir");
    let reference = identical_cameras(dir.path());
    let o = gcpose(&[
        "eval",
        "--calibration",
        demo_calibration().to_str().expect("utf-8"),
        "--reference",
        reference.to_str().expect("utf-8"),
    ]);
    assert_refused(&o, &["the reference rig", "same centre"]);
    assert!(!String::from_utf8_lossy(&o.stdout).contains("0.000"));
}

/// One `1e308` in a BVH frame moved the whole take's placement out of every camera's view, and
/// `synth` wrote a dataset that no camera sees, with exit 0.
#[test]
fn synth_refuses_a_motion_with_a_corrupt_channel_value_naming_the_frame() {
    let dir = tempfile::tempdir().expect("temp dir");
    let text = std::fs::read_to_string(root().join("data/mocap/cmu/131_01.bvh")).expect("bvh");
    let motion_at = text.find("Frame Time:").expect("MOTION section");
    let (head, tail) = text.split_at(motion_at);
    let mut lines: Vec<String> = tail.lines().map(str::to_string).collect();
    // Line 0 is "Frame Time: ..."; frame 40 is line 41. Its first channel is the root's x.
    let mut values: Vec<String> = lines[41].split_whitespace().map(str::to_string).collect();
    values[0] = "1e308".into();
    lines[41] = values.join(" ");
    let bvh = dir.path().join("corrupt.bvh");
    std::fs::write(&bvh, format!("{head}{}\n", lines.join("\n"))).expect("write");
    let out = dir.path().join("scene");
    let o = gcpose(&[
        "synth",
        "--rig",
        "h36m:S9",
        "--motion",
        bvh.to_str().expect("utf-8"),
        "--layout",
        "body25b",
        "--frames",
        "100",
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("corrupt.bvh") && err.contains("frame 40 "),
        "{err}"
    );
    assert!(
        !out.join("pose").exists(),
        "no dataset from a corrupt motion"
    );
}
