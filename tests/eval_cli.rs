//! End-to-end tests of `gcpose eval`: the bundled demo calibration against a copy of itself
//! moved to another world by a similarity (every error about 0), 3D keypoints of the bundled
//! CMU motion mapped through the same similarity, and broken inputs.

mod common;

use common::{demo_calibration, gcpose, json, root, stderr};
use gcpose::camera::{Pose, Rig, so3};
use gcpose::eval::Similarity;
use gcpose::io::{calibration, points3d};
use gcpose::layout::Layout;
use gcpose::motion::{Bvh, CMU_UNIT_METRES, Motion, mapping};
use nalgebra::Vector3;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Output;

/// The similarity from the reference world to the test's other world.
fn other_world() -> Similarity {
    Similarity {
        scale: 0.37,
        r: so3::exp(&Vector3::new(0.4, -1.9, 2.2)),
        t: Vector3::new(3.0, -7.5, 0.25),
    }
}

/// The rig seen from the world `X' = s R X + t`: `R' = R R_s^T`, `t' = s t - R' t_s` (camera
/// coordinates scale with the world, so every projection is unchanged).
fn moved_rig(rig: &Rig, s: &Similarity) -> Rig {
    let mut out = rig.clone();
    for c in &mut out.cameras {
        let r = c.pose.r * s.r.transpose();
        c.pose = Pose::new(r, c.pose.t * s.scale - r * s.t);
    }
    out
}

/// Body-25B keypoints of every 90th frame of the bundled CMU motion (reference world).
fn truth() -> points3d::Points3d {
    let bvh = Bvh::read(&root().join("data/mocap/cmu/131_01.bvh")).expect("bundled");
    let m = Motion::from_bvh(&bvh, CMU_UNIT_METRES);
    let kp = mapping::keypoints(&m, Layout::Body25b).expect("CMU skeleton");
    let frames: Vec<Vec<Vector3<f64>>> = kp.into_iter().step_by(90).collect();
    points3d::Points3d::from_positions(Layout::Body25b, m.fps, &frames)
}

fn moved_points(p: &points3d::Points3d, s: &Similarity) -> points3d::Points3d {
    let mut out = p.clone();
    for f in &mut out.frames {
        for x in f.iter_mut().flatten() {
            *x = s.apply(x);
        }
    }
    out
}

fn path_str(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

fn eval(est: &Path, reference: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "eval",
        "--calibration",
        path_str(est),
        "--reference",
        path_str(reference),
    ];
    args.extend_from_slice(extra);
    gcpose(&args)
}

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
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

/// A temporary folder holding the moved demo rig `est.toml`, the truth `gt.json` and the moved
/// estimate `est.json`.
struct Scene {
    dir: tempfile::TempDir,
}

impl Scene {
    fn new(points: impl FnOnce(&points3d::Points3d) -> points3d::Points3d) -> Self {
        let dir = tempfile::tempdir().expect("temp dir");
        let s = other_world();
        let rig = calibration::read(&demo_calibration()).expect("demo");
        calibration::write(&dir.path().join("est.toml"), &moved_rig(&rig, &s)).expect("write");
        let gt = truth();
        points3d::write(&dir.path().join("gt.json"), &gt).expect("write");
        points3d::write(
            &dir.path().join("est.json"),
            &moved_points(&points(&gt), &s),
        )
        .expect("write");
        Self { dir }
    }
    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }
    fn run(&self, extra: &[&str]) -> Output {
        let (p, t) = (self.path("est.json"), self.path("gt.json"));
        let mut args = vec!["--points", path_str(&p), "--truth", path_str(&t)];
        args.extend_from_slice(extra);
        eval(&self.path("est.toml"), &demo_calibration(), &args)
    }
}

