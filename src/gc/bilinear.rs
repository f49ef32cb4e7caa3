//! GB-2, the two-view Gröbner-basis residual (paper eq. 16): the bilinear (epipolar)
//! generators `m2^T F m1` of the multiview ideal and the cubic `det F`, normalized by the
//! Frobenius norm of `F` for invariance to the scale of each camera matrix.
//!
//! `F` comes from the 4x4 minors of the two (normalized) cameras, paper eq. 7, through
//! [`crate::geometry::fundamental::from_projections`] (convention `x2^T F x1 = 0`).
//! Per joint `r(j) = m̃2^T F m̃1 / ||F||_F`, once per pair `r_det = det F / ||F||_F^3`, and
//! `L_GB-2 = Σ_j r(j)² + r_det² + ε`, which is eq. 16 with `A` the stacked rows
//! `(m̃1 ⊗ m̃2)^T` of the pair's joints. `F` from two cameras has rank 2 identically, so
//! `r_det` vanishes up to rounding; it is kept, as in the paper, for completeness.
//!
//! # Example
//!
//! ```
//! use gcpose::gc::bilinear::{Gb2, det_residual_gradient, fundamental_jacobian, joint_residual_gradient};
//! use gcpose::gc::view::{NormalizedCamera, identity_derivatives};
//! use gcpose::geometry::fundamental::from_projections;
//! use gcpose::nalgebra::{SMatrix, SVector, Vector3};
//! use gcpose::rigs::{Lens, ring};
//!
//! let lens = Lens { image_size: [1000.0, 1000.0], focal_px: 1150.0 };
//! let rig = ring(3, 5.0, 1.5, &Vector3::new(0.0, 0.0, 1.0), &lens)?;
//! let n: Vec<NormalizedCamera> =
//!     rig.cameras.iter().map(NormalizedCamera::from_camera).collect::<Result<_, _>>()?;
//! let m = |k: usize, x: &Vector3<f64>| n[k].normalization.point(&rig.cameras[k].project(x));
//! let gb2 = Gb2::new(&n[0].p, &n[1].p)?;
//! let f = from_projections(&n[0].p, &n[1].p);
//! assert!((gb2.fundamental().normalize() - f.normalize()).norm() < 1e-12);
//! let x = Vector3::new(0.1, -0.2, 1.1);
//! let (m0, m1) = (m(0, &x), m(1, &x));
//! assert!(gb2.residual(&m0, &m1).abs() < 1e-12 && gb2.det_residual().abs() < 1e-12);
//! // A detection off its epipolar line: the residual is the formula's, the loss sums its square.
//! let off = m1 + Vector3::new(0.0, 0.01, 0.0);
//! let r = gb2.residual(&m0, &off);
//! assert!(r.abs() > 1e-5);
//! assert!((joint_residual_gradient(gb2.fundamental(), &m0, &off).0 - r).abs() < 1e-15);
//! let eps = 1e-9;
//! assert!((gb2.loss([(&m0, &off)], eps) - (r * r + gb2.det_residual().powi(2) + eps)).abs() < 1e-15);
//! // Jacobians with respect to the entries of P̃ (identity derivatives), against central differences.
//! let e = identity_derivatives();
//! let h = 1e-6;
//! let (mut up, mut down) = (n[0].p, n[0].p);
//! up[(1, 2)] += h;
//! down[(1, 2)] -= h;
//! let mut jac = [SMatrix::<f64, 1, 12>::zeros(); 2];
//! assert!((gb2.residual_and_jacobian(&m0, &off, [&e, &e], &mut jac) - r).abs() < 1e-15);
//! let fd = (Gb2::new(&up, &n[1].p)?.residual(&m0, &off) - Gb2::new(&down, &n[1].p)?.residual(&m0, &off)) / (2.0 * h);
//! assert!((jac[0][3 * 2 + 1] - fd).abs() < 1e-7);
//! let mut djac = [SMatrix::<f64, 1, 12>::zeros(); 2];
//! let rd = gb2.det_residual_and_jacobian([&e, &e], &mut djac);
//! assert!((rd - det_residual_gradient(gb2.fundamental()).0).abs() < 1e-15);
//! let fd_det = (Gb2::new(&up, &n[1].p)?.det_residual() - Gb2::new(&down, &n[1].p)?.det_residual()) / (2.0 * h);
//! assert!((djac[0][3 * 2 + 1] - fd_det).abs() < 1e-7);
//! let pj = gb2.point_jacobian(&m0, &off);
//! let dx = Vector3::new(h, 0.0, 0.0);
//! let fd_m = (gb2.residual(&(m0 + dx), &off) - gb2.residual(&(m0 - dx), &off)) / (2.0 * h);
//! assert!((pj[0][0] - fd_m).abs() < 1e-7);
//! // `d vec(F) / d vec(P)`: F is linear in each entry of P.
//! let fd_f = (from_projections(&up, &n[1].p) - from_projections(&down, &n[1].p)) / (2.0 * h);
//! let col = fundamental_jacobian(&n[0].p, &n[1].p).column(3 * 2 + 1).into_owned();
//! assert!((col - SVector::<f64, 9>::from_column_slice(fd_f.as_slice())).norm() < 1e-8);
//! # Ok::<(), gcpose::Error>(())
//! ```

