//! `gcpose calibrate`: a rig and the 3D motion from 2D keypoints alone. Each stage is a library
//! function with its own report, so that a structure-from-motion pipeline can call any stage.

pub mod world_frame;
