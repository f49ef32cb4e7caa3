//! The whole calibration: the eight stages in order ([`calibrate_observed`] reads as their
//! list), each a function in its own file with its typed input, its output, its part of the
//! [`CalibrationReport`] and its time ([`Timing`]), and the diagnoses that stop a run rather
//! than return a wrong rig.
//!
//! # Example
//!
//! [`calibrate_observed`] is the list of the eight stages; here they are called one by one
//! on a synthetic capture of the Human3.6M rig (20 frames of a CMU walk at 10 Hz, 1 px of
//! noise), as a caller who wants to look between them would. The true rig is also offered as
//! a candidate initial rig, scored with the classical ones.
//!
//! ```
//! use gcpose::calibrate::observations::Subject;
//! use gcpose::calibrate::initialization::{FLAT_SEARCH_RATIO, FOV_RANGE, FOV_STEPS, InitializationReport};
//! use gcpose::calibrate::pipeline::{CalibrateOptions, CalibrationReport, Context, FinalPass, STAGES};
//! use gcpose::calibrate::refinement::{FinalPassReport, Refined, pass_options};
//! use gcpose::calibrate::timing::{Lines, Steps};
//! use gcpose::calibrate::{initialization, intrinsics, motion, pairwise, refinement, structure, subject, world_frame};
//! use gcpose::eval::compare_rigs;
//! // `cap`, `det`: the capture and its detections (hidden lines; see `calibrate`'s example).
//! # use gcpose::layout::Layout;
//! # use gcpose::rigs::spec::RigSpec;
//! # use gcpose::synth::capture::{CaptureOptions, capture};
//! # use gcpose::synth::noise::NoiseOptions;
//! # let cap = capture(&CaptureOptions {
//! #     rig: RigSpec::H36m("S1".into()),
//! #     motion: "data/mocap/cmu/01_01_first360.bvh".into(),
//! #     unit: gcpose::motion::CMU_UNIT_METRES,
//! #     layout: Layout::Body25b,
//! #     frames: 20,
//! #     fps: Some(10.0),
//! #     noise: NoiseOptions { sigma_px: 1.0, ..NoiseOptions::ideal() },
//! #     seed: 1,
//! #     k1: None,
//! #     k2: None,
//! #     time_offsets: None,
//! # })?;
//! # let det = cap.subject_detections(Layout::Body25b);
//! let mut opts = CalibrateOptions::for_layout(Layout::Body25b, vec![[1000.0, 1002.0]; 4]);
//! opts.focal_uncertainty = false; // the focal profile: 9 more solves
//! opts.initial_candidate = Some(("truth".into(), cap.rig.clone()));
//! opts.validate(4)?;
//! let cx = Context::new(&det, &opts);
//! assert_eq!((cx.num_cameras(), cx.sizes()[0]), (4, [1000.0, 1002.0]));
//! assert!((cx.sampson_threshold_px(0, 1) - 0.006 * cx.diag[0]).abs() < 1e-9 && cx.first_threshold_px() >= 20.0);
//! let mut report = CalibrationReport { cameras: cap.rig.names().iter().map(|n| n.to_string()).collect(), ..CalibrationReport::default() };
//! let mut quiet = |_: &str| {};
//! let mut progress = Lines(&mut quiet);
//! let mut steps = Steps::new(&mut progress);
//!
//! let subjects = subject::stage(&cx, &mut report, &mut steps)?; // 1 of STAGES
//! let mut subj = Subject::new(&det, subjects, opts.confidence);
//! let corr = pairwise::stage(&cx, &subj.view, &mut report); // 2
//! let first: intrinsics::FirstIntrinsics = intrinsics::stage(&cx, &mut report); // 3
//! let rig0 = initialization::stage(&cx, &subj.view, &first, &corr, &mut report, &mut steps)?; // 4
//! let inliers = structure::stage(&cx, &rig0, &mut subj, &mut report, &mut steps); // 5
//! let refined: Refined = refinement::stage(&cx, rig0, &mut subj, &inliers, &mut report, &mut steps)?; // 6
//! let refined = structure::every_frame(&cx, refined, &mut subj, &mut report, &mut steps);
//! let (mut rig, mut points) = (refined.rig, refined.points);
//! world_frame::stage(opts.body.as_ref(), &mut rig, &mut points, &mut report)?; // 7
//! let pass = (&refined.inliers, &refined.options);
//! let points = motion::stage(&cx, &rig, points, &subj.view, pass, &mut report, &mut steps)?; // 8
//! assert_eq!((STAGES, points.len()), (8, 20));
//!
//! assert_eq!((report.pairs.len(), report.focal.len(), first.intrinsics.len()), (6, 4, 4));
//! // Stage 4 searched a common field of view over FOV_RANGE, and the search was not flat.
//! let search = &report.focal_search;
//! assert!(search.len() > 3 && search.len() <= FOV_STEPS);
//! assert!(search.iter().all(|[f, _]| *f >= FOV_RANGE.0 - 1e-9 && *f <= FOV_RANGE.1 + 1e-9));
//! let (lo, hi) = search.iter().fold((f64::INFINITY, 0.0f64), |(a, b), [_, px]| (a.min(*px), b.max(*px)));
//! assert!(hi > (1.0 + FLAT_SEARCH_RATIO) * lo);
//! // The true rig explains the views better than the classical initial rig.
//! let init: &InitializationReport = report.initialization.as_ref().expect("a candidate was given");
//! assert!(init.candidate_score_px <= init.classical_score_px && init.chosen == "truth", "{init:?}");
//! // The final pass, scaled to the noise the second pass measured.
//! assert_eq!(opts.final_pass, Some(FinalPass::default()));
//! let fp: &FinalPassReport = report.final_pass.as_ref().expect("on by default");
//! assert!(fp.sigma_px < 2.0 && fp.thresholds_px.len() == 3);
//! assert!(report.structure.is_some() && report.final_reprojection.is_some());
//! assert_eq!(pass_options(&opts).outlier_thresholds_px, opts.outlier_thresholds_px);
//! let errors = compare_rigs(&rig, &cap.rig)?;
//! assert!(errors.relative_rotation_deg.expect("pairs").max < 2.0, "{errors:?}");
//! # Ok::<(), gcpose::Error>(())
//! ```
//!
//! A subject that stands still gives too few distinct points to calibrate from: the run stops
//! at stage 1 with a diagnosis, and the report of what ran.
//!
//! ```
//! use gcpose::calibrate::pipeline::{
//!     CalibrateOptions, Calibration, CalibrationFailure, STATIC_FRACTION, calibrate_observed, calibrate_with_progress,
//! };
//! use gcpose::calibrate::timing::Progress;
//! // `det`: the capture's detections, its first frame repeated (hidden lines).
//! # use gcpose::layout::Layout;
//! # use gcpose::rigs::spec::RigSpec;
//! # use gcpose::synth::capture::{CaptureOptions, capture};
//! # use gcpose::synth::noise::NoiseOptions;
//! # let cap = capture(&CaptureOptions {
//! #     rig: RigSpec::H36m("S1".into()),
//! #     motion: "data/mocap/cmu/01_01_first360.bvh".into(),
//! #     unit: gcpose::motion::CMU_UNIT_METRES,
//! #     layout: Layout::Body25b,
//! #     frames: 30,
//! #     fps: Some(30.0),
//! #     noise: NoiseOptions { sigma_px: 1.0, ..NoiseOptions::ideal() },
//! #     seed: 1,
//! #     k1: None,
//! #     k2: None,
//! #     time_offsets: None,
//! # })?;
//! # let det = cap.subject_detections(Layout::Body25b);
//! let mut det = det;
//! for cam in &mut det.cameras {
//!     let still = cam.frames[0].clone();
//!     cam.frames.iter_mut().for_each(|f| *f = still.clone());
//! }
//! let opts = CalibrateOptions::for_layout(Layout::Body25b, vec![[1000.0, 1002.0]; 4]);
//! let mut lines = Vec::new();
//! let run: Result<Calibration, Box<CalibrationFailure>> = calibrate_with_progress(&det, &opts, &mut |l| lines.push(l.to_string()));
//! let failure = run.expect_err("a static subject");
//! assert!(failure.error.to_string().contains("static") && failure.report.status == "failed");
//! assert!(failure.report.subject_motion_px.iter().all(|m| *m < STATIC_FRACTION * 1000f64.hypot(1002.0)));
//! assert!(lines.iter().any(|l| l.starts_with("[1/8]")) && !lines.iter().any(|l| l.starts_with("[2/8]")));
//! // The same, watched stage by stage.
//! struct Count(usize);
//! impl Progress for Count {
//!     fn stage(&mut self, _: usize, _: usize, _: &str) {
//!         self.0 += 1;
//!     }
//! }
//! let mut count = Count(0);
//! assert!(calibrate_observed(&det, &opts, &mut count).is_err());
//! assert_eq!(count.0, 1);
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::InitialRigReport;
use super::initialization;
use super::intrinsics::{self, FocalEstimate};
use super::motion;
use super::observations::Subject;
use super::pairwise::{self, PairGeometry};
use super::refinement;
use super::structure::{self, StructureReport};
use super::subject;
use super::timing::{Lines, Progress, StageTime, Steps, Timing, peak_memory_mb, run_stage};
use super::world_frame::{self, BodyModel, WorldFrameReport};
use crate::camera::{Intrinsics, Rig};
use crate::io::openpose::Detections;
use crate::robust::loss::Loss;
use crate::solve::{Freedom, RefineReport};
use crate::{Error, Result};
use nalgebra::Vector3;
use serde::Serialize;

