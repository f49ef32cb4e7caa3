//! The divergence check of a refinement (issue #4): a bundle adjustment that ends worse than
//! it started by its own figures is a failure, not a result. [`refine_checked`] runs the
//! stages `gcpose refine` runs (the subject of each camera and frame, `check` before, the
//! solve, `check` after) and returns the refinement with every criterion it fails, as
//! [`Divergence`]s; `gcpose refine` (exit 3) and the Python bindings (an exception) both
//! refuse a result with any.
//!
//! # Example
//!
//! ```
//! use gcpose::eval::divergence::{Divergence, MAX_FOCAL_FACTOR};
//!
//! let d = Divergence::FocalRunaway { camera: "cam2".into(), before_px: 1000.0, after_px: 2500.0 };
//! assert_eq!(d.criterion(), "focal_runaway");
//! assert_eq!(d.cameras(), ["cam2"]);
//! assert!(2500.0 / 1000.0 > MAX_FOCAL_FACTOR);
//! assert!(d.to_string().starts_with("camera `cam2`: the focal length ran away"));
//! ```
//!
//! `gcpose refine`'s stages on ten frames of a synthetic capture, from a rig with one focal
//! length 5 % long and one camera turned by 0.6°:
//!
//! ```
//! use gcpose::eval::divergence::{
//!     CheckedRefinement, Divergence, MAX_REPROJECTION_GROWTH, MAX_ROTATION_JUMP_DEG, MIN_KEPT_SHARE,
//!     RefineSettings, diagnose, refine_checked,
//! };
//! use gcpose::eval::compare_rigs;
//! use gcpose::layout::Layout;
//! use gcpose::rigs::spec::RigSpec;
//! use gcpose::synth::capture::{CaptureOptions, capture};
//! use gcpose::synth::noise::NoiseOptions;
//!
//! let cap = capture(&CaptureOptions {
//!     rig: RigSpec::Ring(4),
//!     motion: "data/mocap/cmu/01_01_first360.bvh".into(),
//!     unit: gcpose::motion::CMU_UNIT_METRES,
//!     layout: Layout::Coco17,
//!     frames: 10,
//!     fps: Some(10.0),
//!     noise: NoiseOptions { sigma_px: 1.0, ..NoiseOptions::ideal() },
//!     seed: 2,
//!     k1: None,
//!     k2: None,
//!     time_offsets: None,
//! })?;
//! let det = cap.subject_detections(Layout::Coco17);
//! let mut start = cap.rig.clone();
//! start.cameras[1].intrinsics.fx *= 1.05;
//! start.cameras[1].intrinsics.fy *= 1.05;
//! let turn = gcpose::nalgebra::Rotation3::from_euler_angles(0.0, 0.0, 0.01).into_inner();
//! let c2 = &mut start.cameras[2];
//! c2.pose = gcpose::camera::Pose::from_center(c2.pose.r * turn, &c2.center());
//! let (options, check_options) = RefineSettings::default().options()?;
//! let r: CheckedRefinement = refine_checked(&start, &det, &options, &check_options)?;
//! assert!(r.divergence.is_empty(), "{:?}", r.divergence);
//! let (before, after) = (r.before.median_reprojection_px.unwrap(), r.after.median_reprojection_px.unwrap());
//! assert!(after < before && after < MAX_REPROJECTION_GROWTH * before);
//! let moved = compare_rigs(&r.refinement.rig, &start)?;
//! assert!(moved.pairs.iter().all(|p| p.relative_rotation_deg < MAX_ROTATION_JUMP_DEG));
//! let rounds = &r.refinement.report.rounds;
//! let kept = rounds.last().unwrap().observations as f64 / rounds[0].observations as f64;
//! assert!(kept >= MIN_KEPT_SHARE);
//! assert_eq!(diagnose(&start, &r.refinement, &r.before, &r.after)?, r.divergence);
//! // Judged the other way round (the refined rig as the start), the start's error is a growth.
//! let growth = diagnose(&start, &r.refinement, &r.after, &r.before)?;
//! assert!(matches!(growth[..], [Divergence::ReprojectionGrowth { .. }]));
//! // The CLI's flags name the settings in its messages.
//! let bad = RefineSettings { confidence: 1.5, ..RefineSettings::default() };
//! assert!(bad.options_named(|f| format!("--{f}")).unwrap_err().to_string().starts_with("--confidence"));
//! # Ok::<(), gcpose::Error>(())
//! ```

