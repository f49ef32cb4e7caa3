//! The diagnoses that stop a run rather than return a wrong rig: a refined rig whose
//! intrinsics the detections do not determine (end of stage 6), and a final rig that its own
//! reprojection figures show to be wrong for a camera, or that fits only part of the
//! detections (end of stage 8).
//!
//! # Example
//!
//! ```
//! use gcpose::calibrate::diagnosis::{
//!     FinalReprojection, MAX_CAMERA_REPROJECTION_FRACTION, MAX_CAMERA_REPROJECTION_RATIO, MAX_FOCAL_SIGMA_PCT,
//!     MAX_PRINCIPAL_POINT_OFFSET, MAX_ROTATION_SIGMA_DEG, MIN_CAMERA_KEPT_FRACTION, MIN_KEPT_FRACTION,
//!     MIN_LENS_FOCAL_SHIFT, MIN_UNDETERMINED_LENS_SIGMA, SIMILAR_FOCAL_RATIO, bad_camera, check_refined,
//!     final_reprojection, undetermined_lens,
//! };
//! use gcpose::calibrate::distortion::{CameraDistortion, DistortionMode, DistortionReport, WALD_CRITICAL};
//! use gcpose::calibrate::focal_profile::FocalUncertainty;
//! use gcpose::calibrate::observations::SubjectObservations;
//! use gcpose::calibrate::pipeline::{CalibrateOptions, CalibrationReport};
//! use gcpose::solve::Freedom;
//! // `cap`, `det`: 10 frames of a synthetic capture of the Human3.6M rig, BODY_25B keypoints,
//! // 1 px of noise (hidden lines; see `calibrate`'s example).
//! # use gcpose::layout::Layout;
//! # use gcpose::rigs::spec::RigSpec;
//! # use gcpose::synth::capture::{CaptureOptions, capture};
//! # use gcpose::synth::noise::NoiseOptions;
//! # let cap = capture(&CaptureOptions {
//! #     rig: RigSpec::H36m("S1".into()),
//! #     motion: "data/mocap/cmu/01_01_first360.bvh".into(),
//! #     unit: gcpose::motion::CMU_UNIT_METRES,
//! #     layout: Layout::Body25b,
//! #     frames: 10,
//! #     fps: Some(30.0),
//! #     noise: NoiseOptions { sigma_px: 1.0, ..NoiseOptions::ideal() },
//! #     seed: 1,
//! #     k1: None,
//! #     k2: None,
//! #     time_offsets: None,
//! # })?;
//! # let det = cap.subject_detections(Layout::Body25b);
//! let view = SubjectObservations::gather(&det, &vec![vec![Some(0); 10]; 4], 0.3);
//! let truth: Vec<Vec<_>> = cap.truth.iter().map(|f| f.iter().map(|x| Some(*x)).collect()).collect();
//! let names: Vec<String> = cap.rig.names().iter().map(|n| n.to_string()).collect();
//! let diag: Vec<f64> = cap.rig.cameras.iter().map(|c| c.image_size[0].hypot(c.image_size[1])).collect();
//!
//! // The true rig explains every camera's detections to the noise.
//! let fr: FinalReprojection = final_reprojection(&cap.rig, &view, &truth);
//! assert!(fr.overall_median_px.unwrap() < 2.0);
//! assert!(bad_camera(&fr, &fr.observations, &diag, &names).is_none());
//! // Camera 1 turned by 3°: far above MAX_CAMERA_REPROJECTION_RATIO times the others' median
//! // (a wrong rig can also exceed MAX_CAMERA_REPROJECTION_FRACTION of the diagonal).
//! let mut turned = cap.rig.clone();
//! let r = gcpose::nalgebra::Rotation3::from_euler_angles(0.0, 0.0, 3f64.to_radians()).into_inner();
//! turned.cameras[1].pose = gcpose::camera::Pose::from_center(turned.cameras[1].pose.r * r, &cap.rig.cameras[1].center());
//! let wrong = final_reprojection(&turned, &view, &truth);
//! let e = bad_camera(&wrong, &wrong.observations, &diag, &names).expect("camera 1 is wrong");
//! assert!(e.to_string().contains(&format!("camera {}: the final rig is wrong for it", names[1])));
//! // A bundle adjustment that kept under MIN_CAMERA_KEPT_FRACTION of a camera's detections,
//! // or under MIN_KEPT_FRACTION of all of them, fits only part of the data.
//! let starved: Vec<usize> = fr.observations.iter().enumerate().map(|(c, n)| if c == 2 { n / 10 } else { *n }).collect();
//! assert!(bad_camera(&fr, &starved, &diag, &names).is_some());
//! let part: Vec<usize> = fr.observations.iter().map(|n| n * 6 / 10).collect();
//! assert!(bad_camera(&fr, &part, &diag, &names).is_some());
//!
//! // The refined rig's checks: the true rig passes, with a hint (one image size, focal lengths
//! // within SIMILAR_FOCAL_RATIO); a focal length out of range, a wandering principal point
//! // (MAX_PRINCIPAL_POINT_OFFSET of the image side) or one known to worse than
//! // MAX_FOCAL_SIGMA_PCT stop the run. (So does a rotation worse than MAX_ROTATION_SIGMA_DEG.)
//! let opts = CalibrateOptions::for_layout(Layout::Body25b, vec![[1000.0, 1002.0]; 4]);
//! let mut report = CalibrationReport { cameras: names.clone(), ..CalibrationReport::default() };
//! check_refined(&cap.rig, &opts, 10, &mut report)?;
//! assert!(!report.hints.is_empty());
//! let mut far = cap.rig.clone();
//! far.cameras[3].intrinsics.fx *= 10.0;
//! assert!(check_refined(&far, &opts, 10, &mut report).unwrap_err().to_string().contains(&names[3]));
//! let free_pp = CalibrateOptions { principal_point: Freedom::PerCamera, ..opts.clone() };
//! let mut off = cap.rig.clone();
//! off.cameras[0].intrinsics.cx += 200.0;
//! assert!(check_refined(&off, &free_pp, 10, &mut report).is_err());
//! report.focal_uncertainty = vec![FocalUncertainty { camera: names[2].clone(), focal_px: 1145.0, sigma_px: 300.0, sigma_pct: 26.2 }];
//! assert!(report.focal_uncertainty[0].sigma_pct > MAX_FOCAL_SIGMA_PCT);
//! assert!(check_refined(&cap.rig, &opts, 10, &mut report).is_err());
//!
//! // A k1 held at 0 that the detections reject ((k1 / σ)² above WALD_CRITICAL) without
//! // measuring it (σ above MIN_UNDETERMINED_LENS_SIGMA), while freeing it moves a focal length
//! // by more than MIN_LENS_FOCAL_SHIFT: the lens is undetermined.
//! let lens = |fx_free: f64| DistortionReport {
//!     mode: DistortionMode::Auto,
//!     test: String::new(),
//!     cameras: vec![CameraDistortion {
//!         camera: "cam_00".into(), k1: 0.0, k1_sigma: Some(0.2), k1_estimate: 0.9, k2: 0.0, k2_sigma: None,
//!         held: Some("undetermined".into()), fx_sigma_pct_k1_free: None, fx_px_k1_free: Some(fx_free),
//!         fx_px: 1000.0, trimming_factor: None, k1_sigma_trimmed: None,
//!     }],
//! };
//! assert!((0.9f64 / 0.2).powi(2) > WALD_CRITICAL && 0.2 > MIN_UNDETERMINED_LENS_SIGMA);
//! assert!(undetermined_lens(&lens(1000.0 * (1.0 + 2.0 * MIN_LENS_FOCAL_SHIFT))).is_some());
//! assert!(undetermined_lens(&lens(1000.0 * (1.0 + 0.5 * MIN_LENS_FOCAL_SHIFT))).is_none());
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::distortion::{DistortionReport, MAX_K1_SIGMA, WALD_CRITICAL};
use super::observations::SubjectObservations;
use super::pipeline::{CalibrateOptions, CalibrationReport};
use crate::camera::Rig;
use crate::solve::Freedom;
use crate::{Error, Result};
use nalgebra::Vector3;
use serde::Serialize;