pub use super::diagnosis::{
    FinalReprojection, MAX_CAMERA_REPROJECTION_FRACTION, MAX_CAMERA_REPROJECTION_RATIO,
    MAX_FOCAL_SIGMA_PCT, MAX_PRINCIPAL_POINT_OFFSET, MAX_ROTATION_SIGMA_DEG,
    MIN_CAMERA_KEPT_FRACTION, SIMILAR_FOCAL_RATIO,
};
pub use super::focal_profile::{FocalUncertainty, FocalUncertaintyFrom};
pub use super::gc_pass::{GC_MAX_REPROJECTION_RISE, GC_MIN_OBSERVATIONS_KEPT, GcPassReport};
pub use super::initialization::{
    FLAT_SEARCH_RATIO, InitializationReport, SCORE_FRAMES, SearchPairs,
};
pub use super::motion::{MotionPass, MotionPassReport, Smoothness};
pub use super::refinement::FinalPassReport;
pub use super::shared_focal::{
    SHARED_FOCAL_REFUSE_SPREAD, SHARED_FOCAL_WARN_SPREAD, SharedFocalTest,
};

/// Settings of [`calibrate`].
///
/// Example: [the module's](crate::calibrate::pipeline#example).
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
    /// difference in pixels, not their ratio; the test of one focal length against one per
    /// camera, [`super::shared_focal::shared_focal_test`], is then left out with a warning
    /// where the sizes differ by more than
    /// [`super::shared_focal::SHARED_FOCAL_MAX_START_SPREAD`]). Ignored when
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
    /// How [`Self::focal_uncertainty`] is estimated: the profile of the cost (the default,
    /// exhaustive) or the covariance the last pass already computed (no solve; on the
    /// Pose2Sim demo within 5.2% of the profile's σ, see [`FocalUncertaintyFrom`]).
    pub focal_uncertainty_from: FocalUncertaintyFrom,
    /// Warm-start the later bundle adjustments (issue 16, scale): the final pass's joints
    /// start at the second pass's, the focal profile's at the final pass's and the motion
    /// pass's at the rig's refinement's ([`crate::solve::refine_from`]), instead of being
    /// triangulated afresh on each solve's rig. The same optimum to the solver's tolerance, in fewer iterations. Default true;
    /// false is the exhaustive (cold) path.
    pub warm_start: bool,
    /// Seed of every random choice (RANSAC). Default 0.
    pub seed: u64,
    /// Which camera pairs build the field-of-view search's candidate rigs (issue 16, scale):
    /// a spanning tree plus each camera's best pairs, the candidates scored on fewer frames
    /// on rigs of more than four cameras (the default, `extras = 3`), the pick then rebuilt
    /// from every pair; or [`SearchPairs::All`], the exhaustive search.
    pub search_pairs: SearchPairs,
    /// Stages 2 to 4 (the pairwise geometry, the focal lengths, the initial rig) on at most
    /// this many frames of a longer take, well spread by the subject's place in every image
    /// and its pose ([`super::frame_subset`]); stages 5 to 8 triangulate and refine every
    /// frame on that rig (issue 16, scale). Default [`super::frame_subset::RIG_FRAMES`];
    /// `None`: every frame.
    pub rig_frames: Option<usize>,
    /// Stages 5 and 6 (the robust triangulation, the bundle-adjustment passes, the focal
    /// profile) on at most this many spread frames of a longer take, chosen as for
    /// [`Self::rig_frames`]; every frame is then triangulated on the settled rig
    /// ([`super::structure::every_frame`]) and the motion pass (stage 8) runs on every frame
    /// with the rig held, so the cost grows linearly with the take (issue 16, scale). Default
    /// [`super::frame_subset::REFINE_FRAMES`]; `None`, or [`Self::rig_frames`] `None` (the
    /// exhaustive path): stage 6 on every frame.
    pub refine_frames: Option<usize>,
    /// A candidate initial rig from elsewhere (`calibrate --init ttr`: the TTR's), named:
    /// scored with the classical candidates of stage 4 by the same multi-view score, the
    /// better one starts the bundle adjustment ([`InitializationReport`]). Its scale and
    /// world frame do not matter. Default none.
    pub initial_candidate: Option<(String, Rig)>,
    /// The cameras' time offsets (`--sync`, issue 15; [`super::sync`]): estimated against
    /// camera 0 and applied before the first stage. Default: whole frames, up to ±15.
    pub sync: super::sync::SyncOptions,
}