use crate::calibrate::motion::Smoothness;
use crate::calibrate::world_frame::BodyModel;
use crate::camera::Rig;
use crate::check::{CheckOptions, CheckReport, check, select_subjects, subject_grid};
use crate::io::openpose::Detections;
use crate::layout::Layout;
use crate::robust::loss::Loss;
use crate::solve::{
    Freedom, Gauge, GcArgument, GcOptions, IntrinsicsOptions, RefineOptions, Refinement, refine,
};
use crate::{Error, Result};
use serde::Serialize;

/// A refinement whose median reprojection error (as `gcpose check` measures it, before and
/// after) grows by more than this factor has diverged: the solve minimises that error, so
/// a robust refinement from a calibration of this rig never makes it much worse.
///
/// Example: [the module's](crate::eval::divergence#example).
pub const MAX_REPROJECTION_GROWTH: f64 = 1.5;
/// A focal length that changes by more than this factor (either way) has run away: a
/// calibration to refine is not off by a factor of two in field of view.
///
/// Example: [the module's](crate::eval::divergence#example).
pub const MAX_FOCAL_FACTOR: f64 = 2.0;
/// A change of any relative rotation between two cameras larger than this, degrees, is a
/// jump, not a refinement: bundle adjustment is a local method, and a start this far off is
/// not in its basin.
///
/// Example: [the module's](crate::eval::divergence#example).
pub const MAX_ROTATION_JUMP_DEG: f64 = 10.0;
/// The outlier rounds may drop at most half of the observations of the first round.
///
/// Example: [the module's](crate::eval::divergence#example).
pub const MIN_KEPT_SHARE: f64 = 0.5;

/// One criterion a refinement fails, with its figures; its `Display` is the sentence
/// `gcpose refine` prints.
///
/// Example: [the module's](crate::eval::divergence#example).
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "criterion", rename_all = "snake_case")]
#[non_exhaustive]
pub enum Divergence {
    /// The median reprojection error grew by more than [`MAX_REPROJECTION_GROWTH`].
    ReprojectionGrowth {
        /// Before the refinement, px.
        before_px: f64,
        /// After, px.
        after_px: f64,
    },
    /// The median reprojection error could be measured before, and not after (no joint
    /// triangulates on the refined rig).
    ReprojectionLost {
        /// Before the refinement, px.
        before_px: f64,
    },
    /// A camera's focal length changed by more than [`MAX_FOCAL_FACTOR`] (or is not finite).
    FocalRunaway {
        /// The camera's name.
        camera: String,
        /// `fx` before, px.
        before_px: f64,
        /// `fx` after, px.
        after_px: f64,
    },
    /// The relative rotation of two cameras changed by more than [`MAX_ROTATION_JUMP_DEG`]
    /// (or cannot be measured); the pair with the largest change.
    RotationJump {
        /// The two cameras' names.
        pair: [String; 2],
        /// The change, degrees (NaN when it cannot be measured).
        degrees: f64,
    },
    /// The outlier rounds kept less than [`MIN_KEPT_SHARE`] of the first round's observations.
    FewKept {
        /// Observations of the last round.
        kept: usize,
        /// Observations of the first round.
        of: usize,
    },
}

impl Divergence {
    /// The criterion's name, as serialized: `reprojection_growth`, `reprojection_lost`,
    /// `focal_runaway`, `rotation_jump` or `few_kept`.
    ///
    /// Example: [the module's](crate::eval::divergence#example).
    pub fn criterion(&self) -> &'static str {
        match self {
            Self::ReprojectionGrowth { .. } => "reprojection_growth",
            Self::ReprojectionLost { .. } => "reprojection_lost",
            Self::FocalRunaway { .. } => "focal_runaway",
            Self::RotationJump { .. } => "rotation_jump",
            Self::FewKept { .. } => "few_kept",
        }
    }

    /// The cameras the criterion names (none for the rig-wide ones).
    ///
    /// Example: [the module's](crate::eval::divergence#example).
    pub fn cameras(&self) -> Vec<&str> {
        match self {
            Self::FocalRunaway { camera, .. } => vec![camera.as_str()],
            Self::RotationJump { pair, .. } => pair.iter().map(String::as_str).collect(),
            _ => Vec::new(),
        }
    }
}

