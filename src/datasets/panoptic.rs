//! CMU Panoptic Studio 3D body poses (Joo et al., ICCV 2015 / TPAMI 2017):
//! `hdPose3d_stage1_coco19/body3DScene_<8 digits>.json`, one file per HD frame:
//! `{"version": 0.7, "univTime": ..., "fpsType": "hd_29_97", "bodies": [{"id": 0, "joints19":
//! [x, y, z, confidence, ... 19 times]}]}`, in centimetres in the Panoptic world (y down, see
//! [`crate::rigs::panoptic`]), converted here to metres. The calibration file of the same
//! sequence is read by [`crate::rigs::read_panoptic_rig`].
//!
//! # Example
//!
//! ```
//! use gcpose::datasets::panoptic::{
//!     PANOPTIC19_JOINTS, PANOPTIC19_LEFT_RIGHT, PANOPTIC19_NAMES, PANOPTIC19_TORSO, PanopticBody, PanopticFrame,
//!     read_frame, read_sequence,
//! };
//! use std::path::Path;
//!
//! let dir = Path::new("tests/fixtures/datasets/panoptic/hdPose3d_stage1_coco19");
//! let frames: Vec<PanopticFrame> = read_sequence(dir)?;
//! assert!(frames.windows(2).all(|w| w[0].index < w[1].index));
//! assert_eq!(read_frame(&dir.join("body3DScene_00000120.json"))?, frames[0]);
//! let body: &PanopticBody = &frames[0].bodies[0];
//! assert_eq!((body.joints.len(), body.confidence.len()), (PANOPTIC19_JOINTS, PANOPTIC19_JOINTS));
//! assert_eq!(PANOPTIC19_NAMES.len(), PANOPTIC19_JOINTS);
//! for (l, r) in PANOPTIC19_LEFT_RIGHT {
//!     assert_eq!(PANOPTIC19_NAMES[l].strip_prefix("l_"), PANOPTIC19_NAMES[r].strip_prefix("r_"));
//! }
//! assert!(PANOPTIC19_TORSO.iter().all(|&j| PANOPTIC19_NAMES[j].ends_with("hip") || PANOPTIC19_NAMES[j].ends_with("shoulder")));
//! assert!(read_sequence(Path::new("tests/fixtures/datasets/panoptic")).is_err()); // no frames there
//! # Ok::<(), gcpose::Error>(())
//! ```

use crate::rigs::fields::{At, read_json};
use crate::rigs::panoptic::PANOPTIC_CM;
use crate::{Error, Result};
use nalgebra::Vector3;
use std::path::Path;

/// Joints of the `coco19` skeleton.
///
/// Example: [the module's](crate::datasets::panoptic#example).
pub const PANOPTIC19_JOINTS: usize = 19;

/// Names of the 19 joints, in order (the Panoptic toolbox's `joint_names`).
///
/// Example: [the module's](crate::datasets::panoptic#example).
pub const PANOPTIC19_NAMES: [&str; 19] = [
    "neck",
    "nose",
    "body_center",
    "l_shoulder",
    "l_elbow",
    "l_wrist",
    "l_hip",
    "l_knee",
    "l_ankle",
    "r_shoulder",
    "r_elbow",
    "r_wrist",
    "r_hip",
    "r_knee",
    "r_ankle",
    "l_eye",
    "l_ear",
    "r_eye",
    "r_ear",
];

/// Mirror pairs `(left, right)` of the 19-joint skeleton.
///
/// Example: [the module's](crate::datasets::panoptic#example).
pub const PANOPTIC19_LEFT_RIGHT: [(usize, usize); 8] = [
    (3, 9),
    (4, 10),
    (5, 11),
    (6, 12),
    (7, 13),
    (8, 14),
    (15, 17),
    (16, 18),
];

/// Hips and shoulders: the torso for the occlusion proxy.
///
/// Example: [the module's](crate::datasets::panoptic#example).
pub const PANOPTIC19_TORSO: [usize; 4] = [3, 6, 9, 12];

