//! Keypoint layouts: which body point each index of a 2D detection is, by the name used on the
//! command line (`--layout body25b`).
//!
//! A layout is a closed set, so it is an enum. Everything that depends on the layout lives
//! here, as methods of the enum: keypoint names, left/right pairs ([`Layout::left_right_pairs`],
//! [`Layout::mirror`]), bones with default adult lengths ([`Layout::bones`], [`Segment`]), the
//! keypoints that define the body's vertical ([`Layout::vertical`]) and the feet
//! ([`Layout::feet`]).
//!
//! # Default bone lengths
//!
//! Every bone is an anatomical [`Segment`] whose length is a fraction of stature `H`
//! ([`Segment::fraction_of_stature`]); [`Segment::default_length`] evaluates it for an adult of
//! [`ADULT_STATURE_M`] = 1.75 m. The limb and trunk fractions are Winter's (D. A. Winter,
//! *Biomechanics and Motor Control of Human Movement*, 4th ed., Wiley 2009, Fig. 4.1, after
//! Drillis & Contini 1966): upper arm 0.186 H, forearm 0.146 H, thigh 0.245 H, shank (leg)
//! 0.246 H, foot length 0.152 H, ankle height 0.039 H, and the standing heights of the
//! shoulder 0.818 H, the hip 0.530 H, the chin 0.870 H and the eyes 0.936 H. Winter's shoulder
//! and hip *widths* (0.259 H, 0.191 H) are outer body breadths, too wide for joint centres, so
//! the widths between joint centres come from other sources, stated on each [`Segment`]. The
//! face and foot points that no skeleton has are placed by the [`adult`] model, and the
//! segments between them take their lengths from it.
//!
//! # Example
//!
//! ```
//! use gcpose::layout::{ADULT_STATURE_M, Bone, Layout, Segment, Vertical, adult};
//!
//! let l: Layout = "BODY25B".parse()?;
//! assert_eq!((l, l.name(), l.to_string()), (Layout::Body25b, "body25b", "body25b".to_string()));
//! assert!(Layout::from_name("body26").unwrap_err().to_string().contains(&Layout::valid_names()));
//! for l in Layout::ALL {
//!     let n = l.num_keypoints();
//!     assert_eq!(l.keypoint_names().len(), n);
//!     let k = l.index_of("LAnkle").expect("every layout has ankles");
//!     assert_eq!(l.keypoint_names()[k], "LAnkle");
//!     // The bones are a tree over all keypoints.
//!     let bones: Vec<Bone> = l.bones();
//!     assert_eq!(bones.len(), n - 1);
//!     assert!(bones.iter().all(|b| b.parent < n && b.child < n && b.default_length() > 0.0));
//!     // Mirroring swaps each left/right pair and is an involution.
//!     let m = l.mirror();
//!     for [a, b] in l.left_right_pairs() {
//!         assert_eq!((m[a], m[b]), (b, a));
//!     }
//!     assert!((0..n).all(|k| m[m[k]] == k));
//!     let Vertical { bottom, top } = l.vertical();
//!     assert!(bottom.contains(&k) && !top.is_empty());
//!     assert!(!l.feet().is_empty());
//! }
//! // Lengths scale with stature; the defaults are for the adult of ADULT_STATURE_M.
//! let s = Segment::Thigh;
//! assert!((s.default_length() - s.fraction_of_stature() * ADULT_STATURE_M).abs() < 1e-12);
//! assert!((s.length_for_stature(1.5) / s.default_length() - 1.5 / ADULT_STATURE_M).abs() < 1e-12);
//! assert!(s.is_rigid() && !Segment::Trunk.is_rigid());
//! // The face and foot segments come from the adult head and foot model.
//! let d = |a: [f64; 3], b: [f64; 3]| (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt();
//! assert_eq!(adult::HEAD_TOP, [0.0, 0.0, adult::HEAD_TOP_ABOVE_NOSE]);
//! assert!((Segment::NoseToHeadTop.default_length() - d(adult::NOSE, adult::HEAD_TOP)).abs() < 1e-12);
//! assert!((Segment::EyeToEar.default_length() - d(adult::LEFT_EYE, adult::LEFT_EAR)).abs() < 1e-12);
//! assert!((Segment::AnkleToHeel.default_length() - d(adult::LEFT_HEEL, [0.0; 3])).abs() < 1e-12);
//! let (big, small) = (adult::LEFT_BIG_TOE, adult::LEFT_SMALL_TOE);
//! let toe_end = [big[0], adult::TOE_SEGMENT + big[1], big[2]];
//! assert!((Segment::BigToeToSmallToe.default_length() - d(toe_end, small)).abs() < 1e-12);
//! let big_tip = [big[0], adult::ANKLE_TO_TOE_TIP_FORWARD, adult::LEFT_HEEL[2] - big[2]];
//! assert!((Segment::AnkleToBigToe.default_length() - d(big_tip, [0.0; 3])).abs() < 1e-12);
//! # Ok::<(), gcpose::Error>(())
//! ```

use crate::{Error, Result};
use nalgebra::Vector3;
use std::fmt;
use std::str::FromStr;