use crate::gc::exterior::{chain, det4_gradients};
use crate::gc::view::entry_index;
use crate::geometry::fundamental;
use crate::geometry::trifocal::other_rows;
use crate::{Error, Result};
use nalgebra::{Matrix3, Matrix3x4, RowVector3, SMatrix, Vector3, Vector4};

/// `d vec(F) / d [vec(P1); vec(P2)]` for `F = fundamental::from_projections(P1, P2)`: rows
/// `3 col + row` of `F` (column-major), columns as [`entry_index`].
///
/// Example: [the module's](crate::gc::bilinear#example).
pub fn fundamental_jacobian(p1: &Matrix3x4<f64>, p2: &Matrix3x4<f64>) -> SMatrix<f64, 9, 24> {
    let mut jac = SMatrix::<f64, 9, 24>::zeros();
    let r1: [Vector4<f64>; 3] = std::array::from_fn(|i| p1.row(i).transpose());
    let r2: [Vector4<f64>; 3] = std::array::from_fn(|i| p2.row(i).transpose());
    for a in 0..3 {
        let (ka, _) = other_rows(a);
        for b in 0..3 {
            let (kb, _) = other_rows(b);
            let sign = if (a + b) % 2 == 0 { 1.0 } else { -1.0 };
            let (_, g) = det4_gradients([&r1[ka[0]], &r1[ka[1]], &r2[kb[0]], &r2[kb[1]]]);
            let row = 3 * a + b; // F[(b, a)] in column-major order
            for c in 0..4 {
                jac[(row, entry_index(0, ka[0], c))] += sign * g[0][c];
                jac[(row, entry_index(0, ka[1], c))] += sign * g[1][c];
                jac[(row, entry_index(1, kb[0], c))] += sign * g[2][c];
                jac[(row, entry_index(1, kb[1], c))] += sign * g[3][c];
            }
        }
    }
    jac
}

/// `r = m2^T F m1 / ||F||_F` and `dr/dF` (product and quotient rule).
///
/// Example: [the module's](crate::gc::bilinear#example).
pub fn joint_residual_gradient(
    f: &Matrix3<f64>,
    m1: &Vector3<f64>,
    m2: &Vector3<f64>,
) -> (f64, Matrix3<f64>) {
    let n = f.norm();
    let r = m2.dot(&(f * m1)) / n;
    (r, (m2 * m1.transpose() - f * (r / n)) / n)
}

