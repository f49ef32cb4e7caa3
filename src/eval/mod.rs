//! Evaluation metrics: 3D pose errors (MPJPE, PA-MPJPE, N-MPJPE) and rig-against-rig errors,
//! after a similarity alignment and alignment-free; and the divergence check of a refinement
//! ([`divergence`]).

pub mod align;
pub mod divergence;
pub mod pose;
pub mod rig;

pub use align::{Similarity, umeyama};
pub use pose::{PoseErrors, mpjpe, n_mpjpe, pa_mpjpe};
pub use rig::{RigErrors, compare_rigs};
