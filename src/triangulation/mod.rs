//! Triangulation of one 3D point from several calibrated views.

pub mod algebraic;
pub mod dlt;
pub mod refine;
pub mod robust;