/// `r_det = det F / ||F||_F^3` and `d r_det / dF = (cof F - 3 r_det ||F|| F) / ||F||^3`.
///
/// Example: [the module's](crate::gc::bilinear#example).
pub fn det_residual_gradient(f: &Matrix3<f64>) -> (f64, Matrix3<f64>) {
    let n = f.norm();
    let n3 = n * n * n;
    let r = f.determinant() / n3;
    let (c0, c1, c2) = (f.column(0), f.column(1), f.column(2));
    // Cofactor matrix: column j of cof F is the cross product of the other two columns.
    let cof = Matrix3::from_columns(&[c1.cross(&c2), c2.cross(&c0), c0.cross(&c1)]);
    (r, (cof - f * (3.0 * r * n)) / n3)
}

/// GB-2 for one camera pair, with everything that does not depend on the joint precomputed.
/// Build it from normalized cameras `P̃ = N P` and feed it normalized points `m̃ = N m` (see
/// [`crate::gc::view`]).
///
/// Example: [the module's](crate::gc::bilinear#example).
#[derive(Clone, Debug)]
pub struct Gb2 {
    f: Matrix3<f64>,
    norm: f64,
    df_dp: SMatrix<f64, 9, 24>,
}

/// Splits a gradient with respect to `[vec(P1); vec(P2)]` into the two camera blocks.
fn split2(g: &SMatrix<f64, 1, 24>) -> [Matrix3x4<f64>; 2] {
    std::array::from_fn(|k| Matrix3x4::from_column_slice(&g.as_slice()[12 * k..12 * k + 12]))
}

impl Gb2 {
    /// Precomputes `F` (eq. 7), `||F||` and `dF/dP`. `Err(Degenerate)` when `F` vanishes
    /// relative to its cameras: `||F|| <= DEGENERACY_TOL ||P̃1||² ||P̃2||²` (each entry of `F`
    /// is a 4x4 determinant of two rows of each camera, so the ratio does not depend on their
    /// scales). The two cameras then share their centre or are rank-deficient; the same camera
    /// twice gives `||F|| ~ 1e-15` in rounding, which an exact `F = 0` test would let through.
    ///
    /// # Examples
    ///
    /// ```
    /// use gcpose::gc::bilinear::Gb2;
    /// use gcpose::gc::view::NormalizedCamera;
    /// use gcpose::nalgebra::Vector3;
    /// use gcpose::rigs::{Lens, ring};
    /// let lens = Lens { image_size: [1000.0, 1000.0], focal_px: 1150.0 };
    /// let rig = ring(2, 5.0, 1.5, &Vector3::new(0.0, 0.0, 1.0), &lens)?;
    /// let n: Vec<NormalizedCamera> =
    ///     rig.cameras.iter().map(NormalizedCamera::from_camera).collect::<Result<_, _>>()?;
    /// let gb2 = Gb2::new(&n[0].p, &n[1].p)?;
    /// let x = Vector3::new(0.1, -0.2, 1.1);
    /// let m: Vec<Vector3<f64>> =
    ///     (0..2).map(|k| n[k].normalization.point(&rig.cameras[k].project(&x))).collect();
    /// assert!(gb2.residual(&m[0], &m[1]).abs() < 1e-12);
    /// // The same camera twice: an error, though rounding leaves F about 1e-15, not 0.
    /// assert!(Gb2::new(&n[0].p, &n[0].p).is_err());
    /// # Ok::<(), gcpose::Error>(())
    /// ```
    ///
    /// On cameras and raw (distorted) pixels, use [`crate::gc::calibrated::PixelGb2`].
    pub fn new(p1: &Matrix3x4<f64>, p2: &Matrix3x4<f64>) -> Result<Self> {
        let f = fundamental::from_projections(p1, p2);
        let norm = f.norm();
        let scale = p1.norm_squared() * p2.norm_squared();
        if !(norm.is_finite() && norm > super::DEGENERACY_TOL * scale) {
            return Err(Error::Degenerate(format!(
                "GB-2: the fundamental matrix of the pair vanishes (||F|| = {norm:.1e}, relative {:.1e}): the cameras share their centre",
                norm / scale
            )));
        }
        Ok(Self {
            f,
            norm,
            df_dp: fundamental_jacobian(p1, p2),
        })
    }

