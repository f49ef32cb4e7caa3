//! A sub-step of stage 6 with `--focal shared`: the test of one focal length for the rig
//! against one per camera ([`SharedFocalTest`]).
//!
//! # Example
//!
//! Four cameras of one model pass the test; with one lens 50 % longer, one focal length for
//! the rig is refused:
//!
//! ```
//! use gcpose::calibrate::shared_focal::{SHARED_FOCAL_REFUSE_SPREAD, SHARED_FOCAL_WARN_SPREAD, SharedFocalTest, shared_focal_test};
//! use gcpose::camera::Rig;
//! use gcpose::solve::synthetic::{Scene, SceneSpec};
//! use gcpose::solve::{DetectionGrid, RefineOptions};
//!
//! let scene = Scene::generate(&SceneSpec { frames: 6, joints: 12, sigma_px: 1.0, ..SceneSpec::standard() }, 15);
//! let opts = RefineOptions::default();
//! let same: SharedFocalTest = shared_focal_test(&scene.rig, &scene.detections, &opts).expect("enough residuals");
//! assert_eq!((same.dof, same.free_focal_px.len()), (3, 4));
//! assert!(same.spread_pct < 100.0 * SHARED_FOCAL_WARN_SPREAD && same.verdict == "ok");
//!
//! // The same joints seen with camera 2's focal length 50 % longer (the same 1 px of noise
//! // as the scene's detections).
//! let mut long = scene.rig.clone();
//! long.cameras[2].intrinsics.fx *= 1.5;
//! long.cameras[2].intrinsics.fy *= 1.5;
//! let project = |rig: &Rig| -> DetectionGrid {
//!     rig.cameras.iter().enumerate().map(|(c, cam)| {
//!         scene.points.iter().enumerate().map(|(f, joints)| {
//!             joints.iter().enumerate().map(|(j, x)| {
//!                 let noise = scene.detections[c][f][j]?.0 - scene.rig.cameras[c].project(x);
//!                 Some((cam.project(x) + noise, 1.0))
//!             }).collect()
//!         }).collect()
//!     }).collect()
//! };
//! // The test starts from one focal length for every camera, as `calibrate --focal shared` does.
//! let test = shared_focal_test(&scene.rig, &project(&long), &opts).expect("enough residuals");
//! assert!(test.statistic > test.critical && test.spread_pct > 100.0 * SHARED_FOCAL_REFUSE_SPREAD, "{test:?}");
//! assert!((test.free_focal_px[2] / 1725.0 - 1.0).abs() < 0.05);
//! assert_eq!(test.verdict, "refused");
//! ```

use crate::camera::Rig;
use crate::solve::{Freedom, RefineOptions, refine};
use serde::Serialize;

/// The test of one focal length for the rig (`--focal shared`) against one per camera, on
/// the final pass's inliers: both fits are solved from the shared rig with the same loss, and
/// `2 (C_shared - C_free) / σ̂²` (σ̂² = 2 C_free / (m - n), the free fit's residual variance)
/// is a likelihood ratio, χ² with `cameras - 1` degrees of freedom when the cameras do share
/// a focal length and the errors are Gaussian. Keypoint errors are neither independent nor
/// Gaussian, so the statistic alone flags even identical cameras; the decision also needs the
/// free fit's focal lengths to spread apart ([`SHARED_FOCAL_WARN_SPREAD`],
/// [`SHARED_FOCAL_REFUSE_SPREAD`]).
///
/// Example: [the module's](crate::calibrate::shared_focal#example).
#[derive(Clone, Debug, Serialize)]
pub struct SharedFocalTest {
    /// The likelihood-ratio statistic.
    pub statistic: f64,
    /// Its degrees of freedom, `cameras - 1`.
    pub dof: usize,
    /// The χ² quantile at 0.999 for `dof` (tabulated up to 10 degrees of freedom,
    /// Wilson-Hilferty above).
    pub critical: f64,
    /// The per-camera fit's focal lengths, px.
    pub free_focal_px: Vec<f64>,
    /// Their spread, `max / min - 1`, percent.
    pub spread_pct: f64,
    /// `ok`, `warned` or `refused`.
    pub verdict: String,
}

