//! Synthetic data: detector-like noise on ideal keypoints.

pub mod noise;