impl std::fmt::Display for Divergence {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::ReprojectionGrowth {
                before_px: b,
                after_px: a,
            } => write!(
                f,
                "the median reprojection error grew from {b:.3} px to {a:.3} px (more than \
                 {MAX_REPROJECTION_GROWTH}x)"
            ),
            Self::ReprojectionLost { before_px: b } => write!(
                f,
                "the median reprojection error was {b:.3} px before and cannot be measured after \
                 (no joint triangulates on the refined rig)"
            ),
            Self::FocalRunaway {
                camera,
                before_px,
                after_px,
            } => write!(
                f,
                "camera `{camera}`: the focal length ran away from {before_px:.1} px to \
                 {after_px:.1} px"
            ),
            Self::RotationJump {
                pair: [i, j],
                degrees,
            } => write!(
                f,
                "the relative rotation of cameras `{i}` and `{j}` jumped by {degrees:.2}° (more \
                 than {MAX_ROTATION_JUMP_DEG}°)"
            ),
            Self::FewKept { kept, of } => {
                let share = *kept as f64 / (*of).max(1) as f64;
                write!(
                    f,
                    "the outlier rounds kept {kept} of {of} observations ({:.0}%, less than \
                     {:.0}%)",
                    100.0 * share,
                    100.0 * MIN_KEPT_SHARE
                )
            }
        }
    }
}

/// Why `refined` (started from `start`) is bad by its own figures; empty when it is not.
/// `before` and `after` are `check` of `start` and of `refined.rig` on the same detections.
///
/// Example: [the module's](crate::eval::divergence#example).
pub fn diagnose(
    start: &Rig,
    refined: &Refinement,
    before: &CheckReport,
    after: &CheckReport,
) -> Result<Vec<Divergence>> {
    let mut problems = Vec::new();
    match (before.median_reprojection_px, after.median_reprojection_px) {
        (Some(b), Some(a)) if a > MAX_REPROJECTION_GROWTH * b => {
            problems.push(Divergence::ReprojectionGrowth {
                before_px: b,
                after_px: a,
            })
        }
        (Some(b), None) => problems.push(Divergence::ReprojectionLost { before_px: b }),
        _ => {}
    }
    for (s, r) in start.cameras.iter().zip(&refined.rig.cameras) {
        let factor = r.intrinsics.fx / s.intrinsics.fx;
        if !(factor.is_finite() && (1.0 / MAX_FOCAL_FACTOR..=MAX_FOCAL_FACTOR).contains(&factor)) {
            problems.push(Divergence::FocalRunaway {
                camera: s.name.clone(),
                before_px: s.intrinsics.fx,
                after_px: r.intrinsics.fx,
            });
        }
    }
    let moved = super::compare_rigs(&refined.rig, start)?;
    if let Some(p) = moved
        .pairs
        .iter()
        .filter(|p| {
            p.relative_rotation_deg.is_nan() || p.relative_rotation_deg > MAX_ROTATION_JUMP_DEG
        })
        .max_by(|a, b| a.relative_rotation_deg.total_cmp(&b.relative_rotation_deg))
    {
        problems.push(Divergence::RotationJump {
            pair: [
                start.cameras[p.i].name.clone(),
                start.cameras[p.j].name.clone(),
            ],
            degrees: p.relative_rotation_deg,
        });
    }
    let rounds = &refined.report.rounds;
    if let (Some(first), Some(last)) = (rounds.first(), rounds.last()) {
        let kept = last.observations as f64 / first.observations.max(1) as f64;
        if kept < MIN_KEPT_SHARE {
            problems.push(Divergence::FewKept {
                kept: last.observations,
                of: first.observations,
            });
        }
    }
    Ok(problems)
}

/// A refinement with the figures it was judged by.
///
/// Example: [the module's](crate::eval::divergence#example).
#[derive(Clone, Debug)]
pub struct CheckedRefinement {
    /// The solve's result.
    pub refinement: Refinement,
    /// `check` of the starting rig.
    pub before: CheckReport,
    /// `check` of the refined rig.
    pub after: CheckReport,
    /// Every criterion the refinement fails ([`diagnose`]); a caller refuses the result when
    /// it is not empty.
    pub divergence: Vec<Divergence>,
}

