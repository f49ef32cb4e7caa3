//! File formats: Pose2Sim/Anipose calibration TOML, OpenPose JSON keypoints and the 3D
//! keypoint sequences of [`points3d`].

pub mod calibration;
pub mod openpose;
pub mod points3d;

pub use calibration::write_atomic;
