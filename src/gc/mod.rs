//! The Gröbner-basis corrector (paper section 3.4): multi-view residuals GB-2, GB-3, GB-4 and
//! their aggregate `L_GC` (paper eq. 25).
//!
//! Every residual is built from normalized cameras `P̃ = N P` and points `m̃ = N m`
//! ([`view`]), precomputes per camera subset what does not depend on the joint (`F`, `T`, `Q`
//! and the gradients of their norms), and returns per joint residuals with analytic Jacobians
//! with respect to any parameters `θ` of the cameras, given `dP̃/dθ`.

pub mod bilinear;
pub mod corrector;
pub mod exterior;
pub mod quadrilinear;
#[cfg(test)]
pub(crate) mod testing;
pub mod trilinear;
pub mod view;
