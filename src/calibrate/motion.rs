//! Stage 8: the motion pass, the joints once more on the settled rig under bone-length
//! constancy and, when asked, smoothness ([`MotionPass`]); the temporal filter
//! ([`super::temporal`]); and the final reprojection check of the rig.
//!
//! # Example
//!
//! On the true rig, the joints triangulated from detections with 3 px of noise move closer to
//! the truth under rigid bones and smooth motion:
//!
//! ```
//! use gcpose::calibrate::motion::{MotionPass, MotionPassReport, Smoothness, motion_pass};
//! use gcpose::calibrate::observations::SubjectObservations;
//! use gcpose::calibrate::structure::triangulate_all_in;
//! use gcpose::calibrate::world_frame::BodyModel;
//! use gcpose::eval::mpjpe;
//! use gcpose::solve::RefineOptions;
//! // `cap`, `det`: 30 frames at 30 Hz of a synthetic capture of the Human3.6M rig, BODY_25B
//! // keypoints, 3 px of noise (hidden lines; see `calibrate`'s example).
//! # use gcpose::layout::Layout;
//! # use gcpose::rigs::spec::RigSpec;
//! # use gcpose::synth::capture::{CaptureOptions, capture};
//! # use gcpose::synth::noise::NoiseOptions;
//! # let cap = capture(&CaptureOptions {
//! #     rig: RigSpec::H36m("S1".into()),
//! #     motion: "data/mocap/cmu/01_01_first360.bvh".into(),
//! #     unit: gcpose::motion::CMU_UNIT_METRES,
//! #     layout: Layout::Body25b,
//! #     frames: 30,
//! #     fps: Some(30.0),
//! #     noise: NoiseOptions { sigma_px: 3.0, ..NoiseOptions::ideal() },
//! #     seed: 1,
//! #     k1: None,
//! #     k2: None,
//! #     time_offsets: None,
//! # })?;
//! # let det = cap.subject_detections(Layout::Body25b);
//! let view = SubjectObservations::gather(&det, &vec![vec![Some(0); 30]; 4], 0.3);
//! let (points, inliers, _) = triangulate_all_in(&cap.rig, &view, 20.0);
//! let grid = view.to_refine_input(Some(&inliers));
//! let smooth = Smoothness { frame_rate_hz: 30.0, acceleration_m_s2: 20.0 };
//! smooth.validate()?;
//! assert!((smooth.family().sigma_m - 20.0 / 900.0).abs() < 1e-15);
//! assert!(Smoothness { frame_rate_hz: 0.0, ..smooth }.validate().is_err());
//! let pass = MotionPass { smoothness: Some(smooth), ..MotionPass::default() };
//! let body = BodyModel::for_layout(Layout::Body25b, None);
//! let (moved, report): (_, MotionPassReport) =
//!     motion_pass(&cap.rig, &points, &grid, &RefineOptions::default(), &pass, body.as_ref(), Some(Layout::Body25b), true)?
//!         .expect("a body model");
//! assert_eq!(report.bone_sigma_rel, Some(0.02));
//! let truth: Vec<Vec<_>> = cap.truth.iter().map(|f| f.iter().map(|x| Some(*x)).collect()).collect();
//! let (before, after) = (mpjpe(&points, &truth).unwrap(), mpjpe(&moved, &truth).unwrap());
//! assert!(after < before, "{before} m -> {after} m");
//! // Without a body model there are neither bones nor metres: nothing to do.
//! assert!(motion_pass(&cap.rig, &points, &grid, &RefineOptions::default(), &pass, None, None, true)?.is_none());
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::diagnosis::{bad_camera, final_reprojection};
use super::observations::SubjectObservations;
use super::pipeline::{CalibrationReport, Context};
use super::structure::Points;
use super::timing::Steps;
use super::world_frame::BodyModel;
use crate::camera::Rig;
use crate::robust::loss::Loss;
use crate::solve::{BoneLengthOptions, RefineOptions, refine_from};
use crate::{Error, Result};
use nalgebra::Vector3;
use serde::Serialize;

