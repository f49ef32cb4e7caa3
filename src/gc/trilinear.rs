//! GB-3, the three-view Gröbner-basis residual (paper eqs. 17-20): the nine point-point-point
//! trilinear relations `[m̃2]x (Σ_i m̃1^i T_i) [m̃3]x = 0` of the trifocal tensor `T`, as the
//! 9x27 Macaulay matrix `M3` acting on the Segre vector `m̃1 ⊗ m̃2 ⊗ m̃3`, normalized by
//! `η_tri = ||M3||_F`:
//!
//! `R3(j) = M3 m(j) / ||M3||_F ∈ R^9`,  `L_GB-3 = Σ_j ||R3(j)||²`.
//!
//! Rank. As a 9x27 matrix `M3` has rank 8 for generic cameras, not 4 as the paper states: its
//! only left null vector is `e2 ⊗ e3` (the epipoles of camera 1 in views 2 and 3), since
//! `[e2]x T_i [e3]x = 0` for all `i`. The "4" of H&Z (section 16.1) is the rank of the nine
//! relations as linear equations on `T` for one fixed point triple; the test
//! `macaulay_rank_is_eight_and_four_per_point` checks both numbers.
//!
//! Evaluation. `M3 m` is never formed per joint: with the Plücker line
//! `L(m̃1) = Σ_i (-1)^i m̃1^i (rows of P̃1 other than i, wedged)` of the back-projected ray,
//! `(M3 m)_{st} = <L, π2_s ∧ π3_t>` where `π2_s` is row `s` of `[m̃2]x P̃2` and `π3_t` row `t`
//! of `[m̃3]x^T P̃3` (planes through the rays of views 2 and 3). `||M3||_F = 2 ||T||_F`
//! because every entry of `T` appears four times in `M3`, with sign ±1.
//! Under `P̃_k -> λ_k P̃_k` the residual is multiplied by `sign(λ2 λ3)`; the loss is invariant.
//!
//! # Example
//!
//! ```
//! use gcpose::gc::trilinear::{Gb3, incidence_matrix, macaulay, segre};
//! use gcpose::gc::view::{NormalizedCamera, identity_derivatives};
//! use gcpose::nalgebra::{SMatrix, SVector, Vector3};
//! use gcpose::rigs::{Lens, ring};
//!
//! let lens = Lens { image_size: [1000.0, 1000.0], focal_px: 1150.0 };
//! let rig = ring(3, 5.0, 1.5, &Vector3::new(0.0, 0.0, 1.0), &lens)?;
//! let n: Vec<NormalizedCamera> =
//!     rig.cameras.iter().map(NormalizedCamera::from_camera).collect::<Result<_, _>>()?;
//! let x = Vector3::new(0.1, -0.2, 1.1);
//! let ms: Vec<Vector3<f64>> =
//!     (0..3).map(|k| n[k].normalization.point(&rig.cameras[k].project(&x))).collect();
//! let gb3 = Gb3::new([&n[0].p, &n[1].p, &n[2].p])?;
//! assert!(gb3.residuals([&ms[0], &ms[1], &ms[2]]).norm() < 1e-12);
//! // `R3 = M3 m / η` with `η = ||M3||`: the incidence matrix, entry (s, t) at index 3 s + t.
//! let t = gb3.trifocal();
//! assert!((macaulay(t).norm() - gb3.eta()).abs() < 1e-12 * gb3.eta());
//! let off = ms[2] + Vector3::new(0.0, 0.01, 0.0);
//! let mm = [&ms[0], &ms[1], &off];
//! let r = gb3.residuals(mm);
//! assert!(r.norm() > 1e-5);
//! assert!((r * gb3.eta() - macaulay(t) * segre(&ms[0], &ms[1], &off)).norm() < 1e-12);
//! let inc = incidence_matrix(t, mm);
//! assert!((0..9).all(|k| (r[k] * gb3.eta() - inc[(k / 3, k % 3)]).abs() < 1e-12));
//! assert!((gb3.loss([mm]) - r.norm_squared()).abs() < 1e-15);
//! // Jacobians against central differences: camera 0's entry (1, 2), and the third point's x.
//! let e = identity_derivatives();
//! let (mut rr, mut jac) = (SVector::<f64, 9>::zeros(), [SMatrix::<f64, 9, 12>::zeros(); 3]);
//! gb3.residuals_and_jacobian(mm, [&e, &e, &e], &mut rr, &mut jac);
//! assert!((rr - r).norm() < 1e-12);
//! let h = 1e-6;
//! let (mut up, mut down) = (n[0].p, n[0].p);
//! up[(1, 2)] += h;
//! down[(1, 2)] -= h;
//! let fd = (Gb3::new([&up, &n[1].p, &n[2].p])?.residuals(mm) - Gb3::new([&down, &n[1].p, &n[2].p])?.residuals(mm)) / (2.0 * h);
//! assert!((jac[0].column(3 * 2 + 1) - fd).norm() < 1e-7);
//! let dx = Vector3::new(h, 0.0, 0.0);
//! let fd_m = (gb3.residuals([&ms[0], &ms[1], &(off + dx)]) - gb3.residuals([&ms[0], &ms[1], &(off - dx)])) / (2.0 * h);
//! assert!((gb3.point_jacobian(mm)[2].column(0) - fd_m).norm() < 1e-7);
//! # Ok::<(), gcpose::Error>(())
//! ```

