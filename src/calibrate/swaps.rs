//! Repair of left/right swaps: a detector that exchanges a left and a right keypoint in one
//! view (a limb, or the whole body seen from behind) gives two wrong observations that look
//! right once exchanged back. Such views are fixed, not thrown away.

use super::observations::SubjectObservations;
use crate::camera::Rig;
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
/// was above `min_error_px`. Edits the subject's layout `view` in place.
pub fn repair_swaps(
    rig: &Rig,
    view: &mut SubjectObservations,
    points: &[Vec<Option<Vector3<f64>>>],
    pairs: &[[usize; 2]],
    min_error_px: f64,
) -> SwapReport {
    let mut rep = SwapReport::default();
    for (c, camera) in rig.cameras.iter().enumerate().take(view.num_cameras()) {
        for (f, frame) in points.iter().enumerate().take(view.num_frames()) {
            for &[l, r] in pairs {
                let (Some(pl), Some(pr)) = (
                    frame.get(l).copied().flatten(),
                    frame.get(r).copied().flatten(),
                ) else {
                    continue;
                };
                let (Some(ol), Some(or)) = (view.pixel(c, f, l), view.pixel(c, f, r)) else {
                    continue;
                };
                if camera.depth(&pl) <= 0.0 || camera.depth(&pr) <= 0.0 {
                    continue;
                }
                rep.examined += 1;
                let (ul, ur) = (camera.project(&pl), camera.project(&pr));
                let keep = (ul - ol).norm() + (ur - or).norm();
                let swap = (ul - or).norm() + (ur - ol).norm();
                if keep > min_error_px && swap < SWAP_GAIN * keep {
                    view.swap(c, f, l, r);
                    rep.repaired += 1;
                }
            }
        }
    }
    rep
}
