//! Readers for public motion datasets that users may hold (nothing is downloaded): Human3.6M
//! in VideoPose3D's preprocessed `.npz` form and CMU Panoptic Studio's 3D body JSON, with the
//! `.npy`/`.npz` and pickle readers they need.

pub mod h36m;
pub mod npy;
pub mod panoptic;
pub mod pickle;

pub use h36m::{H36M_32_TO_17, H36mDetections2d, H36mMetadata, H36mPoses3d};
pub use npy::{NdArray, Npz};
pub use panoptic::{PanopticBody, PanopticFrame};
