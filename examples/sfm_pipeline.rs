//! The six steps a structure-from-motion pipeline takes with gcpose as a library, on the
//! bundled Pose2Sim demo (`cargo run --release --example sfm_pipeline`):
//!
//! 1. read the keypoints (OpenPose JSON) and a reference calibration (Pose2Sim TOML);
//! 2. a robust fundamental matrix from the pipeline's own matches (two cameras' keypoints);
//! 3. triangulate those keypoints with the reference rig, robustly;
//! 4. bundle-adjust the pipeline's own `(camera, point, pixel)` observations;
//! 5. calibrate the rig from the keypoints alone;
//! 6. evaluate a GB residual (GB-2 and GB-3, on the scale of pixels) on the calibrated rig.
//!
//! `tests/sfm_pipeline_example.rs` runs it and checks each step's figure.

use gcpose::gc::calibrated::{PixelGb2, PixelGb3};
use gcpose::io::calibration;
use gcpose::io::openpose::most_confident;
use gcpose::prelude::*;
use gcpose::solve::observations::{BundleAdjustment, PixelObservation};
use gcpose::solve::{ProblemOptions, SolverOptions};
use std::path::Path;

/// What each step measured.
#[derive(Debug)]
#[allow(dead_code)] // Read by the test and printed by `main`.
pub struct Summary {
    /// Step 2: matches between cameras 1 and 2, and the RANSAC inliers among them.
    pub matches: usize,
    /// Step 2: inliers of `F`.
    pub f_inliers: usize,
    /// Step 3: keypoints of the sampled frames seen by two or more cameras.
    pub candidates: usize,
    /// Step 3: of those, the ones triangulated with two or more inlier views.
    pub triangulated: usize,
    /// Step 3: their median reprojection error on the reference rig, px.
    pub triangulation_median_px: f64,
    /// Step 4: the bundle adjustment's RMS reprojection error before and after, px.
    pub ba_rms_px: [f64; 2],
    /// Step 5: median relative rotation error of the calibrated rig against the reference.
    pub calibration_relative_rotation_deg: f64,
    /// Step 6: median |GB-2| of cameras 1-2 and median max |GB-3| of cameras 1-2-3, px.
    pub gb_median_px: [f64; 2],
}

/// The subject's confident keypoints `[camera][frame][joint]` (most confident person).
fn subject_keypoints(det: &Detections, tau: f64) -> Vec<Vec<Vec<Option<Vector2<f64>>>>> {
    det.cameras
        .iter()
        .map(|cam| {
            cam.frames
                .iter()
                .map(|people| match most_confident(people, tau) {
                    Some(p) => people[p]
                        .keypoints
                        .iter()
                        .map(|k| k.is_confident(tau).then(|| k.pixel()))
                        .collect(),
                    None => vec![None; det.num_keypoints],
                })
                .collect()
        })
        .collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// Runs the six steps and returns their figures.
#[allow(clippy::needless_range_loop)] // f and j index every camera's keypoints.
pub fn run() -> std::result::Result<Summary, Box<dyn std::error::Error>> {
    // 1. Read.
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/pose2sim-demo");
    let det = read_folder(&root.join("pose"), Some(Layout::Body25b))?;
    let reference = calibration::read(&root.join("calibration/Calib_qualisys.toml"))?;
    let kp = subject_keypoints(&det, 0.3);

    // 2. Robust F from the pipeline's own matches: the same keypoint in cameras 1 and 2.
    let (mut x1, mut x2) = (Vec::new(), Vec::new());
    for (a, b) in kp[0].iter().zip(&kp[1]) {
        for (p, q) in a.iter().zip(b) {
            if let (Some(p), Some(q)) = (p, q) {
                x1.push(*p);
                x2.push(*q);
            }
        }
    }
    let ransac = RansacOptions {
        threshold: 10.0,
        ..RansacOptions::default()
    };
    let (_f, f_report) = estimate_fundamental(&x1, &x2, &ransac)?;

    // 3. Triangulate every 10th frame's keypoints with the reference rig, robustly.
    let mut points = Vec::new();
    let mut observations = Vec::new();
    let mut errors = Vec::new();
    let mut candidates = 0;
    for f in (0..det.frames.len()).step_by(10) {
        for j in 0..det.num_keypoints {
            let views: Vec<(usize, Vector2<f64>)> = (0..reference.len())
                .filter_map(|c| kp[c][f][j].map(|p| (c, p)))
                .collect();
            if views.len() < 2 {
                continue;
            }
            candidates += 1;
            let cams: Vec<&Camera> = views.iter().map(|&(c, _)| &reference.cameras[c]).collect();
            let px: Vec<Vector2<f64>> = views.iter().map(|&(_, p)| p).collect();
            let Ok(r) = triangulate_robust(&cams, &px, &RobustOptions::default()) else {
                continue;
            };
            let inliers: Vec<usize> = (0..views.len()).filter(|&k| r.inliers[k]).collect();
            if inliers.len() < 2 {
                continue;
            }
            for &k in &inliers {
                errors.push(r.errors_px[k]);
                observations.push(PixelObservation {
                    camera: views[k].0,
                    point: points.len(),
                    pixel: views[k].1,
                });
            }
            points.push(r.point);
        }
    }
    let triangulation_median_px = median(errors);

    // 4. Bundle-adjust those observations (rig and points; camera 1 and the 1-2 baseline held).
    let mut ba = BundleAdjustment::new(
        &reference,
        &points,
        &observations,
        &ProblemOptions::default(),
    )?;
    let rms = |ba: &BundleAdjustment| {
        let s: f64 = observations
            .iter()
            .map(|o| {
                (ba.rig().cameras[o.camera].project(&ba.points()[o.point]) - o.pixel).norm_squared()
            })
            .sum();
        (s / observations.len() as f64).sqrt()
    };
    let before = rms(&ba);
    ba.solve(&SolverOptions::default());
    let ba_rms_px = [before, rms(&ba)];

    // 5. Calibrate from the keypoints alone, with the command line's defaults.
    let opts =
        CalibrateOptions::for_layout(Layout::Body25b, vec![[1088.0, 1920.0]; det.num_cameras()]);
    let cal = calibrate(&det, &opts)?;
    let errors = gcpose::eval::compare_rigs(&cal.rig, &reference)?;
    let calibration_relative_rotation_deg =
        errors.relative_rotation_deg.map_or(f64::NAN, |s| s.median);

    // 6. GB residuals on the calibrated rig, from the raw detections.
    let c = &cal.rig.cameras;
    let gb2 = PixelGb2::new([&c[0], &c[1]])?;
    let gb3 = PixelGb3::new([&c[0], &c[1], &c[2]])?;
    let (mut r2, mut r3) = (Vec::new(), Vec::new());
    for f in 0..det.frames.len() {
        for j in 0..det.num_keypoints {
            if let (Some(a), Some(b)) = (kp[0][f][j], kp[1][f][j]) {
                r2.push(gb2.residual_px([&a, &b])?.abs());
                if let Some(d) = kp[2][f][j] {
                    r3.push(gb3.residuals_px([&a, &b, &d])?.amax());
                }
            }
        }
    }
    Ok(Summary {
        matches: x1.len(),
        f_inliers: f_report.num_inliers,
        candidates,
        triangulated: points.len(),
        triangulation_median_px,
        ba_rms_px,
        calibration_relative_rotation_deg,
        gb_median_px: [median(r2), median(r3)],
    })
}

#[allow(dead_code)] // The test calls `run`.
fn main() -> std::result::Result<(), Box<dyn std::error::Error>> {
    let s = run()?;
    println!("{s:#?}");
    Ok(())
}
