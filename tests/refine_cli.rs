//! End-to-end tests of `gcpose refine`: on the bundled Pose2Sim demo (real OpenPose
//! detections, started from the reference Qualisys calibration), on a synthetic capture
//! started from a perturbed rig, and on bad input.

mod common;

use common::{demo_calibration, demo_keypoints, gcpose, root, stderr, trc_roughness};
use gcpose::eval::compare_rigs;
use gcpose::io::calibration;
use nalgebra::Vector3;
use serde_json::Value;
use std::path::Path;
use std::process::Output;

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

fn refine(cal: &Path, kp: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "refine",
        "--calibration",
        s(cal),
        "--keypoints",
        s(kp),
        "--out",
        s(out),
    ];
    args.extend_from_slice(extra);
    gcpose(&args)
}

#[track_caller]
fn assert_bad_input(o: &Output, needles: &[&str]) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(2), "exit status, stderr: {err}");
    assert!(o.stdout.is_empty(), "stdout must stay empty on error");
    for n in needles {
        assert!(err.contains(n), "stderr should name {n}:\n{err}");
    }
}

fn max_relative_rotation_deg(est: &Path, reference: &Path) -> f64 {
    let e = compare_rigs(
        &calibration::read(est).expect("estimate"),
        &calibration::read(reference).expect("reference"),
    )
    .expect("comparable rigs");
    e.pairs
        .iter()
        .map(|p| p.relative_rotation_deg)
        .fold(0.0, f64::max)
}

/// Started from the reference calibration, with intrinsics held, a Huber loss at 5 px and
/// outlier rejection at 15, 10, 6 px: the median reprojection error (as `gcpose check`
/// measures it) falls in every camera, and the relative rotations move by less than 1.5°.
#[test]
fn demo_refinement_lowers_reprojection_and_keeps_relative_rotations() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let out = tmp.path().join("refined");
    let o = refine(
        &demo_calibration(),
        &demo_keypoints(),
        &out,
        &[
            "--layout",
            "body25b",
            "--free",
            "none",
            "--loss",
            "huber:5",
            "--outliers",
            "15,10,6",
            "--json",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let stdout: Value = serde_json::from_slice(&o.stdout).expect("stdout is JSON");
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).expect("report"))
            .expect("report.json is JSON");
    assert_eq!(stdout, report);
    let before = report["median_reprojection_before_px"]
        .as_f64()
        .expect("before");
    let after = report["median_reprojection_after_px"]
        .as_f64()
        .expect("after");
    eprintln!("median reprojection {before:.3} -> {after:.3} px");
    assert!(after < 0.8 * before, "{before} -> {after}");
    for c in report["cameras"].as_array().expect("cameras") {
        let (b, a) = (
            c["before_px"].as_f64().unwrap(),
            c["after_px"].as_f64().unwrap(),
        );
        assert!(a < b, "{}: {b} -> {a}", c["name"]);
    }
    assert_eq!(report["solve"]["rounds"].as_array().map(Vec::len), Some(4));
    // The uncertainty: camera 1's pose is the gauge, the intrinsics are held (`--free none`).
    let u = report["solve"]["uncertainty"]["cameras"]
        .as_array()
        .expect("uncertainty per camera");
    assert_eq!(u.len(), 4);
    assert!(u[0]["rotation_deg"].is_null() && u[0]["centre"].is_null());
    for c in u {
        assert!(c["fx_px"].is_null() && c["cx_px"].is_null(), "{c}");
    }
    for c in &u[1..] {
        let r = c["rotation_deg"].as_f64().expect("free rotation");
        assert!(r > 0.0 && r < 1.0, "{c}");
    }
    let dr = max_relative_rotation_deg(&out.join("calibration.toml"), &demo_calibration());
    eprintln!("largest relative rotation change {dr:.3} deg");
    assert!(dr < 1.5, "{dr} deg");
    // The TRC names the layout's keypoints and holds every frame.
    let trc = std::fs::read_to_string(out.join("points3d.trc")).expect("trc");
    let lines: Vec<&str> = trc.lines().collect();
    assert!(
        lines[3].contains("Nose") && lines[3].contains("RHeel"),
        "{}",
        lines[3]
    );
    assert_eq!(lines.len(), 5 + 100, "header + 100 frames");
    assert!(out.join("points3d.json").is_file());
}

