//! Radial lens distortion from the keypoints (issue 15): which of OpenCV's radial terms
//! (`k1`, `k2`) the bundle adjustment estimates per camera, and, in [`DistortionMode::Auto`],
//! which of them the data determine.
//!
//! `auto` frees `k1` for every camera, then tests each camera's estimate against zero with
//! the Wald form of the likelihood-ratio test: `(k1 / σ)² > χ²₁(0.999) = 10.83`, `σ` the
//! marginal standard deviation of the bundle adjustment's covariance
//! ([`crate::solve::covariance`], every other parameter re-optimized). To second order in
//! `k1` this statistic is the cost drop `2 (C_held - C_free) / σ̂²` that freeing the term buys,
//! so a term is kept only when its cost drop beats what noise gives at p = 0.001. A term whose
//! `σ` exceeds [`MAX_K1_SIGMA`] is undetermined whatever its value (a person who stays in the
//! image centre, where `r²` is small, determines nothing). An undetermined camera's `k1` is held
//! at 0, the others at their estimates, and the rig is refined once more so that the held
//! values are the ones the geometry is fitted to. `none` runs the same refinement with `k1`
//! free as a probe of the lens it assumes, and keeps the rig fitted with `k1` held.
//!
//! # Example
//!
//! The webcam rig of issue 15 (`k1` = −0.35, −0.2, +0.15, 0), refined with every `k1` held at
//! 0, then settled by `auto`:
//!
//! ```
//! use gcpose::calibrate::distortion::{
//!     CameraDistortion, DistortionMode, DistortionReport, GATE_DIAGONAL_FRACTION, MAX_K1_SIGMA, TRIM_BAND_FRACTION,
//!     WALD_CRITICAL, free_thresholds, gated, residual_norms, settle, trimming_factor,
//! };
//! use gcpose::calibrate::observations::SubjectObservations;
//! use gcpose::solve::{Freedom, RefineOptions, refine};
//! // `cap`, `det`: 30 frames of a synthetic capture of the webcam rig, BODY_25B keypoints,
//! // 1 px of noise (hidden lines; see `calibrate`'s example).
//! # use gcpose::layout::Layout;
//! # use gcpose::rigs::spec::RigSpec;
//! # use gcpose::synth::capture::{CaptureOptions, capture};
//! # use gcpose::synth::noise::NoiseOptions;
//! # let cap = capture(&CaptureOptions {
//! #     rig: RigSpec::Webcam,
//! #     motion: "data/mocap/cmu/01_01_first360.bvh".into(),
//! #     unit: gcpose::motion::CMU_UNIT_METRES,
//! #     layout: Layout::Body25b,
//! #     frames: 30,
//! #     fps: Some(10.0),
//! #     noise: NoiseOptions { sigma_px: 1.0, ..NoiseOptions::ideal() },
//! #     seed: 1,
//! #     k1: None,
//! #     k2: None,
//! #     time_offsets: None,
//! # })?;
//! # let det = cap.subject_detections(Layout::Body25b);
//! let auto: DistortionMode = "auto".parse().expect("a mode");
//! assert_eq!((auto.freedoms(), auto.frees_from_the_first_pass()), ((Freedom::PerCamera, Freedom::Fixed), false));
//! assert!(DistortionMode::K1K2.frees_from_the_first_pass());
//! let every = SubjectObservations::gather(&det, &vec![vec![Some(0); 30]; 4], 0.3).to_refine_input(None);
//! let mut start = cap.rig.clone();
//! start.cameras.iter_mut().for_each(|c| c.distortion.k1 = 0.0);
//! let ropts = RefineOptions { outlier_thresholds_px: vec![10.0, 5.0], ..RefineOptions::default() };
//! let settled = refine(&start, &every, &ropts)?;
//!
//! // What `settle` refines on: the detections within the gate of their reprojection, with
//! // outlier thresholds from half and a quarter of the gate down to the refinement's.
//! let gate = GATE_DIAGONAL_FRACTION * 1280f64.hypot(720.0);
//! let kept = gated(&settled.rig, &settled.points, &every, gate);
//! let count = |g: &gcpose::solve::DetectionGrid| g.iter().flatten().flatten().flatten().count();
//! assert!(count(&kept) <= count(&every) && count(&kept) > count(&every) / 2);
//! assert_eq!(free_thresholds(gate, &ropts), [gate / 2.0, gate / 4.0, 10.0, 5.0]);
//! let norms = residual_norms(&settled.rig, &settled.points, &kept);
//! // The outlier rounds' factor on the σ (residuals in a band of TRIM_BAND_FRACTION of the
//! // last threshold): at least 1, and 1 without a threshold.
//! assert!(trimming_factor(&norms[0], 5.0).expect("residuals within 5 px") >= 1.0);
//! assert_eq!(trimming_factor(&norms[0], f64::INFINITY), Some(1.0));
//!
//! let (report, again, _warnings): (DistortionReport, _, _) = settle(auto, &settled, &every, &ropts);
//! let cam0: &CameraDistortion = &report.cameras[0];
//! // The strongest lens is measured: σ under MAX_K1_SIGMA, (k1 / σ)² above WALD_CRITICAL, and
//! // the estimate near the truth.
//! let sigma = cam0.k1_sigma.expect("k1 was free");
//! assert!(sigma < MAX_K1_SIGMA && (cam0.k1 / sigma).powi(2) > WALD_CRITICAL && cam0.held.is_none());
//! assert!((cam0.k1 + 0.35).abs() < 0.1, "k1 {}", cam0.k1);
//! assert!(again.is_some() || report.cameras.iter().all(|c| c.held.is_none()));
//! # Ok::<(), gcpose::Error>(())
//! ```

