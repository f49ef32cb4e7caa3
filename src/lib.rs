//! # gcpose
//!
//! Recover a whole camera rig (intrinsics `K`, rotations `R`, translations `t`) and 3D human
//! poses from 2D human keypoints seen by several synchronized, uncalibrated cameras.
//!
//! The crate follows the multi-view algebra of Qin et al., *Unconstrained Multi-view Human Pose
//! Estimation with Algebraic Priors* (the "paper"): the Gröbner-basis residuals GB-2, GB-3 and
//! GB-4 (paper eqs. 16-25) are available both as scalar losses and as residual vectors with
//! analytic Jacobians, next to the classical tools of multi-view geometry.
//!
//! Module map (one concept per file, named after the math):
//! - [`camera`]: pinhole intrinsics, OpenCV distortion, poses on SO(3), projection with Jacobians.
//! - [`geometry`]: fundamental matrix (7- and 8-point), essential matrix, focal from `F`,
//!   trifocal and quadrifocal tensors.
//! - [`gc`]: the Gröbner-basis corrector residuals GB-2, GB-3, GB-4 and `L_GC`.
//! - [`triangulation`]: DLT, confidence-weighted algebraic triangulation, refinement, robust.
//! - [`robust`]: generic RANSAC with MSAC scoring and the fundamental-matrix estimator.
//! - [`io`]: Pose2Sim/Anipose calibration TOML and OpenPose JSON.
//! - [`check`]: how well a calibration explains a set of detections (`gcpose check`).
#![warn(missing_docs)]

pub mod calibrate;
pub mod camera;
pub mod check;
pub mod datasets;
pub mod error;
pub mod eval;
pub mod figure;
pub mod gc;
pub mod geometry;
pub mod global;
pub mod io;
pub mod layout;
pub mod learned;
pub mod motion;
pub mod numdiff;
pub mod rigs;
pub mod robust;
pub mod solve;
/// Synthetic data: seeded scenes and detector-like noise for tests and benchmarks.
pub mod synth;
pub mod triangulation;

pub use error::{Error, Result};
