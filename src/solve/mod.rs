//! Bundle adjustment of a camera rig and 3D joints (issue #4, `gcpose refine`).
//!
//! Entry point: [`refine()`] (rig + detections in, refined rig + joints + [`RefineReport`]
//! out). Lower level: [`Problem::new`] + [`Problem::add_camera_family`] + [`solve()`].
//!
//! **Parameter blocks.** Per-camera intrinsics as a shared base plus per-camera updates
//! (paper section 3.3, S+Δ; [`IntrinsicsOptions`], [`Freedom`]); rotations on SO(3) by left
//! perturbation `R' = exp(δ) R`; translations; one 3D joint per (frame, joint); one length
//! per bone.
//!
//! **Residual families**, each switchable, weighted and with its own robust loss (scale in
//! px): reprojection through the full camera model (distortion included) weighted by the
//! detection confidence; camera-only families — the Sampson error ([`SampsonFamily`]) and
//! the Gröbner-basis families GB-2/3/4 through the plug-in trait [`CameraResidualFamily`];
//! bone-length constancy over frames ([`BoneLengthOptions`]); temporal smoothness of the
//! joints ([`SmoothnessOptions`]). With [`TimeOffsetOptions`], each camera's reprojection sees
//! the joints at its own continuous time offset ([`time_offset`]). The cost is `½ Σ w ρ(||r||²)`.
//!
//! **Robust losses** enter the normal equations through Ceres' corrector (Triggs
//! correction where `ρ'' > 0`, IRLS weighting `√ρ'` otherwise, see [`robust_scaling`]).
//!
//! **Gauge** (the 7-dimensional similarity null space): camera 0's pose is held, and the
//! scale either by the distance between the centres of camera 0 and a second camera
//! (default) or by a bone length in metres ([`Gauge`], [`parameterization`]); or every
//! camera pose is held ([`Gauge::Rig`]), for the joints alone on a settled rig.
//!
//! **Solver**: Levenberg-Marquardt with a Ceres-style trust region and Nielsen's rule
//! ([`levenberg_marquardt`]); the points are eliminated by the Schur complement
//! (`schur.rs`): 3x3 blocks per point, or 3J x 3J blocks per frame when bone residuals couple
//! the joints of a frame (the bone lengths are then reduced-system parameters next to the
//! cameras, so the point matrix stays block diagonal), or a block-tridiagonal chain of
//! two-frame groups when smoothness residuals couple frames (`schur_banded.rs`). The reduced
//! camera system is solved by dense Cholesky (nalgebra) or faer's sparse Cholesky
//! ([`LinearSolver`]). Residuals, Jacobians and the reduction run in parallel (rayon) over
//! chunks of point groups with per-chunk partial sums. Analytic Jacobians everywhere.
//!
//! **Uncertainty** ([`covariance`]): at the optimum, the marginal covariance of the camera
//! parameters `σ̂² S⁻¹` from the reduced camera system at zero damping, mapped to rotation
//! angle, centre, focal length, principal point and distortion per camera
//! ([`RefineReport::uncertainty`]).

#[cfg(feature = "argmin")]
pub mod argmin_adapter;
mod bone_length;
pub mod camera_residual;
pub mod covariance;
pub mod gc_family;
pub mod levenberg_marquardt;
pub mod observations;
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
pub mod time_offset;

pub use camera_residual::{CameraBlock, CameraResidualFamily};
pub use covariance::{CameraUncertainty, Uncertainty, uncertainty};
pub use levenberg_marquardt::{SolveSummary, Termination, solve};
pub use options::{
    BoneLengthOptions, FamilyOptions, Freedom, Gauge, GcArgument, GcOptions, IntrinsicsOptions,
    LinearSolver, ProblemOptions, RefineOptions, ReprojectionOptions, SmoothnessOptions,
    SolverOptions,
};
pub use problem::{Observation, PointBlock, Problem, State};
pub use refine::{
    CameraStats, Detection, DetectionGrid, RefineReport, Refinement, Round, refine, refine_from,
};
pub use sampson::{SampsonFamily, SampsonPair};
pub use time_offset::TimeOffsetOptions;