/// A keypoint layout (the order of the `x y c` triples in a detection).
///
/// Example: [the module's](crate::layout#example).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "lowercase")]
#[non_exhaustive]
pub enum Layout {
    /// COCO-17 (MS COCO keypoints; also the order of most 2D detectors).
    Coco17,
    /// Human3.6M 17 joints, in the order used by VideoPose3D (pelvis first). Index 9 is
    /// Human3.6M's "Neck/Nose", named `Nose` here as in Pose2Sim.
    H36m17,
    /// OpenPose BODY_25 (the standard OpenPose body model, `MidHip` at 8).
    Body25,
    /// OpenPose BODY_25B (the experimental model: COCO-17 order, then `UpperNeck`, `HeadTop`
    /// and six foot points). The Pose2Sim demo data uses it.
    Body25b,
    /// CMU Panoptic's COCO-19 (`Neck` first, `BodyCenter` at 2).
    Coco19,
    /// AlphaPose HALPE-26 (COCO-17, then head, neck, hip and six foot points).
    Halpe26,
}

const COCO17: [&str; 17] = [
    "Nose",
    "LEye",
    "REye",
    "LEar",
    "REar",
    "LShoulder",
    "RShoulder",
    "LElbow",
    "RElbow",
    "LWrist",
    "RWrist",
    "LHip",
    "RHip",
    "LKnee",
    "RKnee",
    "LAnkle",
    "RAnkle",
];

const H36M17: [&str; 17] = [
    "Hip",
    "RHip",
    "RKnee",
    "RAnkle",
    "LHip",
    "LKnee",
    "LAnkle",
    "Spine",
    "Thorax",
    "Nose",
    "Head",
    "LShoulder",
    "LElbow",
    "LWrist",
    "RShoulder",
    "RElbow",
    "RWrist",
];

const BODY25: [&str; 25] = [
    "Nose",
    "Neck",
    "RShoulder",
    "RElbow",
    "RWrist",
    "LShoulder",
    "LElbow",
    "LWrist",
    "MidHip",
    "RHip",
    "RKnee",
    "RAnkle",
    "LHip",
    "LKnee",
    "LAnkle",
    "REye",
    "LEye",
    "REar",
    "LEar",
    "LBigToe",
    "LSmallToe",
    "LHeel",
    "RBigToe",
    "RSmallToe",
    "RHeel",
];

const BODY25B: [&str; 25] = [
    "Nose",
    "LEye",
    "REye",
    "LEar",
    "REar",
    "LShoulder",
    "RShoulder",
    "LElbow",
    "RElbow",
    "LWrist",
    "RWrist",
    "LHip",
    "RHip",
    "LKnee",
    "RKnee",
    "LAnkle",
    "RAnkle",
    "UpperNeck",
    "HeadTop",
    "LBigToe",
    "LSmallToe",
    "LHeel",
    "RBigToe",
    "RSmallToe",
    "RHeel",
];

const COCO19: [&str; 19] = [
    "Neck",
    "Nose",
    "BodyCenter",
    "LShoulder",
    "LElbow",
    "LWrist",
    "LHip",
    "LKnee",
    "LAnkle",
    "RShoulder",
    "RElbow",
    "RWrist",
    "RHip",
    "RKnee",
    "RAnkle",
    "LEye",
    "LEar",
    "REye",
    "REar",
];

const HALPE26: [&str; 26] = [
    "Nose",
    "LEye",
    "REye",
    "LEar",
    "REar",
    "LShoulder",
    "RShoulder",
    "LElbow",
    "RElbow",
    "LWrist",
    "RWrist",
    "LHip",
    "RHip",
    "LKnee",
    "RKnee",
    "LAnkle",
    "RAnkle",
    "Head",
    "Neck",
    "Hip",
    "LBigToe",
    "RBigToe",
    "LSmallToe",
    "RSmallToe",
    "LHeel",
    "RHeel",
];

impl Layout {
    /// Every layout, in the order they are listed in messages.
    ///
    /// Example: [the module's](crate::layout#example).
    pub const ALL: [Layout; 6] = [
        Layout::Coco17,
        Layout::H36m17,
        Layout::Body25,
        Layout::Body25b,
        Layout::Coco19,
        Layout::Halpe26,
    ];

    /// The layout of a command-line name (`coco17`, `h36m17`, `body25`, `body25b`, `coco19`,
    /// `halpe26`; case-insensitive). The error lists the valid names.
    ///
    /// Example: [the module's](crate::layout#example).
    pub fn from_name(name: &str) -> Result<Self> {
        let lower = name.to_ascii_lowercase();
        Self::ALL
            .into_iter()
            .find(|l| l.name() == lower)
            .ok_or_else(|| {
                Error::Invalid(format!(
                    "unknown keypoint layout '{name}'; valid layouts: {}",
                    Self::valid_names()
                ))
            })
    }

    /// The valid names, comma separated (for messages and help text).
    ///
    /// Example: [the module's](crate::layout#example).
    pub fn valid_names() -> String {
        Self::ALL.map(|l| l.name()).join(", ")
    }

