//! End-to-end tests of `gcpose synth`: ideal data read back by `gcpose check` with zero error,
//! Gaussian noise measured back through the Sampson distance, and bad input.

mod common;

use common::{gcpose, stderr};
use gcpose::geometry::fundamental;
use gcpose::io::{calibration, openpose, points3d};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Output;

fn bvh() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/mocap/cmu/131_01.bvh")
}

/// Runs `gcpose synth` with `--motion` the CMU walk and `--out out`, plus `extra`.
fn synth(out: &Path, extra: &[&str]) -> Output {
    let motion = bvh();
    let mut args = vec![
        "synth",
        "--motion",
        motion.to_str().expect("utf-8"),
        "--out",
        out.to_str().expect("utf-8"),
    ];
    args.extend_from_slice(extra);
    gcpose(&args)
}

fn check_json(dir: &Path, layout: &str) -> Value {
    let o = gcpose(&[
        "check",
        "--calibration",
        dir.join("calibration.toml").to_str().expect("utf-8"),
        "--keypoints",
        dir.join("pose").to_str().expect("utf-8"),
        "--layout",
        layout,
        "--json",
    ]);
    assert!(o.status.success(), "check failed: {}", stderr(&o));
    serde_json::from_slice(&o.stdout).expect("JSON")
}

#[track_caller]
fn assert_bad_input(o: &Output, needles: &[&str]) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(2), "exit status, stderr: {err}");
    for n in needles {
        assert!(err.contains(n), "stderr should name {n}:\n{err}");
    }
}

#[test]
fn ideal_synth_is_read_back_by_check_with_zero_error() {
    // The demo's Qualisys calibration has OpenCV distortion: its detections are distorted
    // pixels, which `check` undistorts.
    let demo = format!(
        "toml:{}",
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("data/pose2sim-demo/calibration/Calib_qualisys.toml")
            .display()
    );
    for (rig, layout) in [
        ("h36m:S9", "body25b"),
        ("dome:8", "coco17"),
        ("ring:5", "h36m17"),
        (demo.as_str(), "halpe26"),
    ] {
        let tmp = tempfile::tempdir().expect("temp dir");
        let out = tmp.path().join("scene");
        let o = synth(
            &out,
            &[
                "--rig", rig, "--layout", layout, "--frames", "40", "--fps", "30", "--seed", "3",
                "--ideal",
            ],
        );
        assert!(o.status.success(), "{rig}: {}", stderr(&o));
        let report = check_json(&out, layout);
        assert_eq!(report["frames_used"], 40, "{rig}");
        let cams = report["cameras"].as_array().expect("cameras");
        assert!(!cams.is_empty());
        for c in cams {
            let e = c["median_reprojection_px"]
                .as_f64()
                .expect("reprojection figure");
            assert!(e < 1e-6, "{rig} {}: {e} px", c["name"]);
        }
        for p in report["pairs"].as_array().expect("pairs") {
            let e = p["median_sampson_px"].as_f64().expect("Sampson figure");
            assert!(e < 1e-6, "{rig} {:?}: {e} px", p["cameras"]);
        }
        // The ground truth and the manifest are there and agree with the request.
        let truth = points3d::read(&out.join("points3d.json")).expect("points3d");
        assert_eq!(truth.frames.len(), 40);
        assert_eq!(truth.layout.name(), layout);
        let manifest: Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap())
                .expect("manifest JSON");
        assert_eq!(manifest["seed"], 3);
        assert_eq!(manifest["rig"]["spec"], rig);
        assert_eq!(manifest["noise"]["sigma_px"], 0.0);
        // Nothing is left beside the output.
        let left: Vec<_> = std::fs::read_dir(tmp.path()).unwrap().collect();
        assert_eq!(left.len(), 1, "{left:?}");
    }
}