use crate::camera::{Camera, Rig};
use crate::solve::{Detection, DetectionGrid, Freedom, RefineOptions, Refinement, refine};
use nalgebra::Vector3;
use serde::Serialize;

/// Which radial terms the bundle adjustment estimates.
///
/// Example: [the module's](crate::calibrate::distortion#example).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub enum DistortionMode {
    /// Every term held at the input's value (0 without intrinsics). The default. The
    /// undistorted lens is probed once with `k1` free ([`settle`]): a measured `k1` is a
    /// warning, a significant but undetermined one a diagnosis
    /// ([`super::diagnosis::undetermined_lens`]).
    #[default]
    None,
    /// `k1` free per camera.
    K1,
    /// `k1` and `k2` free per camera.
    K1K2,
    /// `k1` free per camera, kept only where the data determine it (module documentation).
    Auto,
}

impl std::str::FromStr for DistortionMode {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "none" => Ok(Self::None),
            "k1" => Ok(Self::K1),
            "k1k2" => Ok(Self::K1K2),
            "auto" => Ok(Self::Auto),
            _ => Err(format!(
                "unknown distortion model `{s}` (expected none, k1, k1k2 or auto)"
            )),
        }
    }
}

impl DistortionMode {
    /// Whether the terms are free in every bundle-adjustment pass (`k1`, `k1k2`); `auto`
    /// frees `k1` only from the settled rig of the last pass, since a rough initial rig lets
    /// the terms run wild (on the webcam scene, `k1` free from the first pass reached +1.86).
    ///
    /// Example: [the module's](crate::calibrate::distortion#example).
    pub fn frees_from_the_first_pass(&self) -> bool {
        matches!(self, Self::K1 | Self::K1K2)
    }

    /// The freedoms of `k1` and `k2` in the bundle adjustment's passes.
    ///
    /// Example: [the module's](crate::calibrate::distortion#example).
    pub fn freedoms(&self) -> (Freedom, Freedom) {
        match self {
            Self::None => (Freedom::Fixed, Freedom::Fixed),
            Self::K1 | Self::Auto => (Freedom::PerCamera, Freedom::Fixed),
            Self::K1K2 => (Freedom::PerCamera, Freedom::PerCamera),
        }
    }
}