impl CalibrateOptions {
    /// The defaults of `gcpose calibrate` WITHOUT a body model, for cameras of the given image
    /// sizes: [`CalibrateOptions::body`] is `None`, so the run leaves the world frame (metric
    /// scale, z up, floor) out, with a warning, and the motion pass has no bone-length family.
    /// For the command line's defaults use [`CalibrateOptions::for_layout`]; this is for
    /// keypoints of a layout without a body model, or a caller who sets
    /// [`CalibrateOptions::body`] itself.
    ///
    /// ```
    /// use gcpose::calibrate::pipeline::CalibrateOptions;
    /// let opts = CalibrateOptions::without_body(vec![[1000.0, 1000.0]; 3]);
    /// assert!(opts.body.is_none());
    /// assert!(opts.validate(3).is_ok());
    /// ```
    pub fn without_body(image_sizes: Vec<[f64; 2]>) -> Self {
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
            focal_uncertainty_from: FocalUncertaintyFrom::Profile,
            warm_start: true,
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
            sync: super::sync::SyncOptions::default(),
            search_pairs: SearchPairs::default(),
            rig_frames: Some(super::frame_subset::RIG_FRAMES),
            refine_frames: Some(super::frame_subset::REFINE_FRAMES),
        }
    }

    /// Checks every field.
    ///
    /// Example: [the module's](crate::calibrate::pipeline#example).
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
        if self.rig_frames.is_some_and(|m| m < 2) {
            return Err(Error::Invalid(format!(
                "rig frames: the rig is estimated on at least 2 frames, got {:?}",
                self.rig_frames
            )));
        }
        if self.refine_frames.is_some_and(|m| m < 2) {
            return Err(Error::Invalid(format!(
                "refine frames: the rig is refined on at least 2 frames, got {:?}",
                self.refine_frames
            )));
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
        self.sync.validate().map_err(Error::Invalid)?;
        Ok(())
    }
}