/// The motion pass: once the rig is settled and in metres (after the world frame), the
/// subject's joints are refined with every camera held ([`crate::solve::Gauge::Rig`], the
/// intrinsics fixed), on the final pass's inliers with its robust loss, under bone-length
/// constancy and, when asked, temporal smoothness. The rig does not move, so these priors
/// cannot bias it (in the rig's refinement, bone-length constancy biases the synthetic
/// Human3.6M rig, see
/// [`CalibrateOptions::bone_length`](super::pipeline::CalibrateOptions::bone_length)); they
/// only pull the joints towards a rigid, smoothly moving body. On the synthetic Human3.6M scene (principal points given)
/// the bones take the mean joint error (after a similarity alignment) from 37 mm to 26 mm,
/// and the bones with smoothness at 20 m/s² (120 Hz) to 7 mm.
///
/// Example: [the module's](crate::calibrate::motion#example).
#[derive(Clone, Debug, PartialEq)]
pub struct MotionPass {
    /// Bone-length constancy (needs a body model): `σ` as a fraction of each bone's length,
    /// with a Huber loss at 3 σ. Default `Some(0.02)`.
    pub bone_sigma_rel: Option<f64>,
    /// Temporal smoothness of every joint's trajectory. Default `None` (it needs the frame
    /// rate).
    pub smoothness: Option<Smoothness>,
    /// A temporal filter of the joints after the pass (`--temporal`): Pose2Sim's Butterworth
    /// or the learned TER ([`super::temporal`]). Default `None`.
    pub temporal: Option<super::temporal::Temporal>,
}

impl Default for MotionPass {
    fn default() -> Self {
        Self {
            bone_sigma_rel: Some(0.02),
            smoothness: None,
            temporal: None,
        }
    }
}

/// Temporal smoothness in the motion pass: the second difference of each joint's trajectory
/// costs one pixel of reprojection error at `acceleration_m_s2 / frame_rate_hz²` metres, with
/// a Huber loss at 3 σ, so that an impact (a foot striking the floor) pulls linearly, not
/// quadratically. (A Cauchy loss at 3 σ took 20 iterations instead of 6 on the synthetic
/// Human3.6M scene, and ended at 13 mm of joint error instead of 7.)
///
/// Example: [the module's](crate::calibrate::motion#example).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Smoothness {
    /// Frame rate of the synchronized cameras, Hz.
    pub frame_rate_hz: f64,
    /// Acceleration that costs as much as one pixel of reprojection error, m/s².
    pub acceleration_m_s2: f64,
}

impl Smoothness {
    /// Errors, naming the field, when the frame rate or the acceleration is not a positive
    /// number.
    ///
    /// Example: [the module's](crate::calibrate::motion#example).
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("frame rate (--fps)", self.frame_rate_hz),
            ("acceleration σ (--smooth)", self.acceleration_m_s2),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::Invalid(format!(
                    "the {name} must be positive, got {v}"
                )));
            }
        }
        Ok(())
    }

    /// The solver's smoothness family: σ of the second difference
    /// `acceleration_m_s2 / frame_rate_hz²` metres, Huber loss at 3 σ.
    ///
    /// Example: [the module's](crate::calibrate::motion#example).
    pub fn family(&self) -> crate::solve::SmoothnessOptions {
        crate::solve::SmoothnessOptions {
            sigma_m: self.acceleration_m_s2 / (self.frame_rate_hz * self.frame_rate_hz),
            weight: 1.0,
            loss: Loss::Huber(3.0),
        }
    }
}

/// What the motion pass did.
///
/// Example: [the module's](crate::calibrate::motion#example).
#[derive(Clone, Debug, Serialize)]
pub struct MotionPassReport {
    /// Bone-length σ, fraction of the length (`None`: off).
    pub bone_sigma_rel: Option<f64>,
    /// The subject's bone lengths the pass estimated, metres, with the keypoint names.
    pub bone_lengths_m: Vec<(String, String, f64)>,
    /// Smoothness σ of the second difference per frame, metres (`None`: off).
    pub smoothness_sigma_m: Option<f64>,
    /// RMS reprojection error of the inliers before (the rig's refinement) and after, px.
    pub rms_px: [f64; 2],
    /// Wall time, seconds.
    pub time_s: f64,
}

