//! Human3.6M in VideoPose3D's preprocessed form (Pavllo et al., CVPR 2019,
//! `data/prepare_data_h36m.py`).
//!
//! - `data_3d_h36m.npz`, key `positions_3d`: a 0-d object array holding a pickled dict
//!   `{subject: {action: float32 (frames, 32, 3)}}`, world coordinates in metres (the
//!   Human3.6M world, z up, the frame of `data/rigs/h36m_cameras.json`).
//! - `data_2d_h36m_<name>.npz`, key `positions_2d`: `{subject: {action: [float (frames, J, 2)
//!   for each camera]}}` in pixels, cameras in the camera file's order, and key `metadata`:
//!   `{'layout_name': 'h36m', 'num_joints': 17, 'keypoints_symmetry': [left, right]}`.
//!
//! The 32 joints of the motion-capture skeleton map to the usual 17-joint Human3.6M layout by
//! [`H36M_32_TO_17`] (VideoPose3D's `remove_joints` keeps these).
//!
//! # Example
//!
//! The test fixtures hold subjects S1 and S9, two actions each, in VideoPose3D's format:
//!
//! ```
//! use gcpose::datasets::h36m::{
//!     H36M_32_TO_17, H36M17_LEFT_RIGHT, H36M17_NAMES, H36M17_TORSO, H36M_MOCAP_JOINTS, H36mDetections2d,
//!     H36mMetadata, H36mPoses3d, Sequence2d, Sequence3d, select_17,
//! };
//! use gcpose::layout::Layout;
//!
//! let poses = H36mPoses3d::read("tests/fixtures/datasets/data_3d_h36m.npz".as_ref())?;
//! let walk: &Sequence3d = poses.sequence("S9", "Walking 1").expect("in the fixture");
//! assert!(walk.iter().all(|f| f.len() == H36M_MOCAP_JOINTS));
//! let p17 = poses.to_17_joints()?;
//! let walk17 = p17.sequence("S9", "Walking 1").expect("in the fixture");
//! assert_eq!(walk17[2][3], walk[2][H36M_32_TO_17[3]]);
//! assert_eq!(select_17(&walk[2]).as_ref(), Some(&walk17[2]));
//! assert_eq!(select_17(&walk[2][..31]), None);
//!
//! let det = H36mDetections2d::read("tests/fixtures/datasets/data_2d_h36m_gt.npz".as_ref())?;
//! let meta: &H36mMetadata = det.metadata.as_ref().expect("metadata");
//! assert_eq!(meta.num_joints, Some(H36M17_NAMES.len()));
//! let cam0: &Sequence2d = &det.subjects["S1"]["Directions"][0];
//! assert_eq!(cam0[0].len(), 17);
//! // The pairs and the torso match the crate's Human3.6M layout.
//! let layout = Layout::H36m17;
//! assert_eq!(layout.num_keypoints(), H36M17_NAMES.len());
//! let [left, right] = meta.keypoints_symmetry.clone().expect("symmetry");
//! assert!(H36M17_LEFT_RIGHT.iter().all(|(l, r)| left.contains(l) && right.contains(r)));
//! assert!(H36M17_TORSO.iter().all(|&j| H36M17_NAMES[j].ends_with("hip") || H36M17_NAMES[j].ends_with("shoulder")));
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::npy::{ArrayData, Npz, ndarray_from_pickle};
use super::pickle::Value;
use crate::{Error, Result};
use nalgebra::{Vector2, Vector3};
use std::collections::BTreeMap;
use std::path::Path;

/// Indices into the 32 motion-capture joints of the 17 joints of the Human3.6M layout.
///
/// Example: [the module's](crate::datasets::h36m#example).
pub const H36M_32_TO_17: [usize; 17] =
    [0, 1, 2, 3, 6, 7, 8, 12, 13, 14, 15, 17, 18, 19, 25, 26, 27];

/// Names of the 17 joints, in order.
///
/// Example: [the module's](crate::datasets::h36m#example).
pub const H36M17_NAMES: [&str; 17] = [
    "pelvis",
    "r_hip",
    "r_knee",
    "r_ankle",
    "l_hip",
    "l_knee",
    "l_ankle",
    "spine",
    "thorax",
    "neck_nose",
    "head",
    "l_shoulder",
    "l_elbow",
    "l_wrist",
    "r_shoulder",
    "r_elbow",
    "r_wrist",
];

