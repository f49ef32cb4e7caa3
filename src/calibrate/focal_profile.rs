//! A sub-step of stage 6: how well the bundle adjustment determines each focal length, from the
//! profile of its cost ([`focal_profile`]).
//!
//! # Example
//!
//! The profile and the covariance agree on how well each focal length is known:
//!
//! ```
//! use gcpose::calibrate::focal_profile::{FocalUncertainty, FocalUncertaintyFrom, focal_from_covariance, focal_profile};
//! use gcpose::solve::synthetic::{Scene, SceneSpec};
//! use gcpose::solve::{RefineOptions, refine};
//!
//! let scene = Scene::generate(&SceneSpec { frames: 6, joints: 12, sigma_px: 1.0, ..SceneSpec::standard() }, 14);
//! let opts = RefineOptions::default();
//! let fit = refine(&scene.rig, &scene.detections, &opts)?;
//! let mut solves = 0;
//! let profile: Vec<FocalUncertainty> = focal_profile(&fit.rig, &scene.detections, &opts, Some(&fit.points), &mut |k| solves += k);
//! assert_eq!((profile.len(), solves), (4, 1 + 2 * 4));
//! let covariance = focal_from_covariance(&fit.rig, fit.report.uncertainty.as_ref());
//! for (p, c) in profile.iter().zip(&covariance) {
//!     assert_eq!((&p.camera, p.focal_px), (&c.camera, c.focal_px));
//!     assert!(p.sigma_px > 0.5 * c.sigma_px && p.sigma_px < 2.0 * c.sigma_px, "{} against {} px", p.sigma_px, c.sigma_px);
//!     assert!((p.sigma_pct - 100.0 * p.sigma_px / p.focal_px).abs() < 1e-9);
//! }
//! assert_eq!(FocalUncertaintyFrom::default(), FocalUncertaintyFrom::Profile);
//! assert!(focal_from_covariance(&fit.rig, None).is_empty() && FocalUncertaintyFrom::Covariance != FocalUncertaintyFrom::Profile);
//! # Ok::<(), gcpose::Error>(())
//! ```

use crate::camera::Rig;
use crate::solve::{Freedom, RefineOptions, refine_from};
use nalgebra::Vector3;
use rayon::prelude::*;
use serde::Serialize;

/// The profile uncertainty of one focal length.
///
/// Example: [the module's](crate::calibrate::focal_profile#example).
#[derive(Clone, Debug, Serialize)]
pub struct FocalUncertainty {
    /// Camera name.
    pub camera: String,
    /// The refined focal length, px.
    pub focal_px: f64,
    /// `σ_f` from the profile curvature, px.
    pub sigma_px: f64,
    /// `σ_f / f`, percent.
    pub sigma_pct: f64,
}

/// Step of the focal profile, as a fraction of the focal length.
const PROFILE_STEP: f64 = 0.03;