    /// The command-line name.
    ///
    /// Example: [the module's](crate::layout#example).
    pub fn name(&self) -> &'static str {
        match self {
            Layout::Coco17 => "coco17",
            Layout::H36m17 => "h36m17",
            Layout::Body25 => "body25",
            Layout::Body25b => "body25b",
            Layout::Coco19 => "coco19",
            Layout::Halpe26 => "halpe26",
        }
    }

    /// The keypoint names, in the order of the detections.
    ///
    /// Example: [the module's](crate::layout#example).
    pub fn keypoint_names(&self) -> &'static [&'static str] {
        match self {
            Layout::Coco17 => &COCO17,
            Layout::H36m17 => &H36M17,
            Layout::Body25 => &BODY25,
            Layout::Body25b => &BODY25B,
            Layout::Coco19 => &COCO19,
            Layout::Halpe26 => &HALPE26,
        }
    }

    /// Number of keypoints per person.
    ///
    /// Example: [the module's](crate::layout#example).
    pub fn num_keypoints(&self) -> usize {
        self.keypoint_names().len()
    }

    /// The index of a keypoint by name (case-sensitive, as in [`Layout::keypoint_names`]).
    ///
    /// Example: [the module's](crate::layout#example).
    pub fn index_of(&self, keypoint: &str) -> Option<usize> {
        self.keypoint_names().iter().position(|&k| k == keypoint)
    }
}

/// The stature of the adult that [`Segment::default_length`] describes, metres.
///
/// Example: [the module's](crate::layout#example).
pub const ADULT_STATURE_M: f64 = 1.75;

/// The adult head and foot model: where the keypoints that a motion-capture skeleton lacks
/// (nose, eyes, ears, head top, heels, toe tips) sit, as offsets in metres in a segment's
/// rest frame `(left, forward, up)` of a subject standing upright (left: the subject's left).
/// Values are for an adult of [`ADULT_STATURE_M`]:
///
/// - Head offsets are from the head's axis at nose-tip height. The head top is
///   `HEAD_TOP_ABOVE_NOSE` above it: the eyes sit `(1 - 0.936) H = 0.112 m` below the vertex
///   (Winter) and the nose tip 0.045 m below the eyes. The nose tip is 0.11 m in front of the
///   head's axis (half a 0.20 m head length plus the nose). Eyes: half a 0.064 m interpupillary
///   distance to each side (Dodgson, "Variation and extrema of human interpupillary distance",
///   SPIE 2004: adult mean 63-64 mm), 0.08 m forward. Ears (tragion): half a 0.15 m head
///   breadth to each side, on the head's axis, 0.03 m above the nose tip.
/// - Foot offsets: the heel is a quarter foot length (0.25 · 0.152 H = 0.066 m) behind the
///   ankle centre and one ankle height (0.039 H = 0.068 m, Winter) below it; the toe tips are
///   0.02 m below the toe joints' axis (half a toe's thickness); the big toe is 0.015 m medial
///   of the toe segment's end and the small toe 0.035 m lateral and 0.035 m in front of the
///   toe (metatarsophalangeal) joint.
///
/// Example: [the module's](crate::layout#example).
pub mod adult {
    /// Nose tip, from the head axis at nose height.
    ///
    /// Example: [the module's](crate::layout#example).
    pub const NOSE: [f64; 3] = [0.0, 0.11, 0.0];
    /// Left eye (mirror `left` for the right eye), from the head axis at nose height.
    ///
    /// Example: [the module's](crate::layout#example).
    pub const LEFT_EYE: [f64; 3] = [0.032, 0.08, 0.045];
    /// Left ear (tragion; mirror for the right), from the head axis at nose height.
    ///
    /// Example: [the module's](crate::layout#example).
    pub const LEFT_EAR: [f64; 3] = [0.075, 0.0, 0.03];
    /// Head top (vertex) above the head axis at nose height.
    ///
    /// Example: [the module's](crate::layout#example).
    pub const HEAD_TOP_ABOVE_NOSE: f64 = 0.157;
    /// Head top, from the head axis at nose height.
    ///
    /// Example: [the module's](crate::layout#example).
    pub const HEAD_TOP: [f64; 3] = [0.0, 0.0, HEAD_TOP_ABOVE_NOSE];
    /// Left heel from the left ankle centre (mirror for the right).
    ///
    /// Example: [the module's](crate::layout#example).
    pub const LEFT_HEEL: [f64; 3] = [0.0, -0.066, -0.068];
    /// Left big-toe tip from the end of the left toe segment.
    ///
    /// Example: [the module's](crate::layout#example).
    pub const LEFT_BIG_TOE: [f64; 3] = [-0.015, 0.0, -0.02];
    /// Left small-toe tip from the left toe (metatarsophalangeal) joint.
    ///
    /// Example: [the module's](crate::layout#example).
    pub const LEFT_SMALL_TOE: [f64; 3] = [0.035, 0.035, -0.02];
    /// Forward length of the toe segment (toe joint to the big toe's end) of the model,
    /// used only for [`super::Segment::BigToeToSmallToe`] (0.064 m, CMU's typical toe).
    ///
    /// Example: [the module's](crate::layout#example).
    pub const TOE_SEGMENT: f64 = 0.064;
    /// Distance of the big-toe tip ahead of the ankle centre, `(0.75 · 0.152) H`: the foot
    /// minus the heel's quarter.
    ///
    /// Example: [the module's](crate::layout#example).
    pub const ANKLE_TO_TOE_TIP_FORWARD: f64 = 0.75 * 0.152 * super::ADULT_STATURE_M;
}

fn norm(v: [f64; 3]) -> f64 {
    Vector3::from(v).norm()
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    (Vector3::from(a) - Vector3::from(b)).norm()
}

