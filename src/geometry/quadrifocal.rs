//! The quadrifocal tensor of four cameras (paper eq. 21; Hartley & Zisserman eq. 17.21) and
//! the point-point-point-point incidence relation (H&Z section 17.2.1, paper eqs. 22-24).
//!
//! Sign convention. We use H&Z's `Q^{pqrs} = det[a^p; b^q; c^r; d^s]` (rows `p, q, r, s` of the
//! four cameras, 0-based, flattened at `27 p + 9 q + 3 r + s`), for which the incidence
//! relation `x^i x'^j x''^k x'''^l ε_{ipw} ε_{jqx} ε_{kry} ε_{lsz} Q^{pqrs} = 0_{wxyz}` holds.
//! The paper's eq. 21 carries an extra factor `(-1)^{p+q+r+s}`: that is `Q` of the cameras
//! `D P_k` with `D = diag(1, -1, 1)`, whose incidence relation holds for the points `D x_k`,
//! not for `x_k` (the test `paper_sign_factor_breaks_the_incidence_relation` shows it). The
//! trifocal tensor needs its cofactor sign `(-1)^{α+1}` because a row is removed; here no row
//! is removed and no sign is needed.
//!
//! # Example
//!
//! ```
//! use gcpose::camera::{Camera, Intrinsics, Pose};
//! use gcpose::geometry::quadrifocal::{Quadrifocal, from_projections, incidence, jacobian};
//! use gcpose::nalgebra::{Vector3, Vector4};
//!
//! let view = |eye: Vector3<f64>| {
//!     let pose = Pose::look_at(&eye, &Vector3::new(0.0, 0.0, 1.0), &Vector3::z()).expect("a valid view");
//!     Camera::new("cam", Intrinsics::new(1.0, 0.0, 0.0), pose, [2.0, 2.0]).projection_matrix()
//! };
//! let p = [
//!     view(Vector3::new(0.0, -4.0, 1.5)),
//!     view(Vector3::new(3.0, -3.0, 2.5)),
//!     view(Vector3::new(-3.0, -2.0, 1.0)),
//!     view(Vector3::new(1.0, 4.0, 2.0)),
//! ];
//! let q: Quadrifocal = from_projections([&p[0], &p[1], &p[2], &p[3]]);
//! assert!(q.norm() > 1e-3);
//! // The images of one point satisfy the quadrilinear incidence; a wrong fourth point does not.
//! let x = Vector4::new(0.3, -0.2, 1.1, 1.0);
//! let m: [Vector3<f64>; 4] = std::array::from_fn(|k| p[k] * x);
//! assert!(incidence(&q, [&m[0], &m[1], &m[2], &m[3]]).norm() < 1e-12);
//! let wrong = m[3] + Vector3::new(0.05, 0.0, 0.0);
//! assert!(incidence(&q, [&m[0], &m[1], &m[2], &wrong]).norm() > 1e-5);
//! // The Jacobian's column for entry (0, 0) of the first camera against a central difference.
//! let h = 1e-4; // the tensors are linear in each entry: no truncation error
//! let (mut up, mut down) = (p[0], p[0]);
//! up[(0, 0)] += h;
//! down[(0, 0)] -= h;
//! let fd = (from_projections([&up, &p[1], &p[2], &p[3]]) - from_projections([&down, &p[1], &p[2], &p[3]])) / (2.0 * h);
//! assert!((jacobian([&p[0], &p[1], &p[2], &p[3]]).column(0) - fd).norm() < 1e-8);
//! ```

use crate::gc::exterior::{det4_gradients, pairing, wedge};
use crate::gc::view::entry_index;
use nalgebra::{Matrix3, Matrix3x4, SMatrix, SVector, Vector3, Vector4};

/// The 81 entries of a quadrifocal tensor, `Q^{pqrs}` at index `27 p + 9 q + 3 r + s`.
///
/// Example: [the module's](crate::geometry::quadrifocal#example).
pub type Quadrifocal = SVector<f64, 81>;

fn rows(p: &Matrix3x4<f64>) -> [Vector4<f64>; 3] {
    std::array::from_fn(|i| p.row(i).transpose())
}