/// The profile of the bundle-adjustment cost in each camera's focal length: the focal is set
/// to `f (1 ± 3%)` with every focal held, everything else re-optimized, and the curvature `k`
/// of the profile cost gives `σ_f² = σ̂² / k`, with `σ̂² = 2 C / (m - n)` the residual variance
/// (`C` the cost at the optimum, `m` residuals, `n` parameters). Unlike the curvature with
/// everything else held, the profile counts the trade of focal length against depth. With a
/// focal length shared by the rig (`ropts`' focal [`Freedom::Shared`]) the one parameter is
/// profiled, every camera's focal scaled together (two solves instead of two per camera), and
/// each camera reports its share of it (the same relative σ). The cameras' solves are
/// independent and run in parallel, as many cameras at a time as rayon has threads;
/// `on_solves(k)` is called as each batch of `k` solves ends (`1 + 2 × cameras` solves in all,
/// `3` with a shared focal length). With `start` (the joints of the solve that gave `rig`,
/// [`crate::solve::Refinement::points`]) every solve starts its joints there
/// ([`refine_from`]): the solve at `rig` itself then begins at its optimum, and the profile
/// is the same to the solver's tolerance (`CalibrateOptions::warm_start`); `None`
/// triangulates them afresh on each solve's rig.
///
/// Example: [the module's](crate::calibrate::focal_profile#example).
pub fn focal_profile(
    rig: &Rig,
    detections: &crate::solve::DetectionGrid,
    ropts: &RefineOptions,
    start: Option<&[Vec<Option<Vector3<f64>>>]>,
    on_solves: &mut dyn FnMut(usize),
) -> Vec<FocalUncertainty> {
    let shared = ropts.problem.intrinsics.focal == Freedom::Shared;
    let mut fixed = ropts.clone();
    fixed.problem.intrinsics.focal = Freedom::Fixed;
    fixed.outlier_thresholds_px.clear();
    let cost = |r: &Rig| {
        refine_from(r, detections, &fixed, start)
            .ok()
            .map(|x| x.report)
    };
    let base = cost(rig);
    on_solves(1);
    let Some(base) = base else {
        return Vec::new();
    };
    let Some(last) = base.rounds.last() else {
        return Vec::new();
    };
    let m = 2 * last.observations;
    let n = 3 * last.points + 6 * rig.len();
    if m <= n {
        return Vec::new();
    }
    let var = 2.0 * base.final_cost / (m - n) as f64;
    // The relative σ of the focal lengths of `cameras`, scaled together.
    let profile = |cameras: &[usize]| -> Option<f64> {
        let at = |s: f64| {
            let mut r = rig.clone();
            for &c in cameras {
                r.cameras[c].intrinsics.fx *= 1.0 + s;
                r.cameras[c].intrinsics.fy *= 1.0 + s;
            }
            cost(&r).map(|x| x.final_cost)
        };
        let (plus, minus) = rayon::join(|| at(PROFILE_STEP), || at(-PROFILE_STEP));
        let (plus, minus) = (plus?, minus?);
        // The cost's curvature in the relative focal change.
        let k = (plus - 2.0 * base.final_cost + minus) / (PROFILE_STEP * PROFILE_STEP);
        Some(if k > 0.0 {
            (var / k).sqrt()
        } else {
            f64::INFINITY
        })
    };
    let every: Vec<usize> = (0..rig.len()).collect();
    let rel: Vec<Option<f64>> = if shared {
        let common = profile(&every);
        on_solves(2);
        vec![common; every.len()]
    } else {
        let mut rel = Vec::with_capacity(every.len());
        for batch in every.chunks(rayon::current_num_threads().max(1)) {
            rel.par_extend(batch.par_iter().map(|&c| profile(&[c])));
            on_solves(2 * batch.len());
        }
        rel
    };
    every
        .iter()
        .zip(rel)
        .filter_map(|(&c, rel)| {
            let f = rig.cameras[c].intrinsics.fx;
            let rel = rel?;
            Some(FocalUncertainty {
                camera: rig.cameras[c].name.clone(),
                focal_px: f,
                sigma_px: rel * f,
                sigma_pct: 100.0 * rel,
            })
        })
        .collect()
}

/// How the focal lengths' uncertainty is estimated
/// ([`CalibrateOptions::focal_uncertainty_from`](super::pipeline::CalibrateOptions)).
///
/// Example: [the module's](crate::calibrate::focal_profile#example).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum FocalUncertaintyFrom {
    /// The profile of the bundle-adjustment cost ([`focal_profile`]): `1 + 2 × cameras` more
    /// solves. The default.
    #[default]
    Profile,
    /// The marginal covariance the last refinement pass already computed
    /// ([`focal_from_covariance`]): no solve. It holds the other parameters at their optimum
    /// only to first order, where the profile re-optimizes them.
    Covariance,
}

/// The focal σ of every camera of `rig` from the last refinement pass's marginal covariance
/// (`uncertainty`, [`crate::solve::RefineReport::uncertainty`]): `σ_f` of each camera's `fx`.
/// Empty when the covariance is missing (a singular reduced system); a camera whose `fx` has
/// no σ there is left out.
///
/// Example: [the module's](crate::calibrate::focal_profile#example).
pub fn focal_from_covariance(
    rig: &Rig,
    uncertainty: Option<&crate::solve::covariance::Uncertainty>,
) -> Vec<FocalUncertainty> {
    let Some(u) = uncertainty else {
        return Vec::new();
    };
    rig.cameras
        .iter()
        .zip(&u.cameras)
        .filter_map(|(cam, cu)| {
            let f = cam.intrinsics.fx;
            let sigma = cu.fx_px?;
            Some(FocalUncertainty {
                camera: cam.name.clone(),
                focal_px: f,
                sigma_px: sigma,
                sigma_pct: 100.0 * sigma / f,
            })
        })
        .collect()
}
