//! The world frame of a calibration: metric scale from a bone-length prior, z up from the
//! person's vertical, and the origin on the floor under the subject (issue: world frame).
//!
//! A keypoint-only reconstruction is known up to a similarity. This step fixes it:
//! 1. **Up**: the mean over frames of the unit vector from the mean of the `lower` keypoints
//!    (ankles) to the mean of the `upper` keypoints (shoulders), rotated onto +z by the smallest
//!    rotation. Heading is kept: the rotation is about the axis `u × z`.
//! 2. **Scale**, from the subject's stature when it is known (`--height`): per frame, the
//!    height of the `top` keypoints (the head top, else the eyes) above the lower heel (else
//!    ankle), which rising on tiptoe or jumping with straight legs leaves unchanged; its 95th
//!    percentile over frames (the subject upright) against the stature less what lies above
//!    the top keypoints and below the heels or ankles. The subject's own proportions do not
//!    enter. Otherwise from the bones: for each bone with a reference length (default adult
//!    anthropometry), the median over frames of its reconstructed length; the scale is the
//!    median over bones of reference / reconstructed. Both are reported when both exist.
//! 3. **Origin**: x and y at the geometric median over frames of the subject's horizontal
//!    centroid (the point of least summed distance to them, a robust centre that turns with
//!    the points: a median of x and of y taken apart depends on the axes, so the origin moved
//!    with the input's heading); z = 0 at the floor, the 5th percentile of the height of the
//!    `feet` keypoints less their standing height (an ankle height when the layout's feet are
//!    its ankles).
//!
//! It also diagnoses solutions that a similarity cannot fix: points behind cameras (a rig
//! turned inside out) and a mirrored body (left and right exchanged with respect to the facing
//! direction), each reported as a warning with the fraction that triggered it.
//!
//! # Example
//!
//! The world frame's scale, up direction and floor are properties of the reconstruction, not
//! of the frame it comes in: moved into an arbitrary frame (half the scale, turned, shifted),
//! the true reconstruction of a synthetic capture comes back with every camera at the height
//! and the distances from the others that the truth itself gets (the heading about z stays
//! free). That frame is metric, with z along the walking subject's mean vertical (within its
//! lean of the truth's z).
//!
//! ```
//! use gcpose::calibrate::pipeline::CalibrationReport;
//! use gcpose::calibrate::world_frame::{
//!     BodyModel, MIN_IN_FRONT_FRACTION, MIN_SCALE_BONE_M, STANDING_PERCENTILE, STATURE_BONES_DISAGREE,
//!     WorldFrameReport, apply, estimate, stage,
//! };
//! use gcpose::eval::Similarity;
//! use gcpose::nalgebra::{Rotation3, Vector3};
//! // `cap`: 40 frames of a synthetic capture of the Human3.6M rig, BODY_25B keypoints (hidden
//! // lines; see `calibrate`'s example); `cap.truth` is in metres, z up, floor at z = 0.
//! # use gcpose::layout::Layout;
//! # use gcpose::rigs::spec::RigSpec;
//! # use gcpose::synth::capture::{CaptureOptions, capture};
//! # use gcpose::synth::noise::NoiseOptions;
//! # let cap = capture(&CaptureOptions {
//! #     rig: RigSpec::H36m("S1".into()),
//! #     motion: "data/mocap/cmu/01_01_first360.bvh".into(),
//! #     unit: gcpose::motion::CMU_UNIT_METRES,
//! #     layout: Layout::Body25b,
//! #     frames: 40,
//! #     fps: Some(30.0),
//! #     noise: NoiseOptions { sigma_px: 1.0, ..NoiseOptions::ideal() },
//! #     seed: 1,
//! #     k1: None,
//! #     k2: None,
//! #     time_offsets: None,
//! # })?;
//! # let det = cap.subject_detections(Layout::Body25b);
//! let body = BodyModel::for_layout(Layout::Body25b, None).expect("BODY_25B has shoulders");
//! // Only bones of at least MIN_SCALE_BONE_M enter the scale.
//! assert!(body.bones.iter().all(|&(_, _, len)| len >= MIN_SCALE_BONE_M));
//! assert_eq!(body.bone_length_family().bones.len(), body.bones.len());
//! let truth: Vec<Vec<Option<Vector3<f64>>>> = cap.truth.iter().map(|f| f.iter().map(|x| Some(*x)).collect()).collect();
//! let (here, report): (Similarity, WorldFrameReport) = estimate(&cap.rig, &truth, &body)?;
//! // The scale from the bones of a default adult: within the subject's difference from it.
//! assert!((report.scale - 1.0).abs() < 0.15 && report.scale_from == "bones");
//! let tilt = (here.r * Vector3::z()).angle(&Vector3::z()).to_degrees();
//! assert!(tilt < 10.0, "{tilt}°");
//! let (mut rig, mut points) = (cap.rig.clone(), truth.clone());
//! apply(&here, &mut rig, &mut points);
//!
//! let away = Similarity { scale: 0.5, r: Rotation3::from_euler_angles(0.3, -0.2, 1.0).into_inner(), t: Vector3::new(1.0, 2.0, 3.0) };
//! let (mut moved, mut moved_points) = (cap.rig.clone(), truth.clone());
//! apply(&away, &mut moved, &mut moved_points);
//! let (back, moved_report) = estimate(&moved, &moved_points, &body)?;
//! assert!((moved_report.scale / report.scale - 2.0).abs() < 1e-9);
//! apply(&back, &mut moved, &mut moved_points);
//! let c = |r: &gcpose::camera::Rig, i: usize| r.cameras[i].center();
//! for i in 0..4 {
//!     assert!((c(&moved, i).z - c(&rig, i).z).abs() < 1e-6);
//!     assert!(((c(&moved, i) - c(&moved, 0)).norm() - (c(&rig, i) - c(&rig, 0)).norm()).abs() < 1e-6);
//! }
//! // Stage 7 does the same into the run's report, and refuses a rig turned inside out (fewer
//! // than MIN_IN_FRONT_FRACTION of the points in front of the cameras).
//! let (mut staged, mut staged_points) = (cap.rig.clone(), truth.clone());
//! apply(&away, &mut staged, &mut staged_points);
//! let mut run = CalibrationReport::default();
//! stage(Some(&body), &mut staged, &mut staged_points, &mut run)?;
//! assert!(run.world_frame.is_some() && (staged.cameras[0].center() - moved.cameras[0].center()).norm() < 1e-9);
//! // With a known stature the scale comes from the standing height (the STANDING_PERCENTILE of
//! // the head top's height over frames), checked against the bones' (STATURE_BONES_DISAGREE).
//! let tall = BodyModel::for_layout(Layout::Body25b, Some(1.8)).expect("shoulders");
//! assert_eq!(estimate(&rig, &points, &tall)?.1.scale_from, "stature");
//! # Ok::<(), gcpose::Error>(())
//! ```