/// `Q^{pqrs} = det[a^p; b^q; c^r; d^s]` where `a^p` is row `p` of `P1` and so on (H&Z
/// eq. 17.21). Under `P_k -> P_k H^-1` every entry is multiplied by `1 / det H`; under
/// `P_k -> λ_k P_k` by `λ1 λ2 λ3 λ4`.
///
/// Example: [the module's](crate::geometry::quadrifocal#example).
pub fn from_projections(p: [&Matrix3x4<f64>; 4]) -> Quadrifocal {
    let [a, b, c, d] = p.map(rows);
    let mut q = Quadrifocal::zeros();
    for (i, ai) in a.iter().enumerate() {
        for (j, bj) in b.iter().enumerate() {
            let top = wedge(ai, bj);
            for (k, ck) in c.iter().enumerate() {
                for (l, dl) in d.iter().enumerate() {
                    q[27 * i + 9 * j + 3 * k + l] = pairing(&top, &wedge(ck, dl));
                }
            }
        }
    }
    q
}

/// `d Q / d [vec(P1); ...; vec(P4)]`: rows as [`Quadrifocal`], columns `12 k + 3 c + a` for
/// entry `(a, c)` of camera `k` (see [`entry_index`]). Each entry of `Q` depends on one row of
/// each camera, through the cofactor rows of its 4x4 determinant.
///
/// Example: [the module's](crate::geometry::quadrifocal#example).
pub fn jacobian(p: [&Matrix3x4<f64>; 4]) -> SMatrix<f64, 81, 48> {
    let r = p.map(rows);
    let mut jac = SMatrix::<f64, 81, 48>::zeros();
    for idx in 0..81 {
        let ix = [idx / 27, (idx / 9) % 3, (idx / 3) % 3, idx % 3];
        let (_, g) = det4_gradients([&r[0][ix[0]], &r[1][ix[1]], &r[2][ix[2]], &r[3][ix[3]]]);
        for v in 0..4 {
            for c in 0..4 {
                jac[(idx, entry_index(v, ix[v], c))] = g[v][c];
            }
        }
    }
    jac
}