    /// The pair's `F` (of the normalized cameras).
    ///
    /// Example: [the module's](crate::gc::bilinear#example).
    pub fn fundamental(&self) -> &Matrix3<f64> {
        &self.f
    }

    /// Per joint residual `m̃2^T F m̃1 / ||F||_F`.
    ///
    /// Example: [the module's](crate::gc::bilinear#example).
    #[inline]
    pub fn residual(&self, m1: &Vector3<f64>, m2: &Vector3<f64>) -> f64 {
        m2.dot(&(self.f * m1)) / self.norm
    }

    /// Per joint residual and its derivatives with respect to the `NP` parameters of each
    /// camera, given `dP̃_k/dθ` (for example [`crate::gc::view::ImageNormalization::camera_derivatives`]).
    ///
    /// Example: [the module's](crate::gc::bilinear#example).
    pub fn residual_and_jacobian<const NP: usize>(
        &self,
        m1: &Vector3<f64>,
        m2: &Vector3<f64>,
        dp: [&[Matrix3x4<f64>; NP]; 2],
        jac: &mut [SMatrix<f64, 1, NP>; 2],
    ) -> f64 {
        let (r, g) = joint_residual_gradient(&self.f, m1, m2);
        self.chain_f_gradient(&g, dp, jac);
        r
    }

    /// `d r / d m̃1` and `d r / d m̃2` (for pixels multiply the first two entries by the
    /// normalization scale `s`).
    ///
    /// Example: [the module's](crate::gc::bilinear#example).
    pub fn point_jacobian(&self, m1: &Vector3<f64>, m2: &Vector3<f64>) -> [RowVector3<f64>; 2] {
        [
            (self.f.transpose() * m2).transpose() / self.norm,
            (self.f * m1).transpose() / self.norm,
        ]
    }

    /// The determinant residual `det F / ||F||_F^3` of the pair.
    ///
    /// Example: [the module's](crate::gc::bilinear#example).
    pub fn det_residual(&self) -> f64 {
        det_residual_gradient(&self.f).0
    }

    /// The determinant residual and its derivatives with respect to each camera's parameters.
    ///
    /// Example: [the module's](crate::gc::bilinear#example).
    pub fn det_residual_and_jacobian<const NP: usize>(
        &self,
        dp: [&[Matrix3x4<f64>; NP]; 2],
        jac: &mut [SMatrix<f64, 1, NP>; 2],
    ) -> f64 {
        let (r, g) = det_residual_gradient(&self.f);
        self.chain_f_gradient(&g, dp, jac);
        r
    }

    fn chain_f_gradient<const NP: usize>(
        &self,
        g: &Matrix3<f64>,
        dp: [&[Matrix3x4<f64>; NP]; 2],
        jac: &mut [SMatrix<f64, 1, NP>; 2],
    ) {
        let gv = SMatrix::<f64, 1, 9>::from_column_slice(g.as_slice());
        let gp = split2(&(gv * self.df_dp));
        for k in 0..2 {
            jac[k] = chain(&gp[k], dp[k]);
        }
    }

