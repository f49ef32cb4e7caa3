//! A sub-step of stage 6 with `--gc`: the last refinement pass once more with the Gröbner-basis
//! families next to the reprojection error, kept only when it stays with the detections.
//!
//! # Example
//!
//! On clean detections GB-2, GB-3 and GB-4 next to the reprojection error keep the rig where
//! it fits the detections, and the pass is accepted:
//!
//! ```
//! use gcpose::calibrate::gc_pass::{GC_MAX_REPROJECTION_RISE, GC_MIN_OBSERVATIONS_KEPT, GcPassReport, gc_pass};
//! use gcpose::calibrate::observations::SubjectObservations;
//! use gcpose::solve::{GcOptions, RefineOptions, refine};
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
//! let every = view.to_refine_input(None);
//! let opts = RefineOptions::default();
//! let refined = refine(&cap.rig, &every, &opts)?;
//! let (report, kept): (GcPassReport, _) = gc_pass(&refined, &every, &view, &opts, &GcOptions::default()).expect("the solve runs");
//! let [without, with] = report.median_px;
//! assert!(report.accepted && kept.is_some());
//! assert!(with.unwrap() <= GC_MAX_REPROJECTION_RISE * without.unwrap());
//! assert!(report.observations[1] as f64 >= GC_MIN_OBSERVATIONS_KEPT * report.observations[0] as f64);
//! let (gc_refined, gc_opts) = kept.expect("accepted");
//! assert!(gc_opts.problem.gc.is_some() && gc_refined.rig.len() == 4);
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::diagnosis::{FinalReprojection, final_reprojection};
use super::observations::SubjectObservations;
use crate::solve::{GcOptions, RefineOptions, Refinement, refine};
use serde::Serialize;

/// A Gröbner-basis pass whose median reprojection error (every confident observation of the
/// reconstructed joints) rises above this factor of the reprojection-only pass's is rejected.
/// On the Pose2Sim demo GB-2 + GB-3 + GB-4 raised it by under 2%; on the synthetic Human3.6M
/// scene GB-2 drove the rig 29° and 87% (focal) off with a rise of 53%.
///
/// Example: [the module's](crate::calibrate::gc_pass#example).
pub const GC_MAX_REPROJECTION_RISE: f64 = 1.1;

/// A Gröbner-basis pass that reconstructs fewer than this fraction of the reprojection-only
/// pass's joint observations is rejected (the degenerate synthetic rig kept 88%).
///
/// Example: [the module's](crate::calibrate::gc_pass#example).
pub const GC_MIN_OBSERVATIONS_KEPT: f64 = 0.95;

/// What the Gröbner-basis pass did.
///
/// Example: [the module's](crate::calibrate::gc_pass#example).
#[derive(Clone, Debug, Serialize)]
pub struct GcPassReport {
    /// Whether its rig was kept.
    pub accepted: bool,
    /// Median reprojection error over every confident observation of the reconstructed
    /// joints, `[without, with]` the GC families, px.
    pub median_px: [Option<f64>; 2],
    /// Those observations, `[without, with]`.
    pub observations: [usize; 2],
    /// Wall time of the pass, seconds.
    pub time_s: f64,
}

/// The Gröbner-basis pass from `refined` (the reprojection-only rig, whose options were
/// `last`) on `every` detection of the subject: an algebraic family can drive a rig to a
/// degenerate solution that fits the detections worse, so its rig is returned (with the
/// options it used) only when the median reprojection error over the subject's confident
/// observations rises by under [`GC_MAX_REPROJECTION_RISE`] and [`GC_MIN_OBSERVATIONS_KEPT`]
/// of them stay reconstructed. Errs (in words) when its solve fails.
///
/// Example: [the module's](crate::calibrate::gc_pass#example).
pub fn gc_pass(
    refined: &Refinement,
    every: &crate::solve::DetectionGrid,
    view: &SubjectObservations,
    last: &RefineOptions,
    gc: &GcOptions,
) -> Result<(GcPassReport, Option<(Refinement, RefineOptions)>), String> {
    let pass_start = std::time::Instant::now();
    let mut gopts = last.clone();
    gopts.problem.gc = Some(gc.clone());
    let without = final_reprojection(&refined.rig, view, &refined.points);
    let r = refine(&refined.rig, every, &gopts).map_err(|e| e.to_string())?;
    let with = final_reprojection(&r.rig, view, &r.points);
    let count = |f: &FinalReprojection| f.observations.iter().sum::<usize>();
    let (n0, n1) = (count(&without), count(&with));
    let accepted = match (without.overall_median_px, with.overall_median_px) {
        (Some(a), Some(b)) => {
            b <= GC_MAX_REPROJECTION_RISE * a && n1 as f64 >= GC_MIN_OBSERVATIONS_KEPT * n0 as f64
        }
        _ => false,
    };
    let report = GcPassReport {
        accepted,
        median_px: [without.overall_median_px, with.overall_median_px],
        observations: [n0, n1],
        time_s: pass_start.elapsed().as_secs_f64(),
    };
    Ok((report, accepted.then_some((r, gopts))))
}