/// The quadrilinear incidence `Σ Q^{pqrs} [x1]x_{wp} [x2]x_{xq} [x3]x_{yr} [x4]x_{zs}` at index
/// `27 w + 9 x + 3 y + z` (H&Z eq. 17.22 with `([x]x)_{wp} = ε_{wip} x^i`); it vanishes when
/// the four points are images of one point. Sixteen of the 81 entries are independent as
/// linear equations on `Q`.
///
/// Example: [the module's](crate::geometry::quadrifocal#example).
pub fn incidence(q: &Quadrifocal, x: [&Vector3<f64>; 4]) -> SVector<f64, 81> {
    let h: [Matrix3<f64>; 4] = x.map(|v| v.cross_matrix());
    let mut out = SVector::<f64, 81>::zeros();
    for (o, out_o) in out.iter_mut().enumerate() {
        let w = [o / 27, (o / 9) % 3, (o / 3) % 3, o % 3];
        let mut sum = 0.0;
        for (idx, qv) in q.iter().enumerate() {
            let ix = [idx / 27, (idx / 9) % 3, (idx / 3) % 3, idx % 3];
            sum += qv
                * h[0][(w[0], ix[0])]
                * h[1][(w[1], ix[1])]
                * h[2][(w[2], ix[2])]
                * h[3][(w[3], ix[3])];
        }
        *out_o = sum;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::numdiff::assert_jacobian;
    use nalgebra::{DMatrix, DVector, Matrix4};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn cameras(rng: &mut ChaCha8Rng) -> [Matrix3x4<f64>; 4] {
        std::array::from_fn(|_| Matrix3x4::from_fn(|_, _| rng.random_range(-1.0..1.0)))
    }

    #[test]
    fn matches_the_determinant_definition() {
        let mut rng = ChaCha8Rng::seed_from_u64(0x9f1);
        let p = cameras(&mut rng);
        let q = from_projections([&p[0], &p[1], &p[2], &p[3]]);
        for idx in [0, 5, 40, 80, 33] {
            let ix = [idx / 27, (idx / 9) % 3, (idx / 3) % 3, idx % 3];
            let m = Matrix4::from_rows(&[
                p[0].row(ix[0]),
                p[1].row(ix[1]),
                p[2].row(ix[2]),
                p[3].row(ix[3]),
            ]);
            assert!((q[idx] - m.determinant()).abs() < 1e-12);
        }
    }

    #[test]
    fn incidence_vanishes_on_projections_only() {
        let mut rng = ChaCha8Rng::seed_from_u64(0x9f2);
        let p = cameras(&mut rng);
        let q = from_projections([&p[0], &p[1], &p[2], &p[3]]);
        for _ in 0..10 {
            let x = Vector4::from_fn(|_, _| rng.random_range(-1.0..1.0));
            let xs = p.map(|pk| (pk * x).normalize());
            assert!(incidence(&q, [&xs[0], &xs[1], &xs[2], &xs[3]]).amax() < 1e-12 * q.norm());
            let off = (xs[3] + Vector3::new(0.05, 0.0, 0.0)).normalize();
            assert!(incidence(&q, [&xs[0], &xs[1], &xs[2], &off]).amax() > 1e-4 * q.norm());
        }
    }

    #[test]
    fn paper_sign_factor_breaks_the_incidence_relation() {
        let mut rng = ChaCha8Rng::seed_from_u64(0x9f3);
        let p = cameras(&mut rng);
        let q = from_projections([&p[0], &p[1], &p[2], &p[3]]);
        let paper = Quadrifocal::from_fn(|idx, _| {
            let parity = idx / 27 + (idx / 9) % 3 + (idx / 3) % 3 + idx % 3;
            if parity % 2 == 0 { q[idx] } else { -q[idx] }
        });
        let x = Vector4::new(0.3, -0.2, 0.5, 1.0);
        let xs = p.map(|pk| pk * x);
        let xr = [&xs[0], &xs[1], &xs[2], &xs[3]];
        assert!(incidence(&q, xr).amax() < 1e-12 * q.norm());
        assert!(incidence(&paper, xr).amax() > 1e-3 * q.norm());
        // ... and it is the quadrifocal tensor of the cameras D P_k, D = diag(1, -1, 1).
        let d = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, 1.0));
        let dp = p.map(|pk| d * pk);
        let qd = from_projections([&dp[0], &dp[1], &dp[2], &dp[3]]);
        assert!((qd - paper).amax() < 1e-14);
    }

    #[test]
    fn world_projective_transform_scales_by_inverse_determinant() {
        let mut rng = ChaCha8Rng::seed_from_u64(0x9f4);
        let p = cameras(&mut rng);
        let h = Matrix4::from_fn(|_, _| rng.random_range(-1.0..1.0));
        let hinv = h.try_inverse().expect("random H is invertible");
        let q = from_projections([&p[0], &p[1], &p[2], &p[3]]);
        let ph = p.map(|pk| pk * hinv);
        let qh = from_projections([&ph[0], &ph[1], &ph[2], &ph[3]]);
        assert!((qh * h.determinant() - q).amax() < 1e-10 * q.amax());
        let r = crate::camera::so3::exp(&Vector3::new(-0.4, 0.2, 0.9));
        let mut sim = Matrix4::identity();
        sim.fixed_view_mut::<3, 3>(0, 0).copy_from(&(r * 0.5));
        sim.fixed_view_mut::<3, 1>(0, 3)
            .copy_from(&Vector3::new(-1.0, 3.0, 2.0));
        let sinv = sim.try_inverse().expect("similarity");
        let ps = p.map(|pk| pk * sinv);
        let qs = from_projections([&ps[0], &ps[1], &ps[2], &ps[3]]);
        assert!((qs * 0.125 - q).amax() < 1e-10 * q.amax());
    }

    #[test]
    fn jacobian_matches_central_differences() {
        let mut rng = ChaCha8Rng::seed_from_u64(0x9f5);
        let p = cameras(&mut rng);
        let x = DVector::from_iterator(48, p.iter().flat_map(|m| m.iter().copied()));
        let f = |x: &DVector<f64>| {
            let q: [Matrix3x4<f64>; 4] = std::array::from_fn(|k| {
                Matrix3x4::from_column_slice(&x.as_slice()[12 * k..12 * k + 12])
            });
            DVector::from_column_slice(from_projections([&q[0], &q[1], &q[2], &q[3]]).as_slice())
        };
        let j = jacobian([&p[0], &p[1], &p[2], &p[3]]);
        assert_jacobian(
            f,
            &x,
            &DMatrix::from_column_slice(81, 48, j.as_slice()),
            1e-8,
        );
    }
}
