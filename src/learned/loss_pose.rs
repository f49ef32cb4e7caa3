//! `L_POSE` (paper eq. 13): the L1 distance between the rectified joints and the true ones,
//! `1/J Σ_j ||M̂_j - M*_j||_1`, averaged over frames and the batch.
//!
//! # Example
//!
//! ```
//! use gcpose::learned::loss_pose::{pose_l1, pose_l1_f64};
//! use tch::Tensor;
//!
//! let a = [[0.1, 0.2, 0.3], [1.0, -1.0, 0.5]];
//! let b = [[0.0, 0.2, 0.5], [1.0, -0.5, 0.5]];
//! assert!((pose_l1_f64(&a, &b) - (0.1 + 0.2 + 0.5) / 2.0).abs() < 1e-12);
//! let t = |x: &[[f64; 3]]| Tensor::from_slice(x.as_flattened()).view([1, 1, 2, 3]); // [B, T, J, 3]
//! assert!((pose_l1(&t(&a), &t(&b)).double_value(&[]) - pose_l1_f64(&a, &b)).abs() < 1e-12);
//! ```

use tch::Tensor;

/// `L_POSE` of `pred` and `truth`, both `[B, T, J, 3]` (metres).
///
/// Example: [the module's](crate::learned::loss_pose#example).
pub fn pose_l1(pred: &Tensor, truth: &Tensor) -> Tensor {
    // Σ over the 3 coordinates of |·|, mean over B, T and J.
    (pred - truth)
        .abs()
        .sum_dim_intlist(-1, false, pred.kind())
        .mean(pred.kind())
}

/// The f64 version of [`pose_l1`] for one frame: `1/J Σ_j Σ_k |a_jk - b_jk|`.
///
/// Example: [the module's](crate::learned::loss_pose#example).
pub fn pose_l1_f64(pred: &[[f64; 3]], truth: &[[f64; 3]]) -> f64 {
    let s: f64 = pred
        .iter()
        .zip(truth)
        .map(|(a, b)| (0..3).map(|k| (a[k] - b[k]).abs()).sum::<f64>())
        .sum();
    s / pred.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learned::testing::random_sequences;

    #[test]
    fn matches_the_f64_loss() {
        // [B = 2, T = 3, J = 4, 3]
        let a = random_sequences(43, 2, 3, 12);
        let b = random_sequences(44, 2, 3, 12);
        let frames = |s: &[Vec<Vec<f64>>]| -> Vec<Vec<[f64; 3]>> {
            s.iter()
                .flat_map(|q| {
                    q.iter()
                        .map(|f| f.chunks(3).map(|c| [c[0], c[1], c[2]]).collect())
                        .collect::<Vec<_>>()
                })
                .collect()
        };
        let (fa, fb) = (frames(&a), frames(&b));
        let want = fa
            .iter()
            .zip(&fb)
            .map(|(x, y)| pose_l1_f64(x, y))
            .sum::<f64>()
            / fa.len() as f64;
        let t = |s: &[Vec<Vec<f64>>]| {
            let flat: Vec<f64> = s.iter().flatten().flatten().copied().collect();
            Tensor::from_slice(&flat).view([2, 3, 4, 3])
        };
        let got = pose_l1(&t(&a), &t(&b)).double_value(&[]);
        assert!((got - want).abs() < 1e-12, "{got} {want}");
        assert_eq!(pose_l1_f64(&fa[0], &fa[0]), 0.0);
    }
}
