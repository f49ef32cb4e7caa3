//! Stage 5: robust triangulation of every joint of every frame.

use crate::camera::{Camera, Rig};
use crate::io::openpose::Detections;
use crate::triangulation::robust::{RobustOptions, triangulate};
use nalgebra::{Vector2, Vector3};
use serde::Serialize;

/// What the triangulation reports.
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
pub type Points = Vec<Vec<Option<Vector3<f64>>>>;

/// Per observation `[camera][frame][keypoint]`: whether it is an inlier of its joint.
pub type InlierMask = Vec<Vec<Vec<bool>>>;

/// The observation of keypoint `j` of the subject in camera `c`, frame `f`: pixel and
/// confidence, when confident.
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

/// Triangulates every joint of every frame from the subject's confident keypoints, dropping
/// views that reproject farther than `threshold_px` from the consensus.
/// Returns `points[frame][keypoint]` and, per observation kept, `inliers[c][f][j]`.
pub fn triangulate_all(
    rig: &Rig,
    det: &Detections,
    subjects: &[Vec<Option<usize>>],
    confidence: f64,
    threshold_px: f64,
) -> (Points, InlierMask, StructureReport) {
    let n = rig.len();
    let (nf, nk) = (det.frames.len(), det.num_keypoints);
    let mut inliers = vec![vec![vec![false; nk]; nf]; n];
    let mut report = StructureReport {
        candidates: 0,
        triangulated: 0,
        rejected_observations: 0,
        kept_observations: 0,
    };
    let opts = RobustOptions {
        threshold_px,
        refine: true,
    };
    let mut points = vec![vec![None; nk]; nf];
    for f in 0..nf {
        for j in 0..nk {
            let views: Vec<(usize, Vector2<f64>)> = (0..n)
                .filter_map(|c| {
                    observation(det, subjects, c, f, j, confidence).map(|(p, _)| (c, p))
                })
                .collect();
            if views.len() < 2 {
                continue;
            }
            report.candidates += 1;
            let cams: Vec<&Camera> = views.iter().map(|&(c, _)| &rig.cameras[c]).collect();
            let px: Vec<Vector2<f64>> = views.iter().map(|&(_, p)| p).collect();
            let Some(r) = triangulate(&cams, &px, &opts) else {
                continue;
            };
            let kept = r.inliers.iter().filter(|&&b| b).count();
            if kept < 2 {
                report.rejected_observations += views.len();
                continue;
            }
            report.triangulated += 1;
            report.kept_observations += kept;
            report.rejected_observations += views.len() - kept;
            for (k, &(c, _)) in views.iter().enumerate() {
                inliers[c][f][j] = r.inliers[k];
            }
            points[f][j] = Some(r.point);
        }
    }
    (points, inliers, report)
}