/// An anatomical segment between two keypoints, with a default adult length. Sources are in
/// the [module documentation](self) and on each variant.
///
/// Example: [the module's](crate::layout#example).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum Segment {
    /// Shoulder to elbow joint centre: 0.186 H (Winter).
    UpperArm,
    /// Elbow to wrist: 0.146 H (Winter).
    Forearm,
    /// Hip to knee joint centre: 0.245 H (Winter).
    Thigh,
    /// Knee to ankle: 0.246 H (Winter).
    Shank,
    /// Mid-hip (pelvis centre) to the neck at shoulder level: shoulder height minus hip height,
    /// (0.818 - 0.530) H = 0.288 H (Winter).
    Trunk,
    /// Half the trunk: pelvis to mid-spine, or mid-spine to thorax (0.144 H).
    HalfTrunk,
    /// Shoulder to the hip of the same side: the trunk height and half the difference of the
    /// shoulder and hip joint-centre widths, `sqrt(0.288² H² + ((0.34 - 0.166) / 2)²)`.
    TrunkSide,
    /// Neck (shoulder level, midline) to a shoulder joint centre: half of a 0.34 m distance
    /// between the shoulder joint centres (a biacromial breadth of about 0.40 m in adult men,
    /// ANSUR 1988, less 0.03 m from each acromion to the glenohumeral centre).
    NeckToShoulder,
    /// Pelvis centre to a hip joint centre: half of a 0.166 m inter-hip distance (Harrington
    /// et al., J. Biomech. 2007: each hip joint 0.33 PW + 7.3 mm from the midline, with an
    /// assumed inter-ASIS width PW = 0.23 m).
    PelvisToHip,
    /// Upper neck (chin level) to a shoulder joint centre: half the 0.34 m shoulder distance
    /// across, and the chin's height above the shoulder joint centre down,
    /// `(0.870 - 0.818) H + 0.035 m` (the joint centre 0.035 m below the acromion).
    UpperNeckToShoulder,
    /// Neck to upper neck (below the chin): (0.870 - 0.818) H = 0.052 H (Winter's chin and
    /// shoulder heights).
    NeckToUpperNeck,
    /// Upper neck (chin level) to head top: vertex to chin, 0.130 H (Winter).
    UpperNeckToHeadTop,
    /// Neck to head top: vertex to shoulder height, 0.182 H (Winter).
    NeckToHeadTop,
    /// Neck to nose tip: the nose's height above the shoulders, `(1 - 0.818) H - 0.157 m`
    /// (the [`adult`] head model), and its 0.11 m forward offset.
    NeckToNose,
    /// Upper neck (chin level) to nose tip: `(1 - 0.870) H - 0.157 m` up and 0.11 m forward.
    UpperNeckToNose,
    /// Nose tip to head top (the [`adult`] head model).
    NoseToHeadTop,
    /// Nose tip to an eye (the [`adult`] head model).
    NoseToEye,
    /// Eye to the ear of the same side (the [`adult`] head model).
    EyeToEar,
    /// Ear to the shoulder of the same side: the ear 0.03 m above the nose tip, the shoulder
    /// joint centre 0.035 m below Winter's shoulder (acromion) height, and their lateral
    /// offsets (0.17 m and 0.075 m).
    EarToShoulder,
    /// Ankle centre to heel (the [`adult`] foot model).
    AnkleToHeel,
    /// Ankle centre to big-toe tip: `0.75 · 0.152 H` forward (the foot length less the
    /// heel's quarter) and the ankle height less 0.02 m down, 0.015 m medial.
    AnkleToBigToe,
    /// Big-toe tip to small-toe tip (the [`adult`] foot model).
    BigToeToSmallToe,
}

impl Segment {
    /// The segment's length as a fraction of stature `H` (the lengths that the sources give
    /// in metres are divided by [`ADULT_STATURE_M`]).
    ///
    /// Example: [the module's](crate::layout#example).
    pub fn fraction_of_stature(&self) -> f64 {
        let h = ADULT_STATURE_M;
        let nose_below_top = adult::HEAD_TOP_ABOVE_NOSE;
        let metres = match self {
            Segment::UpperArm => 0.186 * h,
            Segment::Forearm => 0.146 * h,
            Segment::Thigh => 0.245 * h,
            Segment::Shank => 0.246 * h,
            Segment::Trunk => 0.288 * h,
            Segment::HalfTrunk => 0.144 * h,
            Segment::TrunkSide => (0.288f64 * h).hypot((0.34 - 0.166) / 2.0),
            Segment::NeckToShoulder => 0.17,
            Segment::UpperNeckToShoulder => 0.17f64.hypot(0.052 * h + 0.035),
            Segment::PelvisToHip => 0.083,
            Segment::NeckToUpperNeck => 0.052 * h,
            Segment::UpperNeckToHeadTop => 0.130 * h,
            Segment::NeckToHeadTop => 0.182 * h,
            Segment::NeckToNose => ((1.0 - 0.818) * h - nose_below_top).hypot(adult::NOSE[1]),
            Segment::UpperNeckToNose => ((1.0 - 0.870) * h - nose_below_top).hypot(adult::NOSE[1]),
            Segment::NoseToHeadTop => dist(adult::NOSE, adult::HEAD_TOP),
            Segment::NoseToEye => dist(adult::NOSE, adult::LEFT_EYE),
            Segment::EyeToEar => dist(adult::LEFT_EYE, adult::LEFT_EAR),
            Segment::EarToShoulder => {
                let up = (1.0 - 0.818) * h - nose_below_top + adult::LEFT_EAR[2] + 0.035;
                norm([0.17 - adult::LEFT_EAR[0], adult::LEFT_EAR[1], up])
            }
            Segment::AnkleToHeel => norm(adult::LEFT_HEEL),
            Segment::AnkleToBigToe => norm([
                adult::LEFT_BIG_TOE[0],
                adult::ANKLE_TO_TOE_TIP_FORWARD,
                adult::LEFT_HEEL[2] - adult::LEFT_BIG_TOE[2],
            ]),
            Segment::BigToeToSmallToe => dist(
                [
                    adult::LEFT_BIG_TOE[0],
                    adult::TOE_SEGMENT + adult::LEFT_BIG_TOE[1],
                    adult::LEFT_BIG_TOE[2],
                ],
                adult::LEFT_SMALL_TOE,
            ),
        };
        metres / h
    }

