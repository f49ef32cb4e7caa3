//! `gcpose calibrate --fps` per camera (issue 15) on the synthetic webcam scene: four 1280 x 720
//! webcams, σ = 2 px, 10% outliers, 300 frames at 60 Hz of CMU 131_01, once as recorded and
//! once with cam_03 and cam_04 decimated to 30 Hz (their even frames, renumbered 0..150).

mod common;

use common::{calibrate_webcam, report, stderr, synth_webcam};
use gcpose::eval::{RigErrors, compare_rigs};
use gcpose::io::{calibration, openpose};
use std::path::{Path, PathBuf};
use std::process::Output;
use std::sync::OnceLock;

/// The scene at 60 Hz, and its copy with the last two cameras at 30 Hz.
fn scenes() -> &'static (tempfile::TempDir, PathBuf, PathBuf) {
    static S: OnceLock<(tempfile::TempDir, PathBuf, PathBuf)> = OnceLock::new();
    S.get_or_init(|| {
        let dir = tempfile::tempdir().expect("temp dir");
        let full = synth_webcam(&dir.path().join("webcam60"), 300, "60", &[]);
        let mixed = decimated(&full, &dir.path().join("webcam60-30"));
        (dir, full, mixed)
    })
}

/// A copy of the 60 Hz scene `full` with cam_03 and cam_04 at 30 Hz (their even frames,
/// renumbered).
fn decimated(full: &Path, mixed: &Path) -> PathBuf {
    let pose = mixed.join("pose");
    for cam in ["cam_01", "cam_02", "cam_03", "cam_04"] {
        let from = full.join("pose").join(openpose::camera_folder_name(cam));
        let to = pose.join(openpose::camera_folder_name(cam));
        std::fs::create_dir_all(&to).expect("camera folder");
        let decimated = cam == "cam_03" || cam == "cam_04";
        for f in 0..300u64 {
            let k = match (decimated, f % 2) {
                (false, _) => f,
                (true, 0) => f / 2,
                (true, _) => continue,
            };
            std::fs::copy(
                from.join(openpose::frame_file_name(cam, f)),
                to.join(openpose::frame_file_name(cam, k)),
            )
            .expect("copy a frame");
        }
    }
    std::fs::copy(
        full.join("calibration.toml"),
        mixed.join("calibration.toml"),
    )
    .expect("the true rig");
    mixed.to_path_buf()
}

fn calibrate(scene: &Path, out: &Path, fps: &str) -> Output {
    calibrate_webcam(scene, out, fps, &[])
}

/// A successful run's rig, in its kept output folder.
fn rig(scene: &Path, fps: &str) -> (tempfile::TempDir, gcpose::camera::Rig) {
    let out = tempfile::tempdir().expect("temp dir");
    let o = calibrate(scene, out.path(), fps);
    assert!(o.status.success(), "{}", stderr(&o));
    let rig = calibration::read(&out.path().join("calibration.toml")).expect("rig");
    (out, rig)
}

fn truth() -> gcpose::camera::Rig {
    calibration::read(&scenes().1.join("calibration.toml")).expect("true rig")
}

fn worst_rotation(e: &RigErrors) -> f64 {
    e.rotation_deg.as_ref().expect("cameras").max
}

fn relative_rotation(e: &RigErrors) -> (f64, f64) {
    let r = e.relative_rotation_deg.as_ref().expect("pairs");
    (r.median, r.max)
}

