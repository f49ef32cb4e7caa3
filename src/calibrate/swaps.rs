//! Repair of left/right swaps: a detector that exchanges a left and a right keypoint in one
//! view (a limb, or the whole body seen from behind) gives two wrong observations that look
//! right once exchanged back. Such views are fixed, not thrown away.

use crate::camera::Rig;
use crate::io::openpose::Detections;
use nalgebra::Vector3;
use serde::Serialize;

/// A swap is repaired when exchanging the two labels at least halves their summed
/// reprojection error.
pub const SWAP_GAIN: f64 = 0.5;

/// What the repair did.
#[derive(Clone, Debug, Default, Serialize)]
pub struct SwapReport {
    /// Left/right pairs examined (both keypoints confident and both joints reconstructed).
    pub examined: usize,
    /// Pairs whose labels were exchanged.
    pub repaired: usize,
}

/// Exchanges the labels of a left/right pair of the subject in one camera and frame when the
/// reconstructed joints `points[frame][keypoint]` explain the exchanged labels much better:
/// the summed reprojection error of the pair drops below [`SWAP_GAIN`] times its value and
/// was above `min_error_px`. Edits `det` in place.
pub fn repair_swaps(
    rig: &Rig,
    det: &mut Detections,
    subjects: &[Vec<Option<usize>>],
    points: &[Vec<Option<Vector3<f64>>>],
    pairs: &[[usize; 2]],
    confidence: f64,
    min_error_px: f64,
) -> SwapReport {
    let mut rep = SwapReport::default();
    for (c, cam) in det.cameras.iter_mut().enumerate() {
        let camera = &rig.cameras[c];
        for (f, people) in cam.frames.iter_mut().enumerate() {
            let Some(s) = subjects[c][f] else { continue };
            let kps = &mut people[s].keypoints;
            for &[l, r] in pairs {
                let (Some(pl), Some(pr)) = (points[f][l], points[f][r]) else {
                    continue;
                };
                if !(kps[l].is_confident(confidence) && kps[r].is_confident(confidence)) {
                    continue;
                }
                if camera.depth(&pl) <= 0.0 || camera.depth(&pr) <= 0.0 {
                    continue;
                }
                rep.examined += 1;
                let (ul, ur) = (camera.project(&pl), camera.project(&pr));
                let (ol, or) = (kps[l].pixel(), kps[r].pixel());
                let keep = (ul - ol).norm() + (ur - or).norm();
                let swap = (ul - or).norm() + (ur - ol).norm();
                if keep > min_error_px && swap < SWAP_GAIN * keep {
                    kps.swap(l, r);
                    rep.repaired += 1;
                }
            }
        }
    }
    rep
}