    /// The length for a subject of stature `stature_m`, metres.
    ///
    /// Example: [the module's](crate::layout#example).
    pub fn length_for_stature(&self, stature_m: f64) -> f64 {
        self.fraction_of_stature() * stature_m
    }

    /// The default adult length ([`ADULT_STATURE_M`] = 1.75 m), metres.
    ///
    /// Example: [the module's](crate::layout#example).
    pub fn default_length(&self) -> f64 {
        self.length_for_stature(ADULT_STATURE_M)
    }

    /// Whether both ends lie on one rigid body part (a long bone, the skull, the foot or the
    /// toes), so that the distance between them does not change with the pose. Trunk, neck and
    /// face-to-neck links cross joints and are not rigid.
    ///
    /// Example: [the module's](crate::layout#example).
    pub fn is_rigid(&self) -> bool {
        matches!(
            self,
            Segment::UpperArm
                | Segment::Forearm
                | Segment::Thigh
                | Segment::Shank
                | Segment::NoseToHeadTop
                | Segment::NoseToEye
                | Segment::EyeToEar
                | Segment::AnkleToHeel
                | Segment::BigToeToSmallToe
        )
    }
}

/// A bone of a layout: two keypoint indices (`parent` nearer the root of the layout's tree)
/// and the anatomical segment it spans.
///
/// Example: [the module's](crate::layout#example).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
pub struct Bone {
    /// Parent keypoint index.
    pub parent: usize,
    /// Child keypoint index.
    pub child: usize,
    /// The anatomical segment (default length, rigidity).
    pub segment: Segment,
}

impl Bone {
    /// The default adult length of the bone, metres ([`Segment::default_length`]).
    ///
    /// Example: [the module's](crate::layout#example).
    pub fn default_length(&self) -> f64 {
        self.segment.default_length()
    }
}

/// The keypoints that define the body's vertical: the up direction of a person standing
/// upright is from the mean of `bottom` to the mean of `top`.
///
/// Example: [the module's](crate::layout#example).
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct Vertical {
    /// Keypoints whose mean is the bottom end (the ankles).
    pub bottom: Vec<usize>,
    /// Keypoints whose mean is the top end (the head top where the layout has one, else the
    /// shoulders).
    pub top: Vec<usize>,
}

use Segment as S;

/// Bones by keypoint name: `(parent, child, segment)`. Each list is a tree rooted at its first
/// bone's parent (checked by a test).
const COCO17_BONES: &[(&str, &str, Segment)] = &[
    // COCO's own skeleton links, less the ones that close cycles (hip-hip, shoulder-shoulder,
    // eye-eye, ...).
    ("Nose", "LEye", S::NoseToEye),
    ("Nose", "REye", S::NoseToEye),
    ("LEye", "LEar", S::EyeToEar),
    ("REye", "REar", S::EyeToEar),
    ("LEar", "LShoulder", S::EarToShoulder),
    ("REar", "RShoulder", S::EarToShoulder),
    ("LShoulder", "LElbow", S::UpperArm),
    ("LElbow", "LWrist", S::Forearm),
    ("RShoulder", "RElbow", S::UpperArm),
    ("RElbow", "RWrist", S::Forearm),
    ("LShoulder", "LHip", S::TrunkSide),
    ("RShoulder", "RHip", S::TrunkSide),
    ("LHip", "LKnee", S::Thigh),
    ("LKnee", "LAnkle", S::Shank),
    ("RHip", "RKnee", S::Thigh),
    ("RKnee", "RAnkle", S::Shank),
];

const H36M17_BONES: &[(&str, &str, Segment)] = &[
    ("Hip", "RHip", S::PelvisToHip),
    ("RHip", "RKnee", S::Thigh),
    ("RKnee", "RAnkle", S::Shank),
    ("Hip", "LHip", S::PelvisToHip),
    ("LHip", "LKnee", S::Thigh),
    ("LKnee", "LAnkle", S::Shank),
    ("Hip", "Spine", S::HalfTrunk),
    ("Spine", "Thorax", S::HalfTrunk),
    ("Thorax", "Nose", S::NeckToNose),
    ("Nose", "Head", S::NoseToHeadTop),
    ("Thorax", "LShoulder", S::NeckToShoulder),
    ("LShoulder", "LElbow", S::UpperArm),
    ("LElbow", "LWrist", S::Forearm),
    ("Thorax", "RShoulder", S::NeckToShoulder),
    ("RShoulder", "RElbow", S::UpperArm),
    ("RElbow", "RWrist", S::Forearm),
];

