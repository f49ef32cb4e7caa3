//! A sub-step of stage 6 with `--focal shared`: the test of one focal length for the rig
//! against one per camera ([`SharedFocalTest`]).
//!
//! # Example
//!
//! Four cameras of one model pass the test; with one lens 50 % longer, one focal length for
//! the rig is refused; a start rig of several focal lengths is refused before any fit:
//!
//! ```
//! use gcpose::calibrate::shared_focal::{
//!     SHARED_FOCAL_MAX_START_SPREAD, SHARED_FOCAL_REFUSE_SPREAD, SHARED_FOCAL_WARN_SPREAD, SharedFocalTest, shared_focal_test,
//! };
//! use gcpose::camera::Rig;
//! use gcpose::solve::synthetic::{Scene, SceneSpec};
//! use gcpose::solve::{DetectionGrid, RefineOptions};
//!
//! let scene = Scene::generate(&SceneSpec { frames: 6, joints: 12, sigma_px: 1.0, ..SceneSpec::standard() }, 15);
//! let opts = RefineOptions::default();
//! let same: SharedFocalTest = shared_focal_test(&scene.rig, &scene.detections, &opts)?.expect("enough residuals");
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
//! let test = shared_focal_test(&scene.rig, &project(&long), &opts)?.expect("enough residuals");
//! assert!(test.statistic > test.critical && test.spread_pct > 100.0 * SHARED_FOCAL_REFUSE_SPREAD, "{test:?}");
//! assert!((test.free_focal_px[2] / 1725.0 - 1.0).abs() < 0.05);
//! assert_eq!(test.verdict, "refused");
//!
//! // The rig with those focal lengths as the start: the shared fit would keep camera 2's
//! // 50 % (it moves every camera by one number of pixels), so the test is refused, naming
//! // the cameras (more than SHARED_FOCAL_MAX_START_SPREAD apart).
//! let e = shared_focal_test(&long, &project(&long), &opts).unwrap_err().to_string();
//! let named = format!("{} {:.1} px", long.cameras[2].name, long.cameras[2].intrinsics.fx);
//! assert!(e.contains(&named), "{e}");
//! assert!(SHARED_FOCAL_MAX_START_SPREAD < SHARED_FOCAL_WARN_SPREAD);
//! # Ok::<(), gcpose::Error>(())
//! ```

use crate::camera::{Camera, Rig};
use crate::solve::{Freedom, RefineOptions, refine};
use crate::{Error, Result};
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

/// The most that the start rig's focal lengths may spread (`max / min - 1`, over `fx` and
/// over `fy`) for [`shared_focal_test`]: its shared fit moves every camera's focal length by
/// one common number of pixels, so it keeps the start's differences and would test whether
/// the cameras differ as in the start, not whether they share one; and the free fit's spread,
/// the verdict's measure, would carry the start's. A seventh of [`SHARED_FOCAL_WARN_SPREAD`],
/// so that the start alone cannot draw the warning. `calibrate --focal shared` starts every
/// camera at one field of view: one focal length on cameras of one image size, 0.2% apart on
/// the Human3.6M rig (1000 × 1000 and 1000 × 1002 images).
///
/// Example: [the module's](crate::calibrate::shared_focal#example).
pub const SHARED_FOCAL_MAX_START_SPREAD: f64 = 0.01;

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
/// `detections`; `Ok(None)` when a solve fails or there are too few residuals.
///
/// `rig` must hold one focal length: its cameras' `fx` (and their `fy`) may spread by at most
/// [`SHARED_FOCAL_MAX_START_SPREAD`], else the error names the two cameras farthest apart and
/// their focal lengths (start every camera at one, say their median, to test a rig refined
/// per camera).
///
/// Example: [the module's](crate::calibrate::shared_focal#example).
pub fn shared_focal_test(
    rig: &Rig,
    detections: &crate::solve::DetectionGrid,
    ropts: &RefineOptions,
) -> Result<Option<SharedFocalTest>> {
    check_one_focal_length(rig)?;
    Ok(test_from_one_focal_length(rig, detections, ropts))
}

/// Errors when `rig`'s `fx` or `fy` spread by more than [`SHARED_FOCAL_MAX_START_SPREAD`].
fn check_one_focal_length(rig: &Rig) -> Result<()> {
    for axis in ["fx", "fy"] {
        let f = |c: &Camera| {
            if axis == "fx" {
                c.intrinsics.fx
            } else {
                c.intrinsics.fy
            }
        };
        let by = |a: &&Camera, b: &&Camera| f(a).total_cmp(&f(b));
        let (Some(lo), Some(hi)) = (rig.cameras.iter().min_by(by), rig.cameras.iter().max_by(by))
        else {
            return Ok(());
        };
        let within = f(hi) <= f(lo) * (1.0 + SHARED_FOCAL_MAX_START_SPREAD);
        // A NaN focal length compares false, so it is refused too.
        if !within {
            return Err(Error::Invalid(format!(
                "shared-focal test: the rig's focal lengths are not one: {} has {axis} {:.1} px and {} {:.1} px, {:.1}% apart (at most {:.0}%); one focal length fitted from them keeps that difference, so start every camera at one",
                lo.name,
                f(lo),
                hi.name,
                f(hi),
                100.0 * (f(hi) / f(lo) - 1.0),
                100.0 * SHARED_FOCAL_MAX_START_SPREAD
            )));
        }
    }
    Ok(())
}

fn test_from_one_focal_length(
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

    /// A start rig of one focal length passes the check, as does one 0.2% apart (one field of
    /// view on 1000 × 1000 and 1000 × 1002 images, as `calibrate` starts the Human3.6M rig);
    /// one whose camera is 5% apart in `fx` or in `fy`, or whose focal length is not a number,
    /// is refused naming the cameras and their focal lengths, before any solve.
    #[test]
    fn a_start_of_several_focal_lengths_is_refused_naming_the_cameras() {
        let lens = crate::rigs::Lens::default();
        let target = nalgebra::Vector3::new(0.0, 0.0, 1.0);
        let rig = crate::rigs::ring(4, 5.0, 1.5, &target, &lens).expect("a ring");
        let f0 = rig.cameras[0].intrinsics.fx;
        assert!(
            rig.cameras
                .iter()
                .all(|c| c.intrinsics.fx == f0 && c.intrinsics.fy == f0)
        );
        check_one_focal_length(&rig).expect("one focal length");
        let mut near = rig.clone();
        near.cameras[1].intrinsics.fx *= 1.002;
        near.cameras[1].intrinsics.fy *= 1.002;
        check_one_focal_length(&near).expect("one field of view");
        for axis in ["fx", "fy"] {
            let mut apart = rig.clone();
            let k = &mut apart.cameras[2].intrinsics;
            let f = if axis == "fx" { &mut k.fx } else { &mut k.fy };
            *f *= 1.05;
            let far = *f;
            let e = shared_focal_test(&apart, &Vec::new(), &RefineOptions::default())
                .expect_err("5% apart")
                .to_string();
            let (this, other) = (
                format!("{} {far:.1} px", apart.cameras[2].name),
                format!("{} has {axis} {f0:.1} px", apart.cameras[0].name),
            );
            assert!(e.contains(&this) && e.contains(&other), "{e}");
            assert!(e.contains("5.0% apart"), "{e}");
        }
        let mut nan = rig;
        nan.cameras[1].intrinsics.fx = f64::NAN;
        assert!(check_one_focal_length(&nan).is_err());
    }
}