/// Mirror pairs `(left, right)` of the 17-joint layout (VideoPose3D's `keypoints_symmetry`).
///
/// Example: [the module's](crate::datasets::h36m#example).
pub const H36M17_LEFT_RIGHT: [(usize, usize); 6] =
    [(4, 1), (5, 2), (6, 3), (11, 14), (12, 15), (13, 16)];

/// Hips and shoulders of the 17-joint layout: the torso for the occlusion proxy.
///
/// Example: [the module's](crate::datasets::h36m#example).
pub const H36M17_TORSO: [usize; 4] = [1, 4, 11, 14];

/// Joints per frame of `positions_3d`.
///
/// Example: [the module's](crate::datasets::h36m#example).
pub const H36M_MOCAP_JOINTS: usize = 32;

/// One sequence of 3D poses: `positions[frame][joint]`, metres.
///
/// Example: [the module's](crate::datasets::h36m#example).
pub type Sequence3d = Vec<Vec<Vector3<f64>>>;

/// One camera's 2D keypoints: `keypoints[frame][joint]`, pixels.
///
/// Example: [the module's](crate::datasets::h36m#example).
pub type Sequence2d = Vec<Vec<Vector2<f64>>>;

/// The 3D poses of `data_3d_h36m.npz`.
///
/// Example: [the module's](crate::datasets::h36m#example).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct H36mPoses3d {
    /// `subject -> action -> positions[frame][joint]` (32 joints, or 17 after
    /// [`H36mPoses3d::to_17_joints`]).
    pub subjects: BTreeMap<String, BTreeMap<String, Sequence3d>>,
}

/// The 2D keypoints of a `data_2d_h36m_<name>.npz`.
///
/// Example: [the module's](crate::datasets::h36m#example).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct H36mDetections2d {
    /// `subject -> action -> [camera] -> keypoints[frame][joint]`.
    pub subjects: BTreeMap<String, BTreeMap<String, Vec<Sequence2d>>>,
    /// The `metadata` entry, when the archive has one.
    pub metadata: Option<H36mMetadata>,
}

/// The `metadata` dict of a VideoPose3D 2D archive.
///
/// Example: [the module's](crate::datasets::h36m#example).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct H36mMetadata {
    /// `layout_name` (`h36m`, `coco`).
    pub layout_name: Option<String>,
    /// `num_joints`.
    pub num_joints: Option<usize>,
    /// `keypoints_symmetry`: the left joints and the right joints.
    pub keypoints_symmetry: Option<[Vec<usize>; 2]>,
}

/// `{subject: {action: v}}` as a flat list, with errors naming the archive and the key.
fn nested<'v>(root: &'v Value, path: &Path, key: &str) -> Result<Vec<(String, String, &'v Value)>> {
    let subjects = root.as_dict().ok_or_else(|| {
        Error::parse(
            path,
            format!(
                "`{key}` holds a {}, expected a dict {{subject: {{action: ...}}}}",
                root.kind()
            ),
        )
    })?;
    let mut out = Vec::new();
    for (s, actions) in subjects {
        let s = s
            .as_str()
            .ok_or_else(|| Error::parse(path, format!("`{key}`: a subject key is not a string")))?;
        let actions = actions.as_dict().ok_or_else(|| {
            Error::parse(
                path,
                format!(
                    "`{key}`[{s}] holds a {}, expected a dict {{action: ...}}",
                    actions.kind()
                ),
            )
        })?;
        for (a, v) in actions {
            let a = a.as_str().ok_or_else(|| {
                Error::parse(path, format!("`{key}`[{s}]: an action key is not a string"))
            })?;
            out.push((s.to_string(), a.to_string(), v));
        }
    }
    Ok(out)
}