/// A second person in every view (ideal projections): `gcpose check`'s subject selection picks
/// the subject, and the errors stay at zero.
#[test]
fn ideal_synth_with_a_second_person_is_read_back_with_zero_error() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let out = tmp.path().join("two");
    let o = synth(
        &out,
        &[
            "--rig",
            "dome:6",
            "--layout",
            "body25",
            "--frames",
            "20",
            "--fps",
            "20",
            "--ideal",
            "--second-person",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let det = openpose::read_folder(&out.join("pose"), None).expect("keypoints");
    assert!(
        det.cameras
            .iter()
            .all(|c| c.frames.iter().all(|f| f.len() == 2))
    );
    let report = check_json(&out, "body25");
    for c in report["cameras"].as_array().expect("cameras") {
        let e = c["median_reprojection_px"].as_f64().expect("figure");
        assert!(e < 1e-6, "{}: {e} px", c["name"]);
    }
}

/// With Gaussian pixel noise of standard deviation σ per coordinate in both views, the
/// Sampson distance is to first order `d = ε / ||∇ε||` with `ε = x₂ᵀ F x₁` and `∇ε` its
/// gradient in the four pixel coordinates: `ε ≈ ∇εᵀ n` with `n ~ N(0, σ² I₄)`, so `d ~ N(0,
/// σ²)` and the RMS of the (unsigned) Sampson distance over many correspondences is σ. Its
/// median is then `0.6745 σ` (the median of `|N(0, σ²)|`), which is what `gcpose check` prints.
/// The second-order terms are of relative size σ / (image scale), negligible at 2 px.
#[test]
fn gaussian_noise_comes_back_as_sampson_rms_near_sigma() {
    let sigma = 2.0;
    let tmp = tempfile::tempdir().expect("temp dir");
    let out = tmp.path().join("noisy");
    let o = synth(
        &out,
        &[
            "--rig",
            "ring:4",
            "--layout",
            "body25b",
            "--frames",
            "60",
            "--fps",
            "30",
            "--seed",
            "11",
            "--sigma",
            "2",
            "--student-t",
            "none",
            "--outliers",
            "0",
            "--swaps",
            "0",
            "--dropout",
            "0",
            "--no-occlusion",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let rig = calibration::read(&out.join("calibration.toml")).expect("calibration");
    let det = openpose::read_folder(&out.join("pose"), None).expect("keypoints");
    let (mut sum, mut n) = (0.0, 0usize);
    for a in 0..rig.len() {
        for b in a + 1..rig.len() {
            let (ca, cb) = (&rig.cameras[a], &rig.cameras[b]);
            let f =
                fundamental::from_calibrated(&ca.intrinsics, &cb.intrinsics, &ca.pose, &cb.pose);
            for (pa, pb) in det.cameras[a].frames.iter().zip(&det.cameras[b].frames) {
                for (ka, kb) in pa[0].keypoints.iter().zip(&pb[0].keypoints) {
                    if ka.confidence > 0.0 && kb.confidence > 0.0 {
                        let d = fundamental::sampson(&f, &ka.pixel(), &kb.pixel());
                        sum += d * d;
                        n += 1;
                    }
                }
            }
        }
    }
    let rms = (sum / n as f64).sqrt();
    eprintln!("Sampson RMS {rms:.3} px over {n} correspondences (sigma {sigma})");
    assert!(n > 5000, "{n}");
    assert!(
        (rms - sigma).abs() < 0.25 * sigma,
        "Sampson RMS {rms} px, sigma {sigma}"
    );
    // `gcpose check`'s per-pair medians: 0.6745 σ each.
    let report = check_json(&out, "body25b");
    for p in report["pairs"].as_array().expect("pairs") {
        let m = p["median_sampson_px"].as_f64().expect("median");
        assert!(
            (m - 0.6745 * sigma).abs() < 0.25 * 0.6745 * sigma,
            "{:?}: median {m}",
            p["cameras"]
        );
    }
}

#[test]
fn the_same_seed_gives_the_same_files_and_another_seed_other_noise() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let read = |name: &str, seed: &str| {
        let out = tmp.path().join(name);
        let o = synth(
            &out,
            &[
                "--rig", "ring:3", "--layout", "coco17", "--frames", "5", "--seed", seed,
            ],
        );
        assert!(o.status.success(), "{}", stderr(&o));
        std::fs::read_to_string(
            out.join("pose/cam_02_json")
                .join(openpose::frame_file_name("cam_02", 4)),
        )
        .expect("frame file")
    };
    let (a, b, c) = (read("a", "5"), read("b", "5"), read("c", "6"));
    assert_eq!(a, b);
    assert_ne!(a, c);
}

#[test]
fn bad_input_is_refused_naming_the_culprit() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let out = tmp.path().join("x");
    let o = synth(
        &out,
        &["--rig", "ring:4", "--layout", "coco99", "--frames", "5"],
    );
    assert_bad_input(&o, &["--layout", "coco99"]);
    let o = synth(
        &out,
        &["--rig", "sphere:4", "--layout", "coco17", "--frames", "5"],
    );
    assert_bad_input(&o, &["--rig", "sphere:4"]);
    let o = synth(
        &out,
        &["--rig", "h36m:S42", "--layout", "coco17", "--frames", "5"],
    );
    assert_bad_input(&o, &["S42"]);
    // 994 frames at 120 Hz last 8.275 s: 300 frames at 30 Hz need 9.967 s.
    let o = synth(
        &out,
        &[
            "--rig", "ring:4", "--layout", "coco17", "--frames", "300", "--fps", "30",
        ],
    );
    assert_bad_input(&o, &["131_01.bvh", "994 frames", "300 frames"]);
    let o = synth(
        &out,
        &[
            "--rig",
            "ring:4",
            "--layout",
            "coco17",
            "--frames",
            "5",
            "--sigma=-1",
        ],
    );
    assert_bad_input(&o, &["--sigma"]);
    let o = synth(
        &out,
        &[
            "--rig", "ring:4", "--layout", "coco17", "--frames", "5", "--fps=0",
        ],
    );
    assert_bad_input(&o, &["--fps"]);

    // A BVH whose hierarchy is broken: a joint block is never closed.
    let broken = tmp.path().join("broken.bvh");
    let text = std::fs::read_to_string(bvh()).expect("bvh");
    let cut = text.find("MOTION").expect("MOTION section");
    let mut bad = text[..cut].to_string();
    let last_brace = bad.rfind('}').expect("a closing brace");
    bad.replace_range(last_brace..last_brace + 1, "");
    bad.push_str(&text[cut..]);
    std::fs::write(&broken, bad).expect("write");
    let o = gcpose(&[
        "synth",
        "--rig",
        "ring:4",
        "--layout",
        "coco17",
        "--frames",
        "5",
        "--motion",
        broken.to_str().expect("utf-8"),
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    assert_bad_input(&o, &["broken.bvh"]);
    // No failed run left anything behind.
    let left: Vec<_> = std::fs::read_dir(tmp.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left, vec![std::ffi::OsString::from("broken.bvh")]);

    // An existing, non-empty output folder is not overwritten.
    std::fs::create_dir_all(&out).expect("mkdir");
    std::fs::write(out.join("keep.txt"), "x").expect("write");
    let o = synth(
        &out,
        &["--rig", "ring:4", "--layout", "coco17", "--frames", "5"],
    );
    assert_bad_input(&o, &["not an empty folder"]);
    assert!(out.join("keep.txt").exists());
}

/// Issue 15's webcam scene: the `webcam` rig's distortion is written to the calibration, a
/// point past a barrel lens's fold is not detected, and with `--time-offsets` camera `c`'s
/// frame `k` shows the truth at frame `k + offset_c` (at the BVH's own rate an integer offset
/// is a source frame exactly, a half frame the mean of two).
#[test]
fn the_webcam_scene_distorts_and_offsets_each_camera() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let out = tmp.path().join("webcam");
    let o = synth(
        &out,
        &[
            "--rig",
            "webcam",
            "--layout",
            "coco17",
            "--frames",
            "60",
            "--seed",
            "2",
            "--ideal",
            "--k1=-0.35,-0.2,0.15,0.05",
            "--time-offsets=0,1,-2,0.5",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let rig = calibration::read(&out.join("calibration.toml")).expect("rig");
    let k1: Vec<f64> = rig.cameras.iter().map(|c| c.distortion.k1).collect();
    assert_eq!(k1, [-0.35, -0.2, 0.15, 0.05]);
    assert!(rig.cameras.iter().all(|c| c.image_size == [1280.0, 720.0]));
    let truth = points3d::read(&out.join("points3d.json")).expect("truth");
    let det = openpose::read_folder(&out.join("pose"), None).expect("detections");
    let at = |f: usize| -> Vec<nalgebra::Vector3<f64>> {
        truth
            .frame(f as u64)
            .expect("frame")
            .iter()
            .map(|x| x.expect("every joint"))
            .collect()
    };
    let mut compared = 0;
    for (c, cam) in rig.cameras.iter().enumerate() {
        let offset = [0.0, 1.0, -2.0, 0.5][c];
        for k in 2..58 {
            let seen: Vec<nalgebra::Vector3<f64>> = if offset == 0.5 {
                at(k)
                    .iter()
                    .zip(at(k + 1))
                    .map(|(a, b)| 0.5 * (a + b))
                    .collect()
            } else {
                at((k as f64 + offset) as usize)
            };
            for (kp, x) in det.cameras[c].frames[k][0].keypoints.iter().zip(&seen) {
                if kp.confidence > 0.0 {
                    let p = cam.project(x);
                    assert!(
                        (p.x - kp.x).abs() < 1e-6 && (p.y - kp.y).abs() < 1e-6,
                        "camera {c} frame {k}: {p} against {kp:?}"
                    );
                    let xc = cam.pose.transform(x);
                    let r2 = (xc.x * xc.x + xc.y * xc.y) / (xc.z * xc.z);
                    assert!(cam.distortion.radially_monotonic(r2));
                    compared += 1;
                }
            }
        }
    }
    assert!(compared > 3000, "{compared}");
    let manifest: Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("manifest.json")).expect("manifest"),
    )
    .expect("JSON");
    assert_eq!(manifest["time_offsets_frames"][2], -2.0);
    // One value per camera, or the flag names itself.
    let o = synth(
        &tmp.path().join("bad"),
        &[
            "--rig",
            "webcam",
            "--layout",
            "coco17",
            "--frames",
            "5",
            "--k1=0.1,0.2",
        ],
    );
    assert_bad_input(&o, &["--k1", "2 values", "4 cameras"]);
}
