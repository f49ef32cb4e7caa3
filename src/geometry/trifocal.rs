//! The trifocal tensor of three cameras from 4x4 minors (paper eq. 17; Hartley & Zisserman
//! eq. 17.12) and the point-point-point incidence relation (H&Z Table 15.1, paper eqs. 18-20).
//!
//! Convention: `T[i][(q, r)] = T_i^{qr}`, indices 0-based, the first camera carries the
//! covariant index `i`. With `P1 = [I | 0]` this is H&Z's `T_i = a_i b_4^T - a_4 b_i^T`.
//!
//! # Example
//!
//! ```
//! use gcpose::camera::{Camera, Intrinsics, Pose};
//! use gcpose::geometry::trifocal::{Trifocal, from_projections, jacobian, norm_squared, point_point_point, to_vector};
//! use gcpose::nalgebra::{Vector3, Vector4};
//!
//! let view = |eye: Vector3<f64>| {
//!     let pose = Pose::look_at(&eye, &Vector3::new(0.0, 0.0, 1.0), &Vector3::z()).expect("a valid view");
//!     Camera::new("cam", Intrinsics::new(1.0, 0.0, 0.0), pose, [2.0, 2.0]).projection_matrix()
//! };
//! let p = [view(Vector3::new(0.0, -4.0, 1.5)), view(Vector3::new(3.0, -3.0, 2.5)), view(Vector3::new(-3.0, -2.0, 1.0))];
//! let t: Trifocal = from_projections(&p[0], &p[1], &p[2]);
//! assert!((norm_squared(&t) - to_vector(&t).norm_squared()).abs() < 1e-12);
//! // The images of one point satisfy the point-point-point incidence; a wrong third point does not.
//! let x = Vector4::new(0.3, -0.2, 1.1, 1.0);
//! let [a, b, c] = [p[0] * x, p[1] * x, p[2] * x];
//! assert!(point_point_point(&t, &a, &b, &c).norm() < 1e-12);
//! assert!(point_point_point(&t, &a, &b, &(c + Vector3::new(0.0, 0.05, 0.0))).norm() > 1e-4);
//! // The Jacobian's column for entry (0, 0) of the first camera against a central difference.
//! let h = 1e-4; // the tensors are linear in each entry: no truncation error
//! let (mut up, mut down) = (p[0], p[0]);
//! up[(0, 0)] += h;
//! down[(0, 0)] -= h;
//! let fd = (to_vector(&from_projections(&up, &p[1], &p[2])) - to_vector(&from_projections(&down, &p[1], &p[2]))) / (2.0 * h);
//! assert!((jacobian(&p[0], &p[1], &p[2]).column(0) - fd).norm() < 1e-8);
//! ```

use crate::gc::exterior::{det4_gradients, wedge};
use crate::gc::view::entry_index;
use nalgebra::{Matrix3, Matrix3x4, SMatrix, Vector3, Vector4};

/// The three 3x3 slices `T_i` of a trifocal tensor, `T[i][(q, r)] = T_i^{qr}`.
///
/// Example: [the module's](crate::geometry::trifocal#example).
pub type Trifocal = [Matrix3<f64>; 3];

/// The rows of `P1` other than `i`, in increasing order, and the cofactor sign `(-1)^i`
/// (0-based; the paper's `(-1)^{α+1}` with 1-based `α`).
pub(crate) fn other_rows(i: usize) -> ([usize; 2], f64) {
    match i {
        0 => ([1, 2], 1.0),
        1 => ([0, 2], -1.0),
        _ => ([0, 1], 1.0),
    }
}

fn row(p: &Matrix3x4<f64>, i: usize) -> Vector4<f64> {
    p.row(i).transpose()
}

/// `T_α^{βγ} = (-1)^{α+1} det[P1 without row α; p2_β^T; p3_γ^T]` (paper eq. 17, H&Z
/// eq. 17.12), satisfying `[x2]x (Σ_i x1^i T_i) [x3]x = 0` for the images `x1, x2, x3` of one
/// point (see [`point_point_point`]). Under a world projective transform `P_k -> P_k H^-1`
/// every entry is multiplied by `1 / det H`; under `P_k -> λ_k P_k` by `λ1² λ2 λ3`.
///
/// Example: [the module's](crate::geometry::trifocal#example).
pub fn from_projections(p1: &Matrix3x4<f64>, p2: &Matrix3x4<f64>, p3: &Matrix3x4<f64>) -> Trifocal {
    let mut t = [Matrix3::zeros(); 3];
    for (i, ti) in t.iter_mut().enumerate() {
        let ([a, b], sign) = other_rows(i);
        let top = wedge(&row(p1, a), &row(p1, b));
        for q in 0..3 {
            let r2 = row(p2, q);
            for r in 0..3 {
                let bottom = wedge(&r2, &row(p3, r));
                ti[(q, r)] = sign * crate::gc::exterior::pairing(&top, &bottom);
            }
        }
    }
    t
}

