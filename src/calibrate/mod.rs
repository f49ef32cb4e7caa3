//! `gcpose calibrate`: a rig and the 3D motion from 2D keypoints alone, in eight stages, each a
//! function in its own file with its typed input and output, its part of the report and its
//! time ([`timing`]); [`pipeline::calibrate_observed`] reads as their list. The subject's
//! detections are gathered once into a compact layout ([`observations`]) that every stage
//! reads by reference.
//!
//! 1. [`subject::stage`]: the subject per camera and frame (tracking; later cross-view
//!    consistency);
//! 2. [`pairwise::stage`]: correspondences pooled over frames and a RANSAC `F` per camera pair;
//! 3. [`intrinsics::stage`]: focal lengths from the `F`s (principal point at the image centre,
//!    or where the user puts it);
//! 4. [`initialization::stage`]: relative poses, rotation averaging (SDP) and translation
//!    averaging (LUD) ([`initial_rig`]), with a common field of view searched;
//! 5. [`structure::stage`]: robust triangulation of every joint;
//! 6. [`refinement::stage`]: bundle adjustment in three passes ([`swaps`] repairs left/right
//!    label swaps after the first, and the third is scaled to the noise the second measured),
//!    the Gröbner-basis pass ([`gc_pass`]), the focal profile ([`focal_profile`]), the
//!    shared-focal test ([`shared_focal`]) and the checks of the rig ([`diagnosis`]);
//! 7. [`world_frame::stage`]: metric scale, z up, origin on the floor;
//! 8. [`motion::stage`]: the joints once more on the settled rig under bone-length constancy
//!    and, when the frame rate is known, smoothness ([`motion::MotionPass`]), then, when asked,
//!    a temporal filter: Pose2Sim's Butterworth or the learned TER ([`temporal`]); and the
//!    final reprojection check.
//!
//! A new stage is a file with a `stage` function taking the [`pipeline::Context`], what it
//! needs of the earlier stages' outputs, the report and a [`timing::Steps`] clock, and one
//! `run.stage(...)` line in [`pipeline::calibrate_observed`].
//!
//! # Example
//!
//! Stages 2 to 4 by hand on a synthetic capture of the Human3.6M rig (30 frames of a CMU walk,
//! 1 px of noise): each pair's correspondences and RANSAC `F`, the focal lengths from the
//! `F`s, and the initial rig, which lies within a few degrees of the truth. Stage by stage
//! through the [`pipeline::Context`]: [`pipeline`]'s example.
//!
//! ```
//! use gcpose::calibrate::intrinsics::{FOCAL_RANGE, FocalEstimate, estimate_focals};
//! use gcpose::calibrate::pairwise::{Correspondences, PairGeometry, correspondences, correspondences_in, estimate_pair};
//! use gcpose::calibrate::observations::SubjectObservations;
//! use gcpose::calibrate::{InitialRigReport, RelativePoseReport, initial_rig};
//! use gcpose::camera::Intrinsics;
//! use gcpose::eval::compare_rigs;
//! use gcpose::layout::Layout;
//! use gcpose::nalgebra::Vector2;
//! use gcpose::rigs::spec::RigSpec;
//! use gcpose::synth::capture::{CaptureOptions, capture};
//! use gcpose::synth::noise::NoiseOptions;
//!
//! let cap = capture(&CaptureOptions {
//!     rig: RigSpec::H36m("S1".into()),
//!     motion: "data/mocap/cmu/01_01_first360.bvh".into(),
//!     unit: gcpose::motion::CMU_UNIT_METRES,
//!     layout: Layout::Body25b,
//!     frames: 30,
//!     fps: Some(10.0),
//!     noise: NoiseOptions { sigma_px: 1.0, ..NoiseOptions::ideal() },
//!     seed: 1,
//!     k1: None,
//!     k2: None,
//!     time_offsets: None,
//! })?;
//! let det = cap.subject_detections(Layout::Body25b);
//! let subjects = vec![vec![Some(0); 30]; 4]; // one person per view
//! let view = SubjectObservations::gather(&det, &subjects, 0.3);
//! let (mut pairs, mut corr): (Vec<PairGeometry>, Vec<Correspondences>) = (Vec::new(), Vec::new());
//! for i in 0..4 {
//!     for j in i + 1..4 {
//!         let c = correspondences_in(&view, i, j);
//!         assert_eq!(c.source, correspondences(&det, &subjects, i, j, 0.3).source);
//!         let g = estimate_pair(i, j, &c, 3.0, 20, 1);
//!         assert!(g.failure.is_none() && g.inliers > 9 * g.correspondences / 10);
//!         assert!(g.inlier_rms_sampson_px < 2.0);
//!         pairs.push(g);
//!         corr.push(c);
//!     }
//! }
//! // A pair with too few correspondences is recorded as a failure, not an error.
//! assert!(estimate_pair(0, 1, &corr[0], 3.0, 100_000, 1).failure.is_some());
//!
//! let sizes: Vec<[f64; 2]> = cap.rig.cameras.iter().map(|c| c.image_size).collect();
//! let centres: Vec<Vector2<f64>> = sizes.iter().map(|[w, h]| Vector2::new(w / 2.0, h / 2.0)).collect();
//! let focals: Vec<FocalEstimate> = estimate_focals(&pairs, &sizes, &centres, &[None; 4]);
//! for (e, cam) in focals.iter().zip(&cap.rig.cameras) {
//!     // Searched within FOCAL_RANGE times the larger image side.
//!     assert!(e.focal_px >= FOCAL_RANGE.0 * 1002.0 && e.focal_px <= FOCAL_RANGE.1 * 1002.0);
//!     assert!((e.focal_px / cam.intrinsics.fx - 1.0).abs() < 0.15, "{} px", e.focal_px);
//! }
//! let given = estimate_focals(&pairs, &sizes, &centres, &[Some(1145.0), None, None, None]);
//! assert_eq!((given[0].focal_px, given[0].method), (1145.0, "given"));
//!
//! let k: Vec<Intrinsics> = focals.iter().zip(&centres).map(|(e, c)| Intrinsics::new(e.focal_px, c.x, c.y)).collect();
//! let names: Vec<String> = cap.rig.names().iter().map(|n| n.to_string()).collect();
//! let (rig0, report): (_, InitialRigReport) = initial_rig(&names, &sizes, &k, &pairs, &corr)?;
//! let p: &RelativePoseReport = &report.pairs[0];
//! assert!(p.in_front > 9 * p.inliers / 10 && report.rotation_averaging.tight);
//! let errors = compare_rigs(&rig0, &cap.rig)?;
//! assert!(errors.relative_rotation_deg.expect("pairs").max < 5.0);
//! # Ok::<(), gcpose::Error>(())
//! ```

