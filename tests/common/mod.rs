//! Helpers shared by the end-to-end tests of the `gcpose` binary.
// Each test binary uses a subset of these.
#![allow(dead_code)]

use serde_json::Value;
use std::path::{Path, PathBuf};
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

/// Runs `gcpose calibrate` on `keypoints` in `layout` at `--image-size image_size` into `out`,
/// quietly, with `extra` arguments after the usual ones.
pub fn calibrate_quiet(
    keypoints: &Path,
    layout: &str,
    image_size: &str,
    out: &Path,
    extra: &[&str],
) -> Output {
    let mut args = vec![
        "calibrate",
        "--keypoints",
        keypoints.to_str().expect("utf-8"),
        "--layout",
        layout,
        "--image-size",
        image_size,
        "--out",
        out.to_str().expect("utf-8"),
        "--quiet",
    ];
    args.extend(extra);
    gcpose(&args)
}

/// Runs `gcpose calibrate` on `keypoints` (BODY_25B, 1088x1920, the demo's detections or a copy
/// of them) into `out`, quietly, with `extra` arguments after the usual ones.
pub fn calibrate_body25b(keypoints: &Path, out: &Path, extra: &[&str]) -> Output {
    calibrate_quiet(keypoints, "body25b", "1088x1920", out, extra)
}

/// Runs `gcpose calibrate` on the demo's detections into `out`, with `extra` arguments.
pub fn calibrate_demo(out: &Path, extra: &[&str]) -> Output {
    calibrate_body25b(&demo_keypoints(), out, extra)
}

/// Writes the synthetic webcam scene (`gcpose synth --rig webcam`: four 1280 x 720 webcams,
/// CMU 131_01 in COCO-17, σ = 2 px, 10% outliers, seed 1) of `frames` frames at `fps` into
/// `out`, with `extra` arguments after the usual ones; returns `out`.
pub fn synth_webcam(out: &Path, frames: usize, fps: &str, extra: &[&str]) -> PathBuf {
    let motion = root().join("data/mocap/cmu/131_01.bvh");
    let frames = frames.to_string();
    let mut args = vec![
        "synth",
        "--rig",
        "webcam",
        "--motion",
        motion.to_str().expect("utf-8"),
        "--layout",
        "coco17",
        "--frames",
        &frames,
        "--fps",
        fps,
        "--seed",
        "1",
        "--sigma",
        "2",
        "--outliers",
        "0.1",
        "--out",
        out.to_str().expect("utf-8"),
    ];
    args.extend(extra);
    let o = gcpose(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    out.to_path_buf()
}

/// Runs `gcpose calibrate` on a webcam scene of [`synth_webcam`] (its `pose` folder, COCO-17,
/// 1280 x 720) at `--fps fps` into `out`, quietly, with `extra` arguments after the usual ones.
pub fn calibrate_webcam(scene: &Path, out: &Path, fps: &str, extra: &[&str]) -> Output {
    let args = [&["--fps", fps], extra].concat();
    calibrate_quiet(&scene.join("pose"), "coco17", "1280x720", out, &args)
}

/// The `report.json` a run wrote into `out`.
pub fn report(out: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).expect("report.json"))
        .expect("JSON")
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

/// Mean |second difference| of every coordinate of every joint in a TRC file, metres (the
/// roughness of the trajectories; missing markers are skipped).
pub fn trc_roughness(trc: &Path) -> f64 {
    let text = std::fs::read_to_string(trc).expect("trc");
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(5)
        .map(|l| {
            l.split('\t')
                .skip(2)
                .map(|v| v.parse().unwrap_or(f64::NAN))
                .collect()
        })
        .collect();
    let (mut sum, mut n) = (0.0, 0usize);
    for w in rows.windows(3) {
        for ((a, b), c) in w[0].iter().zip(&w[1]).zip(&w[2]) {
            let d = a - 2.0 * b + c;
            if d.is_finite() {
                sum += d.abs();
                n += 1;
            }
        }
    }
    sum / n as f64
}

/// Asserts that two rigs have the same cameras to the bit: rotations, translations and
/// intrinsics.
pub fn assert_same_cameras(a: &gcpose::camera::Rig, b: &gcpose::camera::Rig) {
    assert_eq!(a.len(), b.len());
    for (x, y) in a.cameras.iter().zip(&b.cameras) {
        assert_eq!(x.pose.r, y.pose.r, "{}", x.name);
        assert_eq!(x.pose.t, y.pose.t, "{}", x.name);
        assert_eq!(x.intrinsics, y.intrinsics, "{}", x.name);
    }
}

/// The demo's camera folders, in order.
pub const DEMO_CAMERAS: [&str; 4] = ["cam1_json", "cam2_json", "cam3_json", "cam4_json"];

/// A copy of the demo's keypoints, modified by `edit(camera index, frame index, json)`.
pub fn modified_copy(edit: impl Fn(usize, usize, &mut Value)) -> tempfile::TempDir {
    let dir = tempfile::tempdir().expect("temp dir");
    for (c, cam) in DEMO_CAMERAS.iter().enumerate() {
        let src = demo_keypoints().join(cam);
        let dst = dir.path().join(cam);
        std::fs::create_dir_all(&dst).expect("mkdir");
        let mut files: Vec<PathBuf> = std::fs::read_dir(&src)
            .expect("dir")
            .map(|e| e.expect("entry").path())
            .collect();
        files.sort();
        for (f, p) in files.iter().enumerate() {
            let mut v: Value =
                serde_json::from_str(&std::fs::read_to_string(p).expect("json")).expect("JSON");
            edit(c, f, &mut v);
            std::fs::write(dst.join(p.file_name().expect("name")), v.to_string()).expect("write");
        }
    }
    dir
}
