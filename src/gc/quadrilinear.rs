//! GB-4, the four-view Gröbner-basis residual (paper eqs. 21-24): the 81 quadrilinear
//! relations `m1^i m2^j m3^k m4^l ε_{ipw} ε_{jqx} ε_{kry} ε_{lsz} Q^{pqrs} = 0_{wxyz}` of the
//! quadrifocal tensor `Q` (H&Z eq. 17.22; sign convention in
//! [`crate::geometry::quadrifocal`]), as the 81x81 Macaulay matrix `M4` acting on the Segre
//! vector `m̃1 ⊗ m̃2 ⊗ m̃3 ⊗ m̃4`, normalized by `η_quad = ||M4||_F`:
//!
//! `R4(j) = M4 m(j) / ||M4||_F ∈ R^81`,  `L_GB-4 = Σ_j ||R4(j)||²`.
//!
//! Rank. For generic cameras `M4` has rank 50 (checked numerically over random rigs; a random
//! tensor in place of `Q` gives 81). The often quoted 16 is the rank of the 81 relations as
//! linear equations on `Q` for one fixed point quadruple (two independent planes through each
//! of the four rays: `2^4`); the test `macaulay_rank_is_fifty_and_sixteen_per_point` checks
//! both.
//!
//! Evaluation. With the planes `π_k,w` = row `w` of `[m̃_k]x P̃_k` (three planes through the ray
//! of view `k`), `(M4 m)_{wxyz} = det[π1_w; π2_x; π3_y; π4_z] = <π1_w ∧ π2_x, π3_y ∧ π4_z>`:
//! 18 bivectors and 81 pairings per joint instead of an 81x81 product, and the four row
//! gradients of each determinant give the Jacobian. `||M4||_F = 4 ||Q||_F` because every
//! entry of `Q` appears 16 times in `M4`, with sign ±1.
//! Under `P̃_k -> λ_k P̃_k` the residual is multiplied by `sign(λ1 λ2 λ3 λ4)`; the loss is
//! invariant.
//!
//! # Example
//!
//! ```
//! use gcpose::gc::quadrilinear::{Gb4, macaulay, segre};
//! use gcpose::gc::view::{NormalizedCamera, identity_derivatives};
//! use gcpose::nalgebra::{SMatrix, SVector, Vector3};
//! use gcpose::rigs::{Lens, ring};
//!
//! let lens = Lens { image_size: [1000.0, 1000.0], focal_px: 1150.0 };
//! let rig = ring(4, 5.0, 1.5, &Vector3::new(0.0, 0.0, 1.0), &lens)?;
//! let n: Vec<NormalizedCamera> =
//!     rig.cameras.iter().map(NormalizedCamera::from_camera).collect::<Result<_, _>>()?;
//! let x = Vector3::new(0.1, -0.2, 1.1);
//! let ms: Vec<Vector3<f64>> =
//!     (0..4).map(|k| n[k].normalization.point(&rig.cameras[k].project(&x))).collect();
//! let gb4 = Gb4::new([&n[0].p, &n[1].p, &n[2].p, &n[3].p])?;
//! assert!(gb4.residuals([&ms[0], &ms[1], &ms[2], &ms[3]]).norm() < 1e-12);
//! // `R4 = M4 m / η` with `η = ||M4||`.
//! let m4 = macaulay(gb4.quadrifocal());
//! assert!((m4.norm() - gb4.eta()).abs() < 1e-12 * gb4.eta());
//! let off = ms[3] + Vector3::new(0.0, 0.01, 0.0);
//! let mm = [&ms[0], &ms[1], &ms[2], &off];
//! let r = gb4.residuals(mm);
//! assert!(r.norm() > 1e-6);
//! let s = segre(mm);
//! assert!(((&m4 * gcpose::nalgebra::DVector::from_column_slice(s.as_slice())) / gb4.eta() - gcpose::nalgebra::DVector::from_column_slice(r.as_slice())).norm() < 1e-12);
//! assert!((gb4.loss([mm]) - r.norm_squared()).abs() < 1e-15);
//! // Jacobians against central differences: camera 0's entry (1, 2), and the fourth point's x.
//! let e = identity_derivatives();
//! let (mut rr, mut jac) = (SVector::<f64, 81>::zeros(), [SMatrix::<f64, 81, 12>::zeros(); 4]);
//! gb4.residuals_and_jacobian(mm, [&e, &e, &e, &e], &mut rr, &mut jac);
//! assert!((rr - r).norm() < 1e-12);
//! let h = 1e-6;
//! let (mut up, mut down) = (n[0].p, n[0].p);
//! up[(1, 2)] += h;
//! down[(1, 2)] -= h;
//! let r_up = Gb4::new([&up, &n[1].p, &n[2].p, &n[3].p])?.residuals(mm);
//! let r_down = Gb4::new([&down, &n[1].p, &n[2].p, &n[3].p])?.residuals(mm);
//! let fd = (r_up - r_down) / (2.0 * h);
//! assert!((jac[0].column(3 * 2 + 1) - fd).norm() < 1e-7);
//! let dx = Vector3::new(h, 0.0, 0.0);
//! let fd_m = (gb4.residuals([&ms[0], &ms[1], &ms[2], &(off + dx)]) - gb4.residuals([&ms[0], &ms[1], &ms[2], &(off - dx)])) / (2.0 * h);
//! assert!((gb4.point_jacobian(mm)[3].column(0) - fd_m).norm() < 1e-7);
//! # Ok::<(), gcpose::Error>(())
//! ```