/// OpenPose's BODY_25 pose pairs (the tree; the two ear-shoulder pairs OpenPose adds for its
/// part affinity fields are left out).
const BODY25_BONES: &[(&str, &str, Segment)] = &[
    ("Neck", "MidHip", S::Trunk),
    ("Neck", "RShoulder", S::NeckToShoulder),
    ("Neck", "LShoulder", S::NeckToShoulder),
    ("RShoulder", "RElbow", S::UpperArm),
    ("RElbow", "RWrist", S::Forearm),
    ("LShoulder", "LElbow", S::UpperArm),
    ("LElbow", "LWrist", S::Forearm),
    ("MidHip", "RHip", S::PelvisToHip),
    ("RHip", "RKnee", S::Thigh),
    ("RKnee", "RAnkle", S::Shank),
    ("MidHip", "LHip", S::PelvisToHip),
    ("LHip", "LKnee", S::Thigh),
    ("LKnee", "LAnkle", S::Shank),
    ("Neck", "Nose", S::NeckToNose),
    ("Nose", "REye", S::NoseToEye),
    ("REye", "REar", S::EyeToEar),
    ("Nose", "LEye", S::NoseToEye),
    ("LEye", "LEar", S::EyeToEar),
    ("LAnkle", "LBigToe", S::AnkleToBigToe),
    ("LBigToe", "LSmallToe", S::BigToeToSmallToe),
    ("LAnkle", "LHeel", S::AnkleToHeel),
    ("RAnkle", "RBigToe", S::AnkleToBigToe),
    ("RBigToe", "RSmallToe", S::BigToeToSmallToe),
    ("RAnkle", "RHeel", S::AnkleToHeel),
];

const BODY25B_BONES: &[(&str, &str, Segment)] = &[
    ("UpperNeck", "Nose", S::UpperNeckToNose),
    ("UpperNeck", "HeadTop", S::UpperNeckToHeadTop),
    ("Nose", "LEye", S::NoseToEye),
    ("Nose", "REye", S::NoseToEye),
    ("LEye", "LEar", S::EyeToEar),
    ("REye", "REar", S::EyeToEar),
    ("UpperNeck", "LShoulder", S::UpperNeckToShoulder),
    ("UpperNeck", "RShoulder", S::UpperNeckToShoulder),
    ("LShoulder", "LElbow", S::UpperArm),
    ("LElbow", "LWrist", S::Forearm),
    ("RShoulder", "RElbow", S::UpperArm),
    ("RElbow", "RWrist", S::Forearm),
    ("LShoulder", "LHip", S::TrunkSide),
    ("RShoulder", "RHip", S::TrunkSide),
    ("LHip", "LKnee", S::Thigh),
    ("LKnee", "LAnkle", S::Shank),
    ("RHip", "RKnee", S::Thigh),
    ("RKnee", "RAnkle", S::Shank),
    ("LAnkle", "LBigToe", S::AnkleToBigToe),
    ("LBigToe", "LSmallToe", S::BigToeToSmallToe),
    ("LAnkle", "LHeel", S::AnkleToHeel),
    ("RAnkle", "RBigToe", S::AnkleToBigToe),
    ("RBigToe", "RSmallToe", S::BigToeToSmallToe),
    ("RAnkle", "RHeel", S::AnkleToHeel),
];

/// CMU Panoptic's COCO-19 body edges.
const COCO19_BONES: &[(&str, &str, Segment)] = &[
    ("Neck", "Nose", S::NeckToNose),
    ("Neck", "BodyCenter", S::Trunk),
    ("Neck", "LShoulder", S::NeckToShoulder),
    ("LShoulder", "LElbow", S::UpperArm),
    ("LElbow", "LWrist", S::Forearm),
    ("BodyCenter", "LHip", S::PelvisToHip),
    ("LHip", "LKnee", S::Thigh),
    ("LKnee", "LAnkle", S::Shank),
    ("Neck", "RShoulder", S::NeckToShoulder),
    ("RShoulder", "RElbow", S::UpperArm),
    ("RElbow", "RWrist", S::Forearm),
    ("BodyCenter", "RHip", S::PelvisToHip),
    ("RHip", "RKnee", S::Thigh),
    ("RKnee", "RAnkle", S::Shank),
    ("Nose", "LEye", S::NoseToEye),
    ("LEye", "LEar", S::EyeToEar),
    ("Nose", "REye", S::NoseToEye),
    ("REye", "REar", S::EyeToEar),
];

const HALPE26_BONES: &[(&str, &str, Segment)] = &[
    ("Neck", "Hip", S::Trunk),
    ("Hip", "LHip", S::PelvisToHip),
    ("Hip", "RHip", S::PelvisToHip),
    ("LHip", "LKnee", S::Thigh),
    ("LKnee", "LAnkle", S::Shank),
    ("RHip", "RKnee", S::Thigh),
    ("RKnee", "RAnkle", S::Shank),
    ("Neck", "LShoulder", S::NeckToShoulder),
    ("LShoulder", "LElbow", S::UpperArm),
    ("LElbow", "LWrist", S::Forearm),
    ("Neck", "RShoulder", S::NeckToShoulder),
    ("RShoulder", "RElbow", S::UpperArm),
    ("RElbow", "RWrist", S::Forearm),
    ("Neck", "Head", S::NeckToHeadTop),
    ("Neck", "Nose", S::NeckToNose),
    ("Nose", "LEye", S::NoseToEye),
    ("LEye", "LEar", S::EyeToEar),
    ("Nose", "REye", S::NoseToEye),
    ("REye", "REar", S::EyeToEar),
    ("LAnkle", "LBigToe", S::AnkleToBigToe),
    ("LBigToe", "LSmallToe", S::BigToeToSmallToe),
    ("LAnkle", "LHeel", S::AnkleToHeel),
    ("RAnkle", "RBigToe", S::AnkleToBigToe),
    ("RBigToe", "RSmallToe", S::BigToeToSmallToe),
    ("RAnkle", "RHeel", S::AnkleToHeel),
];