use crate::gc::exterior::{Bivector, chain, contract, levi_civita, pairing, wedge};
use crate::geometry::trifocal::{self, Trifocal, other_rows};
use crate::{Error, Result};
use nalgebra::{Matrix3, Matrix3x4, SMatrix, SVector, Vector3, Vector4};

/// The Segre vector `m1 ⊗ m2 ⊗ m3 ∈ R^27` (paper eq. 18), Kronecker order: index
/// `9 i + 3 j + k` holds `m1^i m2^j m3^k`.
///
/// Example: [the module's](crate::gc::trilinear#example).
pub fn segre(m1: &Vector3<f64>, m2: &Vector3<f64>, m3: &Vector3<f64>) -> SVector<f64, 27> {
    SVector::from_fn(|n, _| m1[n / 9] * m2[(n / 3) % 3] * m3[n % 3])
}

/// The Macaulay matrix `M3` (paper eq. 19): row `3 s + t` holds the coefficients, on the
/// Segre vector of [`segre`], of entry `(s, t)` of `[m2]x (Σ_i m1^i T_i) [m3]x`:
/// `M3[3s + t, 9i + 3j + k] = Σ_{q,r} ε_{sjq} T_i^{qr} ε_{rkt}`.
///
/// Example: [the module's](crate::gc::trilinear#example).
pub fn macaulay(t: &Trifocal) -> SMatrix<f64, 9, 27> {
    SMatrix::from_fn(|row, col| {
        let (s, tt) = (row / 3, row % 3);
        let (i, j, k) = (col / 9, (col / 3) % 3, col % 3);
        let mut v = 0.0;
        for q in 0..3 {
            for r in 0..3 {
                v += levi_civita(s, j, q) * t[i][(q, r)] * levi_civita(r, k, tt);
            }
        }
        v
    })
}

/// GB-3 for one camera triple, with everything that does not depend on the joint precomputed.
/// Build it from normalized cameras `P̃ = N P` and feed it normalized points `m̃ = N m`.
///
/// Example: [the module's](crate::gc::trilinear#example).
#[derive(Clone, Debug)]
pub struct Gb3 {
    p: [Matrix3x4<f64>; 3],
    rows1: [Vector4<f64>; 3],
    /// `(-1)^i (rows of P̃1 other than i, wedged)`, so that `L(m) = Σ_i m^i b[i]`.
    b: [Bivector; 3],
    t: Trifocal,
    eta: f64,
    /// `d ln η / d P̃_k`.
    grad_log_eta: [Matrix3x4<f64>; 3],
}

