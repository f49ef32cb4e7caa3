//! Synthetic data for tests and benchmarks: seeded random cameras around a person-sized point
//! cloud (the reference scene of issue #2), and detector-like noise on ideal keypoints.

pub mod capture;
pub mod noise;
pub mod scene;