/// χ²₁ at p = 0.999: the Wald statistic `(k1 / σ)²` a kept term must exceed.
///
/// Example: [the module's](crate::calibrate::distortion#example).
pub const WALD_CRITICAL: f64 = 10.828;

/// A `k1` whose one-σ uncertainty exceeds this is undetermined, however large: webcam lenses
/// have `|k1| <= 0.4`, so a σ of 0.05 cannot tell a strong lens from a weak one.
///
/// Example: [the module's](crate::calibrate::distortion#example).
pub const MAX_K1_SIGMA: f64 = 0.05;

/// One camera's radial terms as the run ends.
///
/// Example: [the module's](crate::calibrate::distortion#example).
#[derive(Clone, Debug, Serialize)]
pub struct CameraDistortion {
    /// Camera name.
    pub camera: String,
    /// `k1` of the written rig.
    pub k1: f64,
    /// One-σ uncertainty of the free estimate (`None` where the covariance was singular or
    /// the term was held throughout).
    pub k1_sigma: Option<f64>,
    /// The free estimate before a hold (equal to `k1` where kept).
    pub k1_estimate: f64,
    /// `k2` of the written rig.
    pub k2: f64,
    /// One-σ uncertainty of `k2` (`None` where held).
    pub k2_sigma: Option<f64>,
    /// Why a term was held, `None` where every free term was kept.
    pub held: Option<String>,
    /// One-σ uncertainty of the focal length with `k1` free (percent of `fx`, the
    /// covariance of the refinement with `k1` free): what the focal length is worth once the
    /// lens is not assumed; `None` without that refinement.
    pub fx_sigma_pct_k1_free: Option<f64>,
    /// The focal length `fx` of the refinement with `k1` free, px (`None` without it): against
    /// the rig's `fx`, how far the lens held moves the focal length.
    pub fx_px_k1_free: Option<f64>,
    /// The focal length `fx` of the rig fitted with `k1` held (the settled pass's), px.
    pub fx_px: f64,
    /// The factor [`trimming_factor`] on this camera's σ for the outlier rounds of the
    /// refinement with `k1` free (1 without them); `None` without that refinement.
    pub trimming_factor: Option<f64>,
    /// `k1_sigma` times `trimming_factor`: the σ of the skipped estimator that the outlier
    /// rounds make of the bundle adjustment.
    pub k1_sigma_trimmed: Option<f64>,
}

/// What the distortion stage did.
///
/// Example: [the module's](crate::calibrate::distortion#example).
#[derive(Clone, Debug, Serialize)]
pub struct DistortionReport {
    /// The mode asked for.
    pub mode: DistortionMode,
    /// The test of [`DistortionMode::Auto`], in words.
    pub test: String,
    /// Per camera, in rig order.
    pub cameras: Vec<CameraDistortion>,
}

/// The gate of [`gated`], as a fraction of the smallest image diagonal of the rig (59 px at
/// 1280 × 720): wide enough for what a webcam lens bends beyond what a focal length absorbs,
/// narrow enough that a detection drawn uniformly over the image falls in it with a chance
/// of about 1%.
///
/// Example: [the module's](crate::calibrate::distortion#example).
pub const GATE_DIAGONAL_FRACTION: f64 = 0.04;