/// With the principal points free, the demo's detections leave them undetermined and the rig
/// slides with them (measured: every principal point uncertain by tens of pixels, cam_04's
/// moved by about 500 px, relative rotations by up to 37°). `gcpose refine` refuses that rig
/// (exit 3, the jump named, nothing written); the library's report of the same solve shows
/// why: every principal point uncertain by tens of pixels, the focal lengths by a few percent.
#[test]
fn demo_uncertainty_shows_the_principal_point_undetermined() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let out = tmp.path().join("refined");
    let o = refine(
        &demo_calibration(),
        &demo_keypoints(),
        &out,
        &[
            "--layout",
            "body25b",
            "--free",
            "focal,pp",
            "--loss",
            "huber:5",
            "--outliers",
            "15,10,6",
            "--json",
        ],
    );
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(3), "exit status, stderr: {err}");
    assert!(
        err.contains("relative rotation") && err.contains("jumped"),
        "{err}"
    );
    assert!(!out.exists(), "a refused refine writes nothing");

    let rig = calibration::read(&demo_calibration()).expect("demo calibration");
    let (detections, _) = gcpose::io::openpose::read_folder_with_notes(
        &demo_keypoints(),
        Some(gcpose::layout::Layout::Body25b),
    )
    .expect("demo keypoints");
    let subjects = gcpose::check::select_subjects(&rig, &detections, 0.3).expect("subjects");
    let grid = gcpose::check::subject_grid(&detections, &subjects);
    let mut options = gcpose::solve::RefineOptions {
        min_confidence: 0.3,
        outlier_thresholds_px: vec![15.0, 10.0, 6.0],
        ..Default::default()
    };
    options.problem.intrinsics.focal = gcpose::solve::Freedom::PerCamera;
    options.problem.intrinsics.principal_point = gcpose::solve::Freedom::PerCamera;
    options.problem.intrinsics.k1 = gcpose::solve::Freedom::Fixed;
    options.problem.intrinsics.k2 = gcpose::solve::Freedom::Fixed;
    if let Some(r) = options.problem.reprojection.as_mut() {
        r.loss = gcpose::robust::loss::Loss::Huber(5.0);
    }
    let refined = gcpose::solve::refine(&rig, &grid, &options).expect("refine");
    let report = serde_json::json!({ "solve": refined.report });
    let u = &report["solve"]["uncertainty"];
    let sigma = u["sigma"].as_f64().expect("σ̂");
    assert!(sigma > 1.0 && sigma < 6.0, "σ̂ {sigma} px");
    for c in u["cameras"].as_array().expect("cameras") {
        let (cx, cy) = (
            c["cx_px"].as_f64().expect("cx"),
            c["cy_px"].as_f64().expect("cy"),
        );
        let f = c["fx_pct"].as_f64().expect("fx");
        eprintln!("{}: σ cx {cx:.1} px, cy {cy:.1} px, fx {f:.2}%", c["name"]);
        assert!(cx > 10.0 && cy > 10.0, "{c}");
        assert!(f > 0.1 && f < 20.0, "{c}");
    }
}

