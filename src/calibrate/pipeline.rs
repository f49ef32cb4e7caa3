//! The whole calibration: every stage in order, each with its report, and the diagnoses that
//! stop a run rather than return a wrong rig.

use super::intrinsics::{FocalEstimate, estimate_focals};
use super::pairwise::{Correspondences, PairGeometry, correspondences, estimate_pair};
use super::structure::{Points, StructureReport, observation, triangulate_all, triangulate_frame};
use super::subject::{consistent_tracks, motion_extent, second_tracks, track_subjects};
use super::world_frame::{self, BodyModel, WorldFrameReport};
use super::{InitialRigReport, initial_rig};
use crate::camera::{Camera, Intrinsics, Rig};
use crate::io::openpose::Detections;
use crate::robust::loss::Loss;
use crate::solve::{
    BoneLengthOptions, Freedom, RefineOptions, RefineReport, ReprojectionOptions, refine,
};
use crate::{Error, Result};
use nalgebra::{Vector2, Vector3};
use rayon::prelude::*;
use serde::Serialize;

/// Settings of [`calibrate`].
#[derive(Clone, Debug)]
pub struct CalibrateOptions {
    /// Image size `[w, h]` of every camera, px (the principal point starts at the centre).
    pub image_sizes: Vec<[f64; 2]>,
    /// A keypoint is used when its confidence is above this. Default 0.3.
    pub confidence: f64,
    /// A known focal length for every camera, px (`--focal-px`). Default none.
    pub focal_px: Option<f64>,
    /// Known intrinsics per camera (`--intrinsics FILE`): kept fixed. Default none.
    pub intrinsics: Option<Vec<Intrinsics>>,
    /// RANSAC threshold on the Sampson distance, px. Default `0.6%` of the image diagonal
    /// (13 px at 1088 x 1920, 8.5 px at 1000 x 1000): about three times the noise of a good
    /// 2D detector at that resolution.
    pub sampson_threshold_px: Option<f64>,
    /// A camera pair needs this many correspondences. Default 30.
    pub min_correspondences: usize,
    /// Robust loss of the reprojection error in the refinement. Default soft-L1 at 5 px.
    pub loss: Loss,
    /// Outlier rejection thresholds of the refinement, px (Anipose-style), and the inlier
    /// threshold of the robust triangulation. Default `[30]`: on the Pose2Sim demo, `[20, 12]`
    /// gives a median relative rotation error of 1.71° against 1.66°.
    pub outlier_thresholds_px: Vec<f64>,
    /// The Gröbner-basis families (GB-2/3/4) of the Gröbner-basis pass: the last refinement
    /// pass once more with them next to the reprojection error, from the reprojection-only
    /// rig, kept only when the median reprojection error rises by under
    /// [`GC_MAX_REPROJECTION_RISE`] and [`GC_MIN_OBSERVATIONS_KEPT`] of the joints'
    /// observations stay reconstructed ([`GcPassReport`]). Default none. On the demo, GB-2 +
    /// GB-3 + GB-4 at weight 1 with the soft-L1 loss (as `gcpose calibrate --gc` sets it)
    /// lowered the median relative rotation error from 1.66° to 1.55° and the median focal
    /// error from 3.4% to 1.8%, at eleven times the run time (8.9 s); on the synthetic
    /// Human3.6M scene (10% uniform outliers) GB-2 drives the rig to a degenerate solution
    /// (29°, focal 87% off), and the pass is rejected.
    pub gc: Option<crate::solve::GcOptions>,
    /// Add the bone-length constancy family to the refinement (needs `body`). Default false.
    /// On the Pose2Sim demo it lowers the median relative rotation error from 1.66° to 1.56°
    /// and the worst focal error from 12.3% to 11.5%, at 1.3 times the run time; on the
    /// synthetic Human3.6M scene it biases the rig (worst rotation error 0.34° against 0.25°
    /// with the principal points given; from the true rig, camera 0's focal length comes out
    /// 2.3% short against 0.2% without the family, and 14% short at 200 frames).
    pub bone_length: bool,
    /// Known principal points `[cx, cy]` per camera, px (`--principal-point-px`), used in every
    /// stage instead of the image centres. Default none (image centres). Human motion seldom
    /// determines the principal point: on a straight walk, freeing it moves it by 100 px for a
    /// change of the cost at the noise level, and a principal point held `d` px from the truth
    /// tilts that camera by about `atan(d / f)`.
    pub principal_points: Option<Vec<[f64; 2]>>,
    /// How the focal lengths move in the refinement: one per camera ([`Freedom::PerCamera`],
    /// the default) or one shared by every camera ([`Freedom::Shared`]: cameras of one model
    /// at one zoom; they start at the median field of view of the initial rig, and move by
    /// one common number of pixels, so cameras of different image sizes keep their start's
    /// difference in pixels, not their ratio). Ignored when
    /// the focal length or the intrinsics are given. [`Freedom::Fixed`] is refused (give
    /// `focal_px`).
    pub focal: Freedom,
    /// How the principal point moves in the refinement: held at its start (the image centre
    /// or `principal_points`; [`Freedom::Fixed`], the default), one common offset for every
    /// camera ([`Freedom::Shared`]), or one per camera ([`Freedom::PerCamera`]).
    pub principal_point: Freedom,
    /// The final refinement pass, scaled to the noise that the second pass measured. Default
    /// on (Huber at 2 σ̂, thresholds 6, 4, 3 σ̂). On the synthetic Human3.6M scene with the
    /// principal points given it took the worst rotation error from 0.75° to 0.25°; on the
    /// Pose2Sim demo it changed the median relative rotation error by under 0.01°.
    pub final_pass: Option<FinalPass>,
    /// The motion pass: the 3D joints refined once more on the settled rig, under bone-length
    /// constancy and, when asked, temporal smoothness. Default on, bones only. `None` leaves
    /// the joints of the rig's refinement.
    pub motion: Option<MotionPass>,
    /// Free the radial distortion `k1` in the refinement. Default false.
    pub free_k1: bool,
    /// Which radial terms the refinement estimates per camera (issue 15; `free_k1` is
    /// [`super::distortion::DistortionMode::K1`]). Default `None`.
    pub distortion: super::distortion::DistortionMode,
    /// The body's keypoints for the world frame (scale, up, floor) and the bone-length family;
    /// `None` leaves the reconstruction's own scale and orientation, with a warning.
    pub body: Option<BodyModel>,
    /// Estimate each focal length's uncertainty from the profile of the bundle-adjustment cost
    /// (two more solves per camera, with every focal held, so they converge in a few
    /// iterations). Default true.
    pub focal_uncertainty: bool,
    /// Seed of every random choice (RANSAC). Default 0.
    pub seed: u64,
    /// A candidate initial rig from elsewhere (`calibrate --init ttr`: the TTR's), named:
    /// scored with the classical candidates of stage 4 by the same multi-view score, the
    /// better one starts the bundle adjustment ([`InitializationReport`]). Its scale and
    /// world frame do not matter. Default none.
    pub initial_candidate: Option<(String, Rig)>,
}

impl CalibrateOptions {
    /// Defaults for cameras of the given image sizes.
    pub fn new(image_sizes: Vec<[f64; 2]>) -> Self {
        Self {
            image_sizes,
            confidence: 0.3,
            focal_px: None,
            intrinsics: None,
            sampson_threshold_px: None,
            min_correspondences: 30,
            loss: Loss::SoftL1(5.0),
            outlier_thresholds_px: vec![30.0],
            gc: None,
            focal_uncertainty: true,
            bone_length: false,
            principal_points: None,
            final_pass: Some(FinalPass::default()),
            motion: Some(MotionPass::default()),
            principal_point: Freedom::Fixed,
            focal: Freedom::PerCamera,
            free_k1: false,
            distortion: super::distortion::DistortionMode::None,
            body: None,
            seed: 0,
            initial_candidate: None,
        }
    }

