//! A sub-step of stage 6 with `--gc`: the last refinement pass once more with the Gröbner-basis
//! families next to the reprojection error, kept only when it stays with the detections.

use super::diagnosis::{FinalReprojection, final_reprojection};
use super::observations::SubjectObservations;
use crate::solve::{GcOptions, RefineOptions, Refinement, refine};
use serde::Serialize;

/// A Gröbner-basis pass whose median reprojection error (every confident observation of the
/// reconstructed joints) rises above this factor of the reprojection-only pass's is rejected.
/// On the Pose2Sim demo GB-2 + GB-3 + GB-4 raised it by under 2%; on the synthetic Human3.6M
/// scene GB-2 drove the rig 29° and 87% (focal) off with a rise of 53%.
pub const GC_MAX_REPROJECTION_RISE: f64 = 1.1;

/// A Gröbner-basis pass that reconstructs fewer than this fraction of the reprojection-only
/// pass's joint observations is rejected (the degenerate synthetic rig kept 88%).
pub const GC_MIN_OBSERVATIONS_KEPT: f64 = 0.95;

/// What the Gröbner-basis pass did.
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