/// With `--fps 60,60,30,30` the mixed rig calibrates as well as the scene at 60 Hz: against
/// the truth, its worst camera rotation within 0.1° of the full scene's and its median
/// relative rotation within 0.05°; against the full scene's rig, every relative rotation
/// within 0.3°. Measured: worst 0.575° (full 0.560°), median relative 0.150° (0.182°); against
/// the full rig relative rotations up to 0.140° (the per-camera rotations after the
/// similarity alignment by the centres, up to 0.368°, carry that alignment's own error).
#[test]
fn cameras_at_30_hz_beside_60_hz_calibrate_as_the_full_scene() {
    let (_, full) = rig(&scenes().1, "60");
    let (out, mixed) = rig(&scenes().2, "60,60,30,30");
    let truth = truth();
    let (e_full, e_mixed) = (
        compare_rigs(&full, &truth).expect("same size"),
        compare_rigs(&mixed, &truth).expect("same size"),
    );
    let between = compare_rigs(&mixed, &full).expect("same size");
    eprintln!(
        "against the truth: worst rotation {:.3}° (full {:.3}°), relative rotation median, max \
         {:?} ({:?}); mixed against full: worst rotation {:.3}°, relative rotation {:?}",
        worst_rotation(&e_mixed),
        worst_rotation(&e_full),
        relative_rotation(&e_mixed),
        relative_rotation(&e_full),
        worst_rotation(&between),
        relative_rotation(&between)
    );
    assert!(
        worst_rotation(&e_mixed) <= worst_rotation(&e_full) + 0.1,
        "{e_mixed:?}"
    );
    assert!(
        relative_rotation(&e_mixed).0 <= relative_rotation(&e_full).0 + 0.05,
        "{e_mixed:?}"
    );
    assert!(relative_rotation(&between).1 <= 0.3, "{between:?}");

    // The timeline: 60 Hz, the 30 Hz cameras on every other frame, up to cam_03's and cam_04's
    // last frame 149 (timeline frame 298); no warning, since every pair shares every frame of
    // its slower camera.
    let rep = report(out.path());
    let rates = &rep["frame_rates"];
    assert_eq!(rates["timeline_hz"], 60.0, "{rates}");
    let steps: Vec<u64> = rates["cameras"]
        .as_array()
        .expect("cameras")
        .iter()
        .map(|c| c["step"].as_u64().expect("step"))
        .collect();
    assert_eq!(steps, [1, 1, 2, 2]);
    assert_eq!(
        (rates["span"][0].as_u64(), rates["span"][1].as_u64()),
        (Some(0), Some(298))
    );
    assert_eq!(rates["multi_camera_frames"], 299);
    assert_eq!(rep["frames"], 299);
    // The sync stage's temporal outlier cleaning reaches the 30 Hz cameras (over their own
    // frames, every other one of the timeline): their cost at offset 0 is that of the 60 Hz
    // camera, not twice it (10.9 and 10.5 px² against 4.9 when the cleaning skipped them).
    let costs: Vec<f64> = rep["sync"]["cameras"]
        .as_array()
        .expect("sync cameras")
        .iter()
        .map(|c| c["cost_at_zero_px2"].as_f64().expect("cost at zero"))
        .collect();
    assert!(
        costs[1..].iter().all(|&c| c <= 1.3 * costs[0]),
        "cost at offset 0, cam_02..cam_04: {costs:?} px²"
    );
    let warnings = rep["warnings"].as_array().expect("warnings");
    assert!(
        !warnings
            .iter()
            .any(|w| w.as_str().is_some_and(|w| w.starts_with("frame rates"))),
        "{warnings:?}"
    );
    let trc = std::fs::read_to_string(out.path().join("points3d.trc")).expect("points3d.trc");
    let header: Vec<&str> = trc
        .lines()
        .nth(2)
        .expect("TRC values")
        .split('\t')
        .collect();
    assert_eq!((header[0], header[2]), ("60", "299"), "{trc:.300}");
}

/// The same folders at one rate pair frames of different instants: the run fails with a
/// diagnosis (exit 3, no calibration.toml) whose message suggests the rates per camera.
#[test]
fn cameras_at_30_hz_read_at_60_hz_fail_with_a_hint() {
    let out = tempfile::tempdir().expect("temp dir");
    let o = calibrate(&scenes().2, out.path(), "60");
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    assert!(!out.path().join("calibration.toml").exists());
    let err = stderr(&o);
    assert!(
        err.contains("300, 300, 150, 150 frames") && err.contains("--fps 60,60,30,30"),
        "{err}"
    );
    let rep = report(out.path());
    assert_eq!(rep["status"], "failed");
    assert!(rep.get("frame_rates").is_none(), "{rep}");
}