/// The final refinement pass: `σ̂` is the median reprojection error of the second pass
/// (median over cameras) over 1.1774, the median of the norm of a 2D Gaussian error of unit
/// σ per axis; the pass runs on every detection of the subject with a Huber loss at
/// `huber_sigmas` σ̂ and outlier rounds at `threshold_sigmas` σ̂.
///
/// Example: [the module's](crate::calibrate::pipeline#example).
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

/// Every stage's figures.
///
/// Example: [the module's](crate::calibrate::pipeline#example).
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
    /// Before stage 1: each camera's time offset against camera 0 (`--sync`).
    pub sync: Option<super::sync::SyncReport>,
    /// Stages 2 to 4 ran on this many frames of the take, chosen by
    /// [`super::frame_subset::spread_frames`] (`None`: on every frame).
    pub rig_frames: Option<usize>,
    /// Stages 5 and 6 ran on this many frames of the take
    /// ([`CalibrateOptions::refine_frames`]; `None`: on every frame).
    pub refine_frames: Option<usize>,
    /// Stage 2: per pair, correspondences, RANSAC inliers and residual.
    pub pairs: Vec<PairGeometry>,
    /// Stage 3: focal estimates, with how well each is determined.
    pub focal: Vec<FocalEstimate>,
    /// Stage 4: the common field-of-view search, `[focal / larger image side, median
    /// reprojection px]` per candidate (empty when focal lengths were given).
    pub focal_search: Vec<[f64; 2]>,
    /// Stage 4: how many pairs the field-of-view search's candidates were built on, when
    /// [`CalibrateOptions::search_pairs`] chose fewer than every usable pair (`None`: all).
    pub focal_search_pairs: Option<usize>,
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
    /// Wall time of every stage and its sub-steps, and the peak memory.
    pub timing: Timing,
}