use crate::camera::{Rig, so3};
use crate::check::median;
use crate::eval::Similarity;
use crate::layout::{ADULT_STATURE_M, Layout};
use crate::robust::loss::Loss;
use crate::solve::BoneLengthOptions;
use crate::{Error, Result};
use nalgebra::{Matrix3, Vector2, Vector3};
use serde::Serialize;

/// The keypoints that tell the world frame, by index in the layout.
///
/// Example: [the module's](crate::calibrate::world_frame#example).
#[derive(Clone, Debug)]
pub struct BodyModel {
    /// The keypoint layout whose indices the model holds ([`BodyModel::for_layout`] sets it);
    /// `None` for a model built by hand. [`crate::calibrate::validate::validate_input`]
    /// refuses detections of another layout.
    pub layout: Option<Layout>,
    /// Bones `(a, b, reference length in metres)`.
    pub bones: Vec<(usize, usize, f64)>,
    /// Keypoints whose mean is the bottom of the vertical (ankles).
    pub lower: Vec<usize>,
    /// Keypoints whose mean is the top of the vertical (shoulders).
    pub upper: Vec<usize>,
    /// Keypoints that touch the floor (ankles, heels, toes).
    pub feet: Vec<usize>,
    /// Left and right shoulder, to tell the facing direction.
    pub shoulders: (usize, usize),
    /// The nose, which lies in front of the shoulders in a body that is not mirrored.
    pub nose: Option<usize>,
    /// Height of the `feet` keypoints above the floor when standing, metres (0 for heels and
    /// toes, an ankle height for ankles).
    pub feet_height_m: f64,
    /// Left/right keypoint pairs `[left, right]`, for the repair of label swaps.
    pub left_right: Vec<[usize; 2]>,
    /// The subject's stature when it is known, metres: the scale then comes from it.
    pub stature_m: Option<f64>,
    /// Keypoints whose mean is the top of the measured standing height: the head top, else
    /// the eyes.
    pub top: Vec<usize>,
    /// The height of the `top` keypoints when standing, as a fraction of the stature: 1 for the
    /// head top, 0.936 for the eyes (Winter).
    pub top_height_fraction: f64,
    /// Keypoints from which the standing height is measured, per frame from the lowest: the
    /// heels, else the ankles (points that rise with the body on tiptoe, unlike the toes).
    pub base: Vec<usize>,
    /// Height of the `base` keypoints above the floor when standing, metres: 0 for heels, an
    /// ankle height (0.039 H, Winter) for ankles.
    pub base_height_m: f64,
}

/// Fewer (point, camera) pairs in front of the camera than this fraction means a rig turned
/// inside out.
///
/// Example: [the module's](crate::calibrate::world_frame#example).
pub const MIN_IN_FRONT_FRACTION: f64 = 0.9;

/// Percentile over frames of the `top` keypoints' height above the lower `base` keypoint that
/// is taken as the standing height (the subject upright; walking and bending lower it).
///
/// Example: [the module's](crate::calibrate::world_frame#example).
pub const STANDING_PERCENTILE: f64 = 0.95;

/// A scale from the stature that differs from the bones' (at that stature) by more than this
/// fraction is reported: the subject never stood upright, or the height is wrong.
///
/// Example: [the module's](crate::calibrate::world_frame#example).
pub const STATURE_BONES_DISAGREE: f64 = 0.25;

/// Bones shorter than this are left out of the scale estimate: face and foot segments are a
/// few centimetres, where a detector's pixel noise is a large fraction of the length.
///
/// Example: [the module's](crate::calibrate::world_frame#example).
pub const MIN_SCALE_BONE_M: f64 = 0.2;

impl BodyModel {
    /// Bone-length constancy on this body's bones, as `calibrate` and `refine` use it: one
    /// unknown length per bone, σ the family's default fraction of it
    /// ([`BoneLengthOptions::new`]), and a Huber loss at 3 σ so that a joint the detector put
    /// on the wrong limb pulls linearly.
    ///
    /// Example: [the module's](crate::calibrate::world_frame#example).
    pub fn bone_length_family(&self) -> BoneLengthOptions {
        BoneLengthOptions {
            loss: Loss::Huber(3.0),
            ..BoneLengthOptions::new(self.bones.iter().map(|&(a, c, _)| [a, c]).collect())
        }
    }