use crate::gc::exterior::{Bivector, chain, contract, levi_civita, pairing, wedge};
use crate::geometry::quadrifocal::{self, Quadrifocal};
use crate::{Error, Result};
use nalgebra::{DMatrix, Matrix3x4, SMatrix, SVector, Vector3, Vector4};

/// The Segre vector `m1 ⊗ m2 ⊗ m3 ⊗ m4 ∈ R^81` (paper eq. 22), Kronecker order: index
/// `27 i + 9 j + 3 k + l`.
///
/// Example: [the module's](crate::gc::quadrilinear#example).
pub fn segre(m: [&Vector3<f64>; 4]) -> SVector<f64, 81> {
    SVector::from_fn(|n, _| m[0][n / 27] * m[1][(n / 9) % 3] * m[2][(n / 3) % 3] * m[3][n % 3])
}

/// The Macaulay matrix `M4` (paper eq. 23), 81x81: row `27 w + 9 x + 3 y + z`, column
/// `27 i + 9 j + 3 k + l` (as [`segre`]),
/// `M4[wxyz, ijkl] = Σ_{pqrs} ε_{wip} ε_{xjq} ε_{ykr} ε_{zls} Q^{pqrs}`.
///
/// Example: [the module's](crate::gc::quadrilinear#example).
pub fn macaulay(q: &Quadrifocal) -> DMatrix<f64> {
    let digits = |n: usize| [n / 27, (n / 9) % 3, (n / 3) % 3, n % 3];
    DMatrix::from_fn(81, 81, |row, col| {
        let (o, i) = (digits(row), digits(col));
        let mut sign = 1.0;
        let mut idx = 0;
        for v in 0..4 {
            if o[v] == i[v] {
                return 0.0;
            }
            let p = 3 - o[v] - i[v];
            sign *= levi_civita(o[v], i[v], p);
            idx = 3 * idx + p;
        }
        sign * q[idx]
    })
}

/// GB-4 for one camera quadruple, with everything that does not depend on the joint
/// precomputed. Build it from normalized cameras `P̃ = N P` and feed it normalized points.
///
/// Example: [the module's](crate::gc::quadrilinear#example).
#[derive(Clone, Debug)]
pub struct Gb4 {
    p: [Matrix3x4<f64>; 4],
    q: Quadrifocal,
    eta: f64,
    /// `d ln η / d P̃_k`.
    grad_log_eta: [Matrix3x4<f64>; 4],
}

