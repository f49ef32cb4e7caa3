//! Exterior algebra of `R^4`: bivectors (Plücker coordinates), the pairing that gives 4x4
//! determinants, and the gradients of a 4x4 determinant with respect to its rows.
//!
//! Every multi-view tensor of the paper is built from 4x4 minors of stacked camera rows:
//! `F` (eq. 7), `T` (eq. 17) and `Q` (eq. 21). Writing a 4x4 determinant as the pairing of two
//! bivectors, `det[a; b; c; d] = <a ∧ b, c ∧ d>`, gives its value and all four row gradients
//! (the cofactor rows) with a handful of multiplications, which is what the GB residuals and
//! their Jacobians need per joint.
//!
//! # Example
//!
//! ```
//! use gcpose::gc::exterior::{Bivector, chain, contract, det4_gradients, levi_civita, pairing, pairing_matrix, wedge};
//! use gcpose::nalgebra::{Matrix3x4, Matrix4, Vector4};
//!
//! let a = Vector4::new(1.0, 2.0, 0.5, -1.0);
//! let b = Vector4::new(0.0, 1.0, 3.0, 2.0);
//! let c = Vector4::new(2.0, -1.0, 1.0, 0.0);
//! let d = Vector4::new(1.0, 1.0, -2.0, 4.0);
//! let det = Matrix4::from_rows(&[a.transpose(), b.transpose(), c.transpose(), d.transpose()]).determinant();
//! let (ab, cd): (Bivector, Bivector) = (wedge(&a, &b), wedge(&c, &d));
//! // `<a ∧ b, c ∧ d> = det[a; b; c; d]`, and `u^T S(x) v = <x, u ∧ v>`.
//! assert!((pairing(&ab, &cd) - det).abs() < 1e-12);
//! assert!(((a.transpose() * pairing_matrix(&cd) * b)[0] - det).abs() < 1e-12);
//! assert!((contract(&cd, &b) - pairing_matrix(&cd) * b).norm() < 1e-12);
//! // The determinant is linear in each row: the gradient row dotted with the row is the value.
//! let (value, grads) = det4_gradients([&a, &b, &c, &d]);
//! assert!((value - det).abs() < 1e-12 && (grads[0].dot(&a) - det).abs() < 1e-12);
//! assert_eq!((levi_civita(0, 1, 2), levi_civita(1, 0, 2), levi_civita(0, 0, 2)), (1.0, -1.0, 0.0));
//! // The chain rule from d/dP to d/dθ is a Frobenius inner product.
//! let g = Matrix3x4::from_fn(|r, c| (r + 2 * c) as f64);
//! let dp = [Matrix3x4::from_fn(|r, c| if (r, c) == (1, 2) { 1.0 } else { 0.0 })];
//! assert_eq!(chain(&g, &dp)[0], g[(1, 2)]);
//! ```

use nalgebra::{Matrix4, Vector4, Vector6};

/// A bivector of `R^4` in the basis `e01, e02, e03, e12, e13, e23` (for `a ∧ b`: the 2x2 minors
/// `a_k b_l - a_l b_k`, `k < l`, i.e. the Plücker coordinates of the line joining `a` and `b`).
///
/// Example: [the module's](crate::gc::exterior#example).
pub type Bivector = Vector6<f64>;

/// `a ∧ b`.
///
/// Example: [the module's](crate::gc::exterior#example).
#[inline]
pub fn wedge(a: &Vector4<f64>, b: &Vector4<f64>) -> Bivector {
    Bivector::new(
        a[0] * b[1] - a[1] * b[0],
        a[0] * b[2] - a[2] * b[0],
        a[0] * b[3] - a[3] * b[0],
        a[1] * b[2] - a[2] * b[1],
        a[1] * b[3] - a[3] * b[1],
        a[2] * b[3] - a[3] * b[2],
    )
}

/// The symmetric pairing with `<a ∧ b, c ∧ d> = det[a; b; c; d]` (Laplace expansion of the
/// determinant along its first two rows).
///
/// Example: [the module's](crate::gc::exterior#example).
#[inline]
pub fn pairing(x: &Bivector, y: &Bivector) -> f64 {
    x[0] * y[5] - x[1] * y[4] + x[2] * y[3] + x[3] * y[2] - x[4] * y[1] + x[5] * y[0]
}

/// The antisymmetric 4x4 matrix `S(x)` with `u^T S(x) v = <x, u ∧ v>` for all `u, v`.
/// For `x = c ∧ d`, the gradient of `det[u; v; c; d]` with respect to `u` is `S(x) v` and with
/// respect to `v` is `-S(x) u`.
///
/// Example: [the module's](crate::gc::exterior#example).
#[inline]
pub fn pairing_matrix(x: &Bivector) -> Matrix4<f64> {
    // Hodge dual: x*_{01} = x23, x*_{02} = -x13, x*_{03} = x12, x*_{12} = x03, ...
    let (h01, h02, h03, h12, h13, h23) = (x[5], -x[4], x[3], x[2], -x[1], x[0]);
    Matrix4::new(
        0.0, h01, h02, h03, //
        -h01, 0.0, h12, h13, //
        -h02, -h12, 0.0, h23, //
        -h03, -h13, -h23, 0.0,
    )
}

