//! `L_vel` (paper eq. 33): the mean squared first difference of the rectified normalized
//! poses, `1/(T-1) Σ_{t=2..T} ||ŷ_t - ŷ_{t-1}||²`, averaged over the batch.
//!
//! # Example
//!
//! ```
//! use gcpose::learned::loss_vel::{velocity, velocity_f64};
//! use tch::Tensor;
//!
//! // A point moving by (1, 2) per frame: a mean squared velocity of 5.
//! let y: Vec<Vec<f64>> = (0..4).map(|t| vec![t as f64, 2.0 * t as f64]).collect();
//! assert!((velocity_f64(&y) - 5.0).abs() < 1e-12);
//! let t = Tensor::from_slice(&y.concat()).view([1, 4, 2]); // [B, T, D]
//! assert!((velocity(&t).double_value(&[]) - 5.0).abs() < 1e-12);
//! assert_eq!(velocity_f64(&y[..1]), 0.0);
//! ```

use tch::Tensor;

/// `L_vel` of `y` `[B, T, D]` (the rectified normalized poses `ŷ̄_t`); zero for `T < 2`.
///
/// Example: [the module's](crate::learned::loss_vel#example).
pub fn velocity(y: &Tensor) -> Tensor {
    let t = y.size()[1];
    if t < 2 {
        return y.sum(y.kind()) * 0.0;
    }
    let d = y.narrow(1, 1, t - 1) - y.narrow(1, 0, t - 1); // [B, T-1, D]
    d.square()
        .sum_dim_intlist(-1, false, y.kind())
        .mean(y.kind())
}

/// The f64 version of [`velocity`] for one sequence `y[t][k]`.
///
/// Example: [the module's](crate::learned::loss_vel#example).
pub fn velocity_f64(y: &[Vec<f64>]) -> f64 {
    if y.len() < 2 {
        return 0.0;
    }
    let s: f64 = y
        .windows(2)
        .map(|w| {
            w[1].iter()
                .zip(&w[0])
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
        })
        .sum();
    s / (y.len() - 1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learned::testing::{random_sequences, to_tensor};

    #[test]
    fn matches_the_f64_loss() {
        let seqs = random_sequences(41, 3, 7, 5);
        let got = velocity(&to_tensor(&seqs)).double_value(&[]);
        let want = seqs.iter().map(|s| velocity_f64(s)).sum::<f64>() / 3.0;
        assert!((got - want).abs() < 1e-12 * want.max(1.0), "{got} {want}");
        // A constant sequence has no velocity; a linear one has its slope squared.
        let lin: Vec<Vec<f64>> = (0..6).map(|t| vec![0.5 * t as f64, 1.0]).collect();
        assert!((velocity_f64(&lin) - 0.25).abs() < 1e-15);
        assert!((velocity(&to_tensor(&[lin])).double_value(&[]) - 0.25).abs() < 1e-15);
    }
}