/// The detections of `every` (`[camera][frame][joint]`) within `gate_px` of their joint's
/// reprojection through `rig` (`points[frame][joint]`, the settled refinement's; joints it
/// did not estimate, and joints behind a camera, dropped).
///
/// The refinement with `k1` free must not start from the settled pass's inliers: those were
/// chosen with `k1` held at 0, so that the detections far from the image centre, which the
/// lens bends most, had been dropped as outliers of the undistorted model, and a `k1` fitted to
/// the rest came out half the truth on the webcam scene (-0.167 for -0.35, -0.094 for -0.2,
/// +0.085 for +0.15, each about 10 σ off). Nor from every detection: its first round, before
/// any outlier is dropped, let the 10% gross outliers drive `k1` to +0.49 for +0.15. The wide
/// gate keeps what the lens bends and drops the gross outliers; the refinement's outlier
/// rounds then shrink it ([`free_thresholds`]).
///
/// Example: [the module's](crate::calibrate::distortion#example).
pub fn gated(
    rig: &Rig,
    points: &[Vec<Option<Vector3<f64>>>],
    every: &DetectionGrid,
    gate_px: f64,
) -> DetectionGrid {
    every
        .iter()
        .zip(&rig.cameras)
        .map(|(frames, cam)| {
            frames
                .iter()
                .enumerate()
                .map(|(f, joints)| {
                    joints
                        .iter()
                        .enumerate()
                        .map(|(j, d)| {
                            residual_px(cam, points, f, j, d)
                                .filter(|&r| r <= gate_px)
                                .and(*d)
                        })
                        .collect()
                })
                .collect()
        })
        .collect()
}

/// The half-width of the band about the last outlier threshold `t` in which
/// [`trimming_factor`] counts residuals, as a fraction of `t`.
///
/// Example: [the module's](crate::calibrate::distortion#example).
pub const TRIM_BAND_FRACTION: f64 = 0.1;

/// The factor on the σ of a bundle adjustment whose outlier rounds dropped every detection
/// farther than `threshold_px` from its reprojection, from the residual norms of every
/// detection it started from (`residuals_px`, dropped ones included); `None` when none lies
/// within the threshold.
///
/// The covariance `σ̂² S⁻¹` treats the kept detections as all there are. The rounds make the
/// fit a skipped M-estimator, `ψ(r) = r 1{|r| < t}`, whose sandwich covariance is
/// `E[ψ']⁻¹ E[ψ ψᵀ] E[ψ']⁻¹`: the jump of `ψ` at `t` adds `-t δ(|r| - t) r̂ r̂ᵀ` to `ψ'`, so for
/// isotropic 2D residuals `E[ψ'] = P - t f(t) / 2`, `P` the share within `t` and `f` the density
/// of `|r|` at `t`, where the plain covariance has `P`. Every σ grows by
/// `κ = P / (P - t f(t) / 2) = 1 / (1 - t n_band / (4 h n_in))`, `n_in` the residuals within
/// `t` and `n_band` those within `h = TRIM_BAND_FRACTION t` of it. For Gaussian residuals of
/// unit σ per axis, κ is 1.05 at `t = 3`, 1.46 at `t = 2` and 3.15 at `t = 1.2`: a detection
/// near the threshold moves the estimate twice, by its residual and by whether it is kept.
/// Without an outlier round (`threshold_px` infinite) κ = 1. The denominator is bounded
/// below by 0.1 (κ at most 10).
///
/// Example: [the module's](crate::calibrate::distortion#example).
pub fn trimming_factor(residuals_px: &[f64], threshold_px: f64) -> Option<f64> {
    let n_in = residuals_px.iter().filter(|&&r| r <= threshold_px).count();
    if n_in == 0 {
        return None;
    }
    if !threshold_px.is_finite() {
        return Some(1.0);
    }
    let h = TRIM_BAND_FRACTION * threshold_px;
    let n_band = residuals_px
        .iter()
        .filter(|&&r| (r - threshold_px).abs() <= h)
        .count();
    let x = threshold_px * n_band as f64 / (4.0 * h * n_in as f64);
    Some(1.0 / (1.0 - x).max(0.1))
}

