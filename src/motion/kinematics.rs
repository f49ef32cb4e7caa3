//! Forward kinematics of a BVH skeleton, giving world joint positions in metres, z up.
//!
//! # Example
//!
//! A two-bone leg whose knee bends by 90° in the second frame (units of 1 cm):
//!
//! ```
//! use gcpose::motion::Bvh;
//! use gcpose::motion::kinematics::{CMU_NAMINGS, CMU_UNIT_METRES, Motion};
//!
//! let text = "HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n\
//!     JOINT Knee\n{\nOFFSET 0 -10 0\nCHANNELS 3 Zrotation Xrotation Yrotation\nEnd Site\n{\nOFFSET 0 -10 0\n}\n}\n}\n\
//!     MOTION\nFrames: 2\nFrame Time: 0.1\n0 20 0 0 0 0 0 0 0\n0 20 0 0 0 0 90 0 0\n";
//! let m = Motion::from_bvh(&Bvh::parse(text).expect("valid BVH"), 0.01);
//! assert_eq!((m.len(), m.is_empty(), m.fps), (2, false, 10.0));
//! let (hips, knee, end) = (m.joint("Hips").unwrap(), m.joint("Knee").unwrap(), m.joint("Knee_End").unwrap());
//! assert_eq!(m.parents[end], Some(knee));
//! // BVH's y up is the world's z up; the bones keep their length while the knee bends.
//! assert!((m.positions[0][hips].z - 0.2).abs() < 1e-12);
//! for f in 0..2 {
//!     assert!(((m.positions[f][end] - m.positions[f][knee]).norm() - 0.1).abs() < 1e-12);
//! }
//! assert!((m.positions[1][end] - m.positions[0][end]).norm() > 0.1);
//! assert!((m.rotations[1][end] - m.rotations[1][knee]).norm() < 1e-12);
//!
//! // The bundled CMU walk uses cgspeed's names; `cmu_joint` takes bvh11's too.
//! let walk = Motion::from_bvh(&Bvh::read("data/mocap/cmu/01_01_first360.bvh".as_ref())?, CMU_UNIT_METRES);
//! let (bvh11, cgspeed) = CMU_NAMINGS[0];
//! assert_eq!(walk.cmu_joint(bvh11), walk.joint(cgspeed));
//! assert!(walk.cmu_joint(bvh11).is_some());
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::bvh::{Bvh, Channel};
use nalgebra::{Matrix3, Rotation3, Vector3};

/// One CMU motion-capture unit in metres (CMU BVH files are in these units).
///
/// Example: [the module's](crate::motion::kinematics#example).
pub const CMU_UNIT_METRES: f64 = 0.056444;

/// The joints whose names differ between the two namings of CMU's skeleton: `(bvh11, cgspeed)`
/// (131_01 against 01_01). Every other joint (`Hips`, `LHipJoint`, `Head`, `Head_End`, ...) has
/// one name in both.
///
/// Example: [the module's](crate::motion::kinematics#example).
pub const CMU_NAMINGS: [(&str, &str); 25] = [
    ("LeftHip", "LeftUpLeg"),
    ("LeftKnee", "LeftLeg"),
    ("LeftAnkle", "LeftFoot"),
    ("LeftToe", "LeftToeBase"),
    ("LeftToe_End", "LeftToeBase_End"),
    ("RightHip", "RightUpLeg"),
    ("RightKnee", "RightLeg"),
    ("RightAnkle", "RightFoot"),
    ("RightToe", "RightToeBase"),
    ("RightToe_End", "RightToeBase_End"),
    ("lowerback", "LowerBack"),
    ("Chest", "Spine"),
    ("Chest2", "Spine1"),
    ("lowerneck", "Neck"),
    ("Neck", "Neck1"),
    ("LeftCollar", "LeftShoulder"),
    ("LeftShoulder", "LeftArm"),
    ("LeftElbow", "LeftForeArm"),
    ("LeftWrist", "LeftHand"),
    ("lhand", "LeftFingerBase"),
    ("RightCollar", "RightShoulder"),
    ("RightShoulder", "RightArm"),
    ("RightElbow", "RightForeArm"),
    ("RightWrist", "RightHand"),
    ("rhand", "RightFingerBase"),
];

