//! File formats: Pose2Sim/Anipose calibration TOML and OpenPose JSON keypoints.

pub mod calibration;
pub mod openpose;
pub mod trc;