/// Per joint intermediate values: the 12 planes and the 18 bivectors.
struct Planes {
    pi: [[Vector4<f64>; 3]; 4],
    a: [Bivector; 9],
    b: [Bivector; 9],
}

/// `INDEX[k][w][rest]`: the residual index `27 w0 + 9 w1 + 3 w2 + w3` whose digit of view
/// `k` is `w` and whose other three digits, in view order, read `rest` in base 3.
const INDEX: [[[usize; 27]; 3]; 4] = {
    let mut t = [[[0; 27]; 3]; 4];
    let mut w = 0;
    while w < 3 {
        let mut rest = 0;
        while rest < 27 {
            t[0][w][rest] = 27 * w + rest;
            t[1][w][rest] = 27 * (rest / 9) + 9 * w + rest % 9;
            t[2][w][rest] = 9 * (rest / 3) + 3 * w + rest % 3;
            t[3][w][rest] = 3 * rest + w;
            rest += 1;
        }
        w += 1;
    }
    t
};

impl Gb4 {
    /// Precomputes `Q` (eq. 21), `η = ||M4||_F = 4 ||Q||` and `d ln η / dP̃`.
    /// `Err(Degenerate)` when `Q` vanishes relative to its cameras:
    /// `||Q|| <= DEGENERACY_TOL Π_k ||P̃k||` (each entry is a 4x4 determinant of one row of
    /// each camera), so that rounding is refused like an exact zero.
    ///
    /// `Err(Degenerate)` too when two of the cameras share a centre though `Q` does not vanish
    /// (a camera repeated among others): [`super::CENTRE_TOL`] on their homogeneous centres.
    ///
    /// # Examples
    ///
    /// As [`crate::gc::bilinear::Gb2::new`]'s, with four cameras; on cameras and raw pixels,
    /// [`crate::gc::calibrated::PixelGb4`] (example in [`crate::gc::calibrated`]).
    ///
    /// Example: [the module's](crate::gc::quadrilinear#example).
    pub fn new(p: [&Matrix3x4<f64>; 4]) -> Result<Self> {
        let q = quadrifocal::from_projections(p);
        let qn2 = q.norm_squared();
        let scale: f64 = p.iter().map(|m| m.norm()).product();
        let tol = super::DEGENERACY_TOL * scale;
        if !(qn2.is_finite() && qn2 > tol * tol) {
            return Err(Error::Degenerate(format!(
                "GB-4: the quadrifocal tensor of the quadruple vanishes (relative norm {:.1e}): the cameras share their centre",
                qn2.sqrt() / scale
            )));
        }
        super::check_distinct_centres("GB-4", &p)?;
        let g = q.transpose() * quadrifocal::jacobian(p) / qn2;
        let grad_log_eta = std::array::from_fn(|k| {
            Matrix3x4::from_column_slice(&g.as_slice()[12 * k..12 * k + 12])
        });
        Ok(Self {
            p: [*p[0], *p[1], *p[2], *p[3]],
            q,
            eta: 4.0 * qn2.sqrt(),
            grad_log_eta,
        })
    }

    /// The quadruple's quadrifocal tensor (of the normalized cameras).
    ///
    /// Example: [the module's](crate::gc::quadrilinear#example).
    pub fn quadrifocal(&self) -> &Quadrifocal {
        &self.q
    }

    /// `η_quad = ||M4||_F`.
    ///
    /// Example: [the module's](crate::gc::quadrilinear#example).
    pub fn eta(&self) -> f64 {
        self.eta
    }

    fn planes(&self, m: [&Vector3<f64>; 4]) -> Planes {
        let pi: [[Vector4<f64>; 3]; 4] = std::array::from_fn(|k| {
            let a = m[k].cross_matrix() * self.p[k];
            std::array::from_fn(|w| a.row(w).transpose())
        });
        let a = std::array::from_fn(|n| wedge(&pi[0][n / 3], &pi[1][n % 3]));
        let b = std::array::from_fn(|n| wedge(&pi[2][n / 3], &pi[3][n % 3]));
        Planes { pi, a, b }
    }