    /// The body model of a keypoint layout: its bones of at least [`MIN_SCALE_BONE_M`] with
    /// their default adult lengths ([`crate::layout::Segment`], Winter's fractions of
    /// stature) scaled to `stature_m` (default [`ADULT_STATURE_M`]), its vertical, feet,
    /// shoulders and nose. `stature_m` is also kept as the subject's known stature, from which
    /// [`estimate`] takes the scale. `None` when the layout lacks shoulders.
    ///
    /// Example: [the module's](crate::calibrate::world_frame#example).
    pub fn for_layout(layout: Layout, stature_m: Option<f64>) -> Option<Self> {
        let h = stature_m.unwrap_or(ADULT_STATURE_M);
        let bones = layout
            .bones()
            .into_iter()
            .filter(|b| b.segment.default_length() >= MIN_SCALE_BONE_M)
            .map(|b| (b.parent, b.child, b.segment.length_for_stature(h)))
            .collect();
        let vertical = layout.vertical();
        let feet = layout.feet();
        let ankles_only = feet
            .iter()
            .all(|&i| layout.keypoint_names()[i].contains("Ankle"));
        let head_top = layout
            .index_of("HeadTop")
            .or_else(|| layout.index_of("Head"));
        let heels: Vec<usize> = ["LHeel", "RHeel"]
            .iter()
            .filter_map(|n| layout.index_of(n))
            .collect();
        let (base, base_height_m) = if heels.len() == 2 {
            (heels, 0.0)
        } else {
            (vertical.bottom.clone(), 0.039 * h)
        };
        let (top, top_height_fraction) = match head_top {
            Some(i) => (vec![i], 1.0),
            None => (
                ["LEye", "REye"]
                    .iter()
                    .filter_map(|n| layout.index_of(n))
                    .collect(),
                // Eye level: 0.936 H (Winter).
                0.936,
            ),
        };
        Some(Self {
            layout: Some(layout),
            bones,
            lower: vertical.bottom,
            upper: vertical.top,
            feet,
            shoulders: (layout.index_of("LShoulder")?, layout.index_of("RShoulder")?),
            nose: layout.index_of("Nose"),
            // Ankle height: 0.039 H (Winter).
            feet_height_m: if ankles_only { 0.039 * h } else { 0.0 },
            left_right: layout.left_right_pairs(),
            stature_m,
            top,
            top_height_fraction,
            base,
            base_height_m,
        })
    }
}

/// What the world-frame step did and found.
///
/// Example: [the module's](crate::calibrate::world_frame#example).
#[derive(Clone, Debug, Serialize)]
pub struct WorldFrameReport {
    /// Metres per reconstruction unit.
    pub scale: f64,
    /// What the scale comes from: `"stature"` (the known height) or `"bones"`.
    pub scale_from: &'static str,
    /// The scale the bones give, at the known stature or the default adult's (`None` when no
    /// bone was reconstructed).
    pub bones_scale: Option<f64>,
    /// The subject's standing height as reconstructed, metres at `scale`: the
    /// [`STANDING_PERCENTILE`] over frames of the `top` keypoints' height above the lower
    /// `base` keypoint, plus what the body model puts above the one and below the other;
    /// `None` when they were never reconstructed together.
    pub standing_height_m: Option<f64>,
    /// Bones that entered the bones' scale estimate.
    pub bones_used: usize,
    /// Spread of the per-bone scale estimates: median absolute deviation over the median.
    pub scale_spread: f64,
    /// How much each bone's length varies over frames: per bone, 1.4826 times the median
    /// absolute deviation of its length over its median; the median over bones (`None` with no
    /// bone seen in three frames). A rig that is wrong reconstructs a rigid bone longer in some
    /// poses than in others.
    pub bone_length_variation: Option<f64>,
    /// The largest disagreement between a left bone and its right twin: over the pairs whose
    /// both bones were reconstructed, the largest `|ln(left / right)|` of their median lengths
    /// over frames (`None` without such a pair). People are nearly symmetric; a wrong rig
    /// stretches one side's limbs against the other's.
    pub left_right_bone_asymmetry: Option<f64>,
    /// Frames whose vertical entered the up estimate.
    pub frames_used: usize,
    /// Mean angle between the per-frame verticals and the final up direction, degrees.
    pub vertical_spread_deg: f64,
    /// Fraction of (point, camera) pairs in front of the camera.
    pub in_front_fraction: f64,
    /// Fraction of frames whose nose lies in front of the shoulders (None without a nose).
    pub facing_consistent_fraction: Option<f64>,
    /// Warnings: a rig inside out, a mirrored body, a poorly determined scale or vertical.
    pub warnings: Vec<String>,
}

fn mean_of(frame: &[Option<Vector3<f64>>], idx: &[usize]) -> Option<Vector3<f64>> {
    let pts: Vec<Vector3<f64>> = idx
        .iter()
        .filter_map(|&i| frame.get(i).copied().flatten())
        .collect();
    (!pts.is_empty()).then(|| pts.iter().sum::<Vector3<f64>>() / pts.len() as f64)
}

/// The smallest rotation taking unit vector `a` onto unit vector `b`.
fn rotation_between(a: &Vector3<f64>, b: &Vector3<f64>) -> Matrix3<f64> {
    let axis = a.cross(b);
    let s = axis.norm();
    let c = a.dot(b);
    if s < 1e-12 {
        if c > 0.0 {
            return Matrix3::identity();
        }
        // Opposite: half a turn about any axis orthogonal to a.
        let ortho = if a.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        return so3::exp(&(a.cross(&ortho).normalize() * std::f64::consts::PI));
    }
    so3::exp(&(axis / s * s.atan2(c)))
}

/// Weiszfeld's iterations at most: each costs one pass over the frames.
const WEISZFELD_MAX_ITERATIONS: usize = 1000;