impl Layout {
    fn bone_names(&self) -> &'static [(&'static str, &'static str, Segment)] {
        match self {
            Layout::Coco17 => COCO17_BONES,
            Layout::H36m17 => H36M17_BONES,
            Layout::Body25 => BODY25_BONES,
            Layout::Body25b => BODY25B_BONES,
            Layout::Coco19 => COCO19_BONES,
            Layout::Halpe26 => HALPE26_BONES,
        }
    }

    fn indices(&self, names: &[&str]) -> Vec<usize> {
        // The names are this module's constants; a test checks that every one resolves.
        names.iter().filter_map(|n| self.index_of(n)).collect()
    }

    /// The bones: a tree over all keypoints (`num_keypoints - 1` bones, every keypoint
    /// reached from the first bone's parent), each with its anatomical [`Segment`]. The trees
    /// follow each format's published skeleton (COCO's links, OpenPose's pose pairs, the
    /// Human3.6M / VideoPose3D tree, Panoptic's edges), less the links that would close a
    /// cycle.
    ///
    /// Example: [the module's](crate::layout#example).
    pub fn bones(&self) -> Vec<Bone> {
        self.bone_names()
            .iter()
            .filter_map(|&(p, c, segment)| {
                Some(Bone {
                    parent: self.index_of(p)?,
                    child: self.index_of(c)?,
                    segment,
                })
            })
            .collect()
    }

    /// The left/right pairs `[left, right]`: keypoints named `L<part>` and `R<part>`. A mirror
    /// image of a person swaps each pair.
    ///
    /// Example: [the module's](crate::layout#example).
    pub fn left_right_pairs(&self) -> Vec<[usize; 2]> {
        let names = self.keypoint_names();
        names
            .iter()
            .enumerate()
            .filter_map(|(i, n)| {
                let part = n.strip_prefix('L')?;
                let j = names
                    .iter()
                    .position(|m| m.strip_prefix('R') == Some(part))?;
                Some([i, j])
            })
            .collect()
    }

    /// The permutation that a mirror image applies: `mirror()[k]` is the keypoint that `k`
    /// becomes (its other-side twin, or itself on the midline). An involution.
    ///
    /// Example: [the module's](crate::layout#example).
    pub fn mirror(&self) -> Vec<usize> {
        let mut p: Vec<usize> = (0..self.num_keypoints()).collect();
        for [l, r] in self.left_right_pairs() {
            p.swap(l, r);
        }
        p
    }

    /// The keypoints that define the body's vertical for the world-frame step of a
    /// calibration: from the mid-ankle up to the head top where the layout has one
    /// (`HeadTop`, or `Head` in HALPE-26 and Human3.6M), else to the mid-shoulder. On a person
    /// standing upright this direction is the world's up.
    ///
    /// Example: [the module's](crate::layout#example).
    pub fn vertical(&self) -> Vertical {
        let top = match self {
            Layout::Body25b => vec!["HeadTop"],
            Layout::Halpe26 | Layout::H36m17 => vec!["Head"],
            _ => vec!["LShoulder", "RShoulder"],
        };
        Vertical {
            bottom: self.indices(&["LAnkle", "RAnkle"]),
            top: self.indices(&top),
        }
    }

    /// The keypoints that touch (or nearly touch) the floor when standing: heels and toe
    /// tips where the layout has them, else the ankles (which sit an ankle height, about
    /// 0.039 H = 0.07 m, above the floor).
    ///
    /// Example: [the module's](crate::layout#example).
    pub fn feet(&self) -> Vec<usize> {
        match self {
            Layout::Body25 | Layout::Body25b | Layout::Halpe26 => self.indices(&[
                "LHeel",
                "LBigToe",
                "LSmallToe",
                "RHeel",
                "RBigToe",
                "RSmallToe",
            ]),
            _ => self.indices(&["LAnkle", "RAnkle"]),
        }
    }
}