/// Bad `--fps` lists are bad input (exit 2) naming the argument and the camera, before any
/// output is written.
#[test]
fn bad_rates_are_refused_naming_the_camera() {
    let refused = |fps: &str, needles: &[&str]| {
        let out = tempfile::tempdir().expect("temp dir");
        let o = calibrate_webcam(&scenes().2, out.path(), fps, &[]);
        assert_eq!(o.status.code(), Some(2), "{fps}: {}", stderr(&o));
        let err = stderr(&o);
        for n in needles {
            assert!(err.contains(n), "{fps}: {err}");
        }
        let left: Vec<_> = std::fs::read_dir(out.path()).expect("out").collect();
        assert!(left.is_empty(), "{fps}: {left:?}");
    };
    refused("60,30", &["--fps: 2 rates for 4 cameras"]);
    refused("60,60,-30,30", &["--fps", "camera 3 (cam_03_json)"]);
    refused("60,60,30,inf", &["--fps", "camera 4 (cam_04_json)"]);
    refused("60,60,30,0", &["--fps", "camera 4 (cam_04_json)"]);
    refused("60,60,thirty,30", &["--fps: `thirty`"]);
    refused(
        "30,30,29.97,29.97",
        &[
            "--fps",
            "camera 1 (cam_01_json) at 30 Hz",
            "camera 3 (cam_03_json) at 29.97 Hz",
            "same rate",
        ],
    );
}

/// `--sync subframe` with cameras at 60 and 30 Hz: the fine grid and the bundle adjustment
/// interpolate each camera over its own frames. On the mixed scene with offsets 0, +0.8, -1.6
/// and +2.4 frames (of 60 Hz) every offset comes out within 0.2 frames (measured: 0.867,
/// -1.737, 2.316; on the all-60 Hz scene 0.82, -1.621, 2.382), and the rig within issue 15's
/// webcam targets, worst rotation ≤ 1° and worst focal ≤ 3% (measured 0.659°, 2.0%); on the
/// synchronized mixed scene every offset is within 0.1 frames of 0 (measured at most 0.017).
/// Before, the fine grid interpolated between consecutive timeline frames, which a 30 Hz camera
/// does not have, put cam_03 at -1 frame and failed, and the option was refused.
#[test]
fn subframe_offsets_of_cameras_at_30_and_60_hz() {
    let dir = tempfile::tempdir().expect("temp dir");
    let full = synth_webcam(
        &dir.path().join("off60"),
        300,
        "60",
        &["--time-offsets", "0,0.8,-1.6,2.4"],
    );
    let mixed = decimated(&full, &dir.path().join("off60-30"));
    let offsets = |scene: &Path| -> (tempfile::TempDir, Vec<f64>) {
        let out = tempfile::tempdir().expect("temp dir");
        let o = calibrate_webcam(scene, out.path(), "60,60,30,30", &["--sync", "subframe"]);
        assert!(o.status.success(), "{}", stderr(&o));
        let rep = report(out.path());
        let found = rep["sync"]["cameras"]
            .as_array()
            .expect("sync cameras")
            .iter()
            .map(|c| c["offset_frames"].as_f64().expect("offset"))
            .collect();
        (out, found)
    };
    let (out, found) = offsets(&mixed);
    let truth = [0.8, -1.6, 2.4];
    assert!(
        found.iter().zip(truth).all(|(f, t)| (f - t).abs() <= 0.2),
        "offsets {found:?}, truth {truth:?}"
    );
    let rig = calibration::read(&out.path().join("calibration.toml")).expect("rig");
    let true_rig = calibration::read(&full.join("calibration.toml")).expect("true rig");
    let e = compare_rigs(&rig, &true_rig).expect("same size");
    let focal = e.focal_pct.as_ref().expect("focal").max;
    assert!(worst_rotation(&e) <= 1.0 && focal <= 3.0, "{e:?}");
    let (_, found) = offsets(&scenes().2);
    assert!(
        found.iter().all(|f| f.abs() <= 0.1),
        "offsets {found:?}, truth 0"
    );
}