/// The motion pass ([`MotionPass`]) on `rig`, which is held (`points` are the rig's
/// refinement's joints, for the RMS before, and with `warm` the joints it starts from,
/// [`crate::solve::refine_from`], instead of their triangulation on `rig`); `None` when it has
/// nothing to add (no body model: neither bones nor a metric scale for the smoothness).
///
/// Example: [the module's](crate::calibrate::motion#example).
#[allow(clippy::too_many_arguments)] // The pass's inputs, each from another stage.
pub fn motion_pass(
    rig: &Rig,
    points: &Points,
    detections: &crate::solve::DetectionGrid,
    ropts: &RefineOptions,
    pass: &MotionPass,
    body: Option<&BodyModel>,
    layout: Option<crate::layout::Layout>,
    warm: bool,
) -> Result<Option<(Points, MotionPassReport)>> {
    let Some(body) = body else {
        return Ok(None);
    };
    if pass.bone_sigma_rel.is_none() && pass.smoothness.is_none() {
        return Ok(None);
    }
    let start = std::time::Instant::now();
    let mut o = ropts.clone();
    o.problem.hold_rig();
    // Camera-only families are constant on a held rig.
    o.problem.gc = None;
    o.problem.sampson = None;
    o.outlier_thresholds_px.clear();
    o.problem.bone_length = pass.bone_sigma_rel.map(|s| BoneLengthOptions {
        sigma_rel: s,
        ..body.bone_length_family()
    });
    o.problem.smoothness = pass.smoothness.map(|s| s.family());
    let smoothness_sigma_m = o.problem.smoothness.map(|s| s.sigma_m);
    let r = refine_from(rig, detections, &o, warm.then_some(points.as_slice()))?;
    let name = |k: usize| {
        layout
            .and_then(|l| l.keypoint_names().get(k).copied())
            .map_or_else(|| k.to_string(), str::to_string)
    };
    let bone_lengths_m = if o.problem.bone_length.is_some() {
        body.bones
            .iter()
            .zip(&r.bone_lengths)
            .map(|(&(a, c, _), &l)| (name(a), name(c), l))
            .collect()
    } else {
        Vec::new()
    };
    let report = MotionPassReport {
        bone_sigma_rel: pass.bone_sigma_rel,
        bone_lengths_m,
        smoothness_sigma_m,
        rms_px: [
            rms_px(rig, points, detections),
            rms_px(rig, &r.points, detections),
        ],
        time_s: start.elapsed().as_secs_f64(),
    };
    Ok(Some((r.points, report)))
}

/// RMS reprojection error (px) of `points` over the detections whose joint is estimated.
fn rms_px(
    rig: &Rig,
    points: &[Vec<Option<Vector3<f64>>>],
    detections: &crate::solve::DetectionGrid,
) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for (frames, cam) in detections.iter().zip(&rig.cameras) {
        for (joints, pts) in frames.iter().zip(points) {
            for (d, p) in joints.iter().zip(pts) {
                if let (Some((px, _)), Some(p)) = (d, p) {
                    sum += (cam.project(p) - px).norm_squared();
                    n += 1;
                }
            }
        }
    }
    (sum / n.max(1) as f64).sqrt()
}

/// Stage 8 on the settled rig: the motion pass and the temporal filter (when
/// [`super::pipeline::CalibrateOptions::motion`] asks for them) on `points`, from the
/// refinement's last inliers `detections` with its options `ropts`; then the diagnosis of a
/// rig that its final reprojection figures (`report.final_reprojection`, against every
/// confident observation in `view`) show to be wrong for a camera. Returns the joints.
///
/// Example: [the module's](crate::calibrate::pipeline#example).
pub fn stage(
    cx: &Context,
    rig: &Rig,
    mut points: Points,
    view: &SubjectObservations,
    (detections, ropts): (&crate::solve::DetectionGrid, &RefineOptions),
    report: &mut CalibrationReport,
    steps: &mut Steps,
) -> Result<Points> {
    if let Some(m) = &cx.opts.motion {
        let pass = steps.time("motion pass", |_| {
            motion_pass(
                rig,
                &points,
                detections,
                ropts,
                m,
                cx.opts.body.as_ref(),
                cx.det.layout,
                cx.opts.warm_start,
            )
        });
        match pass {
            Ok(Some((p, r))) => {
                points = p;
                report.motion_pass = Some(r);
            }
            Ok(None) => {}
            Err(e) => report
                .warnings
                .push(format!("motion pass failed, keeping the rig's joints: {e}")),
        }
        if let Some(t) = &m.temporal {
            match steps.time("temporal filter", |_| t.apply(&points)) {
                Ok((p, r)) => {
                    points = p;
                    report.temporal = Some(r);
                }
                Err(e) => report.warnings.push(format!(
                    "the temporal filter failed, keeping the motion pass's joints: {e}"
                )),
            }
        }
    }
    let fr = steps.time("final reprojection", |_| {
        final_reprojection(rig, view, &points)
    });
    // Each camera's observations kept: the bundle adjustment's, or, when it ran on a frame
    // subset, the inliers of every frame's triangulation on the settled rig (`detections`),
    // which `fr` counts against.
    let kept: Vec<usize> = if report.refine_frames.is_some() {
        detections
            .iter()
            .map(|frames| frames.iter().flatten().flatten().count())
            .collect()
    } else {
        report
            .refinement
            .as_ref()
            .map(|r| r.cameras.iter().map(|c| c.count).collect())
            .unwrap_or_default()
    };
    let bad = bad_camera(&fr, &kept, &cx.diag, &report.cameras);
    report.final_reprojection = Some(fr);
    match bad {
        Some(e) => Err(e),
        None => Ok(points),
    }
}