/// A pickled float array of shape `(frames, joints, dims)` as rows of `dims` numbers.
fn frames_of(
    v: &Value,
    joints: Option<usize>,
    dims: usize,
    at: &dyn Fn() -> String,
    path: &Path,
) -> Result<(usize, usize, Vec<f64>)> {
    let arr = ndarray_from_pickle(v).map_err(|m| Error::parse(path, format!("{}: {m}", at())))?;
    let ok = arr.shape.len() == 3
        && arr.shape[2] == dims
        && joints.is_none_or(|j| arr.shape[1] == j)
        && !matches!(arr.data, ArrayData::Object(_));
    if !ok {
        let want = match joints {
            Some(j) => format!("(frames, {j}, {dims})"),
            None => format!("(frames, joints, {dims})"),
        };
        return Err(Error::parse(
            path,
            format!(
                "{}: array of shape {:?} and dtype {}, expected float {want}",
                at(),
                arr.shape,
                arr.dtype()
            ),
        ));
    }
    let (f, j) = (arr.shape[0], arr.shape[1]);
    let data = arr.to_f64().unwrap_or_default();
    Ok((f, j, data))
}

fn object_root(npz: &mut Npz, key: &str, path: &Path) -> Result<Value> {
    let arr = npz.array(key)?;
    arr.object_item().cloned().ok_or_else(|| {
        Error::parse(
            path,
            format!(
                "`{key}` is a {} array of shape {:?}, expected a pickled dict (0-d object array)",
                arr.dtype(),
                arr.shape
            ),
        )
    })
}

impl H36mPoses3d {
    /// Reads `data_3d_h36m.npz`. Every sequence must be `(frames, 32, 3)`; errors name the
    /// file, the subject and the action.
    ///
    /// Example: [the module's](crate::datasets::h36m#example).
    pub fn read(path: &Path) -> Result<Self> {
        let mut npz = Npz::open(path)?;
        let root = object_root(&mut npz, "positions_3d", path)?;
        let mut subjects: BTreeMap<String, BTreeMap<String, Sequence3d>> = BTreeMap::new();
        for (s, a, v) in nested(&root, path, "positions_3d")? {
            let at = || format!("positions_3d[{s}][{a}]");
            let (frames, joints, data) = frames_of(v, Some(H36M_MOCAP_JOINTS), 3, &at, path)?;
            let seq = (0..frames)
                .map(|f| {
                    (0..joints)
                        .map(|j| Vector3::from_column_slice(&data[(f * joints + j) * 3..][..3]))
                        .collect()
                })
                .collect();
            subjects.entry(s).or_default().insert(a, seq);
        }
        Ok(Self { subjects })
    }

    /// The sequence of one subject and action.
    ///
    /// Example: [the module's](crate::datasets::h36m#example).
    pub fn sequence(&self, subject: &str, action: &str) -> Option<&Sequence3d> {
        self.subjects.get(subject)?.get(action)
    }

    /// The same poses in the 17-joint layout ([`H36M_32_TO_17`]).
    ///
    /// Example: [the module's](crate::datasets::h36m#example).
    pub fn to_17_joints(&self) -> Result<Self> {
        let mut out = BTreeMap::new();
        for (s, actions) in &self.subjects {
            let mut m = BTreeMap::new();
            for (a, seq) in actions {
                let frames = seq
                    .iter()
                    .enumerate()
                    .map(|(f, frame)| {
                        select_17(frame).ok_or_else(|| {
                            Error::Invalid(format!(
                                "{s} {a} frame {f}: {} joints, expected {H36M_MOCAP_JOINTS}",
                                frame.len()
                            ))
                        })
                    })
                    .collect::<Result<Vec<_>>>()?;
                m.insert(a.clone(), frames);
            }
            out.insert(s.clone(), m);
        }
        Ok(Self { subjects: out })
    }
}

/// The 17 layout joints of one frame of 32 (`None` if the frame does not have 32 joints).
///
/// Example: [the module's](crate::datasets::h36m#example).
pub fn select_17<T: Clone>(frame: &[T]) -> Option<Vec<T>> {
    (frame.len() == H36M_MOCAP_JOINTS)
        .then(|| H36M_32_TO_17.iter().map(|&i| frame[i].clone()).collect())
}