pub mod api;
pub mod diagnosis;
pub mod distortion;
pub mod focal_profile;
pub mod frame_subset;
pub mod gc_pass;
pub mod initialization;
pub mod intrinsics;
pub mod motion;
pub mod observations;
pub mod pairwise;
pub mod pipeline;
pub mod refinement;
pub mod shared_focal;
pub mod structure;
pub mod subject;
pub mod swaps;
pub mod sync;
pub mod temporal;
pub mod timing;
pub mod validate;
pub mod world_frame;

use crate::camera::{Camera, Intrinsics, Pose, Rig};
use crate::geometry::essential::pose_from_fundamental;
use crate::global::rotation_averaging::{
    RelativeRotation, RotationAveragingReport, average_rotations,
};
use crate::global::translation_averaging::{
    RelativeDirection, TranslationAveragingReport, average_translations,
};
use crate::{Error, Result};
use nalgebra::Vector2;
use pairwise::{Correspondences, PairGeometry};
use serde::Serialize;

/// What stage 4 reports.
///
/// Example: [the module's](crate::calibrate#example).
#[derive(Clone, Debug, Serialize)]
pub struct InitialRigReport {
    /// Per pair: the relative pose's cheirality count (correspondences in front of both).
    pub pairs: Vec<RelativePoseReport>,
    /// The rotation-averaging certificate.
    pub rotation_averaging: RotationAveragingReport,
    /// Translation averaging.
    pub translation_averaging: TranslationAveragingReport,
}