/// With `--focal shared`, a per-camera fit whose focal lengths spread by more than this
/// (`max / min - 1`), with a significant likelihood ratio, draws a warning: the cameras may
/// not share one focal length. The per-camera fit starts at the shared rig and comes out less
/// spread than the truth: on the Human3.6M S9 rig (300 frames of `131_01`, Body25B, seed 3,
/// `examples/shared_focal_spread.rs`) with its focal lengths scaled by 1, 1.1, 1.05, 1 or by
/// 1, 0.9, 0.95, 1 (10% apart) it spreads 7.7% and 9.7% (likelihood ratios 66 and 56), with
/// one focal length 0.3% (ratio 0); on the Pose2Sim demo, four cameras of one model, 6.3%
/// (ratio 35). At 10% (the value before issue 15) the 10% misuse went unwarned; 7% warns on it
/// and not on the demo, a margin of under 1% of spread on the demo's side.
///
/// Example: [the module's](crate::calibrate::shared_focal#example).
pub const SHARED_FOCAL_WARN_SPREAD: f64 = 0.07;

/// ... and by more than this, a diagnosis: forcing one focal length on cameras this different
/// bends the rig (four webcams 40% apart gave a rig 10.7° off).
///
/// Example: [the module's](crate::calibrate::shared_focal#example).
pub const SHARED_FOCAL_REFUSE_SPREAD: f64 = 0.25;

/// The χ² quantile at probability 0.999 with `dof` degrees of freedom: tabulated to 10 (the
/// Wilson-Hilferty approximation is 3% high at 1), Wilson-Hilferty above (0.54% high at 11,
/// less beyond).
fn chi2_999(dof: usize) -> f64 {
    const TABLE: [f64; 10] = [
        10.828, 13.816, 16.266, 18.467, 20.515, 22.458, 24.322, 26.124, 27.877, 29.588,
    ];
    if (1..=10).contains(&dof) {
        return TABLE[dof - 1];
    }
    let k = dof.max(1) as f64;
    let z = 3.090_232_306;
    let a = 2.0 / (9.0 * k);
    k * (1.0 - a + z * a.sqrt()).powi(3)
}

/// [`SharedFocalTest`] of the rig `rig`, refined with one focal length by `ropts` on
/// `detections`; `None` when a solve fails or there are too few residuals.
///
/// Example: [the module's](crate::calibrate::shared_focal#example).
pub fn shared_focal_test(
    rig: &Rig,
    detections: &crate::solve::DetectionGrid,
    ropts: &RefineOptions,
) -> Option<SharedFocalTest> {
    let mut shared = ropts.clone();
    shared.outlier_thresholds_px.clear();
    shared.problem.intrinsics.focal = Freedom::Shared;
    let mut free = shared.clone();
    free.problem.intrinsics.focal = Freedom::PerCamera;
    let s = refine(rig, detections, &shared).ok()?;
    let f = refine(&s.rig, detections, &free).ok()?;
    let last = f.report.rounds.last()?;
    let m = 2 * last.observations;
    let n = 3 * last.points + 7 * rig.len();
    if m <= n || rig.len() < 2 {
        return None;
    }
    let var = 2.0 * f.report.final_cost / (m - n) as f64;
    let statistic = (2.0 * (s.report.final_cost - f.report.final_cost) / var).max(0.0);
    let free_focal_px: Vec<f64> = f.rig.cameras.iter().map(|c| c.intrinsics.fx).collect();
    let (lo, hi) = free_focal_px
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
    let spread = hi / lo - 1.0;
    let dof = rig.len() - 1;
    let critical = chi2_999(dof);
    let significant = statistic > critical;
    let verdict = if significant && spread > SHARED_FOCAL_REFUSE_SPREAD {
        "refused"
    } else if significant && spread > SHARED_FOCAL_WARN_SPREAD {
        "warned"
    } else {
        "ok"
    };
    Some(SharedFocalTest {
        statistic,
        dof,
        critical,
        free_focal_px,
        spread_pct: 100.0 * spread,
        verdict: verdict.into(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_chi_square_quantile_matches_tables() {
        // χ²(0.999) tables beyond the tabulated range: 31.264 (11), 45.315 (20), 59.703 (30).
        for (dof, want) in [(11, 31.264), (20, 45.315), (30, 59.703)] {
            let got = chi2_999(dof);
            assert!((got - want).abs() < 0.006 * want, "dof {dof}: {got}");
        }
        assert!(chi2_999(10) < chi2_999(11));
    }
}