/// The flattened tensor, index `9 i + 3 q + r`.
///
/// Example: [the module's](crate::geometry::trifocal#example).
pub fn to_vector(t: &Trifocal) -> SMatrix<f64, 27, 1> {
    SMatrix::from_fn(|k, _| t[k / 9][((k / 3) % 3, k % 3)])
}

/// `d vec(T) / d [vec(P1); vec(P2); vec(P3)]`: rows `9 i + 3 q + r` (as [`to_vector`]),
/// columns `12 k + 3 c + a` for entry `(a, c)` of camera `k` (column-major `vec(P)`, see
/// [`crate::gc::view::entry_index`]). Each entry of `T` is a 4x4 determinant, so its row of
/// the Jacobian holds the four cofactor rows.
///
/// Example: [the module's](crate::geometry::trifocal#example).
pub fn jacobian(
    p1: &Matrix3x4<f64>,
    p2: &Matrix3x4<f64>,
    p3: &Matrix3x4<f64>,
) -> SMatrix<f64, 27, 36> {
    let mut jac = SMatrix::<f64, 27, 36>::zeros();
    for i in 0..3 {
        let ([a, b], sign) = other_rows(i);
        let (ra, rb) = (row(p1, a), row(p1, b));
        for q in 0..3 {
            let r2 = row(p2, q);
            for r in 0..3 {
                let r3 = row(p3, r);
                let (_, g) = det4_gradients([&ra, &rb, &r2, &r3]);
                let k = 9 * i + 3 * q + r;
                for c in 0..4 {
                    jac[(k, entry_index(0, a, c))] += sign * g[0][c];
                    jac[(k, entry_index(0, b, c))] += sign * g[1][c];
                    jac[(k, entry_index(1, q, c))] += sign * g[2][c];
                    jac[(k, entry_index(2, r, c))] += sign * g[3][c];
                }
            }
        }
    }
    jac
}

/// The point-point-point incidence relation `[x2]x (Σ_i x1^i T_i) [x3]x`, a 3x3 matrix that
/// vanishes when `x1, x2, x3` are the images of one point (H&Z Table 15.1; the rows of the
/// paper's `M3` evaluated at the Segre vector, eq. 20). Four of its nine entries are
/// independent as linear equations on `T`.
///
/// Example: [the module's](crate::geometry::trifocal#example).
pub fn point_point_point(
    t: &Trifocal,
    x1: &Vector3<f64>,
    x2: &Vector3<f64>,
    x3: &Vector3<f64>,
) -> Matrix3<f64> {
    let s = t[0] * x1[0] + t[1] * x1[1] + t[2] * x1[2];
    x2.cross_matrix() * s * x3.cross_matrix()
}