impl H36mDetections2d {
    /// Reads a `data_2d_h36m_<name>.npz` (`positions_2d`, and `metadata` when present). Every
    /// camera's array must be `(frames, J, 2)` with one `J` for the whole file; errors name
    /// the file, subject, action and camera.
    ///
    /// Example: [the module's](crate::datasets::h36m#example).
    pub fn read(path: &Path) -> Result<Self> {
        let mut npz = Npz::open(path)?;
        let root = object_root(&mut npz, "positions_2d", path)?;
        let mut subjects: BTreeMap<String, BTreeMap<String, Vec<Sequence2d>>> = BTreeMap::new();
        let mut joints_seen: Option<usize> = None;
        for (s, a, v) in nested(&root, path, "positions_2d")? {
            let cams = v.as_seq().ok_or_else(|| {
                Error::parse(path, format!("positions_2d[{s}][{a}] holds a {}, expected a list of arrays (one per camera)", v.kind()))
            })?;
            let mut per_camera = Vec::with_capacity(cams.len());
            for (c, arr) in cams.iter().enumerate() {
                let at = || format!("positions_2d[{s}][{a}][camera {c}]");
                let (frames, joints, data) = frames_of(arr, joints_seen, 2, &at, path)?;
                joints_seen = Some(joints);
                per_camera.push(
                    (0..frames)
                        .map(|f| {
                            (0..joints)
                                .map(|j| {
                                    Vector2::from_column_slice(&data[(f * joints + j) * 2..][..2])
                                })
                                .collect()
                        })
                        .collect(),
                );
            }
            subjects.entry(s).or_default().insert(a, per_camera);
        }
        let metadata = if npz.keys().iter().any(|k| k == "metadata") {
            Some(metadata(&object_root(&mut npz, "metadata", path)?, path)?)
        } else {
            None
        };
        if let (Some(m), Some(j)) = (&metadata, joints_seen) {
            if m.num_joints.is_some_and(|n| n != j) {
                return Err(Error::parse(
                    path,
                    format!(
                        "metadata num_joints = {:?} but the arrays hold {j} joints",
                        m.num_joints
                    ),
                ));
            }
        }
        Ok(Self { subjects, metadata })
    }
}

fn metadata(v: &Value, path: &Path) -> Result<H36mMetadata> {
    let bad = |field: &str| {
        Error::parse(
            path,
            format!("metadata field `{field}` has an unexpected type"),
        )
    };
    let layout_name = match v.get("layout_name") {
        Some(x) => Some(x.as_str().ok_or_else(|| bad("layout_name"))?.to_string()),
        None => None,
    };
    let num_joints = match v.get("num_joints") {
        Some(x) => Some(
            x.as_int()
                .and_then(|i| usize::try_from(i).ok())
                .ok_or_else(|| bad("num_joints"))?,
        ),
        None => None,
    };
    let list = |x: &Value| -> Option<Vec<usize>> {
        x.as_seq()?
            .iter()
            .map(|i| i.as_int().and_then(|i| usize::try_from(i).ok()))
            .collect()
    };
    let keypoints_symmetry = match v.get("keypoints_symmetry") {
        Some(x) => {
            let s = x
                .as_seq()
                .filter(|s| s.len() == 2)
                .ok_or_else(|| bad("keypoints_symmetry"))?;
            Some([
                list(&s[0]).ok_or_else(|| bad("keypoints_symmetry"))?,
                list(&s[1]).ok_or_else(|| bad("keypoints_symmetry"))?,
            ])
        }
        None => None,
    };
    Ok(H36mMetadata {
        layout_name,
        num_joints,
        keypoints_symmetry,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_17_joint_subset_is_videopose3ds() {
        // VideoPose3D removes these 15 joints of 32.
        let removed = [4, 5, 9, 10, 11, 16, 20, 21, 22, 23, 24, 28, 29, 30, 31];
        let kept: Vec<usize> = (0..32).filter(|i| !removed.contains(i)).collect();
        assert_eq!(kept, H36M_32_TO_17);
        let frame: Vec<usize> = (0..32).collect();
        assert_eq!(select_17(&frame).unwrap(), H36M_32_TO_17);
        assert!(select_17(&frame[..31]).is_none());
        // The symmetry pairs match VideoPose3D's metadata [[4, 5, 6, 11, 12, 13], [1, 2, 3, 14, 15, 16]].
        let (l, r): (Vec<usize>, Vec<usize>) = H36M17_LEFT_RIGHT.iter().copied().unzip();
        assert_eq!(
            (l, r),
            (vec![4, 5, 6, 11, 12, 13], vec![1, 2, 3, 14, 15, 16])
        );
        for (l, r) in H36M17_LEFT_RIGHT {
            assert!(H36M17_NAMES[l].starts_with("l_") && H36M17_NAMES[r].starts_with("r_"));
        }
    }
}