#[test]
fn a_rig_and_its_points_moved_by_a_similarity_have_zero_errors() {
    let scene = Scene::new(Clone::clone);
    let out = json(&scene.run(&["--json"]));
    assert_eq!(out["alignment"]["method"], "umeyama_centres");
    // The estimate lives in s(X), so estimate-to-reference scales by 1 / s.
    assert!((num(&out["alignment"]["scale"]) - 1.0 / 0.37).abs() < 1e-9);
    let cams = out["cameras"].as_array().expect("cameras");
    assert_eq!(cams.len(), 4);
    for c in cams {
        assert!(num(&c["rotation_deg"]) < 1e-6, "{c}");
        assert!(num(&c["centre_m"]) < 1e-9, "{c}");
        assert!(num(&c["centre_pct_of_diameter"]) < 1e-7, "{c}");
        assert_eq!(num(&c["focal_pct"]), 0.0, "{c}");
        assert_eq!(num(&c["principal_point_px"]), 0.0, "{c}");
    }
    let pairs = out["pairs"].as_array().expect("pairs");
    assert_eq!(pairs.len(), 6);
    for p in pairs {
        assert!(num(&p["relative_rotation_deg"]) < 1e-6, "{p}");
        assert!(num(&p["translation_direction_deg"]) < 1e-5, "{p}");
    }
    for key in [
        "rotation_deg",
        "relative_rotation_deg",
        "translation_direction_deg",
    ] {
        assert!(num(&out[key]["max"]) < 1e-5, "{key}");
    }
    assert!((num(&out["diameter_m"]) - 6.689184229703445).abs() < 1e-9);
    let p = &out["points"];
    assert_eq!(p["layout"], "body25b");
    assert_eq!(p["frames"], 12);
    assert_eq!(p["joints"], 12 * 25);
    for key in ["mpjpe_mm", "pa_mpjpe_mm", "n_mpjpe_mm"] {
        assert!(num(&p[key]) < 1e-6, "{key}: {}", p[key]);
    }
}

#[test]
fn point_errors_measure_a_known_offset_after_the_rig_alignment() {
    // 10 mm on the left wrist in every frame, in the reference world: MPJPE = 10 / 25 mm. One
    // frame and one keypoint are missing from the estimate and are left out.
    let wrist = Layout::Body25b.index_of("LWrist").expect("keypoint");
    let scene = Scene::new(|gt| {
        let mut est = gt.clone();
        for f in &mut est.frames {
            f[wrist] = f[wrist].map(|p| p + Vector3::new(0.0, 0.006, 0.008));
        }
        est.frames[3][0] = None;
        est.frames.pop();
        est.frame_numbers.pop();
        est
    });
    let out = json(&scene.run(&["--json"]));
    let p = &out["points"];
    assert_eq!(p["frames"], 11);
    assert_eq!(p["joints"], 11 * 25 - 1);
    let expected = 10.0 * 11.0 / (11.0 * 25.0 - 1.0);
    assert!((num(&p["mpjpe_mm"]) - expected).abs() < 1e-6, "{p}");
    // PA and N alignments are least-squares fits, so their mean error is at most the RMS error
    // before alignment: 10 mm / sqrt(24) in the frame with 24 keypoints, 10 / 5 in the others.
    let bound = 10.0 / 24f64.sqrt();
    let (pa, n) = (num(&p["pa_mpjpe_mm"]), num(&p["n_mpjpe_mm"]));
    assert!(pa > 0.0 && pa <= bound && n > 0.0 && n <= bound, "{p}");

    let text = scene.run(&[]);
    assert!(text.status.success(), "{}", stderr(&text));
    let text = String::from_utf8_lossy(&text.stdout);
    for needle in [
        "cam_01 - cam_04",
        "MPJPE (rig alignment) 0.40 mm",
        "rotation deg",
    ] {
        assert!(text.contains(needle), "{needle} in\n{text}");
    }
}

#[test]
fn a_calibration_with_a_missing_field_is_refused_naming_file_camera_and_field() {
    let dir = tempfile::tempdir().expect("temp dir");
    let text = std::fs::read_to_string(demo_calibration()).expect("demo");
    let line = "translation = [ -0.11152829000000017, 0.7766184800000001, 3.0675519599999994]";
    assert!(text.contains(line), "the demo changed");
    let broken = dir.path().join("broken.toml");
    std::fs::write(&broken, text.replacen(line, "", 1)).expect("write");
    let o = eval(&broken, &demo_calibration(), &[]);
    assert_bad_input(&o, &["broken.toml", "[cam_02] translation: missing"]);
    // As the reference too.
    let o = eval(&demo_calibration(), &broken, &["--json"]);
    assert_bad_input(&o, &["broken.toml", "[cam_02] translation"]);
    let o = eval(&dir.path().join("absent.toml"), &demo_calibration(), &[]);
    assert_bad_input(&o, &["absent.toml"]);
}