/// The squared Frobenius norm `||T||²` (the sum of the squares of the 27 entries).
///
/// Example: [the module's](crate::geometry::trifocal#example).
pub fn norm_squared(t: &Trifocal) -> f64 {
    t.iter().map(|m| m.norm_squared()).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::numdiff::assert_jacobian;
    use nalgebra::{DMatrix, DVector, Matrix4};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_camera(rng: &mut ChaCha8Rng) -> Matrix3x4<f64> {
        Matrix3x4::from_fn(|_, _| rng.random_range(-1.0..1.0))
    }

    #[test]
    fn matches_the_determinant_definition_and_the_canonical_form() {
        let mut rng = ChaCha8Rng::seed_from_u64(0x7f1);
        let p: [Matrix3x4<f64>; 3] = std::array::from_fn(|_| random_camera(&mut rng));
        let t = from_projections(&p[0], &p[1], &p[2]);
        // Eq. 17 with nalgebra's determinant.
        for (i, ti) in t.iter().enumerate() {
            let ([a, b], sign) = other_rows(i);
            for q in 0..3 {
                for r in 0..3 {
                    let m =
                        Matrix4::from_rows(&[p[0].row(a), p[0].row(b), p[1].row(q), p[2].row(r)]);
                    assert!((ti[(q, r)] - sign * m.determinant()).abs() < 1e-12);
                }
            }
        }
        // Canonical cameras: T_i = a_i b_4^T - a_4 b_i^T (H&Z eq. 15.1).
        let mut p1 = Matrix3x4::zeros();
        p1.fixed_view_mut::<3, 3>(0, 0).fill_with_identity();
        let t = from_projections(&p1, &p[1], &p[2]);
        for (i, ti) in t.iter().enumerate() {
            let expect = p[1].column(i) * p[2].column(3).transpose()
                - p[1].column(3) * p[2].column(i).transpose();
            assert!((ti - expect).amax() < 1e-12, "slice {i}");
        }
    }

    #[test]
    fn incidence_vanishes_on_projections_only() {
        let mut rng = ChaCha8Rng::seed_from_u64(0x7f2);
        let p: [Matrix3x4<f64>; 3] = std::array::from_fn(|_| random_camera(&mut rng));
        let t = from_projections(&p[0], &p[1], &p[2]);
        let scale = norm_squared(&t).sqrt();
        for _ in 0..20 {
            let x = Vector4::from_fn(|_, _| rng.random_range(-1.0..1.0));
            let xs = p.map(|pk| (pk * x).normalize());
            let r = point_point_point(&t, &xs[0], &xs[1], &xs[2]);
            assert!(r.amax() < 1e-12 * scale);
            let off = (xs[2] + Vector3::new(0.0, 0.05, 0.0)).normalize();
            assert!(point_point_point(&t, &xs[0], &xs[1], &off).amax() > 1e-4 * scale);
        }
    }

    #[test]
    fn world_projective_transform_scales_by_inverse_determinant() {
        let mut rng = ChaCha8Rng::seed_from_u64(0x7f3);
        let p: [Matrix3x4<f64>; 3] = std::array::from_fn(|_| random_camera(&mut rng));
        let h = Matrix4::from_fn(|_, _| rng.random_range(-1.0..1.0));
        let hinv = h.try_inverse().expect("random H is invertible");
        let t = from_projections(&p[0], &p[1], &p[2]);
        let th = from_projections(&(p[0] * hinv), &(p[1] * hinv), &(p[2] * hinv));
        let d = h.determinant();
        for i in 0..3 {
            assert!((th[i] * d - t[i]).amax() < 1e-10 * t[i].amax());
        }
        // A similarity X -> s R X + c is the special case H = [s R, c; 0, 1].
        let r = crate::camera::so3::exp(&Vector3::new(0.3, -0.7, 1.1));
        let mut sim = Matrix4::identity();
        sim.fixed_view_mut::<3, 3>(0, 0).copy_from(&(r * 2.5));
        sim.fixed_view_mut::<3, 1>(0, 3)
            .copy_from(&Vector3::new(1.0, -2.0, 0.5));
        let sinv = sim.try_inverse().expect("similarity");
        let ts = from_projections(&(p[0] * sinv), &(p[1] * sinv), &(p[2] * sinv));
        for i in 0..3 {
            assert!((ts[i] * 2.5f64.powi(3) - t[i]).amax() < 1e-10 * t[i].amax());
        }
    }

    #[test]
    fn jacobian_matches_central_differences() {
        let mut rng = ChaCha8Rng::seed_from_u64(0x7f4);
        let p: [Matrix3x4<f64>; 3] = std::array::from_fn(|_| random_camera(&mut rng));
        let x = DVector::from_iterator(36, p.iter().flat_map(|m| m.iter().copied()));
        let f = |x: &DVector<f64>| {
            let q: [Matrix3x4<f64>; 3] = std::array::from_fn(|k| {
                Matrix3x4::from_column_slice(&x.as_slice()[12 * k..12 * k + 12])
            });
            DVector::from_column_slice(to_vector(&from_projections(&q[0], &q[1], &q[2])).as_slice())
        };
        let j = jacobian(&p[0], &p[1], &p[2]);
        assert_jacobian(
            f,
            &x,
            &DMatrix::from_column_slice(27, 36, j.as_slice()),
            1e-8,
        );
    }
}
