//! End-to-end tests of `gcpose check` on the bundled Pose2Sim demo (real OpenPose detections,
//! real Qualisys calibration), against the numpy/OpenCV reference fixture
//! `tests/fixtures/pose2sim_demo_check_reference.json` written by
//! `scripts/reference_check.py`, and on broken copies of it built in temporary folders.

mod common;

use common::{demo_calibration, demo_keypoints, gcpose, json, root, stderr};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Output;

fn check(cal: &Path, kp: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "check",
        "--calibration",
        cal.to_str().expect("utf-8 path"),
        "--keypoints",
        kp.to_str().expect("utf-8 path"),
    ];
    args.extend_from_slice(extra);
    gcpose(&args)
}

/// Asserts a bad-input failure: exit code 2, nothing on stdout, and every `needle` in stderr.
#[track_caller]
fn assert_bad_input(o: &Output, needles: &[&str]) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(2), "exit status, stderr: {err}");
    assert!(o.stdout.is_empty(), "stdout must stay empty on error");
    for n in needles {
        assert!(err.contains(n), "stderr should name {n}:\n{err}");
    }
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("mkdir");
    for entry in std::fs::read_dir(from).expect("read dir") {
        let entry = entry.expect("entry");
        let target = to.join(entry.file_name());
        if entry.path().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).expect("copy");
        }
    }
}

/// A writable copy of the demo keypoints: `(tempdir guard, keypoint folder)`.
fn demo_copy() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().expect("temp dir");
    let kp = dir.path().join("pose");
    copy_dir(&demo_keypoints(), &kp);
    (dir, kp)
}