    fn values(&self, pl: &Planes, r: &mut SVector<f64, 81>) {
        let ie = 1.0 / self.eta;
        for (wx, a) in pl.a.iter().enumerate() {
            for (yz, b) in pl.b.iter().enumerate() {
                r[9 * wx + yz] = pairing(a, b) * ie;
            }
        }
    }

    /// Gradients of the unnormalized determinant `(M4 m)_o` with respect to the plane of each
    /// view: row `rest` of block `k` for the residuals [`INDEX`]`[k][w][rest]` (the gradient
    /// with respect to the plane of view `k` does not depend on that view's own digit `w`).
    fn plane_gradients(pl: &Planes) -> [SMatrix<f64, 27, 4>; 4] {
        let (pi, a, b) = (&pl.pi, &pl.a, &pl.b);
        let mut g = [SMatrix::<f64, 27, 4>::zeros(); 4];
        for (i, _) in pi[0].iter().enumerate() {
            for (yz, byz) in b.iter().enumerate() {
                // view 0: rest (x, y, z); view 1: rest (w, y, z)
                g[0].set_row(9 * i + yz, &contract(byz, &pi[1][i]).transpose());
                g[1].set_row(9 * i + yz, &(-contract(byz, &pi[0][i])).transpose());
            }
            for (wx, awx) in a.iter().enumerate() {
                // view 2: rest (w, x, z); view 3: rest (w, x, y)
                g[2].set_row(3 * wx + i, &contract(awx, &pi[3][i]).transpose());
                g[3].set_row(3 * wx + i, &(-contract(awx, &pi[2][i])).transpose());
            }
        }
        g
    }

    /// `out[k][(o, p)] = g_k(o) · (row w_k(o) of e[k][p]) / η - r_o gl[k][p]`: the chain rule
    /// from plane gradients to parameters whose plane derivatives are `e[k][p]`, as twelve
    /// 27x4 by 4xNP products.
    fn chain_planes<const NP: usize>(
        &self,
        g: &[SMatrix<f64, 27, 4>; 4],
        e: &[[Matrix3x4<f64>; NP]; 4],
        r: &SVector<f64, 81>,
        gl: Option<&[SMatrix<f64, 1, NP>; 4]>,
        out: &mut [SMatrix<f64, 81, NP>; 4],
    ) {
        let ie = 1.0 / self.eta;
        for k in 0..4 {
            let gk = g[k] * ie;
            let corr = gl.map_or(SMatrix::<f64, 1, NP>::zeros(), |gl| gl[k]);
            for w in 0..3 {
                let f = SMatrix::<f64, 4, NP>::from_fn(|c, p| e[k][p][(w, c)]);
                let prod = gk * f;
                for (rest, &o) in INDEX[k][w].iter().enumerate() {
                    let ro = r[o];
                    for p in 0..NP {
                        out[k][(o, p)] = prod[(rest, p)] - ro * corr[p];
                    }
                }
            }
        }
    }

    /// `R4(j) = M4 m(j) / ||M4||_F` (eq. 24), index `27 w + 9 x + 3 y + z`.
    ///
    /// Example: [the module's](crate::gc::quadrilinear#example).
    pub fn residuals(&self, m: [&Vector3<f64>; 4]) -> SVector<f64, 81> {
        let mut r = SVector::zeros();
        self.values(&self.planes(m), &mut r);
        r
    }

    /// `R4(j)` and its derivatives with respect to the `NP` parameters of each camera, given
    /// `dP̃_k/dθ`. No heap allocation.
    ///
    /// Example: [the module's](crate::gc::quadrilinear#example).
    pub fn residuals_and_jacobian<const NP: usize>(
        &self,
        m: [&Vector3<f64>; 4],
        dp: [&[Matrix3x4<f64>; NP]; 4],
        r: &mut SVector<f64, 81>,
        jac: &mut [SMatrix<f64, 81, NP>; 4],
    ) {
        let pl = self.planes(m);
        self.values(&pl, r);
        let g = Self::plane_gradients(&pl);
        let e: [[Matrix3x4<f64>; NP]; 4] = std::array::from_fn(|k| {
            let h = m[k].cross_matrix();
            std::array::from_fn(|p| h * dp[k][p])
        });
        let gl: [SMatrix<f64, 1, NP>; 4] =
            std::array::from_fn(|k| chain(&self.grad_log_eta[k], dp[k]));
        self.chain_planes(&g, &e, r, Some(&gl), jac);
    }