    /// Checks every field.
    pub fn validate(&self, num_cameras: usize) -> Result<()> {
        if self.image_sizes.len() != num_cameras {
            return Err(Error::Invalid(format!(
                "{} image sizes for {num_cameras} cameras",
                self.image_sizes.len()
            )));
        }
        for (c, s) in self.image_sizes.iter().enumerate() {
            if !(s[0] > 0.0 && s[1] > 0.0 && s[0].is_finite() && s[1].is_finite()) {
                return Err(Error::Invalid(format!(
                    "camera {c}: image size {s:?} is not positive"
                )));
            }
        }
        if !(0.0..1.0).contains(&self.confidence) {
            return Err(Error::Invalid(format!(
                "confidence must be in [0, 1), got {}",
                self.confidence
            )));
        }
        if let Some(f) = self.focal_px {
            if !(f.is_finite() && f > 0.0) {
                return Err(Error::Invalid(format!(
                    "--focal-px must be positive, got {f}"
                )));
            }
        }
        if let Some(k) = &self.intrinsics {
            if k.len() != num_cameras {
                return Err(Error::Invalid(format!(
                    "intrinsics for {} cameras, detections for {num_cameras}",
                    k.len()
                )));
            }
        }
        if let Some(pp) = &self.principal_points {
            if pp.len() != num_cameras {
                return Err(Error::Invalid(format!(
                    "principal points for {} cameras, detections for {num_cameras}",
                    pp.len()
                )));
            }
            for (c, (p, s)) in pp.iter().zip(&self.image_sizes).enumerate() {
                if !(p[0] > 0.0 && p[0] < s[0] && p[1] > 0.0 && p[1] < s[1]) {
                    return Err(Error::Invalid(format!(
                        "camera {c}: principal point {p:?} is not inside its {}x{} image",
                        s[0], s[1]
                    )));
                }
            }
        }
        if let Some(fp) = &self.final_pass {
            if !(fp.huber_sigmas.is_finite() && fp.huber_sigmas > 0.0)
                || fp
                    .threshold_sigmas
                    .iter()
                    .any(|k| !(k.is_finite() && *k > 0.0))
            {
                return Err(Error::Invalid(format!(
                    "final pass: the Huber scale and the thresholds must be positive multiples of σ, got {fp:?}"
                )));
            }
        }
        if self.focal == Freedom::Fixed {
            return Err(Error::Invalid(
                "the focal lengths are held only when given: set focal_px or the intrinsics".into(),
            ));
        }
        if let Some(m) = &self.motion {
            if m.bone_sigma_rel
                .is_some_and(|s| !(s.is_finite() && s > 0.0))
            {
                return Err(Error::Invalid(format!(
                    "motion pass: the bone-length σ must be a positive fraction, got {:?}",
                    m.bone_sigma_rel
                )));
            }
            if let Some(sm) = &m.smoothness {
                sm.validate()
                    .map_err(|e| Error::Invalid(format!("motion pass: {e}")))?;
            }
            if let Some(t) = &m.temporal {
                super::temporal::validate(t)
                    .map_err(|e| Error::Invalid(format!("motion pass: {e}")))?;
            }
        }
        self.loss.validate().map_err(Error::Invalid)?;
        Ok(())
    }
}

/// The final refinement pass: `σ̂` is the median reprojection error of the second pass
/// (median over cameras) over 1.1774, the median of the norm of a 2D Gaussian error of unit
/// σ per axis; the pass runs on every detection of the subject with a Huber loss at
/// `huber_sigmas` σ̂ and outlier rounds at `threshold_sigmas` σ̂.
#[derive(Clone, Debug, PartialEq)]
pub struct FinalPass {
    /// Huber scale in units of σ̂. Default 2.
    pub huber_sigmas: f64,
    /// Outlier thresholds in units of σ̂, decreasing. Default `[6, 4, 3]`.
    pub threshold_sigmas: Vec<f64>,
}

impl Default for FinalPass {
    fn default() -> Self {
        Self {
            huber_sigmas: 2.0,
            threshold_sigmas: vec![6.0, 4.0, 3.0],
        }
    }
}

/// The motion pass: once the rig is settled and in metres (after the world frame), the
/// subject's joints are refined with every camera held ([`crate::solve::Gauge::Rig`], the
/// intrinsics fixed), on the final pass's inliers with its robust loss, under bone-length
/// constancy and, when asked, temporal smoothness. The rig does not move, so these priors
/// cannot bias it (in the rig's refinement, bone-length constancy biases the synthetic
/// Human3.6M rig, see [`CalibrateOptions::bone_length`]); they only pull the joints towards
/// a rigid, smoothly moving body. On the synthetic Human3.6M scene (principal points given)
/// the bones take the mean joint error (after a similarity alignment) from 37 mm to 26 mm,
/// and the bones with smoothness at 20 m/s² (120 Hz) to 7 mm.
#[derive(Clone, Debug, PartialEq)]
pub struct MotionPass {
    /// Bone-length constancy (needs a body model): `σ` as a fraction of each bone's length,
    /// with a Huber loss at 3 σ. Default `Some(0.02)`.
    pub bone_sigma_rel: Option<f64>,
    /// Temporal smoothness of every joint's trajectory. Default `None` (it needs the frame
    /// rate).
    pub smoothness: Option<Smoothness>,
    /// A temporal filter of the joints after the pass (`--temporal`): Pose2Sim's Butterworth
    /// or the learned TER ([`super::temporal`]). Default `None`.
    pub temporal: Option<super::temporal::Temporal>,
}

impl Default for MotionPass {
    fn default() -> Self {
        Self {
            bone_sigma_rel: Some(0.02),
            smoothness: None,
            temporal: None,
        }
    }
}

/// Temporal smoothness in the motion pass: the second difference of each joint's trajectory
/// costs one pixel of reprojection error at `acceleration_m_s2 / frame_rate_hz²` metres, with
/// a Huber loss at 3 σ, so that an impact (a foot striking the floor) pulls linearly, not
/// quadratically. (A Cauchy loss at 3 σ took 20 iterations instead of 6 on the synthetic
/// Human3.6M scene, and ended at 13 mm of joint error instead of 7.)
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Smoothness {
    /// Frame rate of the synchronized cameras, Hz.
    pub frame_rate_hz: f64,
    /// Acceleration that costs as much as one pixel of reprojection error, m/s².
    pub acceleration_m_s2: f64,
}

impl Smoothness {
    /// Errors, naming the field, when the frame rate or the acceleration is not a positive
    /// number.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("frame rate (--fps)", self.frame_rate_hz),
            ("acceleration σ (--smooth)", self.acceleration_m_s2),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::Invalid(format!(
                    "the {name} must be positive, got {v}"
                )));
            }
        }
        Ok(())
    }

    /// The solver's smoothness family: σ of the second difference
    /// `acceleration_m_s2 / frame_rate_hz²` metres, Huber loss at 3 σ.
    pub fn family(&self) -> crate::solve::SmoothnessOptions {
        crate::solve::SmoothnessOptions {
            sigma_m: self.acceleration_m_s2 / (self.frame_rate_hz * self.frame_rate_hz),
            weight: 1.0,
            loss: Loss::Huber(3.0),
        }
    }
}

/// What the motion pass did.
#[derive(Clone, Debug, Serialize)]
pub struct MotionPassReport {
    /// Bone-length σ, fraction of the length (`None`: off).
    pub bone_sigma_rel: Option<f64>,
    /// The subject's bone lengths the pass estimated, metres, with the keypoint names.
    pub bone_lengths_m: Vec<(String, String, f64)>,
    /// Smoothness σ of the second difference per frame, metres (`None`: off).
    pub smoothness_sigma_m: Option<f64>,
    /// RMS reprojection error of the inliers before (the rig's refinement) and after, px.
    pub rms_px: [f64; 2],
    /// Wall time, seconds.
    pub time_s: f64,
}

/// A Gröbner-basis pass whose median reprojection error (every confident observation of the
/// reconstructed joints) rises above this factor of the reprojection-only pass's is rejected.
/// On the Pose2Sim demo GB-2 + GB-3 + GB-4 raised it by under 2%; on the synthetic Human3.6M
/// scene GB-2 drove the rig 29° and 87% (focal) off with a rise of 53%.
pub const GC_MAX_REPROJECTION_RISE: f64 = 1.1;

/// A Gröbner-basis pass that reconstructs fewer than this fraction of the reprojection-only
/// pass's joint observations is rejected (the degenerate synthetic rig kept 88%).
pub const GC_MIN_OBSERVATIONS_KEPT: f64 = 0.95;