impl Gb3 {
    /// Precomputes `T` (eq. 17), `η = ||M3||_F = 2 ||T||` and `d ln η / dP̃`.
    /// `Err(Degenerate)` when `T` vanishes relative to its cameras:
    /// `||T|| <= DEGENERACY_TOL ||P̃1||² ||P̃2|| ||P̃3||` (each entry is a 4x4 determinant of
    /// two rows of the first camera and one of each other), so that rounding (`||T|| ~ 1e-15`
    /// for cameras that share one centre) is refused like an exact zero.
    ///
    /// `Err(Degenerate)` too when two of the cameras share a centre though `T` does not vanish
    /// (a camera repeated among others): [`super::CENTRE_TOL`] on their homogeneous centres.
    ///
    /// # Examples
    ///
    /// As [`crate::gc::bilinear::Gb2::new`]'s, with three cameras; on cameras and raw pixels,
    /// [`crate::gc::calibrated::PixelGb3`] (example in [`crate::gc::calibrated`]).
    ///
    /// Example: [the module's](crate::gc::trilinear#example).
    pub fn new(p: [&Matrix3x4<f64>; 3]) -> Result<Self> {
        let t = trifocal::from_projections(p[0], p[1], p[2]);
        let tn2 = trifocal::norm_squared(&t);
        let scale = p[0].norm_squared() * p[1].norm() * p[2].norm();
        let tol = super::DEGENERACY_TOL * scale;
        if !(tn2.is_finite() && tn2 > tol * tol) {
            return Err(Error::Degenerate(format!(
                "GB-3: the trifocal tensor of the triple vanishes (relative norm {:.1e}): the cameras share their centre",
                tn2.sqrt() / scale
            )));
        }
        let rows1: [Vector4<f64>; 3] = std::array::from_fn(|i| p[0].row(i).transpose());
        let b = std::array::from_fn(|i| {
            let ([a, c], sign) = other_rows(i);
            wedge(&rows1[a], &rows1[c]) * sign
        });
        super::check_distinct_centres("GB-3", &p)?;
        let g = trifocal::to_vector(&t).transpose() * trifocal::jacobian(p[0], p[1], p[2]) / tn2;
        let grad_log_eta = std::array::from_fn(|k| {
            Matrix3x4::from_column_slice(&g.as_slice()[12 * k..12 * k + 12])
        });
        Ok(Self {
            p: [*p[0], *p[1], *p[2]],
            rows1,
            b,
            t,
            eta: 2.0 * tn2.sqrt(),
            grad_log_eta,
        })
    }

    /// The triple's trifocal tensor (of the normalized cameras).
    ///
    /// Example: [the module's](crate::gc::trilinear#example).
    pub fn trifocal(&self) -> &Trifocal {
        &self.t
    }

    /// `η_tri = ||M3||_F`.
    ///
    /// Example: [the module's](crate::gc::trilinear#example).
    pub fn eta(&self) -> f64 {
        self.eta
    }

    fn line(&self, m1: &Vector3<f64>) -> Bivector {
        self.b[0] * m1[0] + self.b[1] * m1[1] + self.b[2] * m1[2]
    }

    fn planes(&self, m: [&Vector3<f64>; 3]) -> ([Vector4<f64>; 3], [Vector4<f64>; 3]) {
        let a2 = m[1].cross_matrix() * self.p[1];
        let a3 = m[2].cross_matrix().transpose() * self.p[2];
        (
            std::array::from_fn(|s| a2.row(s).transpose()),
            std::array::from_fn(|t| a3.row(t).transpose()),
        )
    }

    /// `R3(j) = M3 m(j) / ||M3||_F` (eq. 20), index `3 s + t`.
    ///
    /// Example: [the module's](crate::gc::trilinear#example).
    pub fn residuals(&self, m: [&Vector3<f64>; 3]) -> SVector<f64, 9> {
        let l = self.line(m[0]);
        let (pi2, pi3) = self.planes(m);
        let u: [Vector4<f64>; 3] = std::array::from_fn(|t| contract(&l, &pi3[t]));
        SVector::from_fn(|n, _| pi2[n / 3].dot(&u[n % 3]) / self.eta)
    }

