//! Global rig estimation from pairwise relative poses: rotation averaging (a semidefinite
//! relaxation) and translation averaging (least unsquared deviations), both convex and solved
//! with Clarabel.

pub mod rotation_averaging;
pub mod translation_averaging;