/// One person in one frame.
///
/// Example: [the module's](crate::datasets::panoptic#example).
#[derive(Clone, Debug, PartialEq)]
pub struct PanopticBody {
    /// `id`: the same person keeps the same id through a sequence.
    pub id: i64,
    /// The 19 joints, metres, Panoptic world.
    pub joints: Vec<Vector3<f64>>,
    /// The reconstruction confidence of each joint, as stored (the dataset gives negative
    /// values for joints it could not reconstruct; pick a threshold for your use).
    pub confidence: Vec<f64>,
}

/// One frame of a sequence.
///
/// Example: [the module's](crate::datasets::panoptic#example).
#[derive(Clone, Debug, PartialEq)]
pub struct PanopticFrame {
    /// The HD frame index, from the file name (`body3DScene_00000120.json` is 120).
    pub index: u64,
    /// `univTime`, when present.
    pub univ_time: Option<f64>,
    /// The people, in file order (possibly none).
    pub bodies: Vec<PanopticBody>,
}

/// The frame index of a `body3DScene_<digits>.json` name.
fn frame_index(path: &Path) -> Option<u64> {
    let name = path.file_name()?.to_str()?;
    name.strip_prefix("body3DScene_")?
        .strip_suffix(".json")?
        .parse()
        .ok()
}

/// Reads one `body3DScene_<8 digits>.json`. Errors name the file, the body and the field.
///
/// Example: [the module's](crate::datasets::panoptic#example).
pub fn read_frame(path: &Path) -> Result<PanopticFrame> {
    let index = frame_index(path)
        .ok_or_else(|| Error::parse(path, "file name is not body3DScene_<digits>.json"))?;
    let v = read_json(path)?;
    let top = At::new(path, "");
    let univ_time = v.get("univTime").and_then(|t| t.as_f64());
    let bodies = top
        .array(&v, "bodies")?
        .iter()
        .enumerate()
        .map(|(b, body)| {
            let at = At::new(path, format!("bodies[{b}]"));
            let id = at.i64(body, "id")?;
            let raw = at.array(body, "joints19")?;
            if raw.len() != 4 * PANOPTIC19_JOINTS {
                return Err(at.err(
                    "joints19",
                    format!(
                        "{} numbers, expected 76 (19 × [x, y, z, confidence])",
                        raw.len()
                    ),
                ));
            }
            let nums = raw
                .iter()
                .map(|x| x.as_f64().filter(|x| x.is_finite()))
                .collect::<Option<Vec<f64>>>()
                .ok_or_else(|| at.err("joints19", "holds a value that is not a finite number"))?;
            Ok(PanopticBody {
                id,
                joints: nums
                    .chunks_exact(4)
                    .map(|c| Vector3::new(c[0], c[1], c[2]) * PANOPTIC_CM)
                    .collect(),
                confidence: nums.chunks_exact(4).map(|c| c[3]).collect(),
            })
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(PanopticFrame {
        index,
        univ_time,
        bodies,
    })
}

/// Reads every `body3DScene_<digits>.json` of a folder (such as `hdPose3d_stage1_coco19/`),
/// sorted by frame index; other files are ignored. An empty folder is an error.
///
/// Example: [the module's](crate::datasets::panoptic#example).
pub fn read_sequence(dir: &Path) -> Result<Vec<PanopticFrame>> {
    let entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?;
    let mut paths = Vec::new();
    for e in entries {
        let p = e.map_err(|e| Error::io(dir, e))?.path();
        if frame_index(&p).is_some() {
            paths.push(p);
        }
    }
    if paths.is_empty() {
        return Err(Error::parse(
            dir,
            "no body3DScene_<digits>.json file in this folder",
        ));
    }
    let mut frames = paths
        .iter()
        .map(|p| read_frame(p))
        .collect::<Result<Vec<_>>>()?;
    frames.sort_by_key(|f| f.index);
    Ok(frames)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pairs_are_left_then_right() {
        for (l, r) in PANOPTIC19_LEFT_RIGHT {
            assert!(PANOPTIC19_NAMES[l].starts_with("l_") && PANOPTIC19_NAMES[r].starts_with("r_"));
            assert_eq!(PANOPTIC19_NAMES[l][2..], PANOPTIC19_NAMES[r][2..]);
        }
        assert_eq!(
            frame_index(Path::new("a/body3DScene_00000120.json")),
            Some(120)
        );
        assert_eq!(frame_index(Path::new("a/calibration_x.json")), None);
    }
}