/// Joint trajectories: world positions of every BVH joint (end sites included) per frame.
/// World frame: metres, z up (BVH's y-up frame mapped by `(x, y, z) -> (x, -z, y)`, a proper
/// rotation).
///
/// Example: [the module's](crate::motion::kinematics#example).
#[derive(Clone, Debug)]
pub struct Motion {
    /// Joint names (BVH order; end sites are `<parent>_End`).
    pub names: Vec<String>,
    /// Parent of each joint.
    pub parents: Vec<Option<usize>>,
    /// `positions[frame][joint]`, metres.
    pub positions: Vec<Vec<Vector3<f64>>>,
    /// `rotations[frame][joint]`: the joint's global rotation in the world frame, i.e. the
    /// rotation that takes a direction of the rest pose (world axes) to the current one. In
    /// a CMU rest pose the subject stands upright facing `-y` with its left along `+x`, so
    /// `rotations[f][j] * v` turns a rest-pose offset `v` attached to joint `j` into its
    /// world direction at frame `f`. End sites have their parent's rotation.
    pub rotations: Vec<Vec<Matrix3<f64>>>,
    /// Frames per second.
    pub fps: f64,
}

fn channel_rotation(c: Channel, degrees: f64) -> Option<Matrix3<f64>> {
    let a = degrees.to_radians();
    let axis = match c {
        Channel::Xrotation => Vector3::x_axis(),
        Channel::Yrotation => Vector3::y_axis(),
        Channel::Zrotation => Vector3::z_axis(),
        _ => return None,
    };
    Some(Rotation3::from_axis_angle(&axis, a).into_inner())
}

