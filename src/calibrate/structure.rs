//! Stage 5: robust triangulation of every joint of every frame.
//!
//! # Example
//!
//! ```
//! use gcpose::calibrate::observations::SubjectObservations;
//! use gcpose::calibrate::structure::{
//!     InlierMask, Points, StructureReport, TriangulatedJoint, observation, triangulate_all, triangulate_all_in,
//!     triangulate_frame, triangulate_frame_in,
//! };
//! // `cap`, `det`: 10 frames of a synthetic capture of the Human3.6M rig, one person per view,
//! // BODY_25B keypoints, 1 px of noise (hidden lines; see `calibrate`'s example).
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
//! // One wrong detection: camera 2 sees keypoint 4 of frame 6 100 px off.
//! let mut det = det;
//! det.cameras[2].frames[6][0].keypoints[4].x += 100.0;
//! let subjects = vec![vec![Some(0); 10]; 4];
//! assert_eq!(observation(&det, &subjects, 2, 6, 4, 0.3).map(|o| o.0), Some(det.cameras[2].frames[6][0].keypoints[4].pixel()));
//! let (points, inliers, report): (Points, InlierMask, StructureReport) = triangulate_all(&cap.rig, &det, &subjects, 0.3, 10.0);
//! assert_eq!((report.rejected_observations, report.triangulated), (1, report.candidates));
//! assert!(!inliers[2][6][4] && inliers[1][6][4]);
//! let x = points[6][4].expect("three views agree");
//! assert!((x - cap.truth[6][4]).norm() < 0.02);
//! let view = SubjectObservations::gather(&det, &subjects, 0.3);
//! assert_eq!(triangulate_all_in(&cap.rig, &view, 10.0).0, points);
//! // One frame, with each joint's views.
//! let frame: Vec<(usize, TriangulatedJoint)> = triangulate_frame(&cap.rig, &det, &subjects, 6, 0.3, 10.0);
//! let (_, joint) = frame.iter().find(|(j, _)| *j == 4).expect("keypoint 4");
//! assert!(joint.views.contains(&(2, false)) && joint.views.contains(&(1, true)));
//! assert!((joint.point.expect("a point") - x).norm() < 1e-3); // f64 pixels, the layout's are f32
//! assert_eq!(triangulate_frame_in(&cap.rig, &view, 6, 10.0).len(), frame.len());
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::observations::{Subject, SubjectObservations};
use crate::camera::{Camera, Rig};
use crate::io::openpose::Detections;
use crate::triangulation::robust::{RobustOptions, triangulate_robust};
use nalgebra::{Vector2, Vector3};
use rayon::prelude::*;
use serde::Serialize;

/// What the triangulation reports.
///
/// Example: [the module's](crate::calibrate::structure#example).
#[derive(Clone, Debug, Serialize)]
pub struct StructureReport {
    /// Joints (frame, keypoint) seen confidently by at least two cameras.
    pub candidates: usize,
    /// Joints triangulated with at least two inlier views.
    pub triangulated: usize,
    /// Observations rejected as outliers (their view disagreed with the others).
    pub rejected_observations: usize,
    /// Observations kept.
    pub kept_observations: usize,
}

/// 3D joints `[frame][keypoint]`.
///
/// Example: [the module's](crate::calibrate::structure#example).
pub type Points = Vec<Vec<Option<Vector3<f64>>>>;

/// Per observation `[camera][frame][keypoint]`: whether it is an inlier of its joint.
///
/// Example: [the module's](crate::calibrate::structure#example).
pub type InlierMask = Vec<Vec<Vec<bool>>>;

/// The observation of keypoint `j` of the subject in camera `c`, frame `f`: pixel and
/// confidence, when confident.
///
/// Example: [the module's](crate::calibrate::structure#example).
pub fn observation(
    det: &Detections,
    subjects: &[Vec<Option<usize>>],
    c: usize,
    f: usize,
    j: usize,
    threshold: f64,
) -> Option<(Vector2<f64>, f64)> {
    let k = &det.cameras[c].frames[f][subjects[c][f]?].keypoints[j];
    k.is_confident(threshold).then(|| (k.pixel(), k.confidence))
}

/// One joint triangulated robustly: its point and, per view `(camera, inlier)`.
///
/// Example: [the module's](crate::calibrate::structure#example).
pub struct TriangulatedJoint {
    /// The point, `None` when fewer than two views agree.
    pub point: Option<Vector3<f64>>,
    /// The cameras that saw the joint confidently, each with whether it is an inlier (empty
    /// when the views gave no point at all).
    pub views: Vec<(usize, bool)>,
}