    /// `R3(j)` and its derivatives with respect to the `NP` parameters of each camera, given
    /// `dP̃_k/dθ` (for example `N dP/dθ` from
    /// [`crate::gc::view::ImageNormalization::camera_derivatives`]). No heap allocation.
    ///
    /// Example: [the module's](crate::gc::trilinear#example).
    pub fn residuals_and_jacobian<const NP: usize>(
        &self,
        m: [&Vector3<f64>; 3],
        dp: [&[Matrix3x4<f64>; NP]; 3],
        r: &mut SVector<f64, 9>,
        jac: &mut [SMatrix<f64, 9, NP>; 3],
    ) {
        let l = self.line(m[0]);
        let (pi2, pi3) = self.planes(m);
        // Gradients of (M3 m)_{st} with respect to π2_s (depends on t only) and π3_t (on s).
        let u: [Vector4<f64>; 3] = std::array::from_fn(|t| contract(&l, &pi3[t]));
        let v: [Vector4<f64>; 3] = std::array::from_fn(|s| -contract(&l, &pi2[s]));
        let ie = 1.0 / self.eta;
        for n in 0..9 {
            r[n] = pi2[n / 3].dot(&u[n % 3]) * ie;
        }
        // With respect to row k of P̃1: collecting the terms of L that contain p_k gives
        // L = p_k ∧ c_k + (terms without p_k), so <L, W> has gradient S(W) c_k.
        let [p0, p1, p2] = &self.rows1;
        let x = m[0];
        let c = [
            p1 * x[2] - p2 * x[1],
            p2 * x[0] - p0 * x[2],
            p0 * x[1] - p1 * x[0],
        ];
        let gl: [SMatrix<f64, 1, NP>; 3] =
            std::array::from_fn(|k| chain(&self.grad_log_eta[k], dp[k]));
        // d (M3 m)_n / d P̃1, one 3x4 block per residual.
        let g1: [Matrix3x4<f64>; 9] = std::array::from_fn(|n| {
            let w = wedge(&pi2[n / 3], &pi3[n % 3]);
            Matrix3x4::from_rows(&c.map(|ck| contract(&w, &ck).transpose()))
        });
        let h2 = m[1].cross_matrix();
        let h3t = m[2].cross_matrix().transpose();
        for p in 0..NP {
            let e2 = h2 * dp[1][p];
            let e3 = h3t * dp[2][p];
            let rows2: [Vector4<f64>; 3] = std::array::from_fn(|s| e2.row(s).transpose());
            let rows3: [Vector4<f64>; 3] = std::array::from_fn(|t| e3.row(t).transpose());
            for n in 0..9 {
                let (s, t) = (n / 3, n % 3);
                jac[0][(n, p)] = g1[n].dot(&dp[0][p]) * ie - r[n] * gl[0][p];
                jac[1][(n, p)] = u[t].dot(&rows2[s]) * ie - r[n] * gl[1][p];
                jac[2][(n, p)] = v[s].dot(&rows3[t]) * ie - r[n] * gl[2][p];
            }
        }
    }

    /// `d R3 / d m̃_k` for the three views (9x3 each); for pixels multiply the first two
    /// columns by the normalization scale `s`.
    ///
    /// Example: [the module's](crate::gc::trilinear#example).
    pub fn point_jacobian(&self, m: [&Vector3<f64>; 3]) -> [SMatrix<f64, 9, 3>; 3] {
        let l = self.line(m[0]);
        let (pi2, pi3) = self.planes(m);
        let u: [Vector4<f64>; 3] = std::array::from_fn(|t| contract(&l, &pi3[t]));
        let v: [Vector4<f64>; 3] = std::array::from_fn(|s| -contract(&l, &pi2[s]));
        let ie = 1.0 / self.eta;
        let mut out = [SMatrix::<f64, 9, 3>::zeros(); 3];
        for i in 0..3 {
            // d [m]x / d m_i = [e_i]x.
            let ei = Vector3::ith(i, 1.0).cross_matrix();
            let e2 = ei * self.p[1];
            let e3 = ei.transpose() * self.p[2];
            for n in 0..9 {
                let (s, t) = (n / 3, n % 3);
                out[0][(n, i)] = pairing(&self.b[i], &wedge(&pi2[s], &pi3[t])) * ie;
                out[1][(n, i)] = u[t].dot(&e2.row(s).transpose()) * ie;
                out[2][(n, i)] = v[s].dot(&e3.row(t).transpose()) * ie;
            }
        }
        out
    }