/// A finished calibration.
///
/// Example: [the module's](crate::calibrate::pipeline#example).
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
///
/// Example: [the module's](crate::calibrate::pipeline#example).
#[derive(Debug)]
pub struct CalibrationFailure {
    /// What went wrong.
    pub error: Error,
    /// Every stage that ran.
    pub report: CalibrationReport,
}

/// A static subject moves less than this fraction of the image diagonal (per keypoint, RMS)
/// in every camera: its keypoints give only as many distinct correspondences as the layout has
/// keypoints, which cannot determine a rig with unknown intrinsics.
///
/// Example: [the module's](crate::calibrate::pipeline#example).
pub const STATIC_FRACTION: f64 = 0.005;

/// What every stage reads: the detections, the options, the camera names and image diagonals.
///
/// Example: [the module's](crate::calibrate::pipeline#example).
pub struct Context<'a> {
    /// Every camera's detections (every person).
    pub det: &'a Detections,
    /// The options.
    pub opts: &'a CalibrateOptions,
    /// Per camera: the image diagonal, px.
    pub diag: Vec<f64>,
}

impl<'a> Context<'a> {
    /// The context of a run on `det` with `opts`.
    ///
    /// Example: [the module's](crate::calibrate::pipeline#example).
    pub fn new(det: &'a Detections, opts: &'a CalibrateOptions) -> Self {
        let diag = opts
            .image_sizes
            .iter()
            .map(|s| (s[0] * s[0] + s[1] * s[1]).sqrt())
            .collect();
        Self { det, opts, diag }
    }

    /// Number of cameras.
    ///
    /// Example: [the module's](crate::calibrate::pipeline#example).
    pub fn num_cameras(&self) -> usize {
        self.det.num_cameras()
    }