/// `S(x) v` (see [`pairing_matrix`]) without forming the matrix.
///
/// Example: [the module's](crate::gc::exterior#example).
#[inline]
pub fn contract(x: &Bivector, v: &Vector4<f64>) -> Vector4<f64> {
    let (h01, h02, h03, h12, h13, h23) = (x[5], -x[4], x[3], x[2], -x[1], x[0]);
    Vector4::new(
        h01 * v[1] + h02 * v[2] + h03 * v[3],
        -h01 * v[0] + h12 * v[2] + h13 * v[3],
        -h02 * v[0] - h12 * v[1] + h23 * v[3],
        -h03 * v[0] - h13 * v[1] - h23 * v[2],
    )
}

/// `det[r0; r1; r2; r3]` and its gradient with respect to each row (the rows of the cofactor
/// matrix).
///
/// Example: [the module's](crate::gc::exterior#example).
pub fn det4_gradients(rows: [&Vector4<f64>; 4]) -> (f64, [Vector4<f64>; 4]) {
    let top = wedge(rows[0], rows[1]);
    let bottom = wedge(rows[2], rows[3]);
    let det = pairing(&top, &bottom);
    let g0 = contract(&bottom, rows[1]);
    let g1 = -contract(&bottom, rows[0]);
    let g2 = contract(&top, rows[3]);
    let g3 = -contract(&top, rows[2]);
    (det, [g0, g1, g2, g3])
}

/// The Levi-Civita symbol `ε_{ijk}` (0-based indices): `+1` for even permutations of
/// `(0, 1, 2)`, `-1` for odd ones, `0` otherwise. `([x]x)_{ij} = ε_{ikj} x_k`.
///
/// Example: [the module's](crate::gc::exterior#example).
#[inline]
pub const fn levi_civita(i: usize, j: usize, k: usize) -> f64 {
    match (i, j, k) {
        (0, 1, 2) | (1, 2, 0) | (2, 0, 1) => 1.0,
        (0, 2, 1) | (2, 1, 0) | (1, 0, 2) => -1.0,
        _ => 0.0,
    }
}

/// `Σ_e g_e d_e`, the Frobenius inner product of a gradient with respect to the entries of a
/// camera matrix and one derivative `dP/dθ`: the chain rule from `d/dP` to `d/dθ`.
///
/// Example: [the module's](crate::gc::exterior#example).
#[inline]
pub fn chain<const NP: usize>(
    g: &nalgebra::Matrix3x4<f64>,
    dp: &[nalgebra::Matrix3x4<f64>; NP],
) -> nalgebra::SMatrix<f64, 1, NP> {
    nalgebra::SMatrix::from_fn(|_, p| g.dot(&dp[p]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::numdiff::assert_jacobian;
    use nalgebra::{DMatrix, DVector};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_rows(rng: &mut ChaCha8Rng) -> [Vector4<f64>; 4] {
        std::array::from_fn(|_| Vector4::from_fn(|_, _| rng.random_range(-2.0..2.0)))
    }

    #[test]
    fn pairing_is_the_determinant_and_pairing_matrix_represents_it() {
        let mut rng = ChaCha8Rng::seed_from_u64(0xe7e1);
        for _ in 0..20 {
            let r = random_rows(&mut rng);
            let m = Matrix4::from_rows(&r.map(|v| v.transpose()));
            let d = pairing(&wedge(&r[0], &r[1]), &wedge(&r[2], &r[3]));
            assert!((d - m.determinant()).abs() < 1e-12 * (1.0 + d.abs()));
            let x = wedge(&r[2], &r[3]);
            let s = pairing_matrix(&x);
            assert!((s + s.transpose()).amax() == 0.0);
            assert!((r[0].dot(&(s * r[1])) - d).abs() < 1e-12 * (1.0 + d.abs()));
            assert!((contract(&x, &r[1]) - s * r[1]).amax() < 1e-14);
        }
    }

    #[test]
    fn levi_civita_gives_the_cross_product_matrix() {
        let x = nalgebra::Vector3::new(0.3, -1.2, 2.0);
        let h = x.cross_matrix();
        for i in 0..3 {
            for j in 0..3 {
                let e: f64 = (0..3).map(|k| levi_civita(i, k, j) * x[k]).sum();
                assert_eq!(e, h[(i, j)]);
            }
        }
    }

    #[test]
    fn det4_gradients_match_central_differences() {
        let mut rng = ChaCha8Rng::seed_from_u64(0xe7e2);
        let r = random_rows(&mut rng);
        let x = DVector::from_iterator(16, r.iter().flat_map(|v| v.iter().copied()));
        let f = |x: &DVector<f64>| {
            let rows: [Vector4<f64>; 4] =
                std::array::from_fn(|i| Vector4::from_fn(|k, _| x[4 * i + k]));
            DVector::from_element(
                1,
                det4_gradients([&rows[0], &rows[1], &rows[2], &rows[3]]).0,
            )
        };
        let (_, g) = det4_gradients([&r[0], &r[1], &r[2], &r[3]]);
        let a = DMatrix::from_iterator(1, 16, g.iter().flat_map(|v| v.iter().copied()));
        assert_jacobian(f, &x, &a, 1e-8);
    }
}