    /// `L_GB-3 = Σ_j ||R3(j)||²` (eq. 20) over the given joints.
    ///
    /// Example: [the module's](crate::gc::trilinear#example).
    pub fn loss<'a>(&self, joints: impl IntoIterator<Item = [&'a Vector3<f64>; 3]>) -> f64 {
        joints
            .into_iter()
            .map(|m| self.residuals(m).norm_squared())
            .sum()
    }
}

/// The 3x3 matrix form of [`Gb3::residuals`] (unnormalized), for reference: `[m2]x (Σ m1^i T_i) [m3]x`.
///
/// Example: [the module's](crate::gc::trilinear#example).
pub fn incidence_matrix(t: &Trifocal, m: [&Vector3<f64>; 3]) -> Matrix3<f64> {
    trifocal::point_point_point(t, m[0], m[1], m[2])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gc::testing::{pack, random_generic_cameras, random_point, rank, unpack};
    use crate::gc::view::identity_derivatives;
    use crate::numdiff::assert_jacobian;
    use nalgebra::{DMatrix, DVector};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn residuals_equal_the_macaulay_matrix_on_the_segre_vector() {
        let mut rng = ChaCha8Rng::seed_from_u64(0x3b1);
        let p: [Matrix3x4<f64>; 3] = random_generic_cameras(&mut rng);
        let gb = Gb3::new([&p[0], &p[1], &p[2]]).expect("generic");
        let m3 = macaulay(gb.trifocal());
        assert!((m3.norm() - gb.eta()).abs() < 1e-12 * gb.eta());
        let m: [Vector3<f64>; 3] =
            std::array::from_fn(|_| Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0)));
        let direct = m3 * segre(&m[0], &m[1], &m[2]) / m3.norm();
        let r = gb.residuals([&m[0], &m[1], &m[2]]);
        assert!((direct - r).amax() < 1e-13, "{direct} vs {r}");
        assert!(r.amax() > 1e-3);
        let im = incidence_matrix(gb.trifocal(), [&m[0], &m[1], &m[2]]) / m3.norm();
        assert!((SVector::<f64, 9>::from_row_slice(im.transpose().as_slice()) - r).amax() < 1e-13);
    }

    #[test]
    fn macaulay_rank_is_eight_and_four_per_point() {
        let mut rng = ChaCha8Rng::seed_from_u64(0x3b2);
        for _ in 0..5 {
            let p: [Matrix3x4<f64>; 3] = random_generic_cameras(&mut rng);
            let t = trifocal::from_projections(&p[0], &p[1], &p[2]);
            let m3 = macaulay(&t);
            let d = DMatrix::from_column_slice(9, 27, m3.as_slice());
            assert_eq!(rank(&d, 1e-10), 8);
            // The left null vector is e2 ⊗ e3: the images of camera 1's centre.
            // The centre: C_k = (-1)^k det(P1 without column k).
            let centre = Vector4::from_fn(|k, _| {
                let cols: Vec<usize> = (0..4).filter(|&c| c != k).collect();
                let minor = Matrix3::from_columns(&[
                    p[0].column(cols[0]),
                    p[0].column(cols[1]),
                    p[0].column(cols[2]),
                ]);
                if k % 2 == 0 {
                    minor.determinant()
                } else {
                    -minor.determinant()
                }
            });
            assert!((p[0] * centre).amax() < 1e-12);
            let (e2, e3) = (p[1] * centre, p[2] * centre);
            let left = SVector::<f64, 9>::from_fn(|n, _| e2[n / 3] * e3[n % 3]);
            assert!((left.transpose() * m3).amax() < 1e-10 * m3.amax() * left.amax());
            // For one point triple, the nine relations are rank 4 as equations on T.
            let x = random_point(&mut rng);
            let m = p.map(|pk| pk * x);
            let mut w = DMatrix::<f64>::zeros(9, 27);
            for (col, mut column) in w.column_iter_mut().enumerate() {
                let mut e = [Matrix3::zeros(); 3];
                e[col / 9][((col / 3) % 3, col % 3)] = 1.0;
                let im = trifocal::point_point_point(&e, &m[0], &m[1], &m[2]);
                column.copy_from_slice(im.transpose().as_slice());
            }
            assert_eq!(rank(&w, 1e-10), 4);
        }
    }

    #[test]
    fn jacobians_match_central_differences() {
        let mut rng = ChaCha8Rng::seed_from_u64(0x3b3);
        let p: [Matrix3x4<f64>; 3] = random_generic_cameras(&mut rng);
        let m: [Vector3<f64>; 3] =
            std::array::from_fn(|_| Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0)));
        let mr = [&m[0], &m[1], &m[2]];
        let gb = Gb3::new([&p[0], &p[1], &p[2]]).expect("generic");
        let id = identity_derivatives();
        let mut r = SVector::<f64, 9>::zeros();
        let mut jac = [SMatrix::<f64, 9, 12>::zeros(); 3];
        gb.residuals_and_jacobian(mr, [&id, &id, &id], &mut r, &mut jac);
        assert!((r - gb.residuals(mr)).amax() < 1e-15);
        let mut a = DMatrix::zeros(9, 36);
        for (k, jk) in jac.iter().enumerate() {
            a.view_mut((0, 12 * k), (9, 12)).copy_from(jk);
        }
        let x = pack(&p);
        let f = |x: &DVector<f64>| {
            let q: [Matrix3x4<f64>; 3] = unpack(x);
            let g = Gb3::new([&q[0], &q[1], &q[2]]).expect("generic");
            DVector::from_column_slice(g.residuals(mr).as_slice())
        };
        assert_jacobian(f, &x, &a, 1e-7);

        let pj = gb.point_jacobian(mr);
        let mut a = DMatrix::zeros(9, 9);
        for (k, jk) in pj.iter().enumerate() {
            a.view_mut((0, 3 * k), (9, 3)).copy_from(jk);
        }
        let xm = DVector::from_iterator(9, m.iter().flat_map(|v| v.iter().copied()));
        let f = |x: &DVector<f64>| {
            let v: [Vector3<f64>; 3] =
                std::array::from_fn(|k| Vector3::new(x[3 * k], x[3 * k + 1], x[3 * k + 2]));
            DVector::from_column_slice(gb.residuals([&v[0], &v[1], &v[2]]).as_slice())
        };
        assert_jacobian(f, &xm, &a, 1e-8);
    }

    #[test]
    fn vanishes_on_projections_and_is_invariant_to_camera_scale() {
        let mut rng = ChaCha8Rng::seed_from_u64(0x3b4);
        for _ in 0..10 {
            let p: [Matrix3x4<f64>; 3] = random_generic_cameras(&mut rng);
            let gb = Gb3::new([&p[0], &p[1], &p[2]]).expect("generic");
            let lam = [
                -rng.random_range(0.2..5.0),
                rng.random_range(0.2..5.0),
                -rng.random_range(0.2..5.0),
            ];
            let gs =
                Gb3::new([&(p[0] * lam[0]), &(p[1] * lam[1]), &(p[2] * lam[2])]).expect("generic");
            let x = random_point(&mut rng);
            let m = p.map(|pk| pk * x);
            let m = m.map(|v| v / v.z);
            assert!(gb.residuals([&m[0], &m[1], &m[2]]).amax() < 1e-12);
            let off = m[2] + Vector3::new(0.0, 0.03, 0.0);
            let r = gb.residuals([&m[0], &m[1], &off]);
            assert!(r.norm() > 1e-4);
            let sign = (lam[1] * lam[2]).signum();
            assert!((gs.residuals([&m[0], &m[1], &off]) * sign - r).amax() < 1e-12);
        }
    }
}