/// The relative pose of one pair.
///
/// Example: [the module's](crate::calibrate#example).
#[derive(Clone, Debug, Serialize)]
pub struct RelativePoseReport {
    /// First camera.
    pub i: usize,
    /// Second camera.
    pub j: usize,
    /// Inlier correspondences in front of both cameras.
    pub in_front: usize,
    /// Inlier correspondences.
    pub inliers: usize,
}

/// Stage 4: the first rig from the pairs' `F`, the focal lengths and the correspondences.
/// Rotations by chordal SDP averaging (weights: cheirality-consistent inliers), camera centres
/// by LUD; world frame of camera 0, scale `min d_ij = 1` (fixed later by the world-frame step).
/// Errors when the view graph of usable pairs does not connect every camera (naming them).
///
/// Example: [the module's](crate::calibrate#example).
pub fn initial_rig(
    names: &[String],
    sizes: &[[f64; 2]],
    intrinsics: &[Intrinsics],
    pairs: &[PairGeometry],
    corr: &[Correspondences],
) -> Result<(Rig, InitialRigReport)> {
    let n = names.len();
    let mut rel_r = Vec::new();
    let mut rel_pose = Vec::new();
    let mut reports = Vec::new();
    for (g, c) in pairs.iter().zip(corr) {
        let Some(f) = g.f else { continue };
        let (x1, x2): (Vec<Vector2<f64>>, Vec<Vector2<f64>>) =
            c.x1.iter()
                .zip(&c.x2)
                .zip(&g.inlier_mask)
                .filter(|(_, m)| **m)
                .map(|((a, b), _)| (*a, *b))
                .unzip();
        let Ok((pose, in_front)) =
            pose_from_fundamental(&f, &intrinsics[g.i], &intrinsics[g.j], &x1, &x2)
        else {
            continue;
        };
        reports.push(RelativePoseReport {
            i: g.i,
            j: g.j,
            in_front,
            inliers: x1.len(),
        });
        if in_front * 2 < x1.len() {
            continue;
        }
        rel_r.push(RelativeRotation {
            i: g.i,
            j: g.j,
            r: pose.r,
            weight: in_front as f64,
        });
        rel_pose.push((g.i, g.j, pose, in_front as f64));
    }
    let mut linked = vec![false; n];
    for r in &rel_r {
        linked[r.i] = true;
        linked[r.j] = true;
    }
    let isolated: Vec<&str> = (0..n)
        .filter(|&c| !linked[c])
        .map(|c| names[c].as_str())
        .collect();
    if !isolated.is_empty() {
        return Err(Error::Degenerate(format!(
            "camera(s) {} share no usable two-view geometry with any other camera (too few common keypoints, or no consistent F): they cannot be placed",
            isolated.join(", ")
        )));
    }
    let (rotations, ra) = average_rotations(n, &rel_r)?;
    let dirs: Vec<RelativeDirection> = rel_pose
        .iter()
        .map(|&(i, j, ref p, w)| RelativeDirection {
            i,
            j,
            u: (rotations[j].transpose() * p.t).normalize(),
            weight: w,
        })
        .collect();
    let (centres, ta) = average_translations(n, &dirs)?;
    let cameras = (0..n)
        .map(|c| {
            Camera::new(
                names[c].clone(),
                intrinsics[c],
                Pose::from_center(rotations[c], &centres[c]),
                sizes[c],
            )
        })
        .collect();
    Ok((
        Rig::new(cameras),
        InitialRigReport {
            pairs: reports,
            rotation_averaging: ra,
            translation_averaging: ta,
        },
    ))
}
