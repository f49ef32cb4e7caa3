//! Picking the subject in each camera and frame before any geometry exists: spatial tracking
//! over time, started from the most confident person. Once a first rig exists,
//! [`crate::check::select_subjects`] re-picks by cross-view epipolar consistency.

use crate::io::openpose::{Detections, Person, most_confident};
use nalgebra::Vector2;

/// A tracked person may move at most this fraction of the image diagonal between consecutive
/// frames; farther, the track is lost and restarts from the most confident person.
pub const MAX_JUMP_FRACTION: f64 = 0.15;

fn centroid(p: &Person, threshold: f64) -> Option<Vector2<f64>> {
    let pts: Vec<Vector2<f64>> = p
        .keypoints
        .iter()
        .filter(|k| k.is_confident(threshold))
        .map(|k| k.pixel())
        .collect();
    (!pts.is_empty()).then(|| pts.iter().sum::<Vector2<f64>>() / pts.len() as f64)
}

/// `out[camera][frame]`: the index of the tracked subject in `detections.cameras[c].frames[f]`.
/// Per camera, the track starts at the most confident person of the first frame that has one;
/// each next frame takes the person whose confident-keypoint centroid is nearest to the
/// previous subject's, unless it moved more than [`MAX_JUMP_FRACTION`] of the image diagonal,
/// in which case the most confident person restarts the track. `diagonals[c]` is camera `c`'s
/// image diagonal in px.
pub fn track_subjects(
    detections: &Detections,
    diagonals: &[f64],
    threshold: f64,
) -> Vec<Vec<Option<usize>>> {
    detections
        .cameras
        .iter()
        .zip(diagonals)
        .map(|(cam, &diag)| {
            let mut prev: Option<Vector2<f64>> = None;
            cam.frames
                .iter()
                .map(|people| {
                    let nearest = prev.and_then(|p| {
                        people
                            .iter()
                            .enumerate()
                            .filter_map(|(i, q)| Some((i, (centroid(q, threshold)? - p).norm())))
                            .min_by(|a, b| a.1.total_cmp(&b.1))
                            .filter(|(_, d)| *d <= MAX_JUMP_FRACTION * diag)
                            .map(|(i, _)| i)
                    });
                    let pick = nearest.or_else(|| most_confident(people, threshold));
                    if let Some(i) = pick {
                        prev = centroid(&people[i], threshold).or(prev);
                    }
                    pick
                })
                .collect()
        })
        .collect()
}

/// How much the subject moves: per camera, the median over keypoints of the RMS distance of
/// the keypoint's confident detections from their mean position, px. A static person gives
/// only as many distinct correspondences as the layout has keypoints.
pub fn motion_extent(
    detections: &Detections,
    subjects: &[Vec<Option<usize>>],
    threshold: f64,
) -> Vec<f64> {
    detections
        .cameras
        .iter()
        .zip(subjects)
        .map(|(cam, subj)| {
            let mut spreads: Vec<f64> = (0..detections.num_keypoints)
                .filter_map(|j| {
                    let pts: Vec<Vector2<f64>> = cam
                        .frames
                        .iter()
                        .zip(subj)
                        .filter_map(|(people, s)| {
                            let k = &people[(*s)?].keypoints[j];
                            k.is_confident(threshold).then(|| k.pixel())
                        })
                        .collect();
                    if pts.len() < 2 {
                        return None;
                    }
                    let mean = pts.iter().sum::<Vector2<f64>>() / pts.len() as f64;
                    Some(
                        (pts.iter().map(|p| (p - mean).norm_squared()).sum::<f64>()
                            / pts.len() as f64)
                            .sqrt(),
                    )
                })
                .collect();
            spreads.sort_by(f64::total_cmp);
            spreads.get(spreads.len() / 2).copied().unwrap_or(0.0)
        })
        .collect()
}