impl fmt::Display for Layout {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Layout {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        Self::from_name(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;

    #[test]
    fn names_round_trip_and_unknown_names_list_the_valid_ones() {
        for l in Layout::ALL {
            assert_eq!(Layout::from_name(l.name()).ok(), Some(l));
            assert_eq!(Layout::from_name(&l.name().to_uppercase()).ok(), Some(l));
        }
        let msg = Layout::from_name("body26").unwrap_err().to_string();
        assert!(msg.contains("body26"), "{msg}");
        for l in Layout::ALL {
            assert!(msg.contains(l.name()), "{msg}");
        }
    }

    #[test]
    fn counts_and_unique_names() {
        let expected = [17, 17, 25, 25, 19, 26];
        for (l, n) in Layout::ALL.into_iter().zip(expected) {
            assert_eq!(l.num_keypoints(), n, "{l}");
            let unique: HashSet<_> = l.keypoint_names().iter().collect();
            assert_eq!(unique.len(), n, "{l} has a repeated keypoint name");
        }
    }

    #[test]
    fn spot_check_orders() {
        // OpenPose BODY_25: MidHip at 8, RHeel last; BODY_25B: UpperNeck 17, HeadTop 18
        // (Pose2Sim's skeleton: Neck id 17, Head id 18); Panoptic: Neck first, BodyCenter 2;
        // VideoPose3D's H36M: pelvis first, LShoulder 11; HALPE: Head 17, Neck 18, Hip 19.
        assert_eq!(Layout::Body25.index_of("MidHip"), Some(8));
        assert_eq!(Layout::Body25.index_of("RHeel"), Some(24));
        assert_eq!(Layout::Body25b.index_of("UpperNeck"), Some(17));
        assert_eq!(Layout::Body25b.index_of("HeadTop"), Some(18));
        assert_eq!(Layout::Body25b.keypoint_names()[..17], COCO17);
        assert_eq!(Layout::Halpe26.keypoint_names()[..17], COCO17);
        assert_eq!(Layout::Coco19.index_of("BodyCenter"), Some(2));
        assert_eq!(Layout::H36m17.index_of("LShoulder"), Some(11));
        assert_eq!(Layout::Halpe26.index_of("Hip"), Some(19));
    }

    #[test]
    fn bones_form_a_tree_over_every_keypoint() {
        for l in Layout::ALL {
            let n = l.num_keypoints();
            assert_eq!(
                l.bones().len(),
                l.bone_names().len(),
                "{l}: a bone name does not resolve"
            );
            assert_eq!(l.bones().len(), n - 1, "{l}: a tree has n - 1 bones");
            // Every keypoint is reached from the root, and each child has one parent.
            let bones = l.bones();
            let root = bones[0].parent;
            let mut reached = vec![false; n];
            reached[root] = true;
            for _ in 0..n {
                for b in &bones {
                    if reached[b.parent] {
                        reached[b.child] = true;
                    }
                }
            }
            assert!(reached.iter().all(|&r| r), "{l}: not connected from {root}");
            let children: HashSet<usize> = bones.iter().map(|b| b.child).collect();
            assert_eq!(children.len(), n - 1, "{l}: a keypoint has two parents");
            assert!(!children.contains(&root), "{l}");
        }
    }

    #[test]
    fn left_right_pairs_swap_under_the_mirror() {
        let expected = [8, 6, 11, 11, 8, 11];
        for (l, count) in Layout::ALL.into_iter().zip(expected) {
            let pairs = l.left_right_pairs();
            assert_eq!(pairs.len(), count, "{l}");
            let names = l.keypoint_names();
            for [a, b] in &pairs {
                assert_eq!(names[*a][1..], names[*b][1..], "{l}");
                assert!(names[*a].starts_with('L') && names[*b].starts_with('R'));
            }
            let m = l.mirror();
            for k in 0..l.num_keypoints() {
                assert_eq!(m[m[k]], k, "{l}: the mirror is an involution");
                let (a, b) = (names[k], names[m[k]]);
                // Midline keypoints stay, sided ones change side.
                let sided = a.starts_with('L') || a.starts_with('R');
                assert_eq!(
                    a != b,
                    sided && pairs.iter().any(|p| p.contains(&k)),
                    "{l} {a}"
                );
            }
            // Bones map to bones under the mirror (the trees are symmetric).
            let bones: HashSet<(usize, usize)> =
                l.bones().iter().map(|b| (b.parent, b.child)).collect();
            for &(p, c) in &bones {
                assert!(
                    bones.contains(&(m[p], m[c])),
                    "{l}: {} {}",
                    names[p],
                    names[c]
                );
            }
        }
    }

    #[test]
    fn default_lengths_are_adult_sized_and_vertical_and_feet_resolve() {
        // Independent anchors: the leg (thigh + shank) of a 1.75 m adult is 0.86 m, the arm to
        // the wrist 0.58 m, and Winter's vertex-to-chin is 0.2275 m.
        let leg = Segment::Thigh.default_length() + Segment::Shank.default_length();
        assert!((leg - 0.491 * 1.75).abs() < 1e-12);
        assert!((Segment::UpperArm.default_length() - 0.3255).abs() < 1e-12);
        assert!((Segment::UpperNeckToHeadTop.default_length() - 0.2275).abs() < 1e-12);
        for l in Layout::ALL {
            for b in l.bones() {
                let len = b.default_length();
                assert!((0.04..0.6).contains(&len), "{l}: {:?} {len}", b.segment);
            }
            let v = l.vertical();
            assert_eq!(v.bottom.len(), 2, "{l}");
            assert!(!v.top.is_empty(), "{l}");
            let feet = l.feet();
            assert!(feet.len() == 2 || feet.len() == 6, "{l}");
        }
        // The head model: eyes (1 - 0.936) H below the vertex (Winter), to 5 mm.
        let eye_below_top = adult::HEAD_TOP[2] - adult::LEFT_EYE[2];
        assert!(
            (eye_below_top - 0.064 * 1.75).abs() < 0.005,
            "{eye_below_top}"
        );
        assert!((Segment::Trunk.length_for_stature(2.0) - 0.576).abs() < 1e-12);
    }
}