/// Per camera, the reprojection error norms through `rig` of every detection of `grid`
/// (`[camera][frame][joint]`) whose joint `points` (`[frame][joint]`) has and that lies in
/// front of the camera.
///
/// Example: [the module's](crate::calibrate::distortion#example).
pub fn residual_norms(
    rig: &Rig,
    points: &[Vec<Option<Vector3<f64>>>],
    grid: &DetectionGrid,
) -> Vec<Vec<f64>> {
    grid.iter()
        .zip(&rig.cameras)
        .map(|(frames, cam)| {
            frames
                .iter()
                .enumerate()
                .flat_map(|(f, joints)| {
                    joints
                        .iter()
                        .enumerate()
                        .filter_map(move |(j, d)| residual_px(cam, points, f, j, d))
                })
                .collect()
        })
        .collect()
}

/// The reprojection error norm through `cam` of detection `d` of joint `points[f][j]`, px;
/// `None` without the joint or the detection, or with the joint behind the camera.
fn residual_px(
    cam: &Camera,
    points: &[Vec<Option<Vector3<f64>>>],
    f: usize,
    j: usize,
    d: &Option<Detection>,
) -> Option<f64> {
    let x = points.get(f)?.get(j).copied().flatten()?;
    let (px, _) = (*d)?;
    (cam.depth(&x) > 0.0).then(|| (cam.project(&x) - px).norm())
}

/// The outlier thresholds of the refinement with `k1` free: half and a quarter of the gate,
/// then those of `ropts` below them.
///
/// Example: [the module's](crate::calibrate::distortion#example).
pub fn free_thresholds(gate_px: f64, ropts: &RefineOptions) -> Vec<f64> {
    let wide = [gate_px / 2.0, gate_px / 4.0];
    let below = wide[1];
    wide.into_iter()
        .chain(
            ropts
                .outlier_thresholds_px
                .iter()
                .copied()
                .filter(|&t| t < below),
        )
        .collect()
}

