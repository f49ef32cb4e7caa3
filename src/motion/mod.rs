//! Human motion: BVH motion-capture files and their forward kinematics.

pub mod butterworth;
pub mod bvh;
pub mod kinematics;
pub mod mapping;
pub mod resample;

pub use bvh::{Bvh, Channel, Joint};
pub use kinematics::{CMU_UNIT_METRES, Motion};