    /// Image sizes `[w, h]`, px.
    ///
    /// Example: [the module's](crate::calibrate::pipeline#example).
    pub fn sizes(&self) -> &[[f64; 2]] {
        &self.opts.image_sizes
    }

    /// The RANSAC threshold of camera pair `(i, j)` on the Sampson distance, px.
    ///
    /// Example: [the module's](crate::calibrate::pipeline#example).
    pub fn sampson_threshold_px(&self, i: usize, j: usize) -> f64 {
        self.opts
            .sampson_threshold_px
            .unwrap_or(0.006 * 0.5 * (self.diag[i] + self.diag[j]))
    }

    /// The inlier threshold of the robust triangulation (stages 4 to 6), px: the first
    /// outlier threshold of the refinement, at least 1% of the first image's diagonal.
    ///
    /// Example: [the module's](crate::calibrate::pipeline#example).
    pub fn first_threshold_px(&self) -> f64 {
        self.opts
            .outlier_thresholds_px
            .first()
            .copied()
            .unwrap_or(20.0)
            .max(0.01 * self.diag[0])
    }
}

/// The number of stages.
///
/// Example: [the module's](crate::calibrate::pipeline#example).
pub const STAGES: usize = 8;

/// A run in progress: the report so far, its clock, and who watches.
struct Run<'p> {
    report: CalibrationReport,
    start: std::time::Instant,
    progress: &'p mut dyn Progress,
}

impl Run<'_> {
    /// Runs stage `stage` (`name`, announced as `what`): `body` writes its part of the report.
    fn stage<T>(
        &mut self,
        stage: usize,
        name: &str,
        what: &str,
        body: impl FnOnce(&mut CalibrationReport, &mut Steps) -> Result<T>,
    ) -> std::result::Result<T, Box<CalibrationFailure>> {
        let report = &mut self.report;
        let (out, time): (Result<T>, StageTime) =
            run_stage(self.progress, (stage, STAGES), name, what, |s| {
                body(report, s)
            });
        self.report.timing.stages.push(time);
        out.map_err(|e| self.fail(e))
    }

    fn close(&mut self) {
        let t = self.start.elapsed().as_secs_f64();
        self.report.time_s = t;
        self.report.timing.total_s = t;
        let (mb, what) = peak_memory_mb();
        self.report.timing.peak_memory_mb = mb;
        self.report.timing.memory_measure = what.into();
    }

    fn fail(&mut self, error: Error) -> Box<CalibrationFailure> {
        self.report.status = "failed".into();
        self.report.error = Some(error.to_string());
        self.close();
        Box::new(CalibrationFailure {
            error,
            report: std::mem::take(&mut self.report),
        })
    }
}

/// Calibrates a rig from detections alone. See the module documentation of
/// [`crate::calibrate`] for the stages.
///
/// # Examples
///
/// The crate root's first example; `examples/readme_library.rs` (run by
/// `tests/readme_library.rs`) runs it on the bundled Pose2Sim demo, and
/// `tests/calibrate_synthetic.rs` on synthetic rigs with their true calibration. Invalid input
/// is an error naming the camera, person or field (`tests/api_no_panic.rs`):
///
/// ```
/// use gcpose::calibrate::pipeline::{CalibrateOptions, calibrate};
/// use gcpose::io::openpose::{CameraDetections, Detections};
/// use gcpose::layout::Layout;
/// let det = Detections {
///     folder: "in-memory".into(),
///     layout: Some(Layout::H36m17),
///     num_keypoints: 17,
///     frames: vec![0],
///     dropped_frames: Vec::new(),
///     cameras: (0..2)
///         .map(|c| CameraDetections { name: format!("cam{c}"), folder: format!("cam{c}").into(), frames: vec![Vec::new()] })
///         .collect(),
/// };
/// // Three image sizes for two cameras.
/// let opts = CalibrateOptions::for_layout(Layout::H36m17, vec![[1000.0, 1000.0]; 3]);
/// let failure = calibrate(&det, &opts).expect_err("the sizes do not match the cameras");
/// assert!(failure.to_string().contains("3 image sizes for 2 cameras"));
/// ```
pub fn calibrate(
    det: &Detections,
    opts: &CalibrateOptions,
) -> std::result::Result<Calibration, Box<CalibrationFailure>> {
    calibrate_observed(det, opts, &mut Lines(&mut |_| {}))
}