/// The report of a refinement `settled` whose passes ran with `mode`'s freedoms (in
/// [`DistortionMode::None`], with the free estimates of the probe and a warning per camera
/// whose `k1` it measures), and, in
/// [`DistortionMode::Auto`], the refinement with `k1` free or with the undetermined terms held
/// (refined once more with `ropts` on the detections of `every` that [`gated`] keeps; `None`
/// when `mode` is not `auto` or that solve failed: the caller keeps `settled`, and the report
/// says so).
///
/// Example: [the module's](crate::calibrate::distortion#example).
pub fn settle(
    mode: DistortionMode,
    settled: &Refinement,
    every: &DetectionGrid,
    ropts: &RefineOptions,
) -> (DistortionReport, Option<Refinement>, Vec<String>) {
    // `auto`: k1 freed once, from the settled rig; a failed solve keeps the settled rig.
    let gate_px = GATE_DIAGONAL_FRACTION
        * settled
            .rig
            .cameras
            .iter()
            .map(|c| c.image_size[0].hypot(c.image_size[1]))
            .fold(f64::INFINITY, f64::min);
    let detections = gated(&settled.rig, &settled.points, every, gate_px);
    let mut wide = ropts.clone();
    wide.outlier_thresholds_px = free_thresholds(gate_px, ropts);
    // `none`: the same refinement with k1 free, as a probe of the undistorted lens that the
    // rig is fitted to; its rig is not kept ([`super::diagnosis::undetermined_lens`] reads it).
    let probe = mode == DistortionMode::None;
    let freed = (mode == DistortionMode::Auto || probe).then(|| {
        let mut free = wide.clone();
        free.problem.intrinsics.k1 = Freedom::PerCamera;
        refine(&settled.rig, &detections, &free)
    });
    let mut warnings = Vec::new();
    let refined = match &freed {
        Some(Ok(r)) => r,
        Some(Err(e)) => {
            warnings.push(if probe {
                format!("the probe of the lens (the refinement with k1 free) failed ({e}); the undistorted lens is untested")
            } else {
                format!("the refinement with k1 free failed ({e}); every k1 is held")
            });
            settled
        }
        None => settled,
    };
    let sigma = |c: usize, k2: bool| {
        refined
            .report
            .uncertainty
            .as_ref()
            .and_then(|u| u.cameras.get(c))
            .and_then(|u| if k2 { u.k2 } else { u.k1 })
    };
    // Whether the refinement with k1 free ran: its figures are reported only then.
    let probed = matches!(&freed, Some(Ok(_)));
    let fx_free = |c: usize| {
        probed
            .then(|| {
                refined
                    .report
                    .uncertainty
                    .as_ref()
                    .and_then(|u| u.cameras.get(c))
                    .and_then(|u| u.fx_pct)
            })
            .flatten()
    };
    // The outlier rounds' factor on each camera's σ (the refinement with k1 free).
    let last_threshold = wide
        .outlier_thresholds_px
        .last()
        .copied()
        .unwrap_or(f64::INFINITY);
    let trim: Vec<Option<f64>> = if probed {
        residual_norms(&refined.rig, &refined.points, &detections)
            .iter()
            .map(|r| trimming_factor(r, last_threshold))
            .collect()
    } else {
        vec![None; refined.rig.len()]
    };
    let mut cameras: Vec<CameraDistortion> = refined
        .rig
        .cameras
        .iter()
        .enumerate()
        .map(|(c, cam)| CameraDistortion {
            camera: cam.name.clone(),
            k1: if probe {
                settled.rig.cameras[c].distortion.k1
            } else {
                cam.distortion.k1
            },
            k1_sigma: sigma(c, false),
            k1_estimate: cam.distortion.k1,
            k2: cam.distortion.k2,
            k2_sigma: sigma(c, true),
            held: probe.then(|| "--distortion none".to_string()),
            fx_sigma_pct_k1_free: fx_free(c),
            fx_px_k1_free: probed.then_some(cam.intrinsics.fx),
            fx_px: settled.rig.cameras[c].intrinsics.fx,
            trimming_factor: trim[c],
            k1_sigma_trimmed: sigma(c, false).zip(trim[c]).map(|(s, k)| s * k),
        })
        .collect();
    let mut again = None;
    if probe {
        // A lens that the detections measure: a hint, the rig is fitted without it.
        for d in &cameras {
            let Some(s) = d.k1_sigma.filter(|&s| s <= MAX_K1_SIGMA) else {
                continue;
            };
            let z2 = (d.k1_estimate / s).powi(2);
            if z2 > WALD_CRITICAL {
                warnings.push(format!(
                    "camera {}: the detections measure a radial distortion that --distortion none holds at 0: k1 = {:.3} ± {s:.3} with k1 free ((k1 / σ)² = {z2:.1} > {WALD_CRITICAL}); --distortion auto estimates it",
                    d.camera, d.k1_estimate
                ));
            }
        }
    } else if let Some(Err(_)) = &freed {
        for d in cameras.iter_mut() {
            d.held = Some("the refinement with k1 free failed; held".into());
        }
    } else if mode == DistortionMode::Auto {
        let mut rig: Rig = refined.rig.clone();
        let mut any = false;
        for (c, d) in cameras.iter_mut().enumerate() {
            let why = match d.k1_sigma {
                None => Some("the covariance does not determine it".to_string()),
                Some(s) if s > MAX_K1_SIGMA => Some(format!(
                    "undetermined: σ = {s:.3} > {MAX_K1_SIGMA} (the keypoints stay where the lens bends little)"
                )),
                Some(s) if (d.k1_estimate / s).powi(2) <= WALD_CRITICAL => Some(format!(
                    "not significant: (k1 / σ)² = {:.1} <= {WALD_CRITICAL} (k1 = {:.3} ± {s:.3})",
                    (d.k1_estimate / s).powi(2),
                    d.k1_estimate
                )),
                Some(_) => None,
            };
            if let Some(why) = why {
                if d.k1_sigma.is_none_or(|s| s > MAX_K1_SIGMA) {
                    warnings.push(format!(
                        "camera {}: radial distortion k1 {why}; held at 0",
                        d.camera
                    ));
                }
                d.held = Some(format!("{why}; held at 0"));
                d.k1 = 0.0;
                rig.cameras[c].distortion.k1 = 0.0;
                any = true;
            }
        }
        if !any {
            again = freed.and_then(|r| r.ok());
        } else if cameras.iter().all(|d| d.held.is_some()) {
            // Every k1 held at 0: the settled rig (fitted with k1 held) stands.
            for (d, cam) in cameras.iter_mut().zip(&settled.rig.cameras) {
                d.k1 = cam.distortion.k1;
            }
        } else {
            let mut held = wide.clone();
            held.problem.intrinsics.k1 = Freedom::Fixed;
            match refine(&rig, &detections, &held) {
                Ok(r) => again = Some(r),
                Err(e) => {
                    warnings.push(format!(
                        "the refinement with the undetermined k1 held failed ({e}); every k1 is held"
                    ));
                    for (d, cam) in cameras.iter_mut().zip(&settled.rig.cameras) {
                        d.k1 = cam.distortion.k1;
                        d.held.get_or_insert_with(|| "held with the others".into());
                    }
                }
            }
        }
    }
    let report = DistortionReport {
        mode,
        test: if probe {
            format!(
                "--distortion none: every k1 held at 0; probed once with k1 free per camera (σ from the covariance, the Wald statistic (k1 / σ)² against {WALD_CRITICAL}), the rig not kept"
            )
        } else {
            format!(
                "k1 free per camera, kept where (k1 / σ)² > {WALD_CRITICAL} (Wald form of the likelihood-ratio test, p = 0.001) and σ <= {MAX_K1_SIGMA}"
            )
        },
        cameras,
    };
    (report, again, warnings)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn modes_parse_and_free_what_they_name() {
        for (s, m, f) in [
            (
                "none",
                DistortionMode::None,
                (Freedom::Fixed, Freedom::Fixed),
            ),
            (
                "k1",
                DistortionMode::K1,
                (Freedom::PerCamera, Freedom::Fixed),
            ),
            (
                "k1k2",
                DistortionMode::K1K2,
                (Freedom::PerCamera, Freedom::PerCamera),
            ),
            (
                "auto",
                DistortionMode::Auto,
                (Freedom::PerCamera, Freedom::Fixed),
            ),
        ] {
            let parsed: DistortionMode = s.parse().unwrap();
            assert_eq!(parsed, m);
            assert_eq!(parsed.freedoms(), f);
        }
        assert!("k3".parse::<DistortionMode>().unwrap_err().contains("k1k2"));
    }

    #[test]
    fn the_gate_keeps_what_lies_within_it_of_the_settled_reprojection() {
        use crate::camera::{Camera, Intrinsics, Pose};
        use nalgebra::Vector2;
        let cam = Camera::new(
            "c",
            Intrinsics::new(600.0, 640.0, 360.0),
            Pose::identity(),
            [1280.0, 720.0],
        );
        let rig = Rig::new(vec![cam.clone()]);
        let x = Vector3::new(0.3, -0.1, 3.0);
        let behind = Vector3::new(0.0, 0.0, -3.0);
        let px = cam.project(&x);
        // Frame 0: joint 0 at its point, 1 at 19 px, 2 at 21 px, 3 with no point, 4 behind.
        let points = vec![vec![Some(x), Some(x), Some(x), None, Some(behind)]];
        let d = |dx: f64| Some((px + Vector2::new(dx, 0.0), 0.9));
        let every = vec![vec![vec![d(0.0), d(19.0), d(21.0), d(0.0), d(0.0)]]];
        let kept = gated(&rig, &points, &every, 20.0);
        let kept: Vec<bool> = kept[0][0].iter().map(Option::is_some).collect();
        assert_eq!(kept, [true, true, false, false, false]);
        assert_eq!(gated(&rig, &points, &every, 20.0)[0][0][1], d(19.0));
    }

    /// [`trimming_factor`] against the scatter of the skipped estimator it describes: a 2D
    /// location fitted to 2000 unit Gaussian points, the points farther than `t` from the
    /// estimate dropped and the estimate refitted to a fixed point. Over 400 draws, the plain
    /// σ (the kept points' spread over their count) is too small by κ, and κ times it matches
    /// the scatter; κ is the Gaussian's analytic value. Without the rounds (`t` infinite) κ is
    /// 1 and the plain σ is the scatter.
    #[test]
    fn the_trimming_factor_matches_the_scatter_of_the_trimmed_estimate() {
        use crate::synth::scene::gaussian;
        use nalgebra::Vector2;
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(15);
        for (t, analytic) in [
            (1.2f64, Some(3.15)),
            (2.0, Some(1.46)),
            (f64::INFINITY, None),
        ] {
            let (mut est, mut plain, mut kappa) = (Vec::new(), Vec::new(), Vec::new());
            for _ in 0..400 {
                let x: Vec<Vector2<f64>> = (0..2000)
                    .map(|_| Vector2::new(gaussian(&mut rng), gaussian(&mut rng)))
                    .collect();
                let mut m = x.iter().sum::<Vector2<f64>>() / x.len() as f64;
                for _ in 0..100 {
                    let kept: Vec<&Vector2<f64>> =
                        x.iter().filter(|p| (*p - m).norm() <= t).collect();
                    let next = kept.iter().copied().sum::<Vector2<f64>>() / kept.len() as f64;
                    let done = (next - m).norm() < 1e-12;
                    m = next;
                    if done {
                        break;
                    }
                }
                let r: Vec<f64> = x.iter().map(|p| (p - m).norm()).collect();
                let kept: Vec<f64> = x
                    .iter()
                    .filter(|p| (*p - m).norm() <= t)
                    .map(|p| p.x - m.x)
                    .collect();
                let var = kept.iter().map(|d| d * d).sum::<f64>() / kept.len() as f64;
                plain.push((var / kept.len() as f64).sqrt());
                kappa.push(trimming_factor(&r, t).expect("points within t"));
                est.push(m.x);
            }
            let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
            let scatter = (est.iter().map(|e| e * e).sum::<f64>() / est.len() as f64).sqrt();
            let (plain, kappa) = (mean(&plain), mean(&kappa));
            // 400 draws: the RMS of the estimates has a standard error of 3.5%.
            let ratio = scatter / (kappa * plain);
            assert!(
                (0.88..1.12).contains(&ratio),
                "t = {t}: scatter {scatter:.5}, plain σ {plain:.5}, κ {kappa:.3}"
            );
            match analytic {
                Some(a) => {
                    assert!(
                        (kappa / a - 1.0).abs() < 0.1,
                        "t = {t}: κ {kappa:.3} against {a}"
                    );
                    assert!(
                        scatter > 1.3 * plain,
                        "t = {t}: the plain σ is not too small"
                    );
                }
                None => assert_eq!(kappa, 1.0),
            }
        }
        assert_eq!(trimming_factor(&[3.0, 4.0], 1.0), None);
    }

    #[test]
    fn the_free_thresholds_shrink_from_the_gate_to_the_pass_thresholds() {
        let mut ropts = RefineOptions {
            outlier_thresholds_px: vec![4.8, 3.2, 2.4],
            ..RefineOptions::default()
        };
        assert_eq!(free_thresholds(60.0, &ropts), [30.0, 15.0, 4.8, 3.2, 2.4]);
        // A pass threshold above a quarter of the gate is left to the wide ones.
        ropts.outlier_thresholds_px = vec![20.0, 4.0];
        assert_eq!(free_thresholds(60.0, &ropts), [30.0, 15.0, 4.0]);
    }
}
