//! The Gröbner-basis corrector (paper section 3.4): multi-view residuals GB-2, GB-3, GB-4 and
//! their aggregate `L_GC` (paper eq. 25).
//!
//! Every residual is built from normalized cameras `P̃ = N P` and points `m̃ = N m`
//! ([`view`]), precomputes per camera subset what does not depend on the joint (`F`, `T`, `Q`
//! and the gradients of their norms), and returns per joint residuals with analytic Jacobians
//! with respect to any parameters `θ` of the cameras, given `dP̃/dθ`.

pub mod bilinear;
pub mod calibrated;
pub mod corrector;
pub mod exterior;
pub mod quadrilinear;
#[cfg(test)]
pub(crate) mod testing;
pub mod trilinear;
pub mod view;

/// A multi-view tensor (`F`, `T`, `Q`) whose norm is at most this fraction of the product of
/// its cameras' norms (each to the degree the tensor has in it) is taken as zero: the cameras
/// share a centre. Rounding leaves about `1e-15` for the same camera twice; a baseline of
/// `1e-6` of the scene's scale still gives about `1e-6`.
pub const DEGENERACY_TOL: f64 = 1e-12;