/// The final reprojection figures.
///
/// Example: [the module's](crate::calibrate::diagnosis#example).
#[derive(Clone, Debug, Default, Serialize)]
pub struct FinalReprojection {
    /// Per camera: median reprojection error, px.
    pub median_px: Vec<Option<f64>>,
    /// Per camera: observations compared.
    pub observations: Vec<usize>,
    /// Over every observation of every camera: median, px.
    pub overall_median_px: Option<f64>,
}

/// Reprojection of the reconstructed joints against every confident observation of the
/// subject.
///
/// Example: [the module's](crate::calibrate::diagnosis#example).
pub fn final_reprojection(
    rig: &Rig,
    view: &SubjectObservations,
    points: &[Vec<Option<Vector3<f64>>>],
) -> FinalReprojection {
    let mut per: Vec<Vec<f64>> = vec![Vec::new(); rig.len()];
    for (f, frame) in points.iter().enumerate() {
        for (j, p) in frame.iter().enumerate() {
            let Some(p) = p else { continue };
            for (c, errs) in per.iter_mut().enumerate() {
                if let Some(px) = view.pixel(c, f, j) {
                    errs.push((rig.cameras[c].project(p) - px).norm());
                }
            }
        }
    }
    FinalReprojection {
        observations: per.iter().map(Vec::len).collect(),
        overall_median_px: crate::check::median(&mut per.concat()),
        median_px: per
            .into_iter()
            .map(|mut v| crate::check::median(&mut v))
            .collect(),
    }
}

