//! File formats: Pose2Sim/Anipose calibration TOML, OpenPose JSON keypoints, MediaPipe pose
//! landmarks, the 3D keypoint sequences of [`points3d`] and OpenSim/Pose2Sim TRC marker files;
//! cameras of different frame rates on one [`timeline`].

pub mod calibration;
pub mod mediapipe;
pub mod openpose;
pub mod points3d;
pub mod timeline;
pub mod trc;

pub use calibration::write_atomic;
