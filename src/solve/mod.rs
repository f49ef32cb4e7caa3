//! Bundle adjustment of a camera rig and 3D joints (issue #4, `gcpose refine`).
//!
//! Parameter blocks: per-camera intrinsics as a shared base plus per-camera updates (paper
//! section 3.3, S+Δ; [`IntrinsicsOptions`]), rotations on SO(3) by left perturbation,
//! translations, one 3D joint per (frame, joint), one length per bone. Residual families,
//! each switchable, weighted and with its own robust loss: reprojection through the full
//! camera model weighted by detection confidence; camera-only families (the Sampson error
//! here, the Gröbner-basis families GB-2/3/4 through [`CameraResidualFamily`]); bone-length
//! constancy over frames.
//!
//! Solver: Levenberg-Marquardt with a Ceres-style trust region
//! ([`levenberg_marquardt`]), the Schur complement on point groups ([`schur`]), the reduced
//! camera system by dense or sparse Cholesky, robust losses through Ceres' corrector
//! ([`robust_scaling`]), analytic Jacobians everywhere. Gauge: see [`Gauge`] and
//! [`parameterization`].

mod bone_length;
pub mod camera_residual;
mod initial_points;
pub mod levenberg_marquardt;
pub mod options;
pub mod parameterization;
pub mod problem;
pub mod refine;
mod reprojection;
pub mod robust_scaling;
pub mod sampson;
mod schur;
mod schur_banded;
mod smoothness;
mod sparse;
pub mod synthetic;

pub use camera_residual::{CameraBlock, CameraResidualFamily};
pub use levenberg_marquardt::{SolveSummary, Termination, solve};
pub use options::{
    BoneLengthOptions, FamilyOptions, Freedom, Gauge, IntrinsicsOptions, LinearSolver,
    ProblemOptions, RefineOptions, ReprojectionOptions, SmoothnessOptions, SolverOptions,
};
pub use problem::{Observation, PointBlock, Problem, State};
pub use refine::{CameraStats, Detection, Detections, RefineReport, Refinement, Round, refine};
pub use sampson::{SampsonFamily, SampsonPair};