/// A camera whose final median reprojection error exceeds this fraction of its image
/// diagonal is not calibrated: the rig is wrong for it, whatever the other cameras show. On
/// the Pose2Sim demo every camera ends below 0.4% (4 to 8 px of 2200).
///
/// Example: [the module's](crate::calibrate::diagnosis#example).
pub const MAX_CAMERA_REPROJECTION_FRACTION: f64 = 0.03;

/// A camera whose final median reprojection error exceeds this many times the median of the
/// other cameras' (and 1% of its image diagonal) disagrees with the rest of the rig.
///
/// Example: [the module's](crate::calibrate::diagnosis#example).
pub const MAX_CAMERA_REPROJECTION_RATIO: f64 = 4.0;

/// A camera whose last bundle-adjustment round kept fewer than this fraction of its
/// confident observations of the reconstructed joints fits only the few that agree with a
/// wrong pose. On the Pose2Sim demo every camera keeps over 80%; on the demo with every third
/// frame of cam1 and every fourth of cam4 deleted, cam3 kept 35 of 990 while its median
/// against all of them was 693 px.
///
/// Example: [the module's](crate::calibrate::diagnosis#example).
pub const MIN_CAMERA_KEPT_FRACTION: f64 = 0.25;

/// A final rig whose last bundle-adjustment round kept fewer than this fraction of the
/// subject's confident detections of the reconstructed joints, over all cameras, fits only a
/// part of them: a diagnosis. On 20 held-out cuts each of 5, 20 and 50 frames at 10 and 120 Hz
/// (`examples/few_frames.rs`: σ 3 px, 10 % outliers, 5 % swaps), the four rigs returned more
/// than 5° off (5.8° to 8.7°, with a covariance rotation σ of 0.55° to 1.23°, which
/// [`MAX_ROTATION_SIGMA_DEG`] lets pass) kept 64 % to 68 %; 46 of the 51 rigs within 5° kept
/// 70 % to 89 %, and five (1.4° to 2.6° off) kept 60 % to 69 %, which the check stops too. The
/// Pose2Sim demo keeps 87 % (every camera over 75 %).
///
/// Example: [the module's](crate::calibrate::diagnosis#example).
pub const MIN_KEPT_FRACTION: f64 = 0.7;

/// The diagnosis of a final rig that its own figures show to be wrong for a camera: a median
/// reprojection error far above the image's scale or the other cameras', or a bundle
/// adjustment that kept only a small share of the camera's observations (`kept[c]`, against
/// `fr.observations[c]`), or of every camera's together ([`MIN_KEPT_FRACTION`]: the camera
/// named is the one that kept the least). `None` when every camera is consistent with its
/// detections.
///
/// Example: [the module's](crate::calibrate::diagnosis#example).
pub fn bad_camera(
    fr: &FinalReprojection,
    kept: &[usize],
    diag: &[f64],
    names: &[String],
) -> Option<Error> {
    let medians: Vec<Option<f64>> = fr.median_px.clone();
    for (c, m) in medians.iter().enumerate() {
        let Some(m) = *m else { continue };
        let mut others: Vec<f64> = medians
            .iter()
            .enumerate()
            .filter(|&(k, _)| k != c)
            .filter_map(|(_, v)| *v)
            .collect();
        let others = crate::check::median(&mut others);
        let kept_fraction = kept
            .get(c)
            .map(|&k| k as f64 / fr.observations[c].max(1) as f64);
        let far = m > MAX_CAMERA_REPROJECTION_FRACTION * diag[c]
            || others.is_some_and(|o| m > MAX_CAMERA_REPROJECTION_RATIO * o && m > 0.01 * diag[c]);
        let starved = kept_fraction.is_some_and(|f| f < MIN_CAMERA_KEPT_FRACTION);
        if far || starved {
            return Some(Error::Degenerate(format!(
                "camera {}: the final rig is wrong for it: its median reprojection error over {} confident detections of the subject is {m:.1} px ({}), and the bundle adjustment kept {} of them ({:.0}%); the other cameras agree with their detections. Check that this camera's frames are synchronized with the others' and show the same person; --seed changes the random samples of the pairwise geometry",
                names.get(c).map_or_else(|| c.to_string(), String::clone),
                fr.observations[c],
                others.map_or_else(
                    || "no other camera to compare".to_string(),
                    |o| format!("the other cameras' median is {o:.1} px")
                ),
                kept.get(c).copied().unwrap_or(0),
                100.0 * kept_fraction.unwrap_or(0.0),
            )));
        }
    }
    // Over every camera: a rig that fits only part of the detections, however well.
    let (kept_all, seen_all) = kept
        .iter()
        .zip(&fr.observations)
        .fold((0usize, 0usize), |(k, s), (a, b)| (k + a, s + b));
    let fraction = kept_all as f64 / seen_all.max(1) as f64;
    if kept.len() == fr.observations.len() && seen_all > 0 && fraction < MIN_KEPT_FRACTION {
        let (c, least) = kept
            .iter()
            .zip(&fr.observations)
            .enumerate()
            .filter(|(_, (_, s))| **s > 0)
            .map(|(c, (k, s))| (c, *k as f64 / *s as f64))
            .min_by(|a, b| a.1.total_cmp(&b.1))?;
        return Some(Error::Degenerate(format!(
            "camera {}: the final rig fits only part of the detections: the bundle adjustment kept {kept_all} of the subject's {seen_all} confident detections of the reconstructed joints ({:.0}%; this camera {:.0}%, the least), below {:.0}%, and dropped the rest as outliers, where a rig that the detections determine keeps more (the Pose2Sim demo 87%); on short takes such a rig was up to 9° off with a small covariance σ; record more frames with the person moving through the whole view, or give --focal-px",
            names.get(c).map_or_else(|| c.to_string(), String::clone),
            100.0 * fraction,
            100.0 * least,
            100.0 * MIN_KEPT_FRACTION,
        )));
    }
    None
}

