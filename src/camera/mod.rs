//! Camera models: intrinsics, lens distortion, poses and projection.
//!
//! Convention throughout the crate: a world point `X` maps to camera coordinates
//! `x_cam = R X + t` (world-to-camera, as in OpenCV, Pose2Sim and Anipose), then to normalized
//! coordinates `x_n = (x_cam.x / x_cam.z, x_cam.y / x_cam.z)`, then through the distortion model
//! and finally the intrinsics `K` to pixels.

pub mod distortion;
pub mod intrinsics;
pub mod pinhole;
pub mod pose;
pub mod rig;
pub mod so3;

pub use distortion::{Distortion, DistortionModel};
pub use intrinsics::Intrinsics;
pub use pinhole::{Camera, ProjectionJacobians};
pub use pose::Pose;
pub use rig::Rig;