    /// `d R4 / d m̃_k` for the four views (81x3 each); for pixels multiply the first two
    /// columns by the normalization scale `s`.
    ///
    /// Example: [the module's](crate::gc::quadrilinear#example).
    pub fn point_jacobian(&self, m: [&Vector3<f64>; 4]) -> [SMatrix<f64, 81, 3>; 4] {
        let pl = self.planes(m);
        let mut r = SVector::zeros();
        self.values(&pl, &mut r);
        let g = Self::plane_gradients(&pl);
        let e: [[Matrix3x4<f64>; 3]; 4] = std::array::from_fn(|k| {
            std::array::from_fn(|i| Vector3::ith(i, 1.0).cross_matrix() * self.p[k])
        });
        let mut out = [SMatrix::<f64, 81, 3>::zeros(); 4];
        self.chain_planes(&g, &e, &r, None, &mut out);
        out
    }

    /// `L_GB-4 = Σ_j ||R4(j)||²` (eq. 24) over the given joints.
    ///
    /// Example: [the module's](crate::gc::quadrilinear#example).
    pub fn loss<'a>(&self, joints: impl IntoIterator<Item = [&'a Vector3<f64>; 4]>) -> f64 {
        joints
            .into_iter()
            .map(|m| self.residuals(m).norm_squared())
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gc::testing::{pack, random_generic_cameras, random_point, rank, unpack};
    use crate::gc::view::identity_derivatives;
    use crate::numdiff::assert_jacobian;
    use nalgebra::DVector;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn residuals_equal_the_macaulay_matrix_on_the_segre_vector() {
        let mut rng = ChaCha8Rng::seed_from_u64(0x4b1);
        let p: [Matrix3x4<f64>; 4] = random_generic_cameras(&mut rng);
        let gb = Gb4::new([&p[0], &p[1], &p[2], &p[3]]).expect("generic");
        let m4 = macaulay(gb.quadrifocal());
        assert!((m4.norm() - gb.eta()).abs() < 1e-12 * gb.eta());
        let m: [Vector3<f64>; 4] =
            std::array::from_fn(|_| Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0)));
        let mr = [&m[0], &m[1], &m[2], &m[3]];
        let s = segre(mr);
        let direct = &m4 * DVector::from_column_slice(s.as_slice()) / m4.norm();
        let r = gb.residuals(mr);
        assert!((direct - DVector::from_column_slice(r.as_slice())).amax() < 1e-13);
        assert!(r.amax() > 1e-3);
        let inc = quadrifocal::incidence(gb.quadrifocal(), mr) / gb.eta();
        assert!((inc - r).amax() < 1e-13);
    }

    #[test]
    fn macaulay_rank_is_fifty_and_sixteen_per_point() {
        let mut rng = ChaCha8Rng::seed_from_u64(0x4b2);
        for _ in 0..3 {
            let p: [Matrix3x4<f64>; 4] = random_generic_cameras(&mut rng);
            let q = quadrifocal::from_projections([&p[0], &p[1], &p[2], &p[3]]);
            assert_eq!(rank(&macaulay(&q), 1e-10), 50);
            let random = Quadrifocal::from_fn(|_, _| rng.random_range(-1.0..1.0));
            assert_eq!(rank(&macaulay(&random), 1e-10), 81);
            let x = random_point(&mut rng);
            let m = p.map(|pk| pk * x);
            let mut w = DMatrix::<f64>::zeros(81, 81);
            for col in 0..81 {
                let e = Quadrifocal::from_fn(|i, _| if i == col { 1.0 } else { 0.0 });
                w.set_column(
                    col,
                    &DVector::from_column_slice(
                        quadrifocal::incidence(&e, [&m[0], &m[1], &m[2], &m[3]]).as_slice(),
                    ),
                );
            }
            assert_eq!(rank(&w, 1e-10), 16);
        }
    }

    #[test]
    fn jacobians_match_central_differences() {
        let mut rng = ChaCha8Rng::seed_from_u64(0x4b3);
        let p: [Matrix3x4<f64>; 4] = random_generic_cameras(&mut rng);
        let m: [Vector3<f64>; 4] =
            std::array::from_fn(|_| Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0)));
        let mr = [&m[0], &m[1], &m[2], &m[3]];
        let gb = Gb4::new([&p[0], &p[1], &p[2], &p[3]]).expect("generic");
        let id = identity_derivatives();
        let mut r = SVector::<f64, 81>::zeros();
        let mut jac = [SMatrix::<f64, 81, 12>::zeros(); 4];
        gb.residuals_and_jacobian(mr, [&id, &id, &id, &id], &mut r, &mut jac);
        assert!((r - gb.residuals(mr)).amax() < 1e-15);
        let mut a = DMatrix::zeros(81, 48);
        for (k, jk) in jac.iter().enumerate() {
            a.view_mut((0, 12 * k), (81, 12)).copy_from(jk);
        }
        let x = pack(&p);
        let f = |x: &DVector<f64>| {
            let q: [Matrix3x4<f64>; 4] = unpack(x);
            let g = Gb4::new([&q[0], &q[1], &q[2], &q[3]]).expect("generic");
            DVector::from_column_slice(g.residuals(mr).as_slice())
        };
        assert_jacobian(f, &x, &a, 1e-7);

        let pj = gb.point_jacobian(mr);
        let mut a = DMatrix::zeros(81, 12);
        for (k, jk) in pj.iter().enumerate() {
            a.view_mut((0, 3 * k), (81, 3)).copy_from(jk);
        }
        let xm = DVector::from_iterator(12, m.iter().flat_map(|v| v.iter().copied()));
        let f = |x: &DVector<f64>| {
            let v: [Vector3<f64>; 4] =
                std::array::from_fn(|k| Vector3::new(x[3 * k], x[3 * k + 1], x[3 * k + 2]));
            DVector::from_column_slice(gb.residuals([&v[0], &v[1], &v[2], &v[3]]).as_slice())
        };
        assert_jacobian(f, &xm, &a, 1e-8);
    }

    #[test]
    fn vanishes_on_projections_and_is_invariant_to_camera_scale() {
        let mut rng = ChaCha8Rng::seed_from_u64(0x4b4);
        for _ in 0..10 {
            let p: [Matrix3x4<f64>; 4] = random_generic_cameras(&mut rng);
            let gb = Gb4::new([&p[0], &p[1], &p[2], &p[3]]).expect("generic");
            let lam: [f64; 4] = std::array::from_fn(|k| {
                let v = rng.random_range(0.2..5.0);
                if k % 3 == 0 { -v } else { v }
            });
            let ps: [Matrix3x4<f64>; 4] = std::array::from_fn(|k| p[k] * lam[k]);
            let gs = Gb4::new([&ps[0], &ps[1], &ps[2], &ps[3]]).expect("generic");
            let x = random_point(&mut rng);
            let m = p.map(|pk| pk * x).map(|v| v / v.z);
            assert!(gb.residuals([&m[0], &m[1], &m[2], &m[3]]).amax() < 1e-12);
            let off = m[1] + Vector3::new(-0.03, 0.0, 0.0);
            let r = gb.residuals([&m[0], &off, &m[2], &m[3]]);
            assert!(r.norm() > 1e-4);
            let sign = lam.iter().product::<f64>().signum();
            assert!((gs.residuals([&m[0], &off, &m[2], &m[3]]) * sign - r).amax() < 1e-12);
        }
    }
}