/// Triangulates every keypoint of frame `f` from the subject's confident keypoints, dropping
/// views that reproject farther than `threshold_px` from the consensus. Joints seen by fewer
/// than two cameras are left out.
///
/// Example: [the module's](crate::calibrate::structure#example).
pub fn triangulate_frame(
    rig: &Rig,
    det: &Detections,
    subjects: &[Vec<Option<usize>>],
    f: usize,
    confidence: f64,
    threshold_px: f64,
) -> Vec<(usize, TriangulatedJoint)> {
    triangulate_frame_with(rig, det.num_keypoints, threshold_px, |c, j| {
        observation(det, subjects, c, f, j, confidence).map(|(p, _)| p)
    })
}

/// [`triangulate_frame`] on the compact layout.
///
/// Example: [the module's](crate::calibrate::structure#example).
pub fn triangulate_frame_in(
    rig: &Rig,
    view: &SubjectObservations,
    f: usize,
    threshold_px: f64,
) -> Vec<(usize, TriangulatedJoint)> {
    triangulate_frame_with(rig, view.num_keypoints(), threshold_px, |c, j| {
        view.pixel(c, f, j)
    })
}

/// [`triangulate_frame`] with `pixel(camera, keypoint)` the observations of the frame.
fn triangulate_frame_with(
    rig: &Rig,
    keypoints: usize,
    threshold_px: f64,
    pixel: impl Fn(usize, usize) -> Option<Vector2<f64>>,
) -> Vec<(usize, TriangulatedJoint)> {
    let opts = RobustOptions {
        threshold_px,
        refine: true,
    };
    (0..keypoints)
        .filter_map(|j| {
            let views: Vec<(usize, Vector2<f64>)> = (0..rig.len())
                .filter_map(|c| pixel(c, j).map(|p| (c, p)))
                .collect();
            if views.len() < 2 {
                return None;
            }
            let cams: Vec<&Camera> = views.iter().map(|&(c, _)| &rig.cameras[c]).collect();
            let px: Vec<Vector2<f64>> = views.iter().map(|&(_, p)| p).collect();
            let joint = match triangulate_robust(&cams, &px, &opts).ok() {
                Some(r) if r.inliers.iter().filter(|&&b| b).count() >= 2 => TriangulatedJoint {
                    point: Some(r.point),
                    views: views
                        .iter()
                        .zip(&r.inliers)
                        .map(|(&(c, _), &b)| (c, b))
                        .collect(),
                },
                // Fewer than two views agree: every view is rejected.
                Some(_) => TriangulatedJoint {
                    point: None,
                    views: views.iter().map(|&(c, _)| (c, false)).collect(),
                },
                // No point at all (degenerate views): none is judged.
                None => TriangulatedJoint {
                    point: None,
                    views: Vec::new(),
                },
            };
            Some((j, joint))
        })
        .collect()
}

/// Triangulates every joint of every frame ([`triangulate_frame`], frames in parallel).
/// Returns `points[frame][keypoint]` and, per observation kept, `inliers[c][f][j]`.
///
/// Example: [the module's](crate::calibrate::structure#example).
pub fn triangulate_all(
    rig: &Rig,
    det: &Detections,
    subjects: &[Vec<Option<usize>>],
    confidence: f64,
    threshold_px: f64,
) -> (Points, InlierMask, StructureReport) {
    triangulate_all_in(
        rig,
        &SubjectObservations::gather(det, subjects, confidence),
        threshold_px,
    )
}

/// [`triangulate_all`] on the compact layout.
///
/// Example: [the module's](crate::calibrate::structure#example).
pub fn triangulate_all_in(
    rig: &Rig,
    view: &SubjectObservations,
    threshold_px: f64,
) -> (Points, InlierMask, StructureReport) {
    let (nf, nk) = (view.num_frames(), view.num_keypoints());
    let per_frame: Vec<Vec<(usize, TriangulatedJoint)>> = (0..nf)
        .into_par_iter()
        .map(|f| triangulate_frame_in(rig, view, f, threshold_px))
        .collect();
    let mut inliers = vec![vec![vec![false; nk]; nf]; rig.len()];
    let mut report = StructureReport {
        candidates: 0,
        triangulated: 0,
        rejected_observations: 0,
        kept_observations: 0,
    };
    let mut points = vec![vec![None; nk]; nf];
    for (f, joints) in per_frame.into_iter().enumerate() {
        for (j, joint) in joints {
            report.candidates += 1;
            let kept = joint.views.iter().filter(|v| v.1).count();
            report.kept_observations += kept;
            report.rejected_observations += joint.views.len() - kept;
            if joint.point.is_some() {
                report.triangulated += 1;
                for (c, b) in joint.views {
                    inliers[c][f][j] = b;
                }
            }
            points[f][j] = joint.point;
        }
    }
    (points, inliers, report)
}

