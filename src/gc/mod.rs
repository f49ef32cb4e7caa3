//! The Gröbner-basis corrector (paper section 3.4): multi-view residuals GB-2, GB-3, GB-4 and
//! their aggregate `L_GC` (paper eq. 25).

pub mod bilinear;
pub mod corrector;
pub mod quadrilinear;
pub mod trilinear;