    /// `L_GB-2` of eq. 16 over the given joints: `Σ_j r(j)² + r_det² + ε`.
    ///
    /// Example: [the module's](crate::gc::bilinear#example).
    pub fn loss<'a>(
        &self,
        joints: impl IntoIterator<Item = (&'a Vector3<f64>, &'a Vector3<f64>)>,
        epsilon: f64,
    ) -> f64 {
        let sum: f64 = joints
            .into_iter()
            .map(|(m1, m2)| self.residual(m1, m2).powi(2))
            .sum();
        sum + self.det_residual().powi(2) + epsilon
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gc::testing::{pack, random_generic_cameras, random_point, unpack};
    use crate::gc::view::identity_derivatives;
    use crate::numdiff::assert_jacobian;
    use nalgebra::{DMatrix, DVector};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn the_same_camera_twice_is_degenerate_at_any_scale() {
        let rig = crate::gc::testing::realistic_rig(3, 7);
        let n = crate::gc::view::NormalizedCamera::from_camera(&rig[0]).expect("valid");
        // The same camera, its centre moved by rounding (1e-13 of the matrix's norm): `F` is
        // not exactly zero, so a test for `F = 0` would take the pair as a pair.
        let mut q = n.p;
        q[(0, 3)] += 1e-13 * n.p.norm();
        let f = fundamental::from_projections(&n.p, &q);
        assert!(f.norm() > 0.0 && f.norm() < 1e-10, "{}", f.norm());
        for scale in [1e-3, 1.0, 1e3] {
            let (p, q) = (n.p * scale, q * scale);
            assert!(matches!(Gb2::new(&p, &q), Err(Error::Degenerate(_))));
            assert!(matches!(Gb2::new(&p, &p), Err(Error::Degenerate(_))));
            assert!(crate::gc::trilinear::Gb3::new([&p, &q, &p]).is_err());
            assert!(crate::gc::quadrilinear::Gb4::new([&p, &q, &p, &q]).is_err());
        }
        // A second camera of the rig at any scale is not degenerate.
        let m = crate::gc::view::NormalizedCamera::from_camera(&rig[1]).expect("valid");
        for scale in [1e-3, 1.0, 1e3] {
            assert!(Gb2::new(&(n.p * scale), &(m.p * scale)).is_ok());
        }
    }

    #[test]
    fn fundamental_jacobian_matches_central_differences() {
        let mut rng = ChaCha8Rng::seed_from_u64(0xb21);
        let p: [Matrix3x4<f64>; 2] = random_generic_cameras(&mut rng);
        let x = pack(&p);
        let f = |x: &DVector<f64>| {
            let q: [Matrix3x4<f64>; 2] = unpack(x);
            DVector::from_column_slice(fundamental::from_projections(&q[0], &q[1]).as_slice())
        };
        let j = fundamental_jacobian(&p[0], &p[1]);
        assert_jacobian(
            f,
            &x,
            &DMatrix::from_column_slice(9, 24, j.as_slice()),
            1e-8,
        );
    }

    #[test]
    fn f_level_gradients_match_central_differences_on_a_full_rank_f() {
        // A generic full-rank F, so the determinant term and its gradient are not zero.
        let mut rng = ChaCha8Rng::seed_from_u64(0xb22);
        let f0: Matrix3<f64> = Matrix3::from_fn(|_, _| rng.random_range(-1.0..1.0));
        assert!(f0.determinant().abs() > 1e-2);
        let m1 = Vector3::new(0.2, -0.5, 1.0);
        let m2 = Vector3::new(-0.7, 0.1, 1.0);
        let x = DVector::from_column_slice(f0.as_slice());
        let mat = |x: &DVector<f64>| Matrix3::from_column_slice(x.as_slice());
        let (_, g) = joint_residual_gradient(&f0, &m1, &m2);
        assert_jacobian(
            |x| DVector::from_element(1, joint_residual_gradient(&mat(x), &m1, &m2).0),
            &x,
            &DMatrix::from_row_slice(1, 9, g.as_slice()),
            1e-8,
        );
        let (rd, g) = det_residual_gradient(&f0);
        assert!(rd.abs() > 1e-3);
        assert_jacobian(
            |x| DVector::from_element(1, det_residual_gradient(&mat(x)).0),
            &x,
            &DMatrix::from_row_slice(1, 9, g.as_slice()),
            1e-8,
        );
    }

    #[test]
    fn jacobians_wrt_camera_entries_and_points_match_central_differences() {
        let mut rng = ChaCha8Rng::seed_from_u64(0xb23);
        let p: [Matrix3x4<f64>; 2] = random_generic_cameras(&mut rng);
        let m1 = Vector3::new(0.3, 0.1, 1.0);
        let m2 = Vector3::new(-0.2, 0.4, 1.0);
        let id = identity_derivatives();
        let gb = Gb2::new(&p[0], &p[1]).expect("generic");
        let mut jac = [SMatrix::<f64, 1, 12>::zeros(); 2];
        let r = gb.residual_and_jacobian(&m1, &m2, [&id, &id], &mut jac);
        assert!(
            r.abs() > 1e-3,
            "the test point pair must not be a correspondence"
        );
        let x = pack(&p);
        let a = DMatrix::from_iterator(1, 24, jac.iter().flat_map(|j| j.iter().copied()));
        let f = |x: &DVector<f64>| {
            let q: [Matrix3x4<f64>; 2] = unpack(x);
            DVector::from_element(
                1,
                Gb2::new(&q[0], &q[1]).expect("generic").residual(&m1, &m2),
            )
        };
        assert_jacobian(f, &x, &a, 1e-7);

        // det F vanishes identically on pairs of cameras, so its derivative with respect to
        // the camera entries is exactly zero (the F-level test above exercises the determinant
        // gradient where it is not); the chained value must be zero up to rounding.
        let mut jd = [SMatrix::<f64, 1, 12>::zeros(); 2];
        let rd = gb.det_residual_and_jacobian([&id, &id], &mut jd);
        assert!(rd.abs() < 1e-14);
        assert!(jd.iter().all(|j| j.amax() < 1e-14), "{jd:?}");

        let [g1, g2] = gb.point_jacobian(&m1, &m2);
        let xm = DVector::from_iterator(6, m1.iter().chain(m2.iter()).copied());
        let f = |x: &DVector<f64>| {
            let (a, b) = (
                Vector3::new(x[0], x[1], x[2]),
                Vector3::new(x[3], x[4], x[5]),
            );
            DVector::from_element(1, gb.residual(&a, &b))
        };
        let a = DMatrix::from_iterator(1, 6, g1.iter().chain(g2.iter()).copied());
        assert_jacobian(f, &xm, &a, 1e-8);
    }

    #[test]
    fn vanishes_on_projections_and_is_invariant_to_camera_scale() {
        let mut rng = ChaCha8Rng::seed_from_u64(0xb24);
        for _ in 0..10 {
            let p: [Matrix3x4<f64>; 2] = random_generic_cameras(&mut rng);
            let gb = Gb2::new(&p[0], &p[1]).expect("generic");
            let lambda = [rng.random_range(0.2..5.0), -rng.random_range(0.2..5.0)];
            let gs = Gb2::new(&(p[0] * lambda[0]), &(p[1] * lambda[1])).expect("generic");
            let x = random_point(&mut rng);
            let m = p.map(|pk| pk * x);
            let (m1, m2) = (m[0] / m[0].z, m[1] / m[1].z);
            assert!(gb.residual(&m1, &m2).abs() < 1e-12);
            assert!(gb.det_residual().abs() < 1e-12);
            // Move the second point off its epipolar line l = F m1, along the line's normal:
            // the residual is then exactly δ |l_xy| / ||F||.
            let l = gb.fundamental() * m1;
            let delta = 0.05;
            let off = m2 + Vector3::new(l.x, l.y, 0.0) * (delta / l.xy().norm());
            let r = gb.residual(&m1, &off);
            assert!((r - delta * l.xy().norm() / gb.fundamental().norm()).abs() < 1e-12);
            assert!(r.abs() > 1e-4);
            assert!((gs.residual(&m1, &off) - r).abs() < 1e-12);
        }
    }
}