/// A synthetic capture (ring of 5, Gaussian noise 1 px) refined from its true rig with two
/// cameras turned by 1° and their focal lengths off by 3 %: the rig comes back to within
/// 0.1° in relative rotation and 0.5 % in focal.
#[test]
fn synthetic_refinement_recovers_a_perturbed_rig() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let scene = tmp.path().join("scene");
    let o = gcpose(&[
        "synth",
        "--rig",
        "ring:5",
        "--layout",
        "body25b",
        "--frames",
        "60",
        "--fps",
        "30",
        "--seed",
        "17",
        "--motion",
        s(&root().join("data/mocap/cmu/131_01.bvh")),
        "--noise",
        "ideal,sigma_px=1",
        "--out",
        s(&scene),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let truth = scene.join("calibration.toml");
    let mut rig = calibration::read(&truth).expect("truth");
    for (c, axis) in [(2, Vector3::x()), (4, Vector3::y())] {
        let cam = &mut rig.cameras[c];
        cam.pose = cam
            .pose
            .plus(&(axis * 1f64.to_radians()), &Vector3::zeros());
        cam.intrinsics.fx *= 1.03;
        cam.intrinsics.fy *= 1.03;
    }
    let init = tmp.path().join("init.toml");
    calibration::write(&init, &rig).expect("write init");
    let before = max_relative_rotation_deg(&init, &truth);
    let out = tmp.path().join("refined");
    let o = refine(&init, &scene.join("pose"), &out, &["--layout", "body25b"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let after = max_relative_rotation_deg(&out.join("calibration.toml"), &truth);
    eprintln!("largest relative rotation error {before:.3} -> {after:.4} deg");
    assert!(before > 0.9 && after < 0.1, "{before} -> {after}");
    let est = calibration::read(&out.join("calibration.toml")).expect("estimate");
    let reference = calibration::read(&truth).expect("truth");
    for (e, t) in est.cameras.iter().zip(&reference.cameras) {
        let rel = (e.intrinsics.fx / t.intrinsics.fx - 1.0).abs();
        assert!(rel < 0.005, "{}: focal off by {:.3} %", e.name, 100.0 * rel);
    }
}

#[test]
fn bad_input_is_refused_naming_the_culprit() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let out = tmp.path().join("out");
    let (cal, kp) = (demo_calibration(), demo_keypoints());
    let o = refine(&cal, &kp, &out, &["--layout", "body25b", "--gc", "2,5"]);
    assert_bad_input(&o, &["--gc", "2, 3 and 4"]);
    let o = refine(&cal, &kp, &out, &["--layout", "coco99"]);
    assert_bad_input(&o, &["--layout", "coco99"]);
    let o = refine(
        &cal,
        &kp,
        &out,
        &["--layout", "body25b", "--free", "focal,k3"],
    );
    assert_bad_input(&o, &["--free", "k3"]);
    let o = refine(
        &cal,
        &kp,
        &out,
        &[
            "--layout", "body25b", "--free", "focal", "--shared", "focal",
        ],
    );
    assert_bad_input(&o, &["`focal` is in both --free and --shared"]);
    let o = refine(&cal, &kp, &out, &["--layout", "body25b", "--shared", "f"]);
    assert_bad_input(&o, &["--shared", "`f`"]);
    let o = refine(
        &cal,
        &kp,
        &out,
        &["--layout", "body25b", "--loss", "hubber:5"],
    );
    assert_bad_input(&o, &["--loss", "hubber"]);
    let o = refine(
        &cal,
        &kp,
        &out,
        &["--layout", "body25b", "--outliers", "6,10"],
    );
    assert_bad_input(&o, &["--outliers", "decreasing"]);
    // Detections of another layout.
    let o = refine(&cal, &kp, &out, &["--layout", "coco17"]);
    assert_bad_input(&o, &["coco17"]);
    // A calibration with fewer cameras than keypoint folders.
    let mut rig = calibration::read(&cal).expect("demo calibration");
    rig.cameras.truncate(3);
    let three = tmp.path().join("three.toml");
    calibration::write(&three, &rig).expect("write");
    let o = refine(&three, &kp, &out, &["--layout", "body25b"]);
    assert_bad_input(&o, &["three.toml", "3 cameras", "4 camera folders"]);
    let o = refine(
        &tmp.path().join("none.toml"),
        &kp,
        &out,
        &["--layout", "body25b"],
    );
    assert_bad_input(&o, &["none.toml"]);
    // No failed run left an output folder or a staging folder behind.
    let mut left: Vec<_> = std::fs::read_dir(tmp.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    left.sort();
    assert_eq!(left, ["three.toml"]);
}

/// `--shared focal` moves every camera's focal length by one common update: the differences
/// between the cameras stay as given (to rounding), and the common update is not zero.
#[test]
fn a_shared_focal_length_moves_every_camera_together() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let out = tmp.path().join("refined");
    let o = refine(
        &demo_calibration(),
        &demo_keypoints(),
        &out,
        &[
            "--layout", "body25b", "--free", "none", "--shared", "focal", "--loss", "huber:5",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let before = calibration::read(&demo_calibration()).expect("reference");
    let after = calibration::read(&out.join("calibration.toml")).expect("refined");
    let update: Vec<f64> = after
        .cameras
        .iter()
        .zip(&before.cameras)
        .map(|(a, b)| a.intrinsics.fx - b.intrinsics.fx)
        .collect();
    assert!(
        update[0].abs() > 1.0,
        "the shared focal moved by {} px",
        update[0]
    );
    for (c, u) in update.iter().enumerate() {
        assert!(
            (u - update[0]).abs() < 1e-6,
            "camera {c}: {u} px against {} px",
            update[0]
        );
    }
}

/// `--hold-rig --free none` refines the 3D motion alone on a settled calibration: the rig
/// comes back as given, and with `--bone-lengths --smooth 20` the joints move more smoothly
/// than without the priors. `--smooth` without a held rig is refused, naming why.
#[test]
fn a_held_rig_refines_the_motion_alone() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let (cal, kp) = (demo_calibration(), demo_keypoints());
    let run = |name: &str, extra: &[&str]| {
        let out = tmp.path().join(name);
        let mut args = vec!["--layout", "body25b", "--hold-rig", "--free", "none"];
        args.extend_from_slice(extra);
        let o = refine(&cal, &kp, &out, &args);
        assert!(o.status.success(), "{}", stderr(&o));
        out
    };
    let plain = run("plain", &[]);
    let priors = run("priors", &["--bone-lengths", "--smooth", "20"]);
    let given = calibration::read(&cal).expect("reference");
    for out in [&plain, &priors] {
        let back = calibration::read(&out.join("calibration.toml")).expect("refined");
        for (a, b) in back.cameras.iter().zip(&given.cameras) {
            assert!(
                (a.pose.r - b.pose.r).amax() < 1e-12,
                "{}: rotation moved",
                a.name
            );
            assert!(
                (a.pose.t - b.pose.t).amax() < 1e-12,
                "{}: translation moved",
                a.name
            );
            assert_eq!(a.intrinsics, b.intrinsics, "{}", a.name);
        }
    }
    let (rough, smooth) = (
        trc_roughness(&plain.join("points3d.trc")),
        trc_roughness(&priors.join("points3d.trc")),
    );
    assert!(
        smooth < rough,
        "mean |second difference| {smooth:.5} m with the priors, {rough:.5} m without"
    );
    let o = refine(
        &cal,
        &kp,
        &tmp.path().join("refused"),
        &["--layout", "body25b", "--smooth", "20"],
    );
    assert_bad_input(&o, &["--smooth needs --hold-rig and --free none"]);
}

/// Human3.6M S11, 60 frames of CMU 131_01, BODY_25B, `gcpose synth`'s default detector noise
/// (σ 3 px Student-t ν 5, 2% outliers, 2% left/right swaps), refined from its TRUE rig. Under a squared loss
/// with no outlier rounds the rig runs away (measured before this test: 39.7° of relative
/// rotation, focal 67% off, median reprojection 2.64 -> 6.45 px, exit 0): now that run exits 3
/// with a diagnosis and writes nothing, and the defaults (calibrate's first-pass loss and
/// outlier round) stay at the true rig (measured: 0.86° of relative rotation, focal 10.6%).
#[test]
fn refine_from_the_true_rig_on_noisy_detections_does_not_diverge_silently() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let scene = tmp.path().join("scene");
    let o = gcpose(&[
        "synth",
        "--rig",
        "h36m:S11",
        "--layout",
        "body25b",
        "--frames",
        "60",
        "--fps",
        "120",
        "--motion",
        s(&root().join("data/mocap/cmu/131_01.bvh")),
        "--out",
        s(&scene),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let truth = scene.join("calibration.toml");
    let pose = scene.join("pose");

    // A squared loss, no outlier rounds: refused, and nothing written, neither into a new
    // folder nor over an earlier result.
    let fresh = tmp.path().join("fresh");
    let squared = [
        "--layout",
        "body25b",
        "--loss",
        "trivial",
        "--outliers",
        "none",
    ];
    let o = refine(&truth, &pose, &fresh, &squared);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(3), "exit status, stderr: {err}");
    assert!(err.contains("diverged"), "{err}");
    assert!(o.stdout.is_empty(), "stdout must stay empty on failure");
    assert!(
        !fresh.exists(),
        "a failed refine must not create its output"
    );
    let earlier = tmp.path().join("earlier");
    std::fs::create_dir(&earlier).expect("mkdir");
    std::fs::write(earlier.join("calibration.toml"), "earlier result").expect("write");
    let o = refine(&truth, &pose, &earlier, &squared);
    assert_eq!(o.status.code(), Some(3), "stderr: {}", stderr(&o));
    assert_eq!(
        std::fs::read_to_string(earlier.join("calibration.toml")).expect("read"),
        "earlier result"
    );

    // The defaults: the rig stays where it was.
    let out = tmp.path().join("refined");
    let o = refine(&truth, &pose, &out, &["--layout", "body25b"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let rotation = max_relative_rotation_deg(&out.join("calibration.toml"), &truth);
    let est = calibration::read(&out.join("calibration.toml")).expect("estimate");
    let reference = calibration::read(&truth).expect("truth");
    let focal = est
        .cameras
        .iter()
        .zip(&reference.cameras)
        .map(|(e, t)| (e.intrinsics.fx / t.intrinsics.fx - 1.0).abs())
        .fold(0.0, f64::max);
    eprintln!(
        "defaults: largest relative rotation error {rotation:.3}°, focal {:.2}%",
        100.0 * focal
    );
    assert!(rotation < 2.0 && focal < 0.2, "{rotation}° {focal}");
}
