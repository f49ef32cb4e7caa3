//! `L_equiv` (paper eq. 32): under a random rigid transform `(R_ε, t_ε)` of the input
//! sequence, the rectified output should move by the same transform,
//! `1/T Σ_t ||M̂'_t - (R_ε M̂_t + t_ε 1ᵀ)||²` (Frobenius), averaged over the batch.
//!
//! # Example
//!
//! An equivariant map (the identity) has no loss; one that ignores the transform has:
//!
//! ```
//! use gcpose::learned::loss_equiv::{RigidBatch, apply_rigid, equivariance, equivariance_f64, random_rigid};
//! use gcpose::nalgebra::{Matrix3, Vector3};
//! use tch::{Kind, Tensor};
//!
//! let g: RigidBatch = random_rigid(1, 2, 0.5, Kind::Double);
//! let m = Tensor::from_slice(&(0..2 * 3 * 4 * 3).map(|i| (i as f64 * 0.37).sin()).collect::<Vec<_>>()).view([2, 3, 4, 3]);
//! let moved = apply_rigid(&m, &g);
//! assert!(equivariance(&moved, &m, &g).double_value(&[]) < 1e-24);
//! assert!(equivariance(&m, &m, &g).double_value(&[]) > 1e-3);
//! // The f64 version: rotations and translations as nalgebra's.
//! let r = Matrix3::from_fn(|i, j| g.r.double_value(&[0, i as i64, j as i64]));
//! let t = Vector3::from_fn(|i, _| g.t.double_value(&[0, i as i64]));
//! assert!((r.determinant() - 1.0).abs() < 1e-12 && t.amax() <= 0.5);
//! let seq: Vec<Vec<Vector3<f64>>> = (0..3).map(|f| (0..4).map(|j| Vector3::new(f as f64, j as f64, 1.0)).collect()).collect();
//! let out_moved: Vec<Vec<Vector3<f64>>> = seq.iter().map(|f| f.iter().map(|x| r * x + t).collect()).collect();
//! assert!(equivariance_f64(&out_moved, &seq, &r, &t) < 1e-24 && equivariance_f64(&seq, &seq, &r, &t) > 1e-3);
//! ```

use nalgebra::{Matrix3, UnitQuaternion, Vector3, Vector4};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tch::{Kind, Tensor};

/// A batch of rigid transforms: rotations `r` `[B, 3, 3]`, translations `t` `[B, 3]`.
///
/// Example: [the module's](crate::learned::loss_equiv#example).
pub struct RigidBatch {
    /// Rotations `[B, 3, 3]`.
    pub r: Tensor,
    /// Translations `[B, 3]`, metres.
    pub t: Tensor,
}

/// `batch` transforms with rotations uniform on SO(3) (a normalized Gaussian quaternion) and
/// translations uniform in the cube of half side `max_translation_m`, from `seed`.
///
/// Example: [the module's](crate::learned::loss_equiv#example).
pub fn random_rigid(seed: u64, batch: usize, max_translation_m: f64, kind: Kind) -> RigidBatch {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut r = Vec::with_capacity(9 * batch);
    let mut t = Vec::with_capacity(3 * batch);
    for _ in 0..batch {
        let q = loop {
            let v = Vector4::new(
                crate::synth::scene::gaussian(&mut rng),
                crate::synth::scene::gaussian(&mut rng),
                crate::synth::scene::gaussian(&mut rng),
                crate::synth::scene::gaussian(&mut rng),
            );
            if v.norm() > 1e-6 {
                break UnitQuaternion::from_quaternion(nalgebra::Quaternion::from(v));
            }
        };
        let m = q.to_rotation_matrix().into_inner();
        for i in 0..3 {
            for j in 0..3 {
                r.push(m[(i, j)]);
            }
        }
        for _ in 0..3 {
            t.push(rng.random_range(-max_translation_m..=max_translation_m));
        }
    }
    let b = batch as i64;
    RigidBatch {
        r: Tensor::from_slice(&r).view([b, 3, 3]).to_kind(kind),
        t: Tensor::from_slice(&t).view([b, 3]).to_kind(kind),
    }
}