/// The geometric median of `points`, `argmin_y sum_i |x_i - y|` (`None` without points): by
/// Weiszfeld's iteration `y <- sum_i w_i x_i / sum_i w_i`, `w_i = 1 / |x_i - y|`, from their
/// mean, with Vardi and Zhang's step at an iterate that meets a point (PNAS 97, 2000: a point
/// that is the median is kept, any other is left along the pull of the others), until
/// a step shorter than 1e-12 of the points' mean distance from their mean. Every iterate turns
/// with the points, so a rotation of the input rotates the result to rounding even where the
/// iteration stops before converging.
fn geometric_median(points: &[Vector2<f64>]) -> Option<Vector2<f64>> {
    if points.is_empty() {
        return None;
    }
    // Centred, so that far-off coordinates cost no precision.
    let mean = points.iter().sum::<Vector2<f64>>() / points.len() as f64;
    let q: Vec<Vector2<f64>> = points.iter().map(|p| p - mean).collect();
    let spread = q.iter().map(|p| p.norm()).sum::<f64>() / q.len() as f64;
    if spread == 0.0 {
        return Some(mean);
    }
    let (tol, at) = (1e-12 * spread, 1e-15 * spread);
    let mut y = Vector2::zeros();
    for _ in 0..WEISZFELD_MAX_ITERATIONS {
        let (mut num, mut den, mut pull, mut coincident) =
            (Vector2::zeros(), 0.0, Vector2::zeros(), 0.0);
        for p in &q {
            let d = (p - y).norm();
            if d <= at {
                coincident += 1.0;
                continue;
            }
            num += p / d;
            den += 1.0 / d;
            pull += (p - y) / d;
        }
        if den == 0.0 {
            break;
        }
        let weiszfeld = num / den;
        let next = if coincident == 0.0 {
            weiszfeld
        } else {
            // At a point of multiplicity η: it is the median when the others pull by at most η.
            let r = pull.norm();
            if r <= coincident {
                break;
            }
            let g = coincident / r;
            weiszfeld * (1.0 - g) + y * g
        };
        let step = (next - y).norm();
        y = next;
        if step <= tol {
            break;
        }
    }
    Some(mean + y)
}

