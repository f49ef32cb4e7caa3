//! `L_jerk` (paper eq. 34): the mean squared third difference of the rectified normalized
//! poses, `1/(T-3) Σ_{t=4..T} ||ŷ_t - 3ŷ_{t-1} + 3ŷ_{t-2} - ŷ_{t-3}||²`, averaged over the
//! batch.
//!
//! # Example
//!
//! ```
//! use gcpose::learned::loss_jerk::{jerk, jerk_f64};
//! use tch::Tensor;
//!
//! // A quadratic trajectory has no jerk; a cubic one `t³` a third difference of 6.
//! let quad: Vec<Vec<f64>> = (0..6).map(|t| vec![(t * t) as f64]).collect();
//! let cubic: Vec<Vec<f64>> = (0..6).map(|t| vec![(t * t * t) as f64]).collect();
//! assert!(jerk_f64(&quad).abs() < 1e-12 && (jerk_f64(&cubic) - 36.0).abs() < 1e-9);
//! let t = Tensor::from_slice(&cubic.concat()).view([1, 6, 1]); // [B, T, D]
//! assert!((jerk(&t).double_value(&[]) - 36.0).abs() < 1e-9);
//! ```

use tch::Tensor;

/// `L_jerk` of `y` `[B, T, D]`; zero for `T < 4`.
///
/// Example: [the module's](crate::learned::loss_jerk#example).
pub fn jerk(y: &Tensor) -> Tensor {
    let t = y.size()[1];
    if t < 4 {
        return y.sum(y.kind()) * 0.0;
    }
    let n = t - 3;
    // [B, T-3, D]
    let d =
        y.narrow(1, 3, n) - y.narrow(1, 2, n) * 3.0 + y.narrow(1, 1, n) * 3.0 - y.narrow(1, 0, n);
    d.square()
        .sum_dim_intlist(-1, false, y.kind())
        .mean(y.kind())
}

/// The f64 version of [`jerk`] for one sequence `y[t][k]`.
///
/// Example: [the module's](crate::learned::loss_jerk#example).
pub fn jerk_f64(y: &[Vec<f64>]) -> f64 {
    if y.len() < 4 {
        return 0.0;
    }
    let s: f64 = y
        .windows(4)
        .map(|w| {
            (0..w[0].len())
                .map(|k| (w[3][k] - 3.0 * w[2][k] + 3.0 * w[1][k] - w[0][k]).powi(2))
                .sum::<f64>()
        })
        .sum();
    s / (y.len() - 3) as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learned::testing::{random_sequences, to_tensor};

    #[test]
    fn matches_the_f64_loss() {
        let seqs = random_sequences(42, 4, 9, 6);
        let got = jerk(&to_tensor(&seqs)).double_value(&[]);
        let want = seqs.iter().map(|s| jerk_f64(s)).sum::<f64>() / 4.0;
        assert!((got - want).abs() < 1e-12 * want.max(1.0), "{got} {want}");
        // A quadratic has no jerk, a cubic t³ has a constant third difference of 6.
        let quad: Vec<Vec<f64>> = (0..8).map(|t| vec![(t * t) as f64]).collect();
        assert!(jerk_f64(&quad).abs() < 1e-20);
        let cubic: Vec<Vec<f64>> = (0..8).map(|t| vec![(t * t * t) as f64]).collect();
        assert!((jerk_f64(&cubic) - 36.0).abs() < 1e-12);
        assert!((jerk(&to_tensor(&[cubic])).double_value(&[]) - 36.0).abs() < 1e-12);
    }
}