/// `gcpose refine`'s stages on detections read or built in code: the subject of each camera
/// and frame ([`select_subjects`] at `check_options.confidence`), [`check`] of `rig`, the
/// bundle adjustment ([`refine()`]), [`check`] of the refined rig, and [`diagnose`].
///
/// Example: [the module's](crate::eval::divergence#example).
pub fn refine_checked(
    rig: &Rig,
    detections: &Detections,
    options: &RefineOptions,
    check_options: &CheckOptions,
) -> Result<CheckedRefinement> {
    let subjects = select_subjects(rig, detections, check_options.confidence)?;
    let input = subject_grid(detections, &subjects);
    let before = check(rig, detections, check_options)?;
    let refinement = refine(rig, &input, options)?;
    let after = check(&refinement.rig, detections, check_options)?;
    let divergence = diagnose(rig, &refinement, &before, &after)?;
    Ok(CheckedRefinement {
        refinement,
        before,
        after,
        divergence,
    })
}

/// The settings of `gcpose refine`, with its defaults, as the CLI's flags and the Python
/// bindings' keyword arguments spell them; [`RefineSettings::options`] checks them together
/// and gives the solver's [`RefineOptions`] (and the [`CheckOptions`] of the divergence
/// check), so that every caller refines with the same defaults and the same refusals.
///
/// # Example
///
/// ```
/// use gcpose::eval::divergence::RefineSettings;
/// use gcpose::solve::Freedom;
///
/// let (options, _) = RefineSettings::default().options().unwrap();
/// assert_eq!(options.problem.intrinsics.focal, Freedom::PerCamera);
/// assert_eq!(options.outlier_thresholds_px, [30.0]);
///
/// let shared = RefineSettings { free: vec![], shared: vec!["focal".into()], ..Default::default() };
/// assert_eq!(shared.options().unwrap().0.problem.intrinsics.focal, Freedom::Shared);
///
/// // A parameter in both lists, or the smoothness with a free focal length, is refused, and
/// // the message names the settings as the caller spells them.
/// let both = RefineSettings { shared: vec!["focal".into()], ..Default::default() };
/// let e = both.options_named(|f| format!("--{}", f.replace('_', "-"))).unwrap_err();
/// assert!(e.to_string().contains("`focal` is in both --free and --shared"));
/// let smooth = RefineSettings { smooth: Some(20.0), ..Default::default() };
/// assert!(smooth.options().unwrap_err().to_string().starts_with("smooth needs hold_rig and free none"));
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct RefineSettings {
    /// Intrinsics estimated per camera, from `focal`, `pp`, `k1`, `k2` (`none` is skipped);
    /// the others are held. Default `["focal"]`.
    pub free: Vec<String>,
    /// Intrinsics estimated as one update shared by every camera (the paper's shared base of
    /// S+Δ), from the same names; a name may not be in both lists. Default empty.
    pub shared: Vec<String>,
    /// Robust loss on the squared reprojection error. Default `soft_l1:5`, `gcpose
    /// calibrate`'s first-pass loss.
    pub loss: Loss,
    /// Gröbner-basis residual families next to the reprojection error: orders 2, 3, 4.
    /// Default none.
    pub gc: Vec<usize>,
    /// Weight of each GC family. Default 1.
    pub gc_weight: f64,
    /// Outlier-rejection thresholds, px, decreasing; empty for one solve on every
    /// observation. Default `[30]`.
    pub outliers_px: Vec<f64>,
    /// Keypoints are used when their confidence is above this, in `[0, 1)`. Default 0.3.
    pub confidence: f64,
    /// Frame rate, Hz: the time step of `smooth`. Default 60.
    pub fps: f64,
    /// Hold every camera pose (and, with nothing in `free` or `shared`, the whole rig).
    pub hold_rig: bool,
    /// Bone-length constancy over frames of this layout's bones (σ = 2% of each length).
    pub bone_lengths: Option<Layout>,
    /// Temporal smoothness: an acceleration of this many m/s² costs one pixel. In metres, so
    /// only with `hold_rig` and nothing in `free` or `shared`.
    pub smooth: Option<f64>,
}