/// [`calibrate`], calling `progress` with a one-line description as each stage starts.
///
/// Example: [the module's](crate::calibrate::pipeline#example).
pub fn calibrate_with_progress(
    det: &Detections,
    opts: &CalibrateOptions,
    progress: &mut dyn FnMut(&str),
) -> std::result::Result<Calibration, Box<CalibrationFailure>> {
    calibrate_observed(det, opts, &mut Lines(progress))
}

/// [`calibrate`], reporting each stage and its progress to `progress`: the eight stages, in
/// order.
///
/// Example: [the module's](crate::calibrate::pipeline#example).
pub fn calibrate_observed(
    det: &Detections,
    opts: &CalibrateOptions,
    progress: &mut dyn Progress,
) -> std::result::Result<Calibration, Box<CalibrationFailure>> {
    let (n, frames) = (det.num_cameras(), det.frames.len());
    let mut run = Run {
        report: CalibrationReport {
            status: "running".into(),
            // Camera names from the keypoint folders, less OpenPose's `_json` suffix.
            cameras: det
                .cameras
                .iter()
                .map(|c| c.name.strip_suffix("_json").unwrap_or(&c.name).to_string())
                .collect(),
            frames,
            ..CalibrationReport::default()
        },
        start: std::time::Instant::now(),
        progress,
    };
    if n < 2 {
        return Err(run.fail(Error::Degenerate(format!(
            "{n} camera folder(s) in {}: calibration needs at least two cameras",
            det.folder.display()
        ))));
    }
    super::validate::validate_input(det, opts).map_err(|e| run.fail(e))?;
    // Keypoints that do not lie in the declared images: a wrong image size (or keypoints
    // that are not pixels) would be fitted with a wrong principal point and field of view.
    det.check_image_extent(&opts.image_sizes, opts.confidence)
        .map_err(|e| run.fail(e))?;
    // Hook of issue 15's time offsets (src/calibrate/sync.rs): every stage below reads the
    // detections re-indexed onto camera 0's clock.
    let synced = super::sync::stage(det, opts, &mut run.report).map_err(|e| run.fail(e))?;
    let det = synced.as_ref().unwrap_or(det);
    let cx = Context::new(det, opts);
    let tau = opts.confidence;

    let what = format!("subjects: {n} cameras, {frames} frames");
    let mut subject = run.stage(1, "subjects", &what, |r, s| {
        let subjects = subject::stage(&cx, r, s)?;
        Ok(s.time("compact layout", |_| Subject::new(det, subjects, tau)))
    })?;
    run.report.timing.layout_bytes = subject.view.bytes();
    // Issue 15's time-offset search ran before stage 1: its time counts in stage 1's.
    if let (Some(t), Some(sync)) = (run.report.timing.stages.first_mut(), &run.report.sync) {
        t.seconds += sync.time_s;
        t.steps.insert(
            0,
            super::timing::StepTime {
                name: "time offsets".into(),
                seconds: sync.time_s,
            },
        );
    }
    let what = format!("RANSAC F for {} camera pairs", n * (n - 1) / 2);
    // Issue 16 (scale): stages 2 to 4 on a spread subset of a long take's frames.
    let (corr, rig_view) = run.stage(2, "pairwise", &what, |r, s| {
        let rig_view = match opts.rig_frames {
            Some(m) if frames > m => s.time("frame subset", |_| {
                let pick = super::frame_subset::spread_frames(&subject.view, &cx.diag, m);
                r.rig_frames = (pick.len() < frames).then_some(pick.len());
                (pick.len() < frames).then(|| subject.view.select_frames(&pick))
            }),
            _ => None,
        };
        let view = rig_view.as_ref().unwrap_or(&subject.view);
        Ok((pairwise::stage(&cx, view, r), rig_view))
    })?;
    let view = rig_view.as_ref().unwrap_or(&subject.view);
    let what = "focal lengths from the fundamental matrices";
    let first = run.stage(3, "intrinsics", what, |r, _| Ok(intrinsics::stage(&cx, r)))?;
    let what =
        "initial rig: rotation averaging (SDP), translation averaging (LUD), field-of-view search";
    let rig0 = run.stage(4, "initial rig", what, |r, s| {
        initialization::stage(&cx, view, &first, &corr, r, s)
    })?;
    drop((corr, rig_view));
    // Issue 16 (scale): stages 5 and 6 on a spread subset of a long take's frames, then every
    // frame on the settled rig.
    let (inliers, refine_set) = run.stage(5, "structure", "robust triangulation", |r, s| {
        let nf = subject.view.num_frames();
        let set = match (opts.rig_frames, opts.refine_frames) {
            (Some(_), Some(m)) if nf > m => s.time("refinement frames", |_| {
                let pick = super::frame_subset::spread_frames(&subject.view, &cx.diag, m);
                r.refine_frames = (pick.len() < nf).then_some(pick.len());
                (pick.len() < nf).then(|| super::frame_subset::take_frames(det, &subject, &pick))
            }),
            _ => None,
        };
        Ok(match set {
            Some((sub_det, mut sub)) => {
                let inliers =
                    structure::stage(&Context::new(&sub_det, opts), &rig0, &mut sub, r, s);
                (inliers, Some((sub_det, sub)))
            }
            None => (structure::stage(&cx, &rig0, &mut subject, r, s), None),
        })
    })?;
    let what = "bundle adjustment (three passes)";
    let refined = run.stage(6, "refinement", what, |r, s| match refine_set {
        Some((sub_det, mut sub)) => {
            let scx = Context::new(&sub_det, opts);
            let refined = refinement::stage(&scx, rig0, &mut sub, &inliers, r, s)?;
            drop(sub);
            Ok(structure::every_frame(&cx, refined, &mut subject, r, s))
        }
        None => refinement::stage(&cx, rig0, &mut subject, &inliers, r, s),
    })?;
    drop(inliers);
    let (mut rig, mut points) = (refined.rig, refined.points);
    let what = "world frame: metric scale, z up, origin on the floor";
    run.stage(7, "world frame", what, |r, _| {
        world_frame::stage(opts.body.as_ref(), &mut rig, &mut points, r)
    })?;
    let what = match &opts.motion {
        Some(m) if m.smoothness.is_some() => {
            "motion pass: the joints on the settled rig, bones rigid, motion smooth"
        }
        Some(_) => "motion pass: the joints on the settled rig, bones rigid",
        None => "final reprojection",
    };
    let pass = (&refined.inliers, &refined.options);
    let points = run.stage(8, "motion", what, |r, s| {
        motion::stage(&cx, &rig, points, &subject.view, pass, r, s)
    })?;
    run.report.status = "ok".into();
    run.close();
    Ok(Calibration {
        rig,
        points,
        report: run.report,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every field that `validate` checks is refused with a message naming it.
    #[test]
    fn validate_names_the_bad_field() {
        let ok = CalibrateOptions::without_body(vec![[1000.0, 800.0]; 3]);
        assert!(ok.validate(3).is_ok());
        let refused = |edit: &dyn Fn(&mut CalibrateOptions), needle: &str| {
            let mut o = ok.clone();
            edit(&mut o);
            let e = o.validate(3).expect_err("refused").to_string();
            assert!(e.contains(needle), "{e}");
        };
        refused(&|o| o.focal = Freedom::Fixed, "focal_px");
        refused(&|o| o.refine_frames = Some(1), "refine frames");
        refused(&|o| o.rig_frames = Some(1), "rig frames");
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