/// A focal length whose profile uncertainty (one σ, percent) exceeds this is not determined by
/// the detections: a diagnosis. The Pose2Sim demo's are 0.9-1.3%; the 20-frame cut of the
/// synthetic Human3.6M scene has 7-117%, with a rig 42° off. The bar was 20% until the
/// few-frame benchmark (`examples/ttr_few_frames.rs`, 20 cuts of 20 frames at 10 and 120 Hz,
/// both initializations): of its 49 rigs written with exit 0, every one with a focal σ above
/// 10% (six) was more than 5% off in focal length, and two of them, σ 13.6% and 15.7%, more
/// than 5° off in rotation (one 246% off in focal); the rigs within 2° and 5% had σ of at
/// most 8.0%. A σ is a local figure that understates the error of such rigs (focal lengths
/// 3 to 7 σ off were written there), so the bar sits at twice the 5% a focal length should meet.
///
/// Example: [the module's](crate::calibrate::diagnosis#example).
pub const MAX_FOCAL_SIGMA_PCT: f64 = 10.0;

/// A camera whose rotation the final bundle adjustment determines only to more than this (one
/// σ, degrees: the RMS rotation error angle of the last pass's marginal covariance, relative to
/// camera 0) is not calibrated: a diagnosis. The covariance is a local, Gaussian figure and
/// understates the error of a rig from few frames (on held-out 5- to 50-frame cuts of the
/// S9/S11 rigs, `examples/few_frames.rs`, the worst rotation error was up to 10 times the
/// worst σ), so the bar sits well below the 5° that a written rig must meet: on 10 cuts each,
/// the two rigs that ended more than 5° off had a σ of 3.6°, every other rig at most 1.74°.
/// Over 20 cuts each, two rigs 7.8° and 5.8° off have σ 1.2° and 0.55°: a wrong minimum with a
/// small σ, which this check does not catch ([`MIN_KEPT_FRACTION`] does). The Pose2Sim
/// demo's σ are 0.20°.
///
/// Example: [the module's](crate::calibrate::diagnosis#example).
pub const MAX_ROTATION_SIGMA_DEG: f64 = 2.0;

/// Per-camera focal lengths within this ratio of each other, with one image size, make
/// `calibrate` suggest one focal length for the rig. The Pose2Sim demo's four identical cameras
/// come out 9% apart (the reference's agree within 0.5%).
///
/// Example: [the module's](crate::calibrate::diagnosis#example).
pub const SIMILAR_FOCAL_RATIO: f64 = 1.15;

/// A free principal point that ends farther than this fraction of the larger image side from
/// the image centre is a diagnosis (lenses put it within a few percent). On the Pose2Sim
/// demo, `--principal-point shared` drove it 820 px off, with a rig 45° wrong.
///
/// Example: [the module's](crate::calibrate::diagnosis#example).
pub const MAX_PRINCIPAL_POINT_OFFSET: f64 = 0.1;