impl Default for RefineSettings {
    fn default() -> Self {
        Self {
            free: vec!["focal".into()],
            shared: Vec::new(),
            loss: Loss::SoftL1(5.0),
            gc: Vec::new(),
            gc_weight: 1.0,
            outliers_px: vec![30.0],
            confidence: 0.3,
            fps: 60.0,
            hold_rig: false,
            bone_lengths: None,
            smooth: None,
        }
    }
}

impl RefineSettings {
    /// [`RefineSettings::options_named`] with the fields' own names in the messages.
    ///
    /// Example: [the module's](crate::eval::divergence#example).
    pub fn options(&self) -> Result<(RefineOptions, CheckOptions)> {
        self.options_named(str::to_string)
    }

    /// The solver's options and the divergence check's, or [`Error::Invalid`] naming the
    /// first setting that is wrong, as `name` spells it (`name("free")`, `name("hold_rig")`,
    /// ...: the CLI passes its flags).
    ///
    /// Example: [the module's](crate::eval::divergence#example).
    pub fn options_named(
        &self,
        name: impl Fn(&str) -> String,
    ) -> Result<(RefineOptions, CheckOptions)> {
        let invalid = |m: String| Err(Error::Invalid(m));
        let check_options = CheckOptions {
            confidence: self.confidence,
        };
        if let Err(e) = check_options.validate() {
            return invalid(format!("{}: {e}", name("confidence")));
        }
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return invalid(format!("{} {} must be positive", name("fps"), self.fps));
        }
        if let Some(t) = self
            .outliers_px
            .iter()
            .find(|t| !(t.is_finite() && **t > 0.0))
        {
            return invalid(format!(
                "{}: {t} is not a positive number of px",
                name("outliers")
            ));
        }
        if self.outliers_px.windows(2).any(|w| w[1] > w[0]) {
            return invalid(format!(
                "{} {:?}: thresholds must be decreasing",
                name("outliers"),
                self.outliers_px
            ));
        }
        let mut options = RefineOptions {
            min_confidence: self.confidence,
            outlier_thresholds_px: self.outliers_px.clone(),
            ..RefineOptions::default()
        };
        options.problem.intrinsics = self.intrinsics(&name)?;
        if self.hold_rig {
            options.problem.gauge = Gauge::Rig;
        }
        if let Some(layout) = self.bone_lengths {
            let Some(body) = BodyModel::for_layout(layout, None) else {
                return invalid(format!(
                    "{}: layout {} has no bones",
                    name("bone_lengths"),
                    layout.name()
                ));
            };
            options.problem.bone_length = Some(body.bone_length_family());
        }
        if let Some(a) = self.smooth {
            let smoothness = Smoothness {
                frame_rate_hz: self.fps,
                acceleration_m_s2: a,
            };
            if let Err(e) = smoothness.validate() {
                return invalid(format!("{}: {e}", name("smooth")));
            }
            if !(self.hold_rig && options.problem.intrinsics == IntrinsicsOptions::held()) {
                return invalid(format!(
                    "{} needs {} and {} none: the smoothness is in metres, and a rig whose poses \
                     or focal lengths move lets the scene shrink under it",
                    name("smooth"),
                    name("hold_rig"),
                    name("free")
                ));
            }
            options.problem.smoothness = Some(smoothness.family());
        }
        if !self.gc.is_empty() {
            let gc = GcOptions::new(self.gc.clone(), self.gc_weight).map_err(|e| {
                Error::Invalid(match e {
                    GcArgument::Orders => {
                        format!(
                            "{} {:?}: expected a list of 2, 3 and 4",
                            name("gc"),
                            self.gc
                        )
                    }
                    GcArgument::Weight => {
                        format!("{} {} must be positive", name("gc_weight"), self.gc_weight)
                    }
                })
            })?;
            options.problem.gc = Some(gc);
        }
        if let Some(r) = options.problem.reprojection.as_mut() {
            r.loss = self.loss;
        }
        Ok((options, check_options))
    }

    /// The estimated intrinsics: per camera from `free`, shared by the rig from `shared`.
    fn intrinsics(&self, name: &impl Fn(&str) -> String) -> Result<IntrinsicsOptions> {
        let mut o = IntrinsicsOptions::held();
        for (field, list, how) in [
            ("free", &self.free, Freedom::PerCamera),
            ("shared", &self.shared, Freedom::Shared),
        ] {
            for item in list.iter().map(|s| s.trim()) {
                let slot = match item {
                    "focal" => &mut o.focal,
                    "pp" => &mut o.principal_point,
                    "k1" => &mut o.k1,
                    "k2" => &mut o.k2,
                    "none" | "" => continue,
                    other => {
                        return Err(Error::Invalid(format!(
                            "{}: unknown parameter `{other}` (expected focal, pp, k1, k2 or none)",
                            name(field)
                        )));
                    }
                };
                if *slot != Freedom::Fixed {
                    return Err(Error::Invalid(format!(
                        "`{item}` is in both {} and {}: it is estimated per camera or shared, \
                         not both",
                        name("free"),
                        name("shared")
                    )));
                }
                *slot = how;
            }
        }
        Ok(o)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::{calibration, openpose};
    use nalgebra::{Rotation3, Vector3};

    /// The Pose2Sim demo and its Qualisys reference: a rig the refinement must not move far.
    fn demo() -> (Rig, Detections) {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/pose2sim-demo");
        let rig = calibration::read(&root.join("calibration/Calib_qualisys.toml")).unwrap();
        let det = openpose::read_folder(&root.join("pose"), Some(Layout::Body25b)).unwrap();
        (rig, det)
    }

    fn criteria(d: &[Divergence]) -> Vec<&'static str> {
        d.iter().map(Divergence::criterion).collect()
    }

    #[test]
    fn a_sound_refinement_passes_and_each_spoilt_one_names_its_criterion() {
        let (rig, det) = demo();
        let (options, check_options) = RefineSettings::default().options().unwrap();
        let checked = refine_checked(&rig, &det, &options, &check_options).unwrap();
        assert!(checked.divergence.is_empty(), "{:?}", checked.divergence);
        let judge = |spoilt: &Refinement| {
            let after = check(&spoilt.rig, &det, &check_options).unwrap();
            diagnose(&rig, spoilt, &checked.before, &after).unwrap()
        };

        // One focal length 2.5 times longer: a runaway of that camera alone, and the fit breaks.
        let mut long = checked.refinement.clone();
        long.rig.cameras[1].intrinsics.fx *= 2.5;
        long.rig.cameras[1].intrinsics.fy *= 2.5;
        let d = judge(&long);
        let runaway: Vec<_> = d
            .iter()
            .filter(|p| p.criterion() == "focal_runaway")
            .flat_map(Divergence::cameras)
            .collect();
        assert_eq!(runaway, [rig.cameras[1].name.as_str()], "{d:?}");
        assert!(criteria(&d).contains(&"reprojection_growth"), "{d:?}");

        // A focal length changed by less than the factor is no runaway.
        let mut near = checked.refinement.clone();
        near.rig.cameras[1].intrinsics.fx *= 1.8;
        near.rig.cameras[1].intrinsics.fy *= 1.8;
        assert!(!criteria(&judge(&near)).contains(&"focal_runaway"));

        // One camera turned by 15° about its vertical axis: a jump of a pair that holds it.
        let mut turned = checked.refinement.clone();
        let turn = Rotation3::from_axis_angle(&Vector3::y_axis(), 15f64.to_radians());
        turned.rig.cameras[2].pose.r = turn.matrix() * turned.rig.cameras[2].pose.r;
        let d = judge(&turned);
        let jump = d
            .iter()
            .find(|p| p.criterion() == "rotation_jump")
            .unwrap_or_else(|| panic!("{d:?}"));
        assert!(
            jump.cameras().contains(&rig.cameras[2].name.as_str()),
            "{jump:?}"
        );
        match jump {
            Divergence::RotationJump { degrees, .. } => {
                assert!((degrees - 15.0).abs() < 2.0, "{degrees}")
            }
            other => panic!("{other:?}"),
        }

        // The last outlier round keeping a third of the first's observations.
        let mut few = checked.refinement.clone();
        let first = few.report.rounds[0].observations;
        few.report.rounds.last_mut().unwrap().observations = first / 3;
        assert_eq!(criteria(&judge(&few)), ["few_kept"]);
    }
}