/// Finds the similarity that puts the reconstruction (`rig` and `points[frame][keypoint]`) in
/// the metric, z-up, floor-origin world frame, and reports on it. Apply the result with
/// [`apply`]. Errors when no bone or no vertical can be measured.
///
/// Example: [the module's](crate::calibrate::world_frame#example).
pub fn estimate(
    rig: &Rig,
    points: &[Vec<Option<Vector3<f64>>>],
    body: &BodyModel,
) -> Result<(Similarity, WorldFrameReport)> {
    let mut warnings = Vec::new();
    // 1. Up.
    let verticals: Vec<Vector3<f64>> = points
        .iter()
        .filter_map(|f| {
            let v = mean_of(f, &body.upper)? - mean_of(f, &body.lower)?;
            v.try_normalize(1e-12)
        })
        .collect();
    if verticals.is_empty() {
        return Err(Error::Degenerate(
            "the person's vertical (ankles to shoulders) was not reconstructed in any frame".into(),
        ));
    }
    let up = verticals.iter().sum::<Vector3<f64>>().try_normalize(1e-12).ok_or_else(|| {
        Error::Degenerate("the person's per-frame verticals cancel out: is the subject lying down or tumbling?".into())
    })?;
    let vertical_spread_deg = verticals
        .iter()
        .map(|v| v.dot(&up).clamp(-1.0, 1.0).acos().to_degrees())
        .sum::<f64>()
        / verticals.len() as f64;
    if vertical_spread_deg > 25.0 {
        warnings.push(format!("the person's vertical varies by {vertical_spread_deg:.0}° on average: the up direction is uncertain"));
    }
    // 2. Scale: from the bones, and from the stature when it is known.
    let mut per_bone = Vec::new();
    // Per bone of the model: its median length over frames (reconstruction units) and the
    // robust spread of its length over frames (1.4826 MAD over the median).
    let mut bone_medians: Vec<Option<f64>> = Vec::with_capacity(body.bones.len());
    let mut bone_cv = Vec::new();
    for &(a, b, len) in &body.bones {
        let mut lengths: Vec<f64> = points
            .iter()
            .filter_map(|f| {
                Some((f.get(a).copied().flatten()? - f.get(b).copied().flatten()?).norm())
            })
            .filter(|l| *l > 0.0)
            .collect();
        let m = median(&mut lengths);
        if let Some(m) = m {
            per_bone.push(len / m);
            if lengths.len() >= 3 {
                let mut dev: Vec<f64> = lengths.iter().map(|l| (l - m).abs()).collect();
                bone_cv.push(1.4826 * median(&mut dev).unwrap_or(0.0) / m);
            }
        }
        bone_medians.push(m);
    }
    let bone_length_variation = median(&mut bone_cv);
    let left_right_bone_asymmetry = left_right_asymmetry(body, &bone_medians);
    let bones_used = per_bone.len();
    let bones_scale = median(&mut per_bone.clone());
    let scale_spread = bones_scale.map_or(0.0, |m| {
        let mut dev: Vec<f64> = per_bone.iter().map(|s| (s - m).abs()).collect();
        median(&mut dev).unwrap_or(0.0) / m
    });
    let height_of = |p: &Vector3<f64>| up.dot(p);
    // Per frame, the top keypoints above the lower heel (or ankle): that height does not
    // change when the subject rises on tiptoe or jumps with straight legs, so its high
    // percentile is the upright, straight-legged frames.
    let mut standing: Vec<f64> = points
        .iter()
        .filter_map(|f| {
            let top = height_of(&mean_of(f, &body.top)?);
            let base = body
                .base
                .iter()
                .filter_map(|&i| f.get(i).copied().flatten())
                .map(|p| height_of(&p))
                .reduce(f64::min)?;
            Some(top - base)
        })
        .collect();
    let mut feet_z: Vec<f64> = points
        .iter()
        .flat_map(|f| {
            body.feet
                .iter()
                .filter_map(|&i| f.get(i).copied().flatten())
        })
        .map(|p| height_of(&p))
        .collect();
    standing.sort_by(f64::total_cmp);
    feet_z.sort_by(f64::total_cmp);
    let percentile = |v: &[f64], q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    let standing_units = (!standing.is_empty())
        .then(|| percentile(&standing, STANDING_PERCENTILE))
        .filter(|d| *d > 0.0);
    let (scale, scale_from) = match (body.stature_m, standing_units, bones_scale) {
        (Some(h), Some(d), _) => {
            let s = (h * body.top_height_fraction - body.base_height_m) / d;
            if let Some(b) = bones_scale.filter(|b| (s / b - 1.0).abs() > STATURE_BONES_DISAGREE) {
                warnings.push(format!(
                    "the stature of {h:.2} m and the bones disagree on the scale ({:+.0}%): the subject may never stand upright, or the height is wrong",
                    100.0 * (s / b - 1.0)
                ));
            }
            (s, "stature")
        }
        (stature, _, Some(b)) => {
            if stature.is_some() {
                warnings.push(
                    "the subject's head top (or eyes) and heels (or ankles) were never reconstructed together: the scale comes from the bones at the given height".into(),
                );
            }
            (b, "bones")
        }
        (_, _, None) => {
            return Err(Error::Degenerate(
                "no bone of the layout was reconstructed in any frame: the metric scale is unknown"
                    .into(),
            ));
        }
    };
    if scale_from == "bones" && scale_spread > 0.15 {
        warnings.push(format!(
            "bone lengths disagree on the scale (spread {:.0}%): check the layout or --height",
            100.0 * scale_spread
        ));
    }
    let standing_height_m = standing_units.map(|d| {
        d * scale
            + body.base_height_m
            + (1.0 - body.top_height_fraction) * body.stature_m.unwrap_or(ADULT_STATURE_M)
    });
    let r = rotation_between(&up, &Vector3::z());
    // 3. Origin: after rotation and scale.
    let map = |p: &Vector3<f64>| r * p * scale;
    // The floor lies the feet keypoints' standing height below their 5th percentile.
    let floor = feet_z.first().map_or(0.0, |_| {
        scale * percentile(&feet_z, 0.05) - body.feet_height_m
    });
    let centroids: Vec<Vector2<f64>> = points
        .iter()
        .filter_map(|f| {
            let all: Vec<usize> = (0..f.len()).collect();
            mean_of(f, &all).map(|c| map(&c).xy())
        })
        .collect();
    let centre = geometric_median(&centroids).unwrap_or_else(Vector2::zeros);
    let origin = Vector3::new(centre.x, centre.y, floor);
    let sim = Similarity {
        scale,
        r,
        t: -origin,
    };
    // Diagnoses.
    let (mut front, mut total) = (0usize, 0usize);
    for f in points {
        for p in f.iter().flatten() {
            for c in &rig.cameras {
                total += 1;
                front += usize::from(c.depth(p) > 0.0);
            }
        }
    }
    let in_front_fraction = if total > 0 {
        front as f64 / total as f64
    } else {
        1.0
    };
    if in_front_fraction < MIN_IN_FRONT_FRACTION {
        warnings.push(format!(
            "only {:.0}% of the points lie in front of the cameras that should see them: the rig may be inside out (cameras behind the subject)",
            100.0 * in_front_fraction
        ));
    }
    let facing_consistent_fraction = body.nose.map(|nose| {
        let (l, rr) = body.shoulders;
        let votes: Vec<bool> = points
            .iter()
            .filter_map(|f| {
                let (pl, pr, pn) = (
                    map(&f.get(l).copied().flatten()?),
                    map(&f.get(rr).copied().flatten()?),
                    map(&f.get(nose).copied().flatten()?),
                );
                let left = pl - pr;
                let facing = left.cross(&Vector3::z());
                Some(facing.dot(&(pn - (pl + pr) * 0.5)) > 0.0)
            })
            .collect();
        if votes.is_empty() {
            1.0
        } else {
            votes.iter().filter(|&&v| v).count() as f64 / votes.len() as f64
        }
    });
    if let Some(fr) = facing_consistent_fraction {
        if fr < 0.5 {
            warnings.push(format!(
                "in {:.0}% of the frames the nose lies behind the shoulders: the body is mirrored (left and right exchanged) or the solution is flipped",
                100.0 * (1.0 - fr)
            ));
        }
    }
    Ok((
        sim,
        WorldFrameReport {
            scale,
            scale_from,
            bones_scale,
            standing_height_m,
            bones_used,
            scale_spread,
            bone_length_variation,
            left_right_bone_asymmetry,
            frames_used: verticals.len(),
            vertical_spread_deg,
            in_front_fraction,
            facing_consistent_fraction,
            warnings,
        },
    ))
}

/// Over the body's bones `(a, b)` whose mirror image `(m(a), m(b))` (left and right keypoints
/// exchanged) is another bone of the body, with both `medians` known: the largest
/// `|ln(median(a, b) / median(m(a), m(b)))|`.
fn left_right_asymmetry(body: &BodyModel, medians: &[Option<f64>]) -> Option<f64> {
    let mirror = |k: usize| {
        body.left_right
            .iter()
            .find_map(|&[l, r]| (k == l).then_some(r).or((k == r).then_some(l)))
            .unwrap_or(k)
    };
    let mut worst: Option<f64> = None;
    for (i, &(a, b, _)) in body.bones.iter().enumerate() {
        let (ma, mb) = (mirror(a), mirror(b));
        if (ma, mb) == (a, b) {
            continue;
        }
        let Some(j) = body
            .bones
            .iter()
            .position(|&(x, y, _)| (x, y) == (ma, mb) || (x, y) == (mb, ma))
        else {
            continue;
        };
        if j <= i {
            continue;
        }
        if let (Some(p), Some(q)) = (medians[i], medians[j]) {
            let d = (p / q).ln().abs();
            worst = Some(worst.map_or(d, |w: f64| w.max(d)));
        }
    }
    worst
}