/// A held `k1` whose σ exceeds this (twice [`MAX_K1_SIGMA`]) and whose free estimate is
/// significant is [`undetermined_lens`]'s diagnosis. Between the two bars the run goes on: the
/// Pose2Sim demo under `--distortion auto` holds cam2 at 0.193 ± 0.051 ((k1/σ)² = 14.1) with a
/// rig 1.73° off (median relative rotation), and the webcam rig twice as far along each line of
/// sight holds cam_01 at -0.56 ± 0.093 with a rig 0.66° off and a focal 3.8% off.
///
/// Example: [the module's](crate::calibrate::diagnosis#example).
pub const MIN_UNDETERMINED_LENS_SIGMA: f64 = 2.0 * MAX_K1_SIGMA;

/// [`undetermined_lens`] also needs the lens to bend the rig: some camera's focal length moves
/// by more than this fraction between the rig fitted with `k1` held and the refinement with
/// `k1` free. On the webcam rig 2.5 times as far along each line of sight cam_03's moves from
/// 560 to 731 px (+31%; truth 800), three times as far cam_03's from 711 to 791 px (+11%).
/// On the 120 runs of `examples/few_frames.rs` (no distortion) the probe of `--distortion
/// none` finds two significant, undetermined k1 (20 frames at 10 Hz cut 3: 0.63 ± 0.14,
/// statistic 19.6, a rig 1.32° off; 50 frames at 10 Hz cut 18: 0.40 ± 0.11, 0.83° off) where
/// no focal length moves by more than this: without the bar both were diagnosed. On the demo
/// the focal lengths move at most 2.4%, on the webcam rig twice as far 2.6%.
///
/// Example: [the module's](crate::calibrate::diagnosis#example).
pub const MIN_LENS_FOCAL_SHIFT: f64 = 0.1;

/// The diagnosis of `--distortion auto` holding a camera's `k1` at 0 as undetermined (or of
/// `--distortion none`, whose probe with `k1` free finds the same)
/// (σ above [`MIN_UNDETERMINED_LENS_SIGMA`]) although its free estimate is significant (`(k1 / σ)²` above
/// [`WALD_CRITICAL`]), where freeing `k1` moves some camera's focal length by more than
/// [`MIN_LENS_FOCAL_SHIFT`]: the detections reject the undistorted lens that the rig is then
/// fitted with, but do not determine the distortion, so the focal lengths and rotations absorb
/// it.
/// The camera named is the one whose undistorted lens is rejected most strongly. On the webcam
/// scene with every camera 2.5 times as far along its line of sight to the target (the person
/// centred and small), cam_01's k1 came out -0.77 ± 0.18 (truth -0.35, statistic 18.9) and
/// cam_04's -1.25 ± 0.36 (truth 0), every k1 was held, and the rig written with exit 0 was
/// 3.8° off with a focal length 30% off. On the webcam scene itself every such k1 is kept (σ
/// at most 0.026) or not significant.
///
/// Example: [the module's](crate::calibrate::diagnosis#example).
pub fn undetermined_lens(d: &DistortionReport) -> Option<Error> {
    // The largest move of a focal length between the rig fitted with k1 held and the
    // refinement with k1 free: below MIN_LENS_FOCAL_SHIFT the held lens does not bend the rig.
    let shift = d
        .cameras
        .iter()
        .filter_map(|c| Some((c, c.fx_px_k1_free? / c.fx_px - 1.0)))
        .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()));
    if shift.is_some_and(|(_, s)| s.abs() <= MIN_LENS_FOCAL_SHIFT) {
        return None;
    }
    // `auto` was asked to measure the lens: an undetermined k1 that moves the rig is a
    // diagnosis even where its estimate is not significant (`none` asserts the lens).
    let auto = d.mode == super::distortion::DistortionMode::Auto;
    d.cameras
        .iter()
        .filter(|c| c.held.is_some())
        .filter_map(|c| {
            let s = c.k1_sigma?;
            let z2 = (c.k1_estimate / s).powi(2);
            (s > MIN_UNDETERMINED_LENS_SIGMA && (z2 > WALD_CRITICAL || auto && shift.is_some()))
                .then_some((c, s, z2))
        })
        .max_by(|a, b| a.2.total_cmp(&b.2))
        .map(|(c, s, z2)| {
            let held = if d.mode == super::distortion::DistortionMode::None {
                "held at 0 by --distortion none"
            } else {
                "so k1 was held at 0"
            };
            let moved = shift.map_or_else(String::new, |(m, r)| {
                format!(
                    "; with k1 free camera {}'s focal length moves from {:.0} to {:.0} px ({:+.0}%, more than {:.0}%)",
                    m.camera,
                    m.fx_px,
                    m.fx_px * (1.0 + r),
                    100.0 * r,
                    100.0 * MIN_LENS_FOCAL_SHIFT
                )
            });
            if z2 <= WALD_CRITICAL {
                return Error::Degenerate(format!(
                    "camera {}: the detections do not measure its lens distortion (with k1 free {:.2} ± {s:.2}, σ > {MIN_UNDETERMINED_LENS_SIGMA}; held at 0), and the rig depends on it{moved}: the focal lengths are a guess at the lens; record the person nearer to the cameras and through the image's edges, where the lens bends most, or undistort the keypoints with the lenses' own calibration first and run --distortion none",
                    c.camera, c.k1_estimate,
                ));
            }
            Error::Degenerate(format!(
                "camera {}: the detections show its lens to be distorted but do not measure the distortion: with k1 free it comes out {:.2} ± {s:.2} ((k1 / σ)² = {z2:.1} > {WALD_CRITICAL}, an undistorted lens rejected; σ > {MIN_UNDETERMINED_LENS_SIGMA}, {held}{moved}), and the rig fitted with k1 at 0 is biased (on a webcam rig far from the person, 3.8° off with a focal length 30% off); record the person nearer to the cameras and through the image's edges, where the lens bends most, or undistort the keypoints with the lenses' own calibration first",
                c.camera, c.k1_estimate,
            ))
        })
}