/// `R M + t 1ᵀ` for every frame of `m` `[B, T, J, 3]` (joints as rows: `M Rᵀ + t`).
///
/// Example: [the module's](crate::learned::loss_equiv#example).
pub fn apply_rigid(m: &Tensor, g: &RigidBatch) -> Tensor {
    // [B, 1, 3, 3] and [B, 1, 1, 3] broadcast over T and J.
    m.matmul(&g.r.transpose(1, 2).unsqueeze(1)) + g.t.unsqueeze(1).unsqueeze(1)
}

/// `L_equiv` from the output on the transformed input, `out_moved`, and the output on the
/// input, `out`, both `[B, T, J, 3]`.
///
/// Example: [the module's](crate::learned::loss_equiv#example).
pub fn equivariance(out_moved: &Tensor, out: &Tensor, g: &RigidBatch) -> Tensor {
    // Σ over J and the coordinates, mean over B and T.
    (out_moved - apply_rigid(out, g))
        .square()
        .sum_dim_intlist([-1, -2].as_slice(), false, out.kind())
        .mean(out.kind())
}

/// The f64 version of [`equivariance`] for one sequence `[t][j]`.
///
/// Example: [the module's](crate::learned::loss_equiv#example).
pub fn equivariance_f64(
    out_moved: &[Vec<Vector3<f64>>],
    out: &[Vec<Vector3<f64>>],
    r: &Matrix3<f64>,
    t: &Vector3<f64>,
) -> f64 {
    let s: f64 = out_moved
        .iter()
        .zip(out)
        .map(|(a, b)| {
            a.iter()
                .zip(b)
                .map(|(x, y)| (x - (r * y + t)).norm_squared())
                .sum::<f64>()
        })
        .sum();
    s / out.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learned::testing::random_sequences;

    fn frames(seq: &[Vec<f64>]) -> Vec<Vec<Vector3<f64>>> {
        seq.iter()
            .map(|f| {
                f.chunks(3)
                    .map(|c| Vector3::new(c[0], c[1], c[2]))
                    .collect()
            })
            .collect()
    }

    #[test]
    fn matches_the_f64_loss_and_vanishes_on_an_equivariant_output() {
        let (b, t, j) = (3usize, 5usize, 4usize);
        let a = random_sequences(45, b, t, 3 * j);
        let c = random_sequences(46, b, t, 3 * j);
        let g = random_rigid(7, b, 1.0, Kind::Double);
        let tensor = |s: &[Vec<Vec<f64>>]| {
            let flat: Vec<f64> = s.iter().flatten().flatten().copied().collect();
            Tensor::from_slice(&flat).view([b as i64, t as i64, j as i64, 3])
        };
        let got = equivariance(&tensor(&a), &tensor(&c), &g).double_value(&[]);
        let rs = Vec::<f64>::try_from(g.r.flatten(0, -1)).unwrap();
        let ts = Vec::<f64>::try_from(g.t.flatten(0, -1)).unwrap();
        let mut want = 0.0;
        for k in 0..b {
            let r = Matrix3::from_row_slice(&rs[9 * k..9 * k + 9]);
            assert!((r.determinant() - 1.0).abs() < 1e-12);
            assert!((r.transpose() * r - Matrix3::identity()).norm() < 1e-12);
            let tv = Vector3::new(ts[3 * k], ts[3 * k + 1], ts[3 * k + 2]);
            assert!(tv.amax() <= 1.0);
            want += equivariance_f64(&frames(&a[k]), &frames(&c[k]), &r, &tv);
        }
        want /= b as f64;
        assert!((got - want).abs() < 1e-12 * want, "{got} {want}");
        // The transformed output itself has no equivariance error.
        let moved = apply_rigid(&tensor(&c), &g);
        assert!(equivariance(&moved, &tensor(&c), &g).double_value(&[]) < 1e-24);
        // Seeded: the same seed, the same transforms.
        let g2 = random_rigid(7, b, 1.0, Kind::Double);
        assert!(g.r.equal(&g2.r) && g.t.equal(&g2.t));
    }
}
