//! The plug-in point for camera-only residual families: residual blocks that depend on the
//! parameters of a set of `k` cameras and on nothing else (no 3D point). They add straight to
//! the reduced camera system of the Schur complement, next to the reduced reprojection terms.
//!
//! Implemented here: the Sampson error ([`crate::solve::sampson::SampsonFamily`]). The
//! Gröbner-basis families GB-2, GB-3, GB-4 (paper eqs. 16-24) plug in the same way: implement
//! [`CameraResidualFamily`] with one [`CameraBlock`] per (camera subset, joint, frame),
//! residuals `R_k(j)` and Jacobians `d R / d [δr (3), t (3), fx, fy, cx, cy, skew]` of each
//! camera of the subset, then pass it to [`crate::solve::Problem::add_camera_family`].

use crate::camera::Rig;
use nalgebra::{DMatrix, DVector};

/// One evaluated residual block of a camera-only family.
#[derive(Clone, Debug)]
pub struct CameraBlock {
    /// The cameras the block depends on (indices into the rig), in the order of `jacobians`.
    pub cameras: Vec<usize>,
    /// The residual vector `r` (its units set the scale of the family's robust loss).
    pub residuals: DVector<f64>,
    /// `d r / d θ_c` for each camera of `cameras`: `residuals.len()` rows, 11 columns in the
    /// order of [`crate::camera::Camera::projection_matrix_jacobian`],
    /// `[δr (3), t (3), fx, fy, cx, cy, skew]`, rotation by left perturbation. Empty when the
    /// family was asked for residuals only.
    pub jacobians: Vec<DMatrix<f64>>,
    /// Weight of this block (multiplies the family weight), e.g. from detection confidences.
    pub weight: f64,
}

/// A family of residual blocks that depend only on camera parameters. The solver calls
/// [`CameraResidualFamily::evaluate`] once per linearization or cost evaluation (not once per
/// block), applies the family's weight and robust loss per block on `s = ||r||²`
/// (see [`crate::solve::robust_scaling`]) and adds `J̃ᵀ J̃`, `J̃ᵀ r̃` to the reduced system.
///
/// Contract: the residuals are a smooth function of the cameras' parameters; the Jacobians
/// are exact (test them against [`crate::numdiff`] with the same parameter updates:
/// `pose.plus(δr, δt)` and additive intrinsics); blocks are returned in the same order and
/// number for every call on the same family (the cost must be comparable between calls). A
/// block that cannot be evaluated (degenerate cameras) is left out of the output.
pub trait CameraResidualFamily: Send + Sync {
    /// Name used in reports.
    fn name(&self) -> &str;

    /// Every residual block at the cameras of `rig`, with Jacobians when `jacobians`.
    fn evaluate(&self, rig: &Rig, jacobians: bool) -> Vec<CameraBlock>;
}
