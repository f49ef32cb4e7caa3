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

use crate::Result;
use crate::camera::Rig;
use crate::check::{CheckOptions, CheckReport, check, select_subjects, subject_grid};
use crate::io::openpose::Detections;
use crate::solve::{RefineOptions, Refinement, refine};
use serde::Serialize;

/// A refinement whose median reprojection error (as `gcpose check` measures it, before and
/// after) grows by more than this factor has diverged: the solve minimises that error, so
/// a robust refinement from a calibration of this rig never makes it much worse.
pub const MAX_REPROJECTION_GROWTH: f64 = 1.5;
/// A focal length that changes by more than this factor (either way) has run away: a
/// calibration to refine is not off by a factor of two in field of view.
pub const MAX_FOCAL_FACTOR: f64 = 2.0;
/// A change of any relative rotation between two cameras larger than this, degrees, is a
/// jump, not a refinement: bundle adjustment is a local method, and a start this far off is
/// not in its basin.
pub const MAX_ROTATION_JUMP_DEG: f64 = 10.0;
/// The outlier rounds may drop at most half of the observations of the first round.
pub const MIN_KEPT_SHARE: f64 = 0.5;

/// One criterion a refinement fails, with its figures; its `Display` is the sentence
/// `gcpose refine` prints.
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