#[test]
fn rigs_of_different_sizes_are_refused_naming_both_files() {
    let dir = tempfile::tempdir().expect("temp dir");
    let mut rig = calibration::read(&demo_calibration()).expect("demo");
    rig.cameras.pop();
    let three = dir.path().join("three.toml");
    calibration::write(&three, &rig).expect("write");
    let o = eval(&three, &demo_calibration(), &[]);
    assert_bad_input(
        &o,
        &["three.toml", "Calib_qualisys.toml", "3 cameras", "has 4"],
    );
}

#[test]
fn bad_point_files_are_refused_naming_them() {
    let scene = Scene::new(Clone::clone);
    // Another layout.
    let other = points3d::Points3d::from_positions(
        Layout::Coco17,
        120.0,
        &[vec![Vector3::new(0.0, 0.0, 1.0); 17]],
    );
    points3d::write(&scene.path("est.json"), &other).expect("write");
    assert_bad_input(
        &scene.run(&[]),
        &["est.json", "coco17", "gt.json", "body25b"],
    );
    // An unknown layout lists the valid ones.
    let gt = std::fs::read_to_string(scene.path("gt.json")).expect("text");
    std::fs::write(
        scene.path("est.json"),
        gt.replacen("\"body25b\"", "\"body26\"", 1),
    )
    .expect("write");
    assert_bad_input(
        &scene.run(&[]),
        &[
            "est.json",
            "layout",
            "body26",
            "coco17, h36m17, body25, body25b, coco19, halpe26",
        ],
    );
    // Malformed JSON and a missing field.
    std::fs::write(scene.path("est.json"), "{\"format\": ").expect("write");
    assert_bad_input(&scene.run(&[]), &["est.json", "malformed points3d JSON"]);
    std::fs::write(
        scene.path("est.json"),
        gt.replacen("\"fps\":", "\"rate\":", 1),
    )
    .expect("write");
    assert_bad_input(&scene.run(&["--json"]), &["est.json", "rate"]);
    // No frame in common.
    let mut late = truth();
    late.frame_numbers.iter_mut().for_each(|n| *n += 1000);
    points3d::write(&scene.path("est.json"), &late).expect("write");
    assert_bad_input(
        &scene.run(&[]),
        &["est.json", "gt.json", "no keypoint in common"],
    );
    // --points needs --truth (a usage error, exit 2 as well).
    let p = scene.path("est.json");
    let o = eval(
        &demo_calibration(),
        &demo_calibration(),
        &["--points", path_str(&p)],
    );
    assert_bad_input(&o, &["--truth"]);
}

/// Every key path of a JSON value: `a.b`, arrays of objects as `a[]`, `a[].b`. A key that holds
/// an object is only listed through its members.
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
fn readme_documents_every_eval_json_key() {
    let readme = std::fs::read_to_string(root().join("README.md")).expect("README.md");
    let start = readme
        .find("\n## `gcpose eval`")
        .expect("README has a gcpose eval section");
    let section = &readme[start + 1..];
    let section = section[3..]
        .find("\n## ")
        .map_or(section, |end| &section[..end + 3]);
    let documented: std::collections::BTreeSet<String> = section
        .lines()
        .filter_map(|l| l.strip_prefix("| `"))
        .filter_map(|l| l.split_once('`').map(|(k, _)| k.to_string()))
        .collect();
    let out = json(&Scene::new(Clone::clone).run(&["--json"]));
    let mut actual = std::collections::BTreeSet::new();
    key_paths(&out, "", &mut actual);
    assert_eq!(
        documented, actual,
        "README's eval --json table and the output differ"
    );
}