/// Stage 5: the subject chosen again across views on the initial rig `rig0`, and every joint
/// triangulated robustly (`report.structure`). Returns the inlier observations.
///
/// Example: [the module's](crate::calibrate::pipeline#example).
pub fn stage(
    cx: &super::pipeline::Context,
    rig0: &Rig,
    subject: &mut Subject,
    report: &mut super::pipeline::CalibrationReport,
    steps: &mut super::timing::Steps,
) -> InlierMask {
    // Cross-view subject selection now that a geometry exists.
    steps.time("cross-view subject choice", |_| {
        subject.reselect(rig0, cx.det, cx.opts.confidence)
    });
    let (_, inliers, structure) = steps.time("triangulation", |_| {
        triangulate_all_in(rig0, &subject.view, cx.first_threshold_px())
    });
    report.structure = Some(structure);
    inliers
}

/// After stage 6 ran on a frame subset ([`super::frame_subset::take_frames`],
/// [`CalibrateOptions::refine_frames`](super::pipeline::CalibrateOptions::refine_frames)):
/// every frame from the settled rig of `refined`. The subject is chosen again across views on
/// it, left/right label swaps are repaired against a first triangulation, and every joint of
/// every frame is triangulated robustly (frames in parallel) with the inlier threshold of the
/// last outlier round of the rig's last pass, so that the kept observations pass the same
/// gate as there. Then one final pass: the bundle adjustment once on those inliers of every
/// frame, with the last pass's loss and no further outlier round, from the settled rig (so it
/// converges in a few iterations), which brings the rig from the subset's optimum to every
/// frame's. Returns its rig, joints and inliers with the last pass's options, and reports the
/// triangulation (`report.structure`), the swaps (`report.swaps`) and the final pass
/// (`report.refinement`) of every frame; when that pass fails, the settled rig with the
/// triangulated joints, and a warning. The cost is linear in the frames.
///
/// Example: [the module's](crate::calibrate::pipeline#example).
pub fn every_frame(
    cx: &super::pipeline::Context,
    refined: super::refinement::Refined,
    subject: &mut Subject,
    report: &mut super::pipeline::CalibrationReport,
    steps: &mut super::timing::Steps,
) -> super::refinement::Refined {
    let rig = &refined.rig;
    steps.time("cross-view subject choice, every frame", |_| {
        subject.reselect(rig, cx.det, cx.opts.confidence)
    });
    let threshold = refined
        .options
        .outlier_thresholds_px
        .last()
        .copied()
        .unwrap_or_else(|| cx.first_threshold_px());
    if let Some(b) = &cx.opts.body {
        // The swap gate of stage 6: twice the worst camera's median reprojection error.
        let median = report
            .refinement
            .as_ref()
            .map(|r| {
                r.cameras
                    .iter()
                    .filter_map(|c| c.median_px)
                    .fold(0.0, f64::max)
            })
            .unwrap_or(0.0);
        let (points, _, _) = steps.time("triangulation for the swap repair", |_| {
            triangulate_all_in(rig, &subject.view, threshold)
        });
        report.swaps = Some(steps.time("swap repair, every frame", |_| {
            super::swaps::repair_swaps(rig, &mut subject.view, &points, &b.left_right, 2.0 * median)
        }));
    }
    let (points, mask, structure) = steps.time("triangulation, every frame", |_| {
        triangulate_all_in(rig, &subject.view, threshold)
    });
    report.structure = Some(structure);
    let inliers = steps.time("inliers, every frame", |_| {
        subject.view.to_refine_input(Some(&mask))
    });
    let mut once = refined.options.clone();
    once.outlier_thresholds_px.clear();
    match steps.time("final pass, every frame", |_| {
        crate::solve::refine(rig, &inliers, &once)
    }) {
        Ok(r) => {
            report.refinement = Some(r.report);
            super::refinement::Refined {
                rig: r.rig,
                points: r.points,
                inliers: r.inliers,
                options: refined.options,
            }
        }
        Err(e) => {
            report.warnings.push(format!(
                "the final pass on every frame failed, keeping the rig refined on {} frames: {e}",
                report.refine_frames.unwrap_or(0)
            ));
            super::refinement::Refined {
                points,
                inliers,
                ..refined
            }
        }
    }
}
