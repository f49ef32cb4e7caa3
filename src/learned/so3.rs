//! The SO(3) exponential in tensors, batched and differentiable: the rigid head of the TER
//! (paper eq. 31, `R_t = exp([ω_t]x)`), mirroring [`crate::camera::so3::exp`].
//!
//! # Example
//!
//! ```
//! use gcpose::learned::so3::{exp, hat};
//! use gcpose::nalgebra::Vector3;
//! use tch::Tensor;
//!
//! let w = [0.3, -0.2, 0.5];
//! let r = exp(&Tensor::from_slice(&w).view([1, 3])); // [1, 3, 3]
//! let want = gcpose::camera::so3::exp(&Vector3::from(w));
//! for i in 0..3 {
//!     for j in 0..3 {
//!         assert!((r.double_value(&[0, i as i64, j as i64]) - want[(i, j)]).abs() < 1e-12);
//!     }
//! }
//! // `[ω]x v = ω × v`.
//! let k = hat(&Tensor::from_slice(&w).view([3]));
//! let v = Tensor::from_slice(&[1.0, 2.0, 3.0]);
//! let cross = Vector3::from(w).cross(&Vector3::new(1.0, 2.0, 3.0));
//! let kv = k.matmul(&v);
//! assert!((0..3).all(|i| (kv.double_value(&[i as i64]) - cross[i]).abs() < 1e-12));
//! ```

use tch::Tensor;

/// `[ω]x` for every rotation vector of `w` `[.., 3]`: `[.., 3, 3]`.
///
/// Example: [the module's](crate::learned::so3#example).
pub fn hat(w: &Tensor) -> Tensor {
    let (x, y, z) = (w.select(-1, 0), w.select(-1, 1), w.select(-1, 2));
    let o = x.zeros_like();
    // Rows of [w]x, each [.., 3], stacked to [.., 3, 3].
    Tensor::stack(
        &[
            Tensor::stack(&[&o, &(-&z), &y], -1),
            Tensor::stack(&[&z, &o, &(-&x)], -1),
            Tensor::stack(&[&(-&y), &x, &o], -1),
        ],
        -2,
    )
}

/// Rodrigues' formula `I + a(θ) [ω]x + b(θ) [ω]x²`, `a = sin θ / θ`, `b = (1 - cos θ) / θ²`,
/// for every rotation vector of `w` `[.., 3]`: `[.., 3, 3]`. Below `θ² = 1e-8` the Taylor
/// series `a = 1 - θ²/6`, `b = 1/2 - θ²/24` is used, and the square root is never taken at
/// zero, so the gradient stays finite at `ω = 0` (where it is the identity map to `[ω]x`).
///
/// Example: [the module's](crate::learned::so3#example).
pub fn exp(w: &Tensor) -> Tensor {
    let theta2 = w.square().sum_dim_intlist(-1, true, w.kind()); // [.., 1]
    let small = theta2.lt(1e-8);
    let safe2 = theta2.where_self(&small.logical_not(), &theta2.ones_like());
    // θ where it is not small, 1 where it is (that branch is not used).
    let theta = safe2.sqrt();
    let big = small.logical_not();
    let a = (theta.sin() / &theta).where_self(&big, &(-(&theta2 / 6.0) + 1.0));
    let b = ((-theta.cos() + 1.0) / &safe2).where_self(&big, &(-(&theta2 / 24.0) + 0.5));
    let k = hat(w); // [.., 3, 3]
    let eye = Tensor::eye(3, (w.kind(), w.device()));
    eye + &k * a.unsqueeze(-1) + k.matmul(&k) * b.unsqueeze(-1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::so3;
    use nalgebra::Vector3;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use tch::Kind;

    fn tensor3(v: &Vector3<f64>) -> Tensor {
        Tensor::from_slice(&[v.x, v.y, v.z])
    }

    #[test]
    fn matches_the_f64_exponential_including_tiny_angles() {
        let mut rng = ChaCha8Rng::seed_from_u64(31);
        let mut ws: Vec<Vector3<f64>> = (0..50)
            .map(|_| {
                Vector3::new(
                    rng.random_range(-2.0..2.0),
                    rng.random_range(-2.0..2.0),
                    rng.random_range(-2.0..2.0),
                )
            })
            .collect();
        ws.push(Vector3::zeros());
        ws.push(Vector3::new(3e-5, -1e-5, 2e-5));
        ws.push(Vector3::new(0.0, 0.0, 3.1));
        let flat: Vec<f64> = ws.iter().flat_map(|w| [w.x, w.y, w.z]).collect();
        let t = Tensor::from_slice(&flat).view([-1, 3]); // [N, 3]
        let r = exp(&t); // [N, 3, 3]
        let got = Vec::<f64>::try_from(r.flatten(0, -1)).unwrap();
        for (n, w) in ws.iter().enumerate() {
            let want = so3::exp(w);
            for i in 0..3 {
                for j in 0..3 {
                    let g = got[9 * n + 3 * i + j];
                    assert!((g - want[(i, j)]).abs() < 1e-12, "{w:?} ({i},{j}): {g}");
                }
            }
        }
        // A batch of any leading shape.
        assert_eq!(
            exp(&t.view([-1, 1, 3])).size(),
            vec![ws.len() as i64, 1, 3, 3]
        );
    }

    /// The gradient of `<C, exp(ω)>` for a fixed `C`, by autograd against central differences
    /// of the f64 exponential, at generic vectors, in the Taylor branch and at zero.
    #[test]
    fn autograd_matches_finite_differences() {
        let mut rng = ChaCha8Rng::seed_from_u64(32);
        let c: Vec<f64> = (0..9).map(|_| rng.random_range(-1.0..1.0)).collect();
        let f = |w: &Vector3<f64>| {
            let r = so3::exp(w);
            (0..9).map(|k| c[k] * r[(k / 3, k % 3)]).sum::<f64>()
        };
        let points = [
            Vector3::new(0.3, -0.7, 1.1),
            Vector3::new(-1.5, 0.2, 0.4),
            Vector3::new(2e-5, 1e-5, -3e-5),
            Vector3::zeros(),
        ];
        for w in points {
            let t = tensor3(&w).set_requires_grad(true);
            let ct = Tensor::from_slice(&c).view([3, 3]);
            let loss = (exp(&t) * ct).sum(Kind::Double);
            loss.backward();
            let g = Vec::<f64>::try_from(t.grad()).unwrap();
            let h = 1e-6;
            for k in 0..3 {
                let mut p = w;
                let mut m = w;
                p[k] += h;
                m[k] -= h;
                let fd = (f(&p) - f(&m)) / (2.0 * h);
                assert!(g[k].is_finite(), "{w:?}: gradient {g:?}");
                assert!(
                    (g[k] - fd).abs() < 1e-7,
                    "{w:?} d{k}: autograd {} fd {fd}",
                    g[k]
                );
            }
        }
    }
}
