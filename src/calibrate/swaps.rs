//! Repair of left/right swaps: a detector that exchanges a left and a right keypoint in one
//! view (a limb, or the whole body seen from behind) gives two wrong observations that look
//! right once exchanged back. Such views are fixed, not thrown away.
//!
//! # Example
//!
//! ```
//! use gcpose::calibrate::observations::SubjectObservations;
//! use gcpose::calibrate::structure::triangulate_all_in;
//! use gcpose::calibrate::swaps::{SWAP_GAIN, SwapReport, repair_swaps};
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
//! let mut view = SubjectObservations::gather(&det, &vec![vec![Some(0); 10]; 4], 0.3);
//! let truth = view.clone();
//! let pairs: Vec<[usize; 2]> = Layout::Body25b.left_right_pairs();
//! // Camera 3 mislabels the wrists in frame 5.
//! let [l, r] = pairs.iter().copied().find(|[l, _]| Layout::Body25b.keypoint_names()[*l] == "LWrist").expect("wrists");
//! view.swap(3, 5, l, r);
//! let (points, _, _) = triangulate_all_in(&cap.rig, &truth, 10.0);
//! // Exchanging the labels back at least halves (SWAP_GAIN) their reprojection error.
//! let report: SwapReport = repair_swaps(&cap.rig, &mut view, &points, &pairs, 5.0);
//! assert_eq!(view, truth);
//! assert!(report.repaired == 1 && report.examined > 1);
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::observations::SubjectObservations;
use crate::camera::Rig;
use nalgebra::Vector3;
use serde::Serialize;

/// A swap is repaired when exchanging the two labels at least halves their summed
/// reprojection error.
///
/// Example: [the module's](crate::calibrate::swaps#example).
pub const SWAP_GAIN: f64 = 0.5;

/// What the repair did.
///
/// Example: [the module's](crate::calibrate::swaps#example).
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
///
/// Example: [the module's](crate::calibrate::swaps#example).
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
