//! Shared fixtures of the learned path's tests.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tch::Tensor;

/// `b` sequences of `t` frames of `d` numbers uniform in [-1, 1), from a seeded RNG.
pub fn random_sequences(seed: u64, b: usize, t: usize, d: usize) -> Vec<Vec<Vec<f64>>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..b)
        .map(|_| {
            (0..t)
                .map(|_| (0..d).map(|_| rng.random_range(-1.0..1.0)).collect())
                .collect()
        })
        .collect()
}

/// The sequences as one f64 tensor `[B, T, D]`.
pub fn to_tensor(seqs: &[Vec<Vec<f64>>]) -> Tensor {
    let (b, t, d) = (seqs.len(), seqs[0].len(), seqs[0][0].len());
    let flat: Vec<f64> = seqs.iter().flatten().flatten().copied().collect();
    Tensor::from_slice(&flat).view([b as i64, t as i64, d as i64])
}