impl Motion {
    /// Forward kinematics of every frame of `bvh`, scaled by `unit_metres` (use
    /// [`CMU_UNIT_METRES`] for CMU files). Each joint's local transform is
    /// `T(offset + position channels) · R(c1) · R(c2) · R(c3)` with the rotation channels in the
    /// order the file lists them (the BVH convention), and the global transform is the parent's
    /// global transform times the local one.
    ///
    /// Example: [the module's](crate::motion::kinematics#example).
    pub fn from_bvh(bvh: &Bvh, unit_metres: f64) -> Self {
        let axes = Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0);
        let to_world = axes * unit_metres;
        let n = bvh.joints.len();
        let mut positions = Vec::with_capacity(bvh.frames.len());
        let mut rotations = Vec::with_capacity(bvh.frames.len());
        let mut rot = vec![Matrix3::identity(); n];
        let mut pos = vec![Vector3::zeros(); n];
        for values in &bvh.frames {
            for (j, joint) in bvh.joints.iter().enumerate() {
                let mut local_t = Vector3::from(joint.offset);
                let mut local_r = Matrix3::identity();
                for (k, &c) in joint.channels.iter().enumerate() {
                    let v = values[joint.first_channel + k];
                    match c {
                        Channel::Xposition => local_t.x += v,
                        Channel::Yposition => local_t.y += v,
                        Channel::Zposition => local_t.z += v,
                        _ => local_r *= channel_rotation(c, v).expect("rotation channel"),
                    }
                }
                match joint.parent {
                    Some(p) => {
                        pos[j] = pos[p] + rot[p] * local_t;
                        rot[j] = rot[p] * local_r;
                    }
                    None => {
                        pos[j] = local_t;
                        rot[j] = local_r;
                    }
                }
            }
            positions.push(pos.iter().map(|p| to_world * p).collect());
            // A BVH-frame rotation seen in world axes: A R A^T.
            rotations.push(rot.iter().map(|r| axes * r * axes.transpose()).collect());
        }
        Self {
            names: bvh.joints.iter().map(|j| j.name.clone()).collect(),
            parents: bvh.joints.iter().map(|j| j.parent).collect(),
            positions,
            rotations,
            fps: 1.0 / bvh.frame_time,
        }
    }

    /// Index of the joint named `name`.
    ///
    /// Example: [the module's](crate::motion::kinematics#example).
    pub fn joint(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// Index of a CMU joint named as in the bvh11 conversion of CMU's database (131_01:
    /// `LeftHip`, `LeftKnee`, `Chest`, `Neck`, ...), whichever of the two namings in
    /// circulation the file uses: in the other one (cgspeed's conversion, which fairmotion
    /// ships: `LeftUpLeg`, `LeftLeg`, `Spine`, `Neck1`, ...) the joint is found by its name
    /// there ([`CMU_NAMINGS`]). Both name the same joints of the same ASF skeleton, each at the
    /// start of its bone, but some names mean different joints (`LeftShoulder` is the
    /// glenohumeral joint in one and the clavicle's start in the other; so is `Neck`), so the
    /// naming is told from the whole skeleton, not name by name.
    ///
    /// Example: [the module's](crate::motion::kinematics#example).
    pub fn cmu_joint(&self, name: &str) -> Option<usize> {
        if self.joint("LeftUpLeg").is_some() && self.joint("LeftHip").is_none() {
            let other = CMU_NAMINGS
                .iter()
                .find(|(bvh11, _)| *bvh11 == name)
                .map_or(name, |&(_, cgspeed)| cgspeed);
            self.joint(other)
        } else {
            self.joint(name)
        }
    }

    /// Number of frames.
    ///
    /// Example: [the module's](crate::motion::kinematics#example).
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// Whether there is no frame.
    ///
    /// Example: [the module's](crate::motion::kinematics#example).
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn cmu_131_01() -> Motion {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/mocap/cmu/131_01.bvh");
        Motion::from_bvh(&Bvh::read(&path).expect("valid"), CMU_UNIT_METRES)
    }

    #[test]
    fn a_rotated_child_lands_where_expected() {
        // Root raised by 1 unit; in frame 1 the knee turns 90° about z, so the end site at
        // (0, -2) relative to the knee swings to (+2, 0).
        let text = "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n JOINT Knee\n {\n  OFFSET 0 -2 0\n  CHANNELS 3 Zrotation Yrotation Xrotation\n  End Site\n  {\n   OFFSET 0 -2 0\n  }\n }\n}\nMOTION\nFrames: 2\nFrame Time: 0.5\n0 1 0 0 0 0 0 0 0\n0 1 0 0 0 0 90 0 0\n";
        let m = Motion::from_bvh(&Bvh::parse(text).expect("valid"), 1.0);
        // BVH (x, y, z) -> world (x, -z, y).
        assert!((m.positions[0][2] - Vector3::new(0.0, 0.0, -3.0)).norm() < 1e-12);
        assert!((m.positions[1][1] - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
        assert!((m.positions[1][2] - Vector3::new(2.0, 0.0, -1.0)).norm() < 1e-12);
        assert_eq!(m.fps, 2.0);
    }

    #[test]
    fn rotations_carry_rest_offsets_to_the_bones() {
        // Every bone is its rest offset (world axes, metres) turned by the parent's rotation.
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/mocap/cmu/131_01.bvh");
        let bvh = Bvh::read(&path).expect("valid");
        let m = Motion::from_bvh(&bvh, CMU_UNIT_METRES);
        let axes = Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0);
        for f in [0, 400, 993] {
            for (j, joint) in bvh.joints.iter().enumerate() {
                let Some(p) = joint.parent else { continue };
                let rest = axes * Vector3::from(joint.offset) * CMU_UNIT_METRES;
                let bone = m.positions[f][j] - m.positions[f][p];
                assert!(
                    (bone - m.rotations[f][p] * rest).norm() < 1e-12,
                    "{} at frame {f}",
                    joint.name
                );
                let r = &m.rotations[f][j];
                assert!((r.transpose() * r - Matrix3::identity()).amax() < 1e-12);
                assert!((r.determinant() - 1.0).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn cmu_bone_lengths_are_constant_and_the_legs_human_sized() {
        let m = cmu_131_01();
        for j in 0..m.names.len() {
            let Some(p) = m.parents[j] else { continue };
            let l0 = (m.positions[0][j] - m.positions[0][p]).norm();
            for f in &m.positions {
                assert!(
                    ((f[j] - f[p]).norm() - l0).abs() < 1e-9,
                    "bone {} drifts",
                    m.names[j]
                );
            }
        }
        // Human-sized: hip joint to ankle (thigh + shank) 0.7-0.95 m. Stature needs a head-top
        // point, which CMU's skeleton lacks (its head end site sits near ear height); the
        // keypoint mapping that derives the head top checks the stature.
        let f = &m.positions[0];
        let leg = (f[m.joint("LeftHip").expect("hip")] - f[m.joint("LeftKnee").expect("knee")])
            .norm()
            + (f[m.joint("LeftKnee").expect("knee")] - f[m.joint("LeftAnkle").expect("ankle")])
                .norm();
        assert!((0.7..0.95).contains(&leg), "leg {leg}");
        let feet = f[m.joint("LeftToe_End").expect("toe")]
            .z
            .min(f[m.joint("RightToe_End").expect("toe")].z);
        // Feet near the floor (z = 0 in CMU captures) in the standing frame.
        let ankle = f[m.joint("LeftAnkle").expect("ankle")].z;
        assert!(
            feet.abs() < 0.1 && ankle < 0.2,
            "feet {feet}, ankle {ankle}"
        );
    }
}
