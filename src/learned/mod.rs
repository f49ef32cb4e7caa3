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

/// Holds libtorch's global random generator for one seeded draw. The generator is shared by
/// every thread of the process, so a `tch::manual_seed` followed by draws from it (a model's
/// default initialization, `randn`) is reproducible only while no other thread draws in
/// between: every such sequence in the crate and its tests holds this lock.
///
/// # Example
///
/// ```
/// use tch::{Device, Kind, Tensor};
///
/// let draw = || {
///     let _lock = gcpose::learned::torch_rng_lock();
///     tch::manual_seed(7);
///     Tensor::randn([4], (Kind::Double, Device::Cpu))
/// };
/// // Another thread's draws cannot come between the seed and the draw: the same numbers.
/// let other = std::thread::spawn(move || draw());
/// let (a, b) = (draw(), other.join().expect("no panic"));
/// assert_eq!((&a - &b).abs().max().double_value(&[]), 0.0);
/// ```
#[cfg(feature = "learned")]
pub fn torch_rng_lock() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}