/// The test of one focal length for the rig (`--focal shared`) against one per camera, on
/// the final pass's inliers: both fits are solved from the shared rig with the same loss, and
/// `2 (C_shared - C_free) / σ̂²` (σ̂² = 2 C_free / (m - n), the free fit's residual variance)
/// is a likelihood ratio, χ² with `cameras - 1` degrees of freedom when the cameras do share
/// a focal length and the errors are Gaussian. Keypoint errors are neither independent nor
/// Gaussian, so the statistic alone flags even identical cameras; the decision also needs the
/// free fit's focal lengths to spread apart ([`SHARED_FOCAL_WARN_SPREAD`],
/// [`SHARED_FOCAL_REFUSE_SPREAD`]).
#[derive(Clone, Debug, Serialize)]
pub struct SharedFocalTest {
    /// The likelihood-ratio statistic.
    pub statistic: f64,
    /// Its degrees of freedom, `cameras - 1`.
    pub dof: usize,
    /// The χ² quantile at 0.999 for `dof` (Wilson-Hilferty).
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
/// not share one focal length.
pub const SHARED_FOCAL_WARN_SPREAD: f64 = 0.10;

/// ... and by more than this, a diagnosis: forcing one focal length on cameras this different
/// bends the rig (four webcams 40% apart gave a rig 10.7° off).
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
fn shared_focal_test(
    rig: &Rig,
    detections: &crate::solve::Detections,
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

/// What the final refinement pass used.
#[derive(Clone, Debug, Serialize)]
pub struct FinalPassReport {
    /// The noise the second pass measured, px per axis.
    pub sigma_px: f64,
    /// Scale of its Huber loss, px.
    pub huber_px: f64,
    /// Its outlier thresholds, px.
    pub thresholds_px: Vec<f64>,
}

/// Every stage's figures.
#[derive(Clone, Debug, Default, Serialize)]
pub struct CalibrationReport {
    /// `ok`, or `failed` with `error` saying why.
    pub status: String,
    /// The diagnosis of a failed run.
    pub error: Option<String>,
    /// Camera names, in order.
    pub cameras: Vec<String>,
    /// Frames used.
    pub frames: usize,
    /// Per camera: how far the subject's keypoints move over the sequence (median RMS, px).
    pub subject_motion_px: Vec<f64>,
    /// When several people are in view: per camera, the track taken as the subject (0 the
    /// one started from the most confident person, 1 the other person's), chosen so that the
    /// views agree (the most RANSAC inliers of the pairwise fundamental matrices). Empty when
    /// every camera sees one person.
    pub subject_tracks: Vec<usize>,
    /// Stage 2: per pair, correspondences, RANSAC inliers and residual.
    pub pairs: Vec<PairGeometry>,
    /// Stage 3: focal estimates, with how well each is determined.
    pub focal: Vec<FocalEstimate>,
    /// Stage 4: the common field-of-view search, `[focal / larger image side, median
    /// reprojection px]` per candidate (empty when focal lengths were given).
    pub focal_search: Vec<[f64; 2]>,
    /// How well the bundle adjustment determines each focal length (with
    /// [`CalibrateOptions::focal_uncertainty`]).
    pub focal_uncertainty: Vec<FocalUncertainty>,
    /// Stage 4: relative poses and the rotation-averaging certificate.
    pub initial_rig: Option<InitialRigReport>,
    /// Stage 4, when [`CalibrateOptions::initial_candidate`] was given: which initial rig
    /// won and why.
    pub initialization: Option<InitializationReport>,
    /// Stage 5: triangulation.
    pub structure: Option<StructureReport>,
    /// Stage 6: left/right label swaps repaired between the two bundle-adjustment passes.
    pub swaps: Option<super::swaps::SwapReport>,
    /// Stage 6: the bundle adjustment, with per-camera reprojection statistics.
    pub refinement: Option<RefineReport>,
    /// The final pass's noise estimate and settings (`refinement` is that pass's report).
    pub final_pass: Option<FinalPassReport>,
    /// The Gröbner-basis pass, when the GC families were asked for.
    pub gc_pass: Option<GcPassReport>,
    /// With one focal length for the rig: the test of that assumption against the data.
    pub shared_focal_test: Option<SharedFocalTest>,
    /// Each camera's radial distortion with its σ, or why it was held (`--distortion`).
    pub distortion: Option<super::distortion::DistortionReport>,
    /// Stage 8: the motion pass on the settled rig, when it ran.
    pub motion_pass: Option<MotionPassReport>,
    /// Stage 8: the temporal filter after the motion pass (`--temporal`), when asked for.
    pub temporal: Option<super::temporal::TemporalReport>,
    /// Stage 7: the world frame.
    pub world_frame: Option<WorldFrameReport>,
    /// The final rig's reprojection error against every confident observation of the
    /// subject whose joint was reconstructed (outliers that the bundle adjustment dropped
    /// included), per camera and over all cameras.
    pub final_reprojection: Option<FinalReprojection>,
    /// Warnings from every stage.
    pub warnings: Vec<String>,
    /// Options that the data suggest (for instance one focal length for a rig whose cameras
    /// look alike); nothing is wrong with the run.
    pub hints: Vec<String>,
    /// Wall time of the whole run, seconds.
    pub time_s: f64,
}

/// Which initial rig started the bundle adjustment, when another candidate was given.
#[derive(Clone, Debug, Serialize)]
pub struct InitializationReport {
    /// `classical` or the candidate's name (`ttr`).
    pub chosen: String,
    /// The classical rig's multi-view score (median reprojection px), `None` when stage 4
    /// found no classical rig.
    pub classical_score_px: Option<f64>,
    /// The candidate's score, `None` when its joints do not triangulate in three views.
    pub candidate_score_px: Option<f64>,
    /// Why, in words.
    pub reason: String,
}

/// The profile uncertainty of one focal length.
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
/// each camera reports its share of it (the same relative σ).
fn focal_profile(
    rig: &Rig,
    detections: &crate::solve::Detections,
    ropts: &RefineOptions,
) -> Vec<FocalUncertainty> {
    let shared = ropts.problem.intrinsics.focal == Freedom::Shared;
    let mut fixed = ropts.clone();
    fixed.problem.intrinsics.focal = Freedom::Fixed;
    fixed.outlier_thresholds_px.clear();
    let cost = |r: &Rig| refine(r, detections, &fixed).ok().map(|x| x.report);
    let Some(base) = cost(rig) else {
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
        let (plus, minus) = (at(PROFILE_STEP)?, at(-PROFILE_STEP)?);
        // The cost's curvature in the relative focal change.
        let k = (plus - 2.0 * base.final_cost + minus) / (PROFILE_STEP * PROFILE_STEP);
        Some(if k > 0.0 {
            (var / k).sqrt()
        } else {
            f64::INFINITY
        })
    };
    let every: Vec<usize> = (0..rig.len()).collect();
    let common = if shared { profile(&every) } else { None };
    every
        .iter()
        .filter_map(|&c| {
            let f = rig.cameras[c].intrinsics.fx;
            let rel = if shared { common? } else { profile(&[c])? };
            Some(FocalUncertainty {
                camera: rig.cameras[c].name.clone(),
                focal_px: f,
                sigma_px: rel * f,
                sigma_pct: 100.0 * rel,
            })
        })
        .collect()
}

/// The final reprojection figures.
#[derive(Clone, Debug, Default, Serialize)]
pub struct FinalReprojection {
    /// Per camera: median reprojection error, px.
    pub median_px: Vec<Option<f64>>,
    /// Per camera: observations compared.
    pub observations: Vec<usize>,
    /// Over every observation of every camera: median, px.
    pub overall_median_px: Option<f64>,
}

/// Reprojection of the reconstructed joints against every confident observation.
fn final_reprojection(
    rig: &Rig,
    det: &Detections,
    subjects: &[Vec<Option<usize>>],
    points: &[Vec<Option<Vector3<f64>>>],
    tau: f64,
) -> FinalReprojection {
    let mut per: Vec<Vec<f64>> = vec![Vec::new(); rig.len()];
    for (f, frame) in points.iter().enumerate() {
        for (j, p) in frame.iter().enumerate() {
            let Some(p) = p else { continue };
            for (c, errs) in per.iter_mut().enumerate() {
                if let Some((px, _)) = observation(det, subjects, c, f, j, tau) {
                    errs.push((rig.cameras[c].project(p) - px).norm());
                }
            }
        }
    }
    FinalReprojection {
        observations: per.iter().map(Vec::len).collect(),
        overall_median_px: crate::check::median(&mut per.concat()),
        median_px: per
            .into_iter()
            .map(|mut v| crate::check::median(&mut v))
            .collect(),
    }
}

/// A field-of-view search whose candidates' scores (the median multi-view reprojection error)
/// all lie within this ratio of each other has not determined the field of view. On a
/// two-camera ring (`gcpose synth --rig ring:2`) they span 1.2723 to 1.2738 px (0.12%), and the
/// rig built on its pick was 15° off; on the Pose2Sim demo they span 16 to 28 px.
pub const FLAT_SEARCH_RATIO: f64 = 0.02;

/// A camera whose final median reprojection error exceeds this fraction of its image
/// diagonal is not calibrated: the rig is wrong for it, whatever the other cameras show. On
/// the Pose2Sim demo every camera ends below 0.4% (4 to 8 px of 2200).
pub const MAX_CAMERA_REPROJECTION_FRACTION: f64 = 0.03;

/// A camera whose final median reprojection error exceeds this many times the median of the
/// other cameras' (and 1% of its image diagonal) disagrees with the rest of the rig.
pub const MAX_CAMERA_REPROJECTION_RATIO: f64 = 4.0;

/// A camera whose last bundle-adjustment round kept fewer than this fraction of its
/// confident observations of the reconstructed joints fits only the few that agree with a
/// wrong pose. On the Pose2Sim demo every camera keeps over 80%; on the demo with every third
/// frame of cam1 and every fourth of cam4 deleted, cam3 kept 35 of 990 while its median
/// against all of them was 693 px.
pub const MIN_CAMERA_KEPT_FRACTION: f64 = 0.25;

/// The diagnosis of a final rig that its own figures show to be wrong for a camera: a median
/// reprojection error far above the image's scale or the other cameras', or a bundle
/// adjustment that kept only a small share of the camera's observations (`kept[c]`, against
/// `fr.observations[c]`). `None` when every camera is consistent with its detections.
fn bad_camera(
    fr: &FinalReprojection,
    kept: &[usize],
    diag: &[f64],
    names: &[String],
) -> Option<Error> {
    let medians: Vec<Option<f64>> = fr.median_px.clone();
    for (c, m) in medians.iter().enumerate() {
        let Some(m) = *m else { continue };
        let mut others: Vec<f64> = medians
            .iter()
            .enumerate()
            .filter(|&(k, _)| k != c)
            .filter_map(|(_, v)| *v)
            .collect();
        let others = crate::check::median(&mut others);
        let kept_fraction = kept
            .get(c)
            .map(|&k| k as f64 / fr.observations[c].max(1) as f64);
        let far = m > MAX_CAMERA_REPROJECTION_FRACTION * diag[c]
            || others.is_some_and(|o| m > MAX_CAMERA_REPROJECTION_RATIO * o && m > 0.01 * diag[c]);
        let starved = kept_fraction.is_some_and(|f| f < MIN_CAMERA_KEPT_FRACTION);
        if far || starved {
            return Some(Error::Degenerate(format!(
                "camera {}: the final rig is wrong for it: its median reprojection error over {} confident detections of the subject is {m:.1} px ({}), and the bundle adjustment kept {} of them ({:.0}%); the other cameras agree with their detections. Check that this camera's frames are synchronized with the others' and show the same person; --seed changes the random samples of the pairwise geometry",
                names.get(c).map_or_else(|| c.to_string(), String::clone),
                fr.observations[c],
                others.map_or_else(
                    || "no other camera to compare".to_string(),
                    |o| format!("the other cameras' median is {o:.1} px")
                ),
                kept.get(c).copied().unwrap_or(0),
                100.0 * kept_fraction.unwrap_or(0.0),
            )));
        }
    }
    None
}

/// A finished calibration.
#[derive(Clone, Debug)]
pub struct Calibration {
    /// The rig (metres, z up, origin on the floor when a body model was given).
    pub rig: Rig,
    /// The subject's joints `[frame][keypoint]`, same frame.
    pub points: Vec<Vec<Option<Vector3<f64>>>>,
    /// The report.
    pub report: CalibrationReport,
}

/// A run that stopped with a diagnosis: the error and the report up to that point.
#[derive(Debug)]
pub struct CalibrationFailure {
    /// What went wrong.
    pub error: Error,
    /// Every stage that ran.
    pub report: CalibrationReport,
}

fn fail(
    mut report: CalibrationReport,
    error: Error,
    start: std::time::Instant,
) -> Box<CalibrationFailure> {
    report.status = "failed".into();
    report.error = Some(error.to_string());
    report.time_s = start.elapsed().as_secs_f64();
    Box::new(CalibrationFailure { error, report })
}

/// A static subject moves less than this fraction of the image diagonal (per keypoint, RMS)
/// in every camera: its keypoints give only as many distinct correspondences as the layout has
/// keypoints, which cannot determine a rig with unknown intrinsics.
pub const STATIC_FRACTION: f64 = 0.005;

/// A focal length whose profile uncertainty (one σ, percent) exceeds this is not determined by
/// the detections: a diagnosis. The Pose2Sim demo's are 0.9-1.3%; the 20-frame cut of the
/// synthetic Human3.6M scene has 7-117%, with a rig 42° off.
pub const MAX_FOCAL_SIGMA_PCT: f64 = 20.0;

/// Per-camera focal lengths within this ratio of each other, with one image size, make
/// `calibrate` suggest one focal length for the rig. The Pose2Sim demo's four identical cameras
/// come out 9% apart (the reference's agree within 0.5%).
pub const SIMILAR_FOCAL_RATIO: f64 = 1.15;

/// A free principal point that ends farther than this fraction of the larger image side from
/// the image centre is a diagnosis (lenses put it within a few percent). On the Pose2Sim
/// demo, `--principal-point shared` drove it 820 px off, with a rig 45° wrong.
pub const MAX_PRINCIPAL_POINT_OFFSET: f64 = 0.1;

/// The refinement's input `[camera][frame][keypoint]`: the subject's confident observations,
/// only the inliers (`inliers[c][f][j]`) when given.
fn gather(
    det: &Detections,
    subjects: &[Vec<Option<usize>>],
    inliers: Option<&[Vec<Vec<bool>>]>,
    tau: f64,
) -> crate::solve::Detections {
    (0..det.num_cameras())
        .map(|c| {
            (0..det.frames.len())
                .map(|f| {
                    (0..det.num_keypoints)
                        .map(|j| {
                            if inliers.is_none_or(|i| i[c][f][j]) {
                                observation(det, subjects, c, f, j, tau)
                            } else {
                                None
                            }
                        })
                        .collect()
                })
                .collect()
        })
        .collect()
}

/// The motion pass ([`MotionPass`]) on `rig`, which is held (`points` are the rig's
/// refinement's joints, for the RMS before); `None` when it has nothing to add (no body
/// model: neither bones nor a metric scale for the smoothness).
fn motion_pass(
    rig: &Rig,
    points: &Points,
    detections: &crate::solve::Detections,
    ropts: &RefineOptions,
    pass: &MotionPass,
    body: Option<&BodyModel>,
    layout: Option<crate::layout::Layout>,
) -> Result<Option<(Points, MotionPassReport)>> {
    let Some(body) = body else {
        return Ok(None);
    };
    if pass.bone_sigma_rel.is_none() && pass.smoothness.is_none() {
        return Ok(None);
    }
    let start = std::time::Instant::now();
    let mut o = ropts.clone();
    o.problem.gauge = crate::solve::Gauge::Rig;
    o.problem.intrinsics = crate::solve::IntrinsicsOptions {
        focal: Freedom::Fixed,
        principal_point: Freedom::Fixed,
        k1: Freedom::Fixed,
        k2: Freedom::Fixed,
        ..crate::solve::IntrinsicsOptions::default()
    };
    // Camera-only families are constant on a held rig.
    o.problem.gc = None;
    o.problem.sampson = None;
    o.outlier_thresholds_px.clear();
    o.problem.bone_length = pass.bone_sigma_rel.map(|s| BoneLengthOptions {
        sigma_rel: s,
        ..body.bone_length_family()
    });
    o.problem.smoothness = pass.smoothness.map(|s| s.family());
    let smoothness_sigma_m = o.problem.smoothness.map(|s| s.sigma_m);
    let r = refine(rig, detections, &o)?;
    let name = |k: usize| {
        layout
            .and_then(|l| l.keypoint_names().get(k).copied())
            .map_or_else(|| k.to_string(), str::to_string)
    };
    let bone_lengths_m = if o.problem.bone_length.is_some() {
        body.bones
            .iter()
            .zip(&r.bone_lengths)
            .map(|(&(a, c, _), &l)| (name(a), name(c), l))
            .collect()
    } else {
        Vec::new()
    };
    let report = MotionPassReport {
        bone_sigma_rel: pass.bone_sigma_rel,
        bone_lengths_m,
        smoothness_sigma_m,
        rms_px: [
            rms_px(rig, points, detections),
            rms_px(rig, &r.points, detections),
        ],
        time_s: start.elapsed().as_secs_f64(),
    };
    Ok(Some((r.points, report)))
}

/// RMS reprojection error (px) of `points` over the detections whose joint is estimated.
fn rms_px(
    rig: &Rig,
    points: &[Vec<Option<Vector3<f64>>>],
    detections: &crate::solve::Detections,
) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for (frames, cam) in detections.iter().zip(&rig.cameras) {
        for (joints, pts) in frames.iter().zip(points) {
            for (d, p) in joints.iter().zip(pts) {
                if let (Some((px, _)), Some(p)) = (d, p) {
                    sum += (cam.project(p) - px).norm_squared();
                    n += 1;
                }
            }
        }
    }
    (sum / n.max(1) as f64).sqrt()
}

/// At most this many frames, evenly spaced, score a candidate rig of the field-of-view search
/// ([`multiview_score`]): a median over 300 frames of 17 to 25 joints seen by three or more
/// cameras is one over thousands of observations, and a long take (2700 frames) then costs
/// no more to score than a short one.
pub const SCORE_FRAMES: usize = 300;

/// How well a rig explains all views at once: the median reprojection error (px) of the
/// joints that three or more cameras see (both cameras of a stereo pair), triangulated
/// robustly, over at most
/// [`SCORE_FRAMES`] evenly spaced frames (`None` without such joints).
fn multiview_score(
    rig: &Rig,
    det: &Detections,
    subjects: &[Vec<Option<usize>>],
    tau: f64,
    thr: f64,
) -> Option<f64> {
    let nf = det.frames.len();
    // Three views over-determine a joint more than two; a stereo pair has only two.
    let min_views = 3.min(rig.len());
    let frames: Vec<usize> = (0..nf).step_by(nf.div_ceil(SCORE_FRAMES).max(1)).collect();
    let mut errs: Vec<f64> = frames
        .into_par_iter()
        .flat_map_iter(|f| {
            triangulate_frame(rig, det, subjects, f, tau, thr)
                .into_iter()
                .filter_map(move |(j, t)| {
                    let p = t.point?;
                    (t.views.len() >= min_views).then(|| {
                        t.views
                            .into_iter()
                            .filter_map(move |(c, inlier)| {
                                let (px, _) = observation(det, subjects, c, f, j, tau)?;
                                let e = (rig.cameras[c].project(&p) - px).norm();
                                Some(if inlier { e } else { e.max(thr) })
                            })
                            .collect::<Vec<_>>()
                    })
                })
                .flatten()
        })
        .collect();
    if errs.is_empty() {
        return None;
    }
    errs.sort_by(f64::total_cmp);
    Some(errs[errs.len() / 2])
}

/// Calibrates a rig from detections alone. See the module documentation of
/// [`crate::calibrate`] for the stages.
pub fn calibrate(
    det: &Detections,
    opts: &CalibrateOptions,
) -> std::result::Result<Calibration, Box<CalibrationFailure>> {
    calibrate_with_progress(det, opts, &mut |_| {})
}

/// [`calibrate`], calling `progress` with a one-line description as each stage starts.
pub fn calibrate_with_progress(
    det: &Detections,
    opts: &CalibrateOptions,
    progress: &mut dyn FnMut(&str),
) -> std::result::Result<Calibration, Box<CalibrationFailure>> {
    let start = std::time::Instant::now();
    let n = det.num_cameras();
    let mut report = CalibrationReport {
        status: "running".into(),
        // Camera names from the keypoint folders, less OpenPose's `_json` suffix.
        cameras: det
            .cameras
            .iter()
            .map(|c| c.name.strip_suffix("_json").unwrap_or(&c.name).to_string())
            .collect(),
        frames: det.frames.len(),
        ..CalibrationReport::default()
    };
    if n < 2 {
        return Err(fail(
            report,
            Error::Degenerate(format!(
                "{n} camera folder(s) in {}: calibration needs at least two cameras",
                det.folder.display()
            )),
            start,
        ));
    }
    if let Err(e) = super::validate::validate_input(det, opts) {
        return Err(fail(report, e, start));
    }
    // Keypoints that do not lie in the declared images: a wrong image size (or keypoints
    // that are not pixels) would be fitted with a wrong principal point and field of view.
    if let Err(e) = det.check_image_extent(&opts.image_sizes, opts.confidence) {
        return Err(fail(report, e, start));
    }
    let sizes = &opts.image_sizes;
    let diag: Vec<f64> = sizes
        .iter()
        .map(|s| (s[0] * s[0] + s[1] * s[1]).sqrt())
        .collect();
    let tau = opts.confidence;

    // 1. Subjects.
    progress(&format!(
        "[1/8] subjects: {n} cameras, {} frames",
        det.frames.len()
    ));
    // The RANSAC threshold of camera pair (i, j) on the Sampson distance, px.
    let sampson_threshold = |i: usize, j: usize| {
        opts.sampson_threshold_px
            .unwrap_or(0.006 * 0.5 * (diag[i] + diag[j]))
    };
    let mut subjects = track_subjects(det, &diag, tau);
    // Several people: the subject must be the same person in every view.
    let second = second_tracks(det, &subjects, tau);
    if second.iter().any(Option::is_some) {
        let (s, chosen) = consistent_tracks(
            det,
            &subjects,
            &second,
            &sampson_threshold,
            tau,
            opts.min_correspondences,
            opts.seed,
        );
        subjects = s;
        report.subject_tracks = chosen;
    }
    report.subject_motion_px = motion_extent(det, &subjects, tau);
    if report
        .subject_motion_px
        .iter()
        .zip(&diag)
        .all(|(m, d)| *m < STATIC_FRACTION * d)
    {
        let e = Error::Degenerate(format!(
            "the subject is static: its keypoints move at most {:.1} px (RMS) over {} frames; a still pose gives only as many distinct points as the layout has keypoints, too few to calibrate cameras with unknown intrinsics. Record the person walking through the scene",
            report.subject_motion_px.iter().cloned().fold(0.0, f64::max),
            det.frames.len()
        ));
        return Err(fail(report, e, start));
    }

    // 2. Pairwise geometry.
    progress(&format!(
        "[2/8] RANSAC F for {} camera pairs",
        n * (n - 1) / 2
    ));
    let mut corr: Vec<Correspondences> = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            let c = correspondences(det, &subjects, i, j, tau);
            let g = estimate_pair(
                i,
                j,
                &c,
                sampson_threshold(i, j),
                opts.min_correspondences,
                opts.seed,
            );
            if let Some(why) = &g.failure {
                report.warnings.push(format!(
                    "pair {} - {}: {why}",
                    report.cameras[i], report.cameras[j]
                ));
            }
            report.pairs.push(g);
            corr.push(c);
        }
    }

    // 3. Intrinsics.
    progress("[3/8] focal lengths from the fundamental matrices");
    let given: Vec<Option<f64>> = (0..n)
        .map(|c| opts.intrinsics.as_ref().map(|k| k[c].fx).or(opts.focal_px))
        .collect();
    let centres: Vec<Vector2<f64>> = (0..n)
        .map(|c| match (&opts.intrinsics, &opts.principal_points) {
            (Some(k), _) => Vector2::new(k[c].cx, k[c].cy),
            (None, Some(p)) => Vector2::new(p[c][0], p[c][1]),
            (None, None) => Vector2::new(sizes[c][0] / 2.0, sizes[c][1] / 2.0),
        })
        .collect();
    report.focal = estimate_focals(&report.pairs, sizes, &centres, &given);
    let intrinsics: Vec<Intrinsics> = (0..n)
        .map(|c| match &opts.intrinsics {
            Some(k) => k[c],
            None => Intrinsics::new(report.focal[c].focal_px, centres[c].x, centres[c].y),
        })
        .collect();

    progress(
        "[4/8] initial rig: rotation averaging (SDP), translation averaging (LUD), field-of-view search",
    );
    // 4. Initial rig. The focal lengths from two-view geometry are fragile on human keypoints
    // (Bougnoux's formula scatters by tens of percent), so a common field of view is also
    // searched, each candidate scored by how well the rig it yields explains all views at once:
    // the median reprojection error of joints triangulated from three or more cameras.
    let thr0 = opts
        .outlier_thresholds_px
        .first()
        .copied()
        .unwrap_or(20.0)
        .max(0.01 * diag[0]);
    let rig_for = |scale: Option<f64>| -> Option<(Rig, InitialRigReport, f64)> {
        let k: Vec<Intrinsics> = match scale {
            None => intrinsics.clone(),
            Some(s) => (0..n)
                .map(|c| {
                    Intrinsics::new(s * sizes[c][0].max(sizes[c][1]), centres[c].x, centres[c].y)
                })
                .collect(),
        };
        let (rig, rep) = initial_rig(&report.cameras, sizes, &k, &report.pairs, &corr).ok()?;
        let score = multiview_score(&rig, det, &subjects, tau, thr0)?;
        Some((rig, rep, score))
    };
    let mut best = rig_for(None);
    let mut searched = Vec::new();
    if given.iter().all(Option::is_none) {
        let (lo, hi) = (0.4f64, 2.5f64);
        let steps = 14;
        for k in 0..steps {
            let s = lo * (hi / lo).powf(k as f64 / (steps - 1) as f64);
            if let Some(cand) = rig_for(Some(s)) {
                searched.push([s, cand.2]);
                if best.as_ref().is_none_or(|b| cand.2 < b.2) {
                    best = Some(cand);
                }
            }
        }
    }
    // A search whose every candidate explains the views equally has found nothing: the
    // detections do not determine the field of view (two cameras whose optical axes meet, as a
    // stereo pair aimed at one subject does, cannot; nor can a degenerate motion), and any rig
    // built on a focal length picked from it is a guess that the focal profile does not flag.
    let flat = searched.len() >= 3 && {
        let (lo, hi) = searched.iter().fold((f64::INFINITY, 0.0f64), |(a, b), s| {
            (a.min(s[1]), b.max(s[1]))
        });
        hi <= (1.0 + FLAT_SEARCH_RATIO) * lo
    };
    report.focal_search = searched;
    if flat {
        let (lo, hi) = report
            .focal_search
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), s| {
                (a.min(s[1]), b.max(s[1]))
            });
        let e = Error::Degenerate(format!(
            "the detections do not determine the field of view: every focal length from 0.4 to 2.5 times the image side explains the views equally (median reprojection {lo:.3} to {hi:.3} px){}; give --focal-px or --intrinsics",
            if n == 2 {
                ": two cameras whose optical axes meet, as a stereo pair aimed at one subject, cannot determine a focal length from their epipolar geometry"
            } else {
                ""
            }
        ));
        return Err(fail(report, e, start));
    }
    let mut candidate_rig: Option<Rig> = None;
    if let Some((name, cand)) = &opts.initial_candidate {
        let score = multiview_score(cand, det, &subjects, tau, thr0);
        let classical = best.as_ref().map(|b| b.2);
        let wins = match (score, classical) {
            (Some(s), Some(c)) => s < c,
            (Some(_), None) => true,
            (None, _) => false,
        };
        let reason = match (score, classical) {
            (Some(s), Some(c)) => format!(
                "median multi-view reprojection {s:.2} px ({name}) against {c:.2} px (classical)"
            ),
            (Some(s), None) => format!("no classical rig; {name} scores {s:.2} px"),
            (None, _) => format!("the {name} rig triangulates no joint in three views"),
        };
        report.initialization = Some(InitializationReport {
            chosen: if wins {
                name.clone()
            } else {
                "classical".into()
            },
            classical_score_px: classical,
            candidate_score_px: score,
            reason,
        });
        if wins {
            // The candidate, named as the detections' cameras; the classical stage-4 report
            // stays as a record of what it found.
            let rig = Rig::new(
                cand.cameras
                    .iter()
                    .zip(&report.cameras)
                    .map(|(c, n)| Camera {
                        name: n.clone(),
                        ..c.clone()
                    })
                    .collect(),
            );
            report.initial_rig = best.take().map(|b| b.1);
            candidate_rig = Some(rig);
        }
    }
    let mut rig0 = if let Some(rig) = candidate_rig {
        rig
    } else {
        let Some((rig0, rig_report, _)) = best else {
            let e = initial_rig(&report.cameras, sizes, &intrinsics, &report.pairs, &corr)
                .err()
                .unwrap_or_else(|| {
                    Error::Degenerate(
                        "no focal length gave a rig whose joints triangulate in three or more views (both views of a stereo pair)"
                            .into(),
                    )
                });
            return Err(fail(report, e, start));
        };
        if !rig_report.rotation_averaging.tight {
            report.warnings.push(format!(
                "the rotation-averaging relaxation is not tight (dual certificate λ_min = {:.2e}, gap up to {:.2e}): the relative rotations disagree",
                rig_report.rotation_averaging.certificate_min_eigenvalue,
                rig_report.rotation_averaging.duality_gap
            ));
        }
        report.initial_rig = Some(rig_report);
        rig0
    };

    // Cross-view subject selection now that a geometry exists.
    if let Ok(s) = crate::check::select_subjects_from(&rig0, det, tau, &subjects) {
        subjects = s;
    }

    // 5. Structure.
    progress("[5/8] robust triangulation");
    let (_, inliers, structure) = triangulate_all(&rig0, det, &subjects, tau, thr0);
    report.structure = Some(structure);

    progress("[6/8] bundle adjustment (three passes)");
    // 6. Refinement: reprojection (+ bone lengths) with the focal lengths free.
    let detections = gather(det, &subjects, Some(&inliers), tau);
    let mut ropts = RefineOptions::default();
    ropts.problem.intrinsics.focal = if opts.intrinsics.is_some() || opts.focal_px.is_some() {
        Freedom::Fixed
    } else {
        opts.focal
    };
    if ropts.problem.intrinsics.focal == Freedom::Shared {
        // One focal length for every camera (one field of view where the image sizes differ):
        // start them all at the initial rig's median.
        let mut fov: Vec<f64> = rig0
            .cameras
            .iter()
            .zip(sizes)
            .map(|(c, s)| c.intrinsics.fx / s[0].max(s[1]))
            .collect();
        if let Some(m) = crate::check::median(&mut fov) {
            for (c, s) in rig0.cameras.iter_mut().zip(sizes) {
                let f = m * s[0].max(s[1]);
                c.intrinsics.fx = f;
                c.intrinsics.fy = f;
            }
        }
    }
    if opts.intrinsics.is_none() {
        ropts.problem.intrinsics.principal_point = opts.principal_point;
    }
    if opts.free_k1 && opts.intrinsics.is_none() {
        ropts.problem.intrinsics.k1 = Freedom::PerCamera;
    }
    // Issue 15 hook (distortion stage, src/calibrate/distortion.rs): the radial terms' freedoms.
    // `auto` frees k1 only on the settled rig, in its own stage below.
    if opts.distortion.frees_from_the_first_pass() && opts.intrinsics.is_none() {
        (ropts.problem.intrinsics.k1, ropts.problem.intrinsics.k2) = opts.distortion.freedoms();
    }
    ropts.problem.reprojection = Some(ReprojectionOptions {
        loss: opts.loss,
        ..ReprojectionOptions::default()
    });
    if let Some(b) = opts.body.as_ref().filter(|_| opts.bone_length) {
        // σ is 2% of each bone's length: the residual is relative, so the reconstruction's
        // arbitrary units before the world-frame step do not matter.
        ropts.problem.bone_length = Some(b.bone_length_family());
    }
    ropts.outlier_thresholds_px = opts.outlier_thresholds_px.clone();
    ropts.min_confidence = tau;
    let mut refined = match refine(&rig0, &detections, &ropts) {
        Ok(r) => r,
        Err(e) => return Err(fail(report, e, start)),
    };
    // Second pass: the first rig's inlier sets were chosen on a rough geometry; choose them
    // again on the refined rig (subjects too), repair left/right label swaps against the
    // refined joints, and refine once more from it.
    if let Ok(s) = crate::check::select_subjects_from(&refined.rig, det, tau, &subjects) {
        subjects = s;
    }
    let mut repaired = det.clone();
    if let Some(b) = &opts.body {
        let median = refined
            .report
            .cameras
            .iter()
            .filter_map(|c| c.median_px)
            .fold(0.0, f64::max);
        report.swaps = Some(super::swaps::repair_swaps(
            &refined.rig,
            &mut repaired,
            &subjects,
            &refined.points,
            &b.left_right,
            tau,
            2.0 * median,
        ));
    }
    let det = &repaired;
    let (_, inliers, structure) = triangulate_all(&refined.rig, det, &subjects, tau, thr0);
    report.structure = Some(structure);
    let detections = gather(det, &subjects, Some(&inliers), tau);
    match refine(&refined.rig, &detections, &ropts) {
        Ok(r) => refined = r,
        Err(e) => report.warnings.push(format!(
            "second refinement pass failed, keeping the first: {e}"
        )),
    }
    // Final pass: the robust loss and the shrinking outlier thresholds scaled to the noise
    // the second pass measured, on every detection of the subject (the rounds choose the
    // inliers again, so the gate of the rough robust triangulation no longer binds).
    let mut profile_detections = refined.inliers.clone();
    let mut profile_opts = ropts.clone();
    // Every confident detection of the subject, for the final and the Gröbner-basis passes.
    let every = gather(det, &subjects, None, tau);
    if let Some(fp) = &opts.final_pass {
        let mut medians: Vec<f64> = refined
            .report
            .cameras
            .iter()
            .filter_map(|c| c.median_px)
            .collect();
        medians.sort_by(f64::total_cmp);
        if let Some(&m) = medians.get(medians.len() / 2) {
            // The median of the norm of a 2D isotropic Gaussian error is 1.1774 σ.
            let sigma = (m / 1.1774).max(0.1);
            let mut fopts = ropts.clone();
            fopts.problem.reprojection = Some(ReprojectionOptions {
                loss: Loss::Huber(fp.huber_sigmas * sigma),
                ..ReprojectionOptions::default()
            });
            fopts.outlier_thresholds_px = fp.threshold_sigmas.iter().map(|k| k * sigma).collect();
            match refine(&refined.rig, &every, &fopts) {
                Ok(r) => {
                    report.final_pass = Some(FinalPassReport {
                        sigma_px: sigma,
                        huber_px: fp.huber_sigmas * sigma,
                        thresholds_px: fopts.outlier_thresholds_px.clone(),
                    });
                    profile_detections = r.inliers.clone();
                    profile_opts = fopts;
                    refined = r;
                }
                Err(e) => report.warnings.push(format!(
                    "final refinement pass failed, keeping the second: {e}"
                )),
            }
        }
    }
    // Issue 15 hook (distortion stage): keep only the radial terms the data determine.
    if opts.distortion != super::distortion::DistortionMode::None && opts.intrinsics.is_none() {
        let (rep, held, warnings) = super::distortion::settle(
            opts.distortion,
            &refined,
            &profile_detections,
            &profile_opts,
        );
        if let Some(r) = held {
            profile_detections = r.inliers.clone();
            profile_opts.problem.intrinsics.k1 = Freedom::Fixed;
            refined = r;
        }
        report.warnings.extend(warnings);
        report.distortion = Some(rep);
    }
    // The Gröbner-basis pass: the last pass once more with the GC families next to the
    // reprojection error, from the reprojection-only rig; kept only when it stays with the
    // detections (an algebraic family can drive a rig to a degenerate solution that fits
    // them worse).
    if let Some(gc) = &opts.gc {
        progress("Gröbner-basis pass: the last pass with the GC families");
        let pass_start = std::time::Instant::now();
        let mut gopts = profile_opts.clone();
        gopts.problem.gc = Some(gc.clone());
        let without = final_reprojection(&refined.rig, det, &subjects, &refined.points, tau);
        match refine(&refined.rig, &every, &gopts) {
            Ok(r) => {
                let with = final_reprojection(&r.rig, det, &subjects, &r.points, tau);
                let count = |f: &FinalReprojection| f.observations.iter().sum::<usize>();
                let (n0, n1) = (count(&without), count(&with));
                let accepted = match (without.overall_median_px, with.overall_median_px) {
                    (Some(a), Some(b)) => {
                        b <= GC_MAX_REPROJECTION_RISE * a
                            && n1 as f64 >= GC_MIN_OBSERVATIONS_KEPT * n0 as f64
                    }
                    _ => false,
                };
                let gp = GcPassReport {
                    accepted,
                    median_px: [without.overall_median_px, with.overall_median_px],
                    observations: [n0, n1],
                    time_s: pass_start.elapsed().as_secs_f64(),
                };
                if accepted {
                    profile_detections = r.inliers.clone();
                    profile_opts = gopts;
                    refined = r;
                } else {
                    report.warnings.push(format!(
                        "the Gröbner-basis families drove the rig away from the detections (median reprojection {:.2} -> {:.2} px, joints' observations {n0} -> {n1}): their pass was rejected, the rig is the reprojection-only one",
                        gp.median_px[0].unwrap_or(f64::NAN),
                        gp.median_px[1].unwrap_or(f64::NAN),
                    ));
                }
                report.gc_pass = Some(gp);
            }
            Err(e) => report.warnings.push(format!(
                "the Gröbner-basis pass failed, keeping the reprojection-only rig: {e}"
            )),
        }
    }
    if opts.focal_uncertainty && opts.intrinsics.is_none() && opts.focal_px.is_none() {
        progress("focal uncertainty: profile of the bundle-adjustment cost");
        report.focal_uncertainty = focal_profile(&refined.rig, &profile_detections, &profile_opts);
    }
    if ropts.problem.intrinsics.focal == Freedom::Shared {
        progress("one focal length: tested against one per camera");
        report.shared_focal_test =
            shared_focal_test(&refined.rig, &profile_detections, &profile_opts);
        if let Some(t) = &report.shared_focal_test {
            let what = format!(
                "--focal shared: fitted one per camera, the focal lengths spread {:.0}% apart ({}) and the fit improves far beyond chance (likelihood ratio {:.0} against {:.0} at p = 0.001)",
                t.spread_pct,
                t.free_focal_px
                    .iter()
                    .map(|f| format!("{f:.0}"))
                    .collect::<Vec<_>>()
                    .join(", "),
                t.statistic,
                t.critical
            );
            match t.verdict.as_str() {
                "refused" => {
                    let e = Error::Degenerate(format!(
                        "{what}: the cameras do not share one focal length, and forcing one bends the rig; run with --focal per-camera"
                    ));
                    return Err(fail(report, e, start));
                }
                "warned" => report.warnings.push(format!(
                    "{what}: the cameras may not share one focal length; compare with --focal per-camera"
                )),
                _ => {}
            }
        }
    }
    let mut rig = refined.rig;
    let mut points = refined.points;
    report.refinement = Some(refined.report);
    // Focal lengths that ran out of the plausible range mean the data do not determine the
    // intrinsics (too few frames, too little motion): a diagnosis, not a rig.
    for (c, cam) in rig.cameras.iter().enumerate() {
        let side = sizes[c][0].max(sizes[c][1]);
        let f = cam.intrinsics.fx;
        if !(f >= super::intrinsics::FOCAL_RANGE.0 * side
            && f <= super::intrinsics::FOCAL_RANGE.1 * side)
        {
            let e = Error::Degenerate(format!(
                "camera {}: the bundle adjustment drove its focal length to {f:.0} px, outside {:.0}-{:.0} px: the detections ({} frames) do not determine the intrinsics; record more motion or give --focal-px",
                report.cameras[c],
                super::intrinsics::FOCAL_RANGE.0 * side,
                super::intrinsics::FOCAL_RANGE.1 * side,
                det.frames.len()
            ));
            return Err(fail(report, e, start));
        }
    }
    // A free principal point that wandered far from the image centre was not determined by the
    // detections (the cost moves little as it trades against the rotation): a diagnosis.
    if opts.principal_point != Freedom::Fixed && opts.intrinsics.is_none() {
        for (c, cam) in rig.cameras.iter().enumerate() {
            let side = sizes[c][0].max(sizes[c][1]);
            let off = ((cam.intrinsics.cx - sizes[c][0] / 2.0).powi(2)
                + (cam.intrinsics.cy - sizes[c][1] / 2.0).powi(2))
            .sqrt();
            if off > MAX_PRINCIPAL_POINT_OFFSET * side {
                let e = Error::Degenerate(format!(
                    "camera {}: the bundle adjustment moved its principal point to ({:.0}, {:.0}) px, {off:.0} px from the image centre (more than {:.0}% of the image side): the detections do not determine it; keep it fixed (the default) or give --principal-point-px",
                    report.cameras[c],
                    cam.intrinsics.cx,
                    cam.intrinsics.cy,
                    100.0 * MAX_PRINCIPAL_POINT_OFFSET
                ));
                return Err(fail(report, e, start));
            }
        }
    }
    // A focal length that the cost hardly constrains is a guess, and so is the rig built on it.
    if let Some(u) = report
        .focal_uncertainty
        .iter()
        .filter(|u| u.sigma_pct > MAX_FOCAL_SIGMA_PCT)
        .max_by(|a, b| a.sigma_pct.total_cmp(&b.sigma_pct))
    {
        let e = Error::Degenerate(format!(
            "camera {}: the detections ({} frames) do not determine its focal length: {:.0} px ± {:.0}% (the profile of the bundle-adjustment cost; above {MAX_FOCAL_SIGMA_PCT}% the rig is a guess); record more motion or give --focal-px",
            u.camera,
            det.frames.len(),
            u.focal_px,
            u.sigma_pct
        ));
        return Err(fail(report, e, start));
    }

    // Cameras of one image size whose focal lengths came out close are likely one model.
    if opts.focal == Freedom::PerCamera && opts.intrinsics.is_none() && opts.focal_px.is_none() {
        let f: Vec<f64> = rig.cameras.iter().map(|c| c.intrinsics.fx).collect();
        let (lo, hi) = f
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
        if sizes.iter().all(|s| *s == sizes[0]) && hi <= SIMILAR_FOCAL_RATIO * lo {
            report.hints.push(format!(
                "the cameras share one image size and their focal lengths agree within {:.0}%: if they are one model at one zoom, --focal shared (CalibrateOptions::focal) estimates one focal length for the rig, which the detections determine better (on the Pose2Sim demo it took the median relative rotation error from 1.66° to 1.30°)",
                100.0 * (hi / lo - 1.0)
            ));
        }
    }

    // 7. World frame.
    progress("[7/8] world frame: metric scale, z up, origin on the floor");
    match &opts.body {
        Some(body) => match world_frame::estimate(&rig, &points, body) {
            Ok((sim, wf)) => {
                world_frame::apply(&sim, &mut rig, &mut points);
                report.warnings.extend(wf.warnings.iter().cloned());
                if let (None, Some(h)) = (body.stature_m, wf.standing_height_m) {
                    report.hints.push(format!(
                        "the metric scale comes from a default adult's bone lengths, and the subject comes out {h:.2} m tall standing: if you know their height, --height M takes the scale from it (on the synthetic Human3.6M scene it took the scale error from 22% to 1.6%)"
                    ));
                }
                let inside_out = wf.in_front_fraction < world_frame::MIN_IN_FRONT_FRACTION;
                let mirrored = wf.facing_consistent_fraction.is_some_and(|f| f < 0.5);
                report.world_frame = Some(wf);
                if inside_out || mirrored {
                    let e = Error::Degenerate(if inside_out {
                        "the solution is inside out: most joints lie behind the cameras that see them".to_string()
                    } else {
                        "the solution is mirrored: the body's left and right are exchanged with respect to its facing direction".to_string()
                    });
                    return Err(fail(report, e, start));
                }
            }
            Err(e) => return Err(fail(report, e, start)),
        },
        None => report.warnings.push(
            "no body model (layout) was given: the rig keeps the reconstruction's arbitrary scale and orientation".into(),
        ),
    }
    if let Some(m) = &opts.motion {
        progress(if m.smoothness.is_some() {
            "[8/8] motion pass: the joints on the settled rig, bones rigid, motion smooth"
        } else {
            "[8/8] motion pass: the joints on the settled rig, bones rigid"
        });
        match motion_pass(
            &rig,
            &points,
            &profile_detections,
            &profile_opts,
            m,
            opts.body.as_ref(),
            det.layout,
        ) {
            Ok(Some((p, r))) => {
                points = p;
                report.motion_pass = Some(r);
            }
            Ok(None) => {}
            Err(e) => report
                .warnings
                .push(format!("motion pass failed, keeping the rig's joints: {e}")),
        }
        if let Some(t) = &m.temporal {
            match t.apply(&points) {
                Ok((p, r)) => {
                    points = p;
                    report.temporal = Some(r);
                }
                Err(e) => report.warnings.push(format!(
                    "the temporal filter failed, keeping the motion pass's joints: {e}"
                )),
            }
        }
    }
    let fr = final_reprojection(&rig, det, &subjects, &points, tau);
    let kept: Vec<usize> = report
        .refinement
        .as_ref()
        .map(|r| r.cameras.iter().map(|c| c.count).collect())
        .unwrap_or_default();
    let bad = bad_camera(&fr, &kept, &diag, &report.cameras);
    report.final_reprojection = Some(fr);
    if let Some(e) = bad {
        return Err(fail(report, e, start));
    }
    report.status = "ok".into();
    report.time_s = start.elapsed().as_secs_f64();
    Ok(Calibration {
        rig,
        points,
        report,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The figures of the run that wrote a rig 25° off as `ok` (issue 14: the demo with frames
    /// missing in cam1 and cam4, before the cost refused non-positive focal lengths), and of
    /// the demo's own run.
    #[test]
    fn a_final_rig_that_its_own_figures_show_wrong_is_diagnosed() {
        let names: Vec<String> = (1..=4).map(|c| format!("cam{c}")).collect();
        let diag = vec![(1088.0f64.powi(2) + 1920.0f64.powi(2)).sqrt(); 4];
        let wrong = FinalReprojection {
            median_px: vec![Some(3.29), Some(4.60), Some(692.6), Some(4.94)],
            observations: vec![1162, 1164, 990, 1032],
            overall_median_px: Some(6.1),
        };
        let e = bad_camera(&wrong, &[1038, 1144, 35, 860], &diag, &names)
            .expect("cam3 is wrong")
            .to_string();
        assert!(e.contains("camera cam3") && e.contains("692.6 px"), "{e}");
        // The same medians, but cam3 kept its observations: still far from the others.
        assert!(bad_camera(&wrong, &[1038, 1144, 900, 860], &diag, &names).is_some());
        // A camera that kept 3.5% of its observations, even where its median looks fine.
        let starved = FinalReprojection {
            median_px: vec![Some(3.3), Some(4.6), Some(5.0), Some(4.9)],
            ..wrong.clone()
        };
        let e = bad_camera(&starved, &[1038, 1144, 35, 860], &diag, &names)
            .expect("starved")
            .to_string();
        assert!(e.contains("camera cam3") && e.contains("(4%)"), "{e}");
        let demo = FinalReprojection {
            median_px: vec![Some(4.47), Some(5.51), Some(6.68), Some(5.22)],
            observations: vec![2361, 2427, 2086, 2111],
            overall_median_px: Some(5.3),
        };
        assert!(bad_camera(&demo, &[2223, 2147, 1618, 1856], &diag, &names).is_none());
    }

    #[test]
    fn the_chi_square_quantile_matches_tables() {
        // χ²(0.999) tables beyond the tabulated range: 31.264 (11), 45.315 (20), 59.703 (30).
        for (dof, want) in [(11, 31.264), (20, 45.315), (30, 59.703)] {
            let got = chi2_999(dof);
            assert!((got - want).abs() < 0.006 * want, "dof {dof}: {got}");
        }
        assert!(chi2_999(10) < chi2_999(11));
    }

    /// Every field that `validate` checks is refused with a message naming it.
    #[test]
    fn validate_names_the_bad_field() {
        let ok = CalibrateOptions::new(vec![[1000.0, 800.0]; 3]);
        assert!(ok.validate(3).is_ok());
        let refused = |edit: &dyn Fn(&mut CalibrateOptions), needle: &str| {
            let mut o = ok.clone();
            edit(&mut o);
            let e = o.validate(3).expect_err("refused").to_string();
            assert!(e.contains(needle), "{e}");
        };
        refused(&|o| o.focal = Freedom::Fixed, "focal_px");
        refused(
            &|o| o.image_sizes.truncate(2),
            "2 image sizes for 3 cameras",
        );
        refused(
            &|o| o.principal_points = Some(vec![[1500.0, 400.0]; 3]),
            "camera 0: principal point",
        );
        refused(
            &|o| {
                o.motion = Some(MotionPass {
                    smoothness: Some(Smoothness {
                        frame_rate_hz: 0.0,
                        acceleration_m_s2: 20.0,
                    }),
                    ..MotionPass::default()
                })
            },
            "frame rate",
        );
        refused(
            &|o| {
                o.motion = Some(MotionPass {
                    bone_sigma_rel: Some(-0.1),
                    ..MotionPass::default()
                })
            },
            "bone-length σ",
        );
    }
}