/// Applies a world similarity `X' = s R X + t` to a rig and its points, in place.
///
/// Example: [the module's](crate::calibrate::world_frame#example).
pub fn apply(sim: &Similarity, rig: &mut Rig, points: &mut [Vec<Option<Vector3<f64>>>]) {
    for c in &mut rig.cameras {
        let r = c.pose.r * sim.r.transpose();
        c.pose.t = c.pose.t * sim.scale - r * sim.t;
        c.pose.r = r;
    }
    for f in points.iter_mut() {
        for p in f.iter_mut().flatten() {
            *p = sim.apply(p);
        }
    }
}

/// Stage 7: with a body model, the similarity to metres, z up and the origin on the floor
/// ([`estimate`]), applied to `rig` and `points` (`report.world_frame`); without one, a warning.
/// Errors when the solution is inside out or mirrored.
///
/// Example: [the module's](crate::calibrate::world_frame#example).
pub fn stage(
    body: Option<&BodyModel>,
    rig: &mut Rig,
    points: &mut [Vec<Option<Vector3<f64>>>],
    report: &mut super::pipeline::CalibrationReport,
) -> crate::Result<()> {
    let Some(body) = body else {
        report.warnings.push(
            "no body model (layout) was given: the rig keeps the reconstruction's arbitrary scale and orientation".into(),
        );
        return Ok(());
    };
    let (sim, wf) = estimate(rig, points, body)?;
    apply(&sim, rig, points);
    report.warnings.extend(wf.warnings.iter().cloned());
    if let (None, Some(h)) = (body.stature_m, wf.standing_height_m) {
        report.hints.push(format!(
            "the metric scale comes from a default adult's bone lengths, and the subject comes out {h:.2} m tall standing: if you know their height, --height M takes the scale from it (on the synthetic Human3.6M scene it took the scale error from 22% to 1.6%)"
        ));
    }
    let inside_out = wf.in_front_fraction < MIN_IN_FRONT_FRACTION;
    let mirrored = wf.facing_consistent_fraction.is_some_and(|f| f < 0.5);
    report.world_frame = Some(wf);
    if inside_out || mirrored {
        return Err(crate::Error::Degenerate(if inside_out {
            "the solution is inside out: most joints lie behind the cameras that see them"
                .to_string()
        } else {
            "the solution is mirrored: the body's left and right are exchanged with respect to its facing direction".to_string()
        }));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Camera, Intrinsics, Pose};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A stick figure facing +y (its left at -x), z up, feet on the floor: 0 L ankle, 1 R ankle,
    /// 2 L shoulder, 3 R shoulder, 4 nose.
    fn figure(offset: Vector3<f64>) -> Vec<Option<Vector3<f64>>> {
        [
            [-0.15, 0.0, 0.05],
            [0.15, 0.0, 0.05],
            [-0.2, 0.0, 1.45],
            [0.2, 0.0, 1.45],
            [0.0, 0.1, 1.6],
        ]
        .iter()
        .map(|p| Some(Vector3::from(*p) + offset))
        .collect()
    }

    fn body() -> BodyModel {
        let f = figure(Vector3::zeros());
        let len = |a: usize, b: usize| (f[a].expect("joint") - f[b].expect("joint")).norm();
        BodyModel {
            layout: None,
            bones: vec![(0, 2, len(0, 2)), (1, 3, len(1, 3)), (2, 3, len(2, 3))],
            lower: vec![0, 1],
            upper: vec![2, 3],
            feet: vec![0, 1],
            shoulders: (2, 3),
            nose: Some(4),
            feet_height_m: 0.0,
            left_right: vec![[0, 1], [2, 3]],
            stature_m: None,
            top: vec![4],
            top_height_fraction: 1.0,
            base: vec![0, 1],
            base_height_m: 0.0,
        }
    }

    fn ring() -> Rig {
        Rig::new(
            (0..4)
                .map(|i| {
                    let a = i as f64 * std::f64::consts::FRAC_PI_2 + 0.3;
                    let eye = Vector3::new(4.0 * a.cos(), 4.0 * a.sin(), 1.5);
                    let pose = Pose::look_at(&eye, &Vector3::new(0.0, 0.0, 1.0), &Vector3::z())
                        .expect("generic");
                    Camera::new(
                        format!("c{i}"),
                        Intrinsics::new(1000.0, 500.0, 500.0),
                        pose,
                        [1000.0, 1000.0],
                    )
                })
                .collect(),
        )
    }

    /// The bone figures: a rigid symmetric figure has neither variation nor asymmetry; one
    /// scaled by 0.95, 1 and 1.05 in turn over frames varies by 1.4826 × 5% in every bone; one
    /// whose left ankle-to-shoulder bone is 10% longer than the right has an asymmetry of
    /// ln 1.1, whatever the reconstruction's scale.
    #[test]
    fn bone_figures_measure_variation_and_asymmetry() {
        let at = |k: usize| figure(Vector3::new(0.05 * k as f64, 0.0, 0.0));
        let rigid: Vec<_> = (0..9).map(at).collect();
        let (_, rep) = estimate(&ring(), &rigid, &body()).expect("measurable");
        assert!(rep.bone_length_variation.expect("bones") < 1e-12, "{rep:?}");
        assert!(
            rep.left_right_bone_asymmetry.expect("a pair") < 1e-12,
            "{rep:?}"
        );
        let breathing: Vec<_> = (0..9)
            .map(|k| {
                let s = [0.95, 1.0, 1.05][k % 3];
                at(k).into_iter().map(|p| p.map(|p| p * s)).collect()
            })
            .collect();
        let (_, rep) = estimate(&ring(), &breathing, &body()).expect("measurable");
        let v = rep.bone_length_variation.expect("bones");
        assert!((v - 1.4826 * 0.05).abs() < 1e-9, "{v}");
        assert!(
            rep.left_right_bone_asymmetry.expect("a pair") < 1e-12,
            "{rep:?}"
        );
        let stretched: Vec<_> = (0..9)
            .map(|k| {
                let mut f = at(k);
                let (ankle, shoulder) = (f[0].expect("joint"), f[2].expect("joint"));
                f[0] = Some(shoulder + 1.1 * (ankle - shoulder));
                f.into_iter().map(|p| p.map(|p| 0.3 * p)).collect()
            })
            .collect();
        let (_, rep) = estimate(&ring(), &stretched, &body()).expect("measurable");
        let a = rep.left_right_bone_asymmetry.expect("a pair");
        assert!((a - 1.1f64.ln()).abs() < 1e-9, "{a}");
    }

    #[test]
    fn undoes_an_arbitrary_similarity() {
        let truth: Vec<Vec<Option<Vector3<f64>>>> = (0..10)
            .map(|k| figure(Vector3::new(0.05 * k as f64, 0.0, 0.0)))
            .collect();
        let rig = ring();
        // Scramble: the reconstruction lives in s R X + t.
        let scramble = Similarity {
            scale: 0.31,
            r: so3::exp(&Vector3::new(1.2, -0.4, 2.2)),
            t: Vector3::new(3.0, -1.0, 7.0),
        };
        let (mut est_rig, mut est_pts) = (rig.clone(), truth.clone());
        apply(&scramble, &mut est_rig, &mut est_pts);
        let (sim, rep) = estimate(&est_rig, &est_pts, &body()).expect("measurable");
        apply(&sim, &mut est_rig, &mut est_pts);
        assert!((rep.scale - 1.0 / 0.31).abs() < 1e-9, "{rep:?}");
        assert!(rep.warnings.is_empty(), "{rep:?}");
        // Up and scale are exact; heading and horizontal position are free, so compare heights
        // and distances.
        for (e, t) in est_pts.iter().zip(&truth) {
            for (pe, pt) in e.iter().flatten().zip(t.iter().flatten()) {
                assert!((pe.z - (pt.z - 0.05)).abs() < 1e-9, "floor at the feet");
            }
            let d =
                |f: &Vec<Option<Vector3<f64>>>| (f[4].expect("nose") - f[0].expect("ankle")).norm();
            assert!((d(e) - d(t)).abs() < 1e-9);
        }
        assert!(rep.facing_consistent_fraction.expect("nose") > 0.99);
    }

    /// With the stature known the scale comes from the standing height, whatever the bones'
    /// proportions; the feet keypoints stand their standing height above the floor; and a
    /// stature the bones contradict by more than [`STATURE_BONES_DISAGREE`] is reported.
    #[test]
    fn a_known_stature_gives_the_scale_whatever_the_proportions() {
        let truth: Vec<Vec<Option<Vector3<f64>>>> = (0..10)
            .map(|k| figure(Vector3::new(0.05 * k as f64, 0.0, 0.0)))
            .collect();
        let scramble = Similarity {
            scale: 0.31,
            r: so3::exp(&Vector3::new(1.2, -0.4, 2.2)),
            t: Vector3::new(3.0, -1.0, 7.0),
        };
        for (proportions, disagree) in [(1.2, false), (1.5, true)] {
            let mut body = body();
            for b in &mut body.bones {
                b.2 *= proportions;
            }
            // The figure's nose, 1.6 m up, stands for the head top; its ankles are 0.05 m up.
            body.stature_m = Some(1.6);
            body.feet_height_m = 0.05;
            body.base_height_m = 0.05;
            let (mut rig, mut pts) = (ring(), truth.clone());
            apply(&scramble, &mut rig, &mut pts);
            let (sim, rep) = estimate(&rig, &pts, &body).expect("measurable");
            assert_eq!(rep.scale_from, "stature");
            assert!((rep.scale - 1.0 / 0.31).abs() < 1e-9, "{rep:?}");
            let bones = rep.bones_scale.expect("bones");
            assert!((bones - proportions / 0.31).abs() < 1e-9, "{rep:?}");
            assert!((rep.standing_height_m.expect("measured") - 1.6).abs() < 1e-9);
            assert_eq!(
                rep.warnings.iter().any(|w| w.contains("disagree")),
                disagree,
                "{rep:?}"
            );
            apply(&sim, &mut rig, &mut pts);
            for (e, t) in pts.iter().zip(&truth) {
                for (pe, pt) in e.iter().flatten().zip(t.iter().flatten()) {
                    assert!((pe.z - pt.z).abs() < 1e-9, "{} against {}", pe.z, pt.z);
                }
            }
        }
        // Without the stature the bones set the scale, and the standing height is measured.
        let mut body = body();
        body.feet_height_m = 0.05;
        body.base_height_m = 0.05;
        let (mut rig, mut pts) = (ring(), truth);
        apply(&scramble, &mut rig, &mut pts);
        let (_, rep) = estimate(&rig, &pts, &body).expect("measurable");
        assert_eq!(rep.scale_from, "bones");
        assert!((rep.scale - 1.0 / 0.31).abs() < 1e-9, "{rep:?}");
        // 1.55 m from ankles to nose, the ankles' 0.05 m, and nothing above the "head top".
        assert!((rep.standing_height_m.expect("measured") - 1.6).abs() < 1e-9);
    }

    #[test]
    fn mirrored_bodies_and_inside_out_rigs_are_reported() {
        let truth: Vec<Vec<Option<Vector3<f64>>>> =
            (0..10).map(|_| figure(Vector3::zeros())).collect();
        // Exchange left and right labels: the nose now lies behind the shoulders.
        let mirrored: Vec<Vec<Option<Vector3<f64>>>> = truth
            .iter()
            .map(|f| {
                let mut g = f.clone();
                g.swap(0, 1);
                g.swap(2, 3);
                g
            })
            .collect();
        let (_, rep) = estimate(&ring(), &mirrored, &body()).expect("measurable");
        assert!(
            rep.warnings.iter().any(|w| w.contains("mirrored")),
            "{rep:?}"
        );
        // Turn every camera around: the person is behind all of them.
        let mut inside_out = ring();
        for c in &mut inside_out.cameras {
            let centre = c.center();
            c.pose = Pose::from_center(
                so3::exp(&Vector3::new(0.0, std::f64::consts::PI, 0.0)) * c.pose.r,
                &centre,
            );
        }
        let (_, rep) = estimate(&inside_out, &truth, &body()).expect("measurable");
        assert!(
            rep.in_front_fraction < 0.1 && rep.warnings.iter().any(|w| w.contains("inside out")),
            "{rep:?}"
        );
    }

    #[test]
    fn nothing_to_measure_is_an_error() {
        let empty: Vec<Vec<Option<Vector3<f64>>>> = vec![vec![None; 5]; 3];
        assert!(matches!(
            estimate(&ring(), &empty, &body()),
            Err(Error::Degenerate(_))
        ));
    }

    /// The geometric median: where the unit vectors from it to the points sum to zero (random
    /// points), the middle point of points on a line (a median at a point, Vardi and Zhang's
    /// step), and the centre of a square with a point there.
    #[test]
    fn the_geometric_median_balances_the_pulls() {
        let mut rng = ChaCha8Rng::seed_from_u64(92);
        let points: Vec<Vector2<f64>> = (0..51)
            .map(|_| {
                Vector2::new(
                    3.0 + rng.random_range(-1.0..1.0),
                    -2.0 + 0.3 * rng.random_range(-1.0..1.0),
                )
            })
            .collect();
        let m = geometric_median(&points).expect("points");
        let pull: Vector2<f64> = points.iter().map(|p| (p - m).normalize()).sum();
        assert!(pull.norm() < 1e-9, "{pull}");
        let along: Vec<Vector2<f64>> = points
            .iter()
            .map(|p| Vector2::new(1.0, 2.0) * p.x)
            .collect();
        let mut xs: Vec<f64> = points.iter().map(|p| p.x).collect();
        let middle = Vector2::new(1.0, 2.0) * median(&mut xs).expect("odd");
        let m = geometric_median(&along).expect("points");
        assert!((m - middle).norm() < 1e-9, "{m} against {middle}");
        let square = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0], [1.0, 1.0]]
            .map(|[x, y]| Vector2::new(x, y));
        let m = geometric_median(&square).expect("points");
        assert!((m - Vector2::new(1.0, 1.0)).norm() < 1e-12, "{m}");
        assert_eq!(geometric_median(&[]), None);
    }

    /// The origin is a point of the subject's path, not of the axes the input comes in: turned
    /// about its vertical to any heading (and shifted, and scaled), the input comes out turned
    /// about z with every point as high and as far horizontally from the origin as at the
    /// first heading. A median of x and of y taken apart moved the points' distances from the
    /// origin by 2 cm here.
    #[test]
    fn the_origin_does_not_move_with_the_heading() {
        let mut rng = ChaCha8Rng::seed_from_u64(91);
        // 60 frames along a curved path, every joint 1 cm off at random.
        let truth: Vec<Vec<Option<Vector3<f64>>>> = (0..60)
            .map(|k| {
                let t = k as f64 / 59.0;
                let offset = Vector3::new(2.0 * t - 1.0, 0.3 * (3.0 * t).sin(), 0.0);
                figure(offset)
                    .into_iter()
                    .map(|p| {
                        let jitter = Vector3::from_fn(|_, _| rng.random_range(-0.01..0.01));
                        p.map(|p| p + jitter)
                    })
                    .collect()
            })
            .collect();
        let world = |heading: f64| {
            let input = Similarity {
                scale: 0.7,
                r: so3::exp(&Vector3::new(0.0, 0.0, heading)),
                t: Vector3::new(5.0 * heading, -3.0, 0.4),
            };
            let (mut rig, mut pts) = (ring(), truth.clone());
            apply(&input, &mut rig, &mut pts);
            let (sim, _) = estimate(&rig, &pts, &body()).expect("measurable");
            apply(&sim, &mut rig, &mut pts);
            pts
        };
        let first = world(0.0);
        for heading in [0.4, 1.3, 2.9, -2.2] {
            let turned = world(heading);
            for (a, b) in first.iter().flatten().zip(turned.iter().flatten()) {
                let (a, b) = (a.expect("joint"), b.expect("joint"));
                assert!(
                    (a.z - b.z).abs() < 1e-9,
                    "heading {heading}: {a} against {b}"
                );
                let (ra, rb) = (a.xy().norm(), b.xy().norm());
                assert!(
                    (ra - rb).abs() < 1e-9,
                    "heading {heading}: {ra} against {rb}"
                );
            }
        }
    }
}
