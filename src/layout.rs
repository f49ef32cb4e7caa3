//! Keypoint layouts: which body point each index of a 2D detection is, by the name used on the
//! command line (`--layout body25b`).
//!
//! A layout is a closed set, so it is an enum. Bones and bone lengths will be added here as
//! methods of the same enum.

use crate::{Error, Result};
use std::fmt;
use std::str::FromStr;

/// A keypoint layout (the order of the `x y c` triples in a detection).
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
    pub fn valid_names() -> String {
        Self::ALL.map(|l| l.name()).join(", ")
    }

    /// The command-line name.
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
    pub fn num_keypoints(&self) -> usize {
        self.keypoint_names().len()
    }

    /// The index of a keypoint by name (case-sensitive, as in [`Layout::keypoint_names`]).
    pub fn index_of(&self, keypoint: &str) -> Option<usize> {
        self.keypoint_names().iter().position(|&k| k == keypoint)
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
}