/// The checks of the refined rig (end of stage 6): focal lengths out of the plausible range,
/// a free principal point far from the image centre, or a focal length that the profile of the
/// cost hardly constrains (`report.focal_uncertainty`) are diagnoses; cameras of one image size
/// whose focal lengths came out close draw a hint (`report.hints`). `frames` is the number of
/// frames, for the messages.
///
/// Example: [the module's](crate::calibrate::diagnosis#example).
pub fn check_refined(
    rig: &Rig,
    opts: &CalibrateOptions,
    frames: usize,
    report: &mut CalibrationReport,
) -> Result<()> {
    let sizes = &opts.image_sizes;
    // Focal lengths that ran out of the plausible range mean the data do not determine the
    // intrinsics (too few frames, too little motion): a diagnosis, not a rig.
    for (c, cam) in rig.cameras.iter().enumerate() {
        let side = sizes[c][0].max(sizes[c][1]);
        let f = cam.intrinsics.fx;
        if !(f >= super::intrinsics::FOCAL_RANGE.0 * side
            && f <= super::intrinsics::FOCAL_RANGE.1 * side)
        {
            return Err(Error::Degenerate(format!(
                "camera {}: the bundle adjustment drove its focal length to {f:.0} px, outside {:.0}-{:.0} px: the detections ({frames} frames) do not determine the intrinsics; record more motion or give --focal-px",
                report.cameras[c],
                super::intrinsics::FOCAL_RANGE.0 * side,
                super::intrinsics::FOCAL_RANGE.1 * side,
            )));
        }
    }
    // A free principal point that wandered far from the image centre was not determined by the
    // detections (the cost moves little as it trades against the rotation): a diagnosis.
    if opts.principal_point != Freedom::Fixed && opts.intrinsics.is_none() {
        for (c, cam) in rig.cameras.iter().enumerate() {
            let side = sizes[c][0].max(sizes[c][1]);
            let off = ((cam.intrinsics.cx - sizes[c][0] / 2.0).powi(2)
                + (cam.intrinsics.cy - sizes[c][1] / 2.0).powi(2))
            .sqrt();
            if off > MAX_PRINCIPAL_POINT_OFFSET * side {
                return Err(Error::Degenerate(format!(
                    "camera {}: the bundle adjustment moved its principal point to ({:.0}, {:.0}) px, {off:.0} px from the image centre (more than {:.0}% of the image side): the detections do not determine it; keep it fixed (the default) or give --principal-point-px",
                    report.cameras[c],
                    cam.intrinsics.cx,
                    cam.intrinsics.cy,
                    100.0 * MAX_PRINCIPAL_POINT_OFFSET
                )));
            }
        }
    }
    // A focal length that the cost hardly constrains is a guess, and so is the rig built on it.
    if let Some(u) = report
        .focal_uncertainty
        .iter()
        .filter(|u| u.sigma_pct > MAX_FOCAL_SIGMA_PCT)
        .max_by(|a, b| a.sigma_pct.total_cmp(&b.sigma_pct))
    {
        return Err(Error::Degenerate(format!(
            "camera {}: the detections ({frames} frames) do not determine its focal length: {:.0} px ± {:.0}% (the profile of the bundle-adjustment cost; above {MAX_FOCAL_SIGMA_PCT}% the rig is a guess); record more motion or give --focal-px",
            u.camera, u.focal_px, u.sigma_pct
        )));
    }
    // A rotation that the final covariance hardly constrains: the rig is a guess for that
    // camera, whatever its reprojection error (few frames, a small or still subject).
    if let Some((name, sigma)) = report
        .refinement
        .as_ref()
        .and_then(|r| r.uncertainty.as_ref())
        .and_then(|u| {
            u.cameras
                .iter()
                .filter_map(|c| c.rotation_deg.map(|s| (c.name.as_str(), s)))
                .filter(|&(_, s)| s > MAX_ROTATION_SIGMA_DEG)
                .max_by(|a, b| a.1.total_cmp(&b.1))
        })
    {
        let moving = report.subject_motion_px.iter().copied().fold(0.0, f64::max);
        return Err(Error::Degenerate(format!(
            "camera {name}: the detections ({frames} frames, the subject moving {moving:.0} px RMS at most) do not determine its rotation: ± {sigma:.1}° (one σ of the final bundle adjustment's covariance; above {MAX_ROTATION_SIGMA_DEG}° the rig can be more than 5° off); record more frames with the person moving through the whole view, or give --focal-px"
        )));
    }
    // A lens that the detections show to be distorted but do not measure: the rig fitted with
    // its k1 held at 0 is biased.
    if let Some(e) = report.distortion.as_ref().and_then(undetermined_lens) {
        return Err(e);
    }
    // Cameras of one image size whose focal lengths came out close are likely one model.
    if opts.focal == Freedom::PerCamera && opts.intrinsics.is_none() && opts.focal_px.is_none() {
        let f: Vec<f64> = rig.cameras.iter().map(|c| c.intrinsics.fx).collect();
        let (lo, hi) = f
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
        if sizes.iter().all(|s| *s == sizes[0]) && hi <= SIMILAR_FOCAL_RATIO * lo {
            report.hints.push(format!(
                "the cameras share one image size and their focal lengths agree within {:.0}%: if they are one model at one zoom, --focal shared (CalibrateOptions::focal) estimates one focal length for the rig, which the detections determine better (on the Pose2Sim demo it took the median relative rotation error from 1.66° to 1.30°)",
                100.0 * (hi / lo - 1.0)
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The figures of the run that wrote a rig 25° off as `ok` (issue 14: the demo with frames
    /// missing in cam1 and cam4, before the cost refused non-positive focal lengths), and of
    /// the demo's own run.
    #[test]
    fn a_final_rig_that_its_own_figures_show_wrong_is_diagnosed() {
        let names: Vec<String> = (1..=4).map(|c| format!("cam{c}")).collect();
        let diag = vec![(1088.0f64.powi(2) + 1920.0f64.powi(2)).sqrt(); 4];
        let wrong = FinalReprojection {
            median_px: vec![Some(3.29), Some(4.60), Some(692.6), Some(4.94)],
            observations: vec![1162, 1164, 990, 1032],
            overall_median_px: Some(6.1),
        };
        let e = bad_camera(&wrong, &[1038, 1144, 35, 860], &diag, &names)
            .expect("cam3 is wrong")
            .to_string();
        assert!(e.contains("camera cam3") && e.contains("692.6 px"), "{e}");
        // The same medians, but cam3 kept its observations: still far from the others.
        assert!(bad_camera(&wrong, &[1038, 1144, 900, 860], &diag, &names).is_some());
        // A camera that kept 3.5% of its observations, even where its median looks fine.
        let starved = FinalReprojection {
            median_px: vec![Some(3.3), Some(4.6), Some(5.0), Some(4.9)],
            ..wrong.clone()
        };
        let e = bad_camera(&starved, &[1038, 1144, 35, 860], &diag, &names)
            .expect("starved")
            .to_string();
        assert!(e.contains("camera cam3") && e.contains("(4%)"), "{e}");
        let demo = FinalReprojection {
            median_px: vec![Some(4.47), Some(5.51), Some(6.68), Some(5.22)],
            observations: vec![2361, 2427, 2086, 2111],
            overall_median_px: Some(5.3),
        };
        assert!(bad_camera(&demo, &[2223, 2147, 1618, 1856], &diag, &names).is_none());
        // Every camera's median fine and each camera over a quarter kept, but 65% kept over
        // all (cut 18 of 20 frames at 10 Hz, a rig 7.8° off): the camera that kept least.
        let part = FinalReprojection {
            median_px: vec![Some(1.4); 4],
            observations: vec![287, 283, 272, 280],
            overall_median_px: Some(1.39),
        };
        let e = bad_camera(&part, &[175, 183, 182, 184], &diag, &names)
            .expect("65% kept")
            .to_string();
        assert!(
            e.contains("camera cam1") && e.contains("fits only part") && e.contains("(65%;"),
            "{e}"
        );
        assert!(bad_camera(&part, &[200, 200, 200, 200], &diag, &names).is_none());
    }

    /// `--distortion auto`'s figures on the webcam scenes: 2.5 times as far along each line of
    /// sight (every k1 held, two significant: a rig 3.8° off), the webcam scene itself (kept,
    /// or held as not significant), and 2.5 times as far by the translation (cam_04 held as
    /// undetermined but not significant: no lens diagnosis there).
    #[test]
    fn a_significant_but_undetermined_k1_is_diagnosed() {
        use super::super::distortion::{CameraDistortion, DistortionMode};
        let lens = |name: &str, estimate: f64, sigma: f64, held: bool| CameraDistortion {
            camera: name.to_string(),
            k1: if held { 0.0 } else { estimate },
            k1_sigma: Some(sigma),
            k1_estimate: estimate,
            k2: 0.0,
            k2_sigma: None,
            held: held.then(|| "held".to_string()),
            fx_sigma_pct_k1_free: None,
            fx_px_k1_free: None,
            fx_px: 600.0,
            trimming_factor: None,
            k1_sigma_trimmed: None,
        };
        let rig = |cameras| DistortionReport {
            mode: DistortionMode::Auto,
            test: String::new(),
            cameras,
        };
        // Each camera's focal length with k1 held and with k1 free, px.
        let focals = |d: &mut DistortionReport, fx: [(f64, f64); 4]| {
            for (c, (held, free)) in d.cameras.iter_mut().zip(fx) {
                c.fx_px = held;
                c.fx_px_k1_free = Some(free);
            }
        };
        let mut far = rig(vec![
            lens("cam_01", -0.767, 0.177, true),
            lens("cam_02", -0.448, 0.208, true),
            lens("cam_03", 0.109, 0.268, true),
            lens("cam_04", -1.247, 0.359, true),
        ]);
        // The focal lengths with k1 held and free (truth 600, 700, 800, 900 px).
        focals(
            &mut far,
            [
                (588.4, 630.6),
                (642.0, 641.7),
                (559.6, 731.3),
                (935.3, 848.5),
            ],
        );
        let e = undetermined_lens(&far)
            .expect("cam_01 rejected")
            .to_string();
        assert!(
            e.contains("camera cam_01:")
                && e.contains("-0.77 ± 0.18")
                && e.contains("camera cam_03's focal length moves from 560 to 731 px (+31%"),
            "{e}"
        );
        // The same statistics where freeing k1 moves no focal length by more than 10%.
        far.cameras[2].fx_px_k1_free = Some(600.0);
        assert!(undetermined_lens(&far).is_none());
        // Three times as far along each line of sight: no held k1 significant (cam_03's
        // statistic 9.1 the largest), but with k1 free cam_03's focal moves 711 -> 791 px
        // (truth 800; the rig written was 1.52° off, focal 11%): `auto` is diagnosed,
        // `none` (which asserts the lens) is not.
        let mut three = rig(vec![
            lens("cam_01", 0.069, 0.107, true),
            lens("cam_02", 0.545, 0.338, true),
            lens("cam_03", 1.587, 0.527, true),
            lens("cam_04", -0.217, 0.549, true),
        ]);
        focals(
            &mut three,
            [
                (612.0, 625.0),
                (632.0, 671.0),
                (711.0, 791.0),
                (883.0, 882.0),
            ],
        );
        let e = undetermined_lens(&three).expect("auto").to_string();
        assert!(
            e.contains("camera cam_03: the detections do not measure its lens")
                && e.contains("from 711 to 791 px (+11%"),
            "{e}"
        );
        three.mode = DistortionMode::None;
        assert!(undetermined_lens(&three).is_none());
        let near = rig(vec![
            lens("cam_01", -0.372, 0.007, false),
            lens("cam_02", -0.220, 0.016, false),
            lens("cam_03", 0.129, 0.020, false),
            lens("cam_04", -0.051, 0.031, true),
        ]);
        assert!(undetermined_lens(&near).is_none());
        let translated = rig(vec![
            lens("cam_01", -0.237, 0.037, false),
            lens("cam_02", -0.179, 0.032, false),
            lens("cam_03", 0.072, 0.049, true),
            lens("cam_04", 0.054, 0.080, true),
        ]);
        assert!(undetermined_lens(&translated).is_none());
        // Held with σ between the two bars: the demo's cam2, and the rig twice as far.
        let demo = rig(vec![
            lens("cam1", 0.104, 0.038, true),
            lens("cam2", 0.193, 0.051, true),
            lens("cam3", -0.166, 0.033, false),
            lens("cam4", 0.166, 0.044, false),
        ]);
        assert!(undetermined_lens(&demo).is_none());
        let twice = rig(vec![lens("cam_01", -0.56, 0.093, true)]);
        assert!(undetermined_lens(&twice).is_none());
        // A kept k1 with a large σ is not this diagnosis (auto never keeps one; k1 mode does).
        let kept = rig(vec![lens("cam_01", -0.767, 0.177, false)]);
        assert!(undetermined_lens(&kept).is_none());
    }
}