fn rel_diff(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn demo_agrees_with_the_numpy_opencv_reference() {
    let text =
        std::fs::read_to_string(root().join("tests/fixtures/pose2sim_demo_check_reference.json"))
            .expect("fixture");
    let reference: Value = serde_json::from_str(&text).expect("fixture is JSON");
    let out = json(&check(
        &demo_calibration(),
        &demo_keypoints(),
        &["--json", "--layout", "body25b"],
    ));

    // Like for like: the fixture was made with the same settings.
    let (s, rs) = (&out["settings"], &reference["settings"]);
    assert_eq!(s["confidence_threshold"], rs["confidence_threshold"]);
    assert_eq!(
        s["min_selection_correspondences"],
        rs["min_selection_correspondences"]
    );
    assert_eq!(s["person_selection"], rs["person_selection"]);
    assert_eq!(out["frames_used"], reference["frames_used"]);

    let cams = out["cameras"].as_array().expect("cameras");
    let ref_cams = reference["cameras"].as_array().expect("cameras");
    assert_eq!(cams.len(), 4);
    assert_eq!(cams.len(), ref_cams.len());
    for (c, r) in cams.iter().zip(ref_cams) {
        assert_eq!(c["name"], r["name"]);
        assert_eq!(c["keypoint_folder"], r["keypoint_folder"]);
        // The same subjects and joints were used (exact counts), ...
        assert_eq!(c["reprojected"], r["reprojected"], "{}", c["name"]);
        // ... and the medians agree to 1 %.
        let (a, b) = (
            c["median_reprojection_px"].as_f64().expect("number"),
            r["median_reprojection_px"].as_f64().expect("number"),
        );
        assert!(rel_diff(a, b) < 0.01, "{}: {a} vs reference {b}", c["name"]);
    }
    let pairs = out["pairs"].as_array().expect("pairs");
    let ref_pairs = reference["pairs"].as_array().expect("pairs");
    assert_eq!(pairs.len(), 6);
    assert_eq!(pairs.len(), ref_pairs.len());
    for (p, r) in pairs.iter().zip(ref_pairs) {
        assert_eq!(p["cameras"], r["cameras"]);
        assert_eq!(
            p["correspondences"], r["correspondences"],
            "{}",
            p["cameras"]
        );
        let (a, b) = (
            p["median_sampson_px"].as_f64().expect("number"),
            r["median_sampson_px"].as_f64().expect("number"),
        );
        assert!(
            rel_diff(a, b) < 0.01,
            "{}: {a} vs reference {b}",
            p["cameras"]
        );
    }
    let (a, b) = (
        out["median_reprojection_px"].as_f64().expect("number"),
        reference["median_reprojection_px"]
            .as_f64()
            .expect("number"),
    );
    assert!(rel_diff(a, b) < 0.01, "overall {a} vs {b}");
    // GB-2 / GB-3 / GB-4 means against numpy's independent tensors and Macaulay matrices.
    for k in ["gb2_mean", "gb3_mean", "gb4_mean"] {
        let (a, b) = (
            out[k].as_f64().expect("number"),
            reference[k].as_f64().expect("number"),
        );
        assert!(rel_diff(a, b) < 0.01, "{k}: {a} vs {b}");
    }
}

#[test]
fn demo_text_output_lists_pairs_cameras_and_notes() {
    let o = check(&demo_calibration(), &demo_keypoints(), &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8(o.stdout).expect("utf-8");
    for needle in [
        "cam_01 - cam_02",
        "cam_03 - cam_04",
        "cam4_json",
        "median Sampson px",
        "median reproj px",
        "100 frames used, 0 frames dropped",
        "GB-2 mean: 1.41",
        "frames hold several people",
    ] {
        assert!(text.contains(needle), "missing {needle:?} in:\n{text}");
    }
}

#[test]
fn frames_missing_in_one_camera_are_left_out_with_a_note() {
    let (_guard, kp) = demo_copy();
    for f in 10..15 {
        std::fs::remove_file(kp.join(format!("cam3_json/cam03.{f:04}.json"))).expect("rm");
    }
    let o = check(&demo_calibration(), &kp, &["--json"]);
    let out = json(&o);
    assert_eq!(out["frames_used"], 95);
    assert_eq!(out["frames_dropped"], 5);
    let notes: Vec<&str> = out["notes"]
        .as_array()
        .expect("notes")
        .iter()
        .filter_map(Value::as_str)
        .collect();
    assert!(
        notes
            .iter()
            .any(|n| n.starts_with("5 frames left out") && n.contains("10, 11, 12, 13, 14")),
        "{notes:?}"
    );
    let text = check(&demo_calibration(), &kp, &[]);
    assert!(String::from_utf8_lossy(&text.stdout).contains("5 frames left out"));
}

#[test]
fn malformed_json_is_refused_naming_the_file() {
    let (_guard, kp) = demo_copy();
    let bad = kp.join("cam2_json/cam02.0042.json");
    std::fs::write(
        &bad,
        "{\"version\":1.3,\"people\":[{\"pose_keypoints_2d\":[1,2",
    )
    .expect("write");
    let o = check(&demo_calibration(), &kp, &["--json"]);
    assert_bad_input(
        &o,
        &[bad.to_str().expect("utf-8"), "malformed OpenPose JSON"],
    );
}

#[test]
fn missing_people_field_is_refused_naming_the_file() {
    let (_guard, kp) = demo_copy();
    let bad = kp.join("cam1_json/cam01.0003.json");
    std::fs::write(&bad, "{\"version\":1.3}").expect("write");
    let o = check(&demo_calibration(), &kp, &[]);
    assert_bad_input(&o, &[bad.to_str().expect("utf-8"), "people"]);
}

#[test]
fn missing_camera_folder_is_refused_naming_both_inputs() {
    let (_guard, kp) = demo_copy();
    std::fs::remove_dir_all(kp.join("cam4_json")).expect("rm");
    let cal = demo_calibration();
    let o = check(&cal, &kp, &["--json"]);
    assert_bad_input(
        &o,
        &[
            cal.to_str().expect("utf-8"),
            kp.to_str().expect("utf-8"),
            "4 cameras",
            "3 camera folders",
        ],
    );
}

#[test]
fn missing_keypoint_folder_is_refused_naming_it() {
    let dir = tempfile::tempdir().expect("temp dir");
    let kp = dir.path().join("no_such_pose");
    let o = check(&demo_calibration(), &kp, &[]);
    assert_bad_input(&o, &[kp.to_str().expect("utf-8")]);
}

#[test]
fn disagreeing_keypoint_counts_are_refused_naming_the_file() {
    let (_guard, kp) = demo_copy();
    let bad = kp.join("cam3_json/cam03.0050.json");
    let values: Vec<String> = (0..24 * 3).map(|i| format!("{}", i % 3 + 1)).collect();
    std::fs::write(
        &bad,
        format!(
            "{{\"people\":[{{\"pose_keypoints_2d\":[{}]}}]}}",
            values.join(",")
        ),
    )
    .expect("write");
    // Against the layout ...
    let o = check(&demo_calibration(), &kp, &["--layout", "body25b"]);
    assert_bad_input(
        &o,
        &[
            bad.to_str().expect("utf-8"),
            "24 keypoints",
            "body25b has 25",
        ],
    );
    // ... and, without a layout, against the other files.
    let o = check(&demo_calibration(), &kp, &[]);
    assert_bad_input(
        &o,
        &[bad.to_str().expect("utf-8"), "24 keypoints", "has 25"],
    );
    // A layout that disagrees with every file.
    let o = check(
        &demo_calibration(),
        &demo_keypoints(),
        &["--layout", "coco17"],
    );
    assert_bad_input(&o, &["cam01.0000.json", "25 keypoints", "coco17 has 17"]);
}

#[test]
fn calibration_with_fewer_cameras_than_folders_is_refused() {
    let dir = tempfile::tempdir().expect("temp dir");
    let text = std::fs::read_to_string(demo_calibration()).expect("demo calibration");
    let start = text.find("[cam_04]").expect("cam_04 table");
    let end = text.find("[metadata]").expect("metadata table");
    let cal = dir.path().join("three_cameras.toml");
    std::fs::write(&cal, format!("{}{}", &text[..start], &text[end..])).expect("write");
    let o = check(&cal, &demo_keypoints(), &["--json"]);
    assert_bad_input(
        &o,
        &[
            cal.to_str().expect("utf-8"),
            "3 cameras",
            "4 camera folders",
        ],
    );
}

#[test]
fn malformed_calibration_names_file_section_and_field() {
    let dir = tempfile::tempdir().expect("temp dir");
    let text = std::fs::read_to_string(demo_calibration()).expect("demo calibration");
    let cal = dir.path().join("calibration.toml");
    let broken = text.replacen(
        "matrix = [ [ 1673.729614265625, 0.0, 534.494567875], [ 0.0, 1673.79724121875, 963.225891109375], [ 0.0, 0.0, 1.0]]",
        "matrix = [ [ 1673.7, 0.0], [ 0.0, 1673.8, 963.2]]",
        1,
    );
    assert_ne!(broken, text);
    std::fs::write(&cal, broken).expect("write");
    let o = check(&cal, &demo_keypoints(), &[]);
    assert_bad_input(
        &o,
        &[
            cal.to_str().expect("utf-8"),
            "[cam_02] matrix: expected 3x3 numbers",
        ],
    );
}

#[test]
fn unknown_layout_is_refused_listing_the_valid_ones() {
    let o = check(
        &demo_calibration(),
        &demo_keypoints(),
        &["--layout", "body26"],
    );
    assert_bad_input(
        &o,
        &[
            "body26", "coco17", "h36m17", "body25", "body25b", "coco19", "halpe26",
        ],
    );
}

#[test]
fn bad_confidence_is_refused() {
    let o = check(
        &demo_calibration(),
        &demo_keypoints(),
        &["--confidence", "1.5"],
    );
    assert_bad_input(&o, &["--confidence"]);
}

/// Every key path of a JSON value: `a.b`, arrays of objects as `a[]`, `a[].b`. A key that holds
/// an object is only listed through its members (`settings.layout`, not `settings`).
fn key_paths(v: &Value, prefix: &str, out: &mut std::collections::BTreeSet<String>) {
    match v {
        Value::Object(m) => {
            for (k, v) in m {
                let p = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                let array_of_objects = v.as_array().is_some_and(|a| a.iter().any(Value::is_object));
                if !v.is_object() && !array_of_objects {
                    out.insert(p.clone());
                }
                key_paths(v, &p, out);
            }
        }
        Value::Array(a) => {
            if let Some(first) = a.iter().find(|x| x.is_object()) {
                let p = format!("{prefix}[]");
                out.insert(p.clone());
                key_paths(first, &p, out);
            }
        }
        _ => {}
    }
}

#[test]
fn readme_documents_every_json_key_and_the_ci_test_command() {
    let readme = std::fs::read_to_string(root().join("README.md")).expect("README.md");
    // The `gcpose check` section only (other commands document their own keys).
    let start = readme
        .find("\n## `gcpose check`")
        .expect("README has a gcpose check section");
    let section = &readme[start + 1..];
    let section = section[3..]
        .find("\n## ")
        .map_or(section, |end| &section[..end + 3]);
    let documented: std::collections::BTreeSet<String> = section
        .lines()
        .filter_map(|l| l.strip_prefix("| `"))
        .filter_map(|l| l.split_once('`').map(|(k, _)| k.to_string()))
        .collect();
    let out = json(&check(&demo_calibration(), &demo_keypoints(), &["--json"]));
    let mut actual = std::collections::BTreeSet::new();
    key_paths(&out, "", &mut actual);
    assert_eq!(
        documented, actual,
        "README's --json table and the output differ"
    );

    let ci = std::fs::read_to_string(root().join(".ci/run")).expect(".ci/run");
    let test_line = "cargo test --all-targets --all-features";
    assert!(
        ci.lines()
            .any(|l| l.trim() == test_line
                || l.trim().starts_with(&format!("{test_line} 2>&1 | tee"))),
        ".ci/run runs {test_line}"
    );
    assert!(
        readme.contains("bash .ci/run"),
        "README's quick start runs .ci/run"
    );
}
