//! The learned half of the paper: the Triangulation with Transformer Regressor (TTR, section
//! 3.3) and the Temporal Equivariant Rectifier (TER, section 3.5), trained with the GC loss on
//! synthetic scenes made from real motion capture.
//!
//! Learning is an optional refinement that feeds the classical solver and is measured against
//! it. The models need libtorch and live behind the cargo feature `learned` (off by default);
//! the data split in [`split`], the scene generator in [`scenes`] and the TER's triangulated
//! sequences in [`sequences`] are always compiled, so that benchmarks without the feature hold
//! out the same rigs and motions and draw the same scenes.

pub mod scenes;
pub mod sequences;
pub mod split;

#[cfg(feature = "learned")]
pub mod gc_loss;
#[cfg(feature = "learned")]
pub mod loss_equiv;
#[cfg(feature = "learned")]
pub mod loss_jerk;
#[cfg(feature = "learned")]
pub mod loss_pose;
#[cfg(feature = "learned")]
pub mod loss_vel;
#[cfg(feature = "learned")]
pub mod so3;
#[cfg(feature = "learned")]
pub mod ter;
#[cfg(feature = "learned")]
pub mod ter_train;
#[cfg(all(test, feature = "learned"))]
mod testing;
#[cfg(feature = "learned")]
pub mod train;
#[cfg(feature = "learned")]
pub mod triangulation;
#[cfg(feature = "learned")]
pub mod ttr;
