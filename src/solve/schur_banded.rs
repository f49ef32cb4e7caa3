//! The Schur complement when smoothness residuals couple neighbouring point groups: `H_pp`
//! is then block tridiagonal (groups of two consecutive frames; a second difference over
//! `t-1, t, t+1` touches at most two neighbouring groups), and is eliminated by the block
//! Cholesky factorization `H_pp + λ D_p = L Lᵀ`, `L` block lower bidiagonal with diagonal
//! blocks `L_g` and sub-diagonal blocks `C_g = B_g L_{g-1}⁻ᵀ` (`B_g` the coupling of groups
//! `g` and `g-1`), `L_g L_gᵀ = A_g - C_g C_gᵀ`. Then `Y = L⁻¹ H_pc`, `z = L⁻¹ g_p` by a
//! forward sweep, `S = H_cc - YᵀY`, `rhs = g_c - Yᵀz`, and `δp = -L⁻ᵀ (z + Y δc)` by a
//! backward sweep.
//!
//! The sweep is sequential over groups and keeps `Y` (dense over the reduced parameters) for
//! every group: this path suits the standard rigs; a dome with smoothness needs
//! `3 · points · reduced parameters` doubles.

use super::parameterization::ColumnMap;
use super::problem::{Problem, State};
use super::robust_scaling::Corrector;
use super::schur::{GroupSystem, Reduced, add_camera_terms, clamp_diagonal};
use super::smoothness::{self, COEFFS};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{cholesky_in_place, cholesky_in_place_scratch};
use faer::linalg::triangular_solve::{
    solve_lower_triangular_in_place, solve_upper_triangular_in_place,
};
use faer::{MatMut, MatRef, Par};
use nalgebra::{DMatrix, DVector, Vector3};

/// The lower Cholesky factor `L` of `a = L Lᵀ` (faer, in place; the strict upper triangle
/// zeroed), `None` when `a` is not positive definite.
fn cholesky(mut a: DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = a.nrows();
    let mut buffer = MemBuffer::new(cholesky_in_place_scratch::<f64>(
        n,
        Par::Seq,
        Default::default(),
    ));
    let view = MatMut::from_column_major_slice_mut(a.as_mut_slice(), n, n);
    cholesky_in_place(
        view,
        Default::default(),
        Par::Seq,
        MemStack::new(&mut buffer),
        Default::default(),
    )
    .ok()?;
    a.fill_upper_triangle(0.0, 1);
    (0..n).all(|i| a[(i, i)].is_finite()).then_some(a)
}

/// `L` as a faer view.
fn view(l: &DMatrix<f64>) -> MatRef<'_, f64> {
    MatRef::from_column_major_slice(l.as_slice(), l.nrows(), l.ncols())
}

/// `B ← L⁻¹ B` in place (faer).
fn solve_lower(l: &DMatrix<f64>, b: &mut DMatrix<f64>) {
    let (r, c) = b.shape();
    if r * c > 0 {
        let rhs = MatMut::from_column_major_slice_mut(b.as_mut_slice(), r, c);
        solve_lower_triangular_in_place(view(l), rhs, Par::Seq);
    }
}

/// `x ← L⁻ᵀ x` in place (faer).
fn solve_lower_transpose(l: &DMatrix<f64>, x: &mut DVector<f64>) {
    let n = x.len();
    if n > 0 {
        let rhs = MatMut::from_column_major_slice_mut(x.as_mut_slice(), n, 1);
        solve_upper_triangular_in_place(view(l).transpose(), rhs, Par::Seq);
    }
}

/// What the backward sweep needs of one group.
struct Group {
    l: DMatrix<f64>,
    c: Option<DMatrix<f64>>,
    z: DVector<f64>,
    y: DMatrix<f64>,
    dp: DVector<f64>,
    gp: DVector<f64>,
}

/// The factorization kept between [`reduce`] and [`back_substitute`].
#[derive(Default)]
pub(crate) struct BandedCache {
    groups: Vec<Group>,
}

/// Linearizes every family and eliminates the points with damping `λ` (see the module docs).
pub(crate) fn reduce(
    problem: &Problem,
    state: &State,
    maps: &[ColumnMap],
    lambda: f64,
    cache: &mut BandedCache,
) -> Reduced {
    let n = problem.layout.num_reduced;
    let mut red = Reduced::zeros(n);
    cache.groups.clear();
    let Some(m) = problem.smoothness else {
        red.ok = false;
        return red;
    };
    let mut sys = GroupSystem::default();
    for g in 0..problem.groups.len() {
        sys.build(problem, state, maps, g, true);
        let n3 = sys.n3;
        let range = problem.groups[g].clone();
        let prev = if g > 0 {
            problem.groups[g - 1].clone()
        } else {
            0..0
        };
        let mut a = DMatrix::from_column_slice(n3, n3, &sys.hpp);
        let mut gp = DVector::from_column_slice(&sys.gp);
        let terms = &problem.smooth_index[problem.smooth_start[g]..problem.smooth_start[g + 1]];
        let linked = g > 0
            && terms
                .iter()
                .any(|&t| problem.smooth_terms[t].groups == [g - 1, g]);
        let mut b = DMatrix::zeros(
            if linked { n3 } else { 0 },
            if linked { 3 * prev.len() } else { 0 },
        );
        for &t in terms {
            let term = problem.smooth_terms[t];
            let x = |k: usize| state.points[term.p[k]];
            let r = smoothness::residual(&x(0), &x(1), &x(2), m.sigma);
            let mut rr = [r.x, r.y, r.z];
            // 3 x 9, column-major: column 3k + d is c_k / σ e_d.
            let mut jac = [0.0; 27];
            for (k, c) in COEFFS.iter().enumerate() {
                for d in 0..3 {
                    jac[(3 * k + d) * 3 + d] = c / m.sigma;
                }
            }
            let sq = r.norm_squared();
            Corrector::new(sq, m.loss.evaluate(sq), m.weight).apply(&mut rr, &mut jac);
            let col = |q: usize| &jac[3 * q..3 * q + 3];
            let dot =
                |p: usize, q: usize| col(p).iter().zip(col(q)).map(|(u, v)| u * v).sum::<f64>();
            for ka in 0..3 {
                let pa = term.p[ka];
                if !range.contains(&pa) {
                    continue;
                }
                let ra = 3 * (pa - range.start);
                for xa in 0..3 {
                    gp[ra + xa] += col(3 * ka + xa)
                        .iter()
                        .zip(&rr)
                        .map(|(u, v)| u * v)
                        .sum::<f64>();
                    for kb in 0..3 {
                        let pb = term.p[kb];
                        for xb in 0..3 {
                            let v = dot(3 * ka + xa, 3 * kb + xb);
                            if range.contains(&pb) {
                                a[(ra + xa, 3 * (pb - range.start) + xb)] += v;
                            } else if linked && prev.contains(&pb) {
                                b[(ra + xa, 3 * (pb - prev.start) + xb)] += v;
                            }
                        }
                    }
                }
            }
        }
        red.gradient_max = red.gradient_max.max(gp.amax());
        let dp = DVector::from_iterator(n3, (0..n3).map(|i| clamp_diagonal(a[(i, i)])));
        for i in 0..n3 {
            a[(i, i)] += lambda * dp[i];
        }
        // H_pc over the global columns, and the camera side of the group.
        let mut w = DMatrix::zeros(n3, n);
        for (c, &gc) in sys.cols.iter().enumerate() {
            for r in 0..n3 {
                w[(r, gc)] += sys.w[r + n3 * c];
            }
        }
        red.scatter_vectors(&sys.cols, &sys.gc, &sys.gc, &sys.hcc);
        for &(cam, off) in &sys.cam_offset {
            red.scatter_block(&sys.cols, &sys.hcc, off, maps[cam].cols.len());
        }
        for &(_, off) in &sys.bone_offset {
            red.scatter_block(&sys.cols, &sys.hcc, off, 1);
        }
        let mut zsrc = gp.clone();
        let c = if linked {
            let Some(p) = cache.groups.last() else {
                red.ok = false;
                return red;
            };
            // C Lᵀ_{g-1} = B.
            let mut ct = b.transpose();
            solve_lower(&p.l, &mut ct);
            let c = ct.transpose();
            a -= &c * c.transpose();
            w -= &c * &p.y;
            zsrc -= &c * &p.z;
            Some(c)
        } else {
            None
        };
        let Some(l) = cholesky(a) else {
            red.ok = false;
            return red;
        };
        let (mut y, mut z) = (w, DMatrix::from_column_slice(n3, 1, zsrc.as_slice()));
        solve_lower(&l, &mut y);
        solve_lower(&l, &mut z);
        let z = DVector::from_column_slice(z.as_slice());
        red.s -= y.transpose() * &y;
        red.rhs -= y.transpose() * &z;
        cache.groups.push(Group { l, c, z, y, dp, gp });
    }
    add_camera_terms(problem, state, maps, &mut red);
    red.symmetrize();
    red.gradient_max = red.gradient_max.max(red.gc.amax());
    red
}

/// The backward sweep `δp = -L⁻ᵀ (z + Y δc)`, with `Σ δpᵀ g_p` and `Σ D_p δp²`.
pub(crate) fn back_substitute(
    cache: &BandedCache,
    delta_c: &[f64],
) -> Option<(Vec<Vector3<f64>>, f64, f64)> {
    let dc = DVector::from_column_slice(delta_c);
    let ng = cache.groups.len();
    let mut x: Vec<DVector<f64>> = vec![DVector::zeros(0); ng];
    for g in (0..ng).rev() {
        let grp = &cache.groups[g];
        let mut v = &grp.z + &grp.y * &dc;
        if let Some(next) = cache.groups.get(g + 1) {
            if let Some(c) = &next.c {
                v -= c.transpose() * &x[g + 1];
            }
        }
        solve_lower_transpose(&grp.l, &mut v);
        if !v.iter().all(|e| e.is_finite()) {
            return None;
        }
        x[g] = v;
    }
    let mut out = Vec::new();
    let (mut dg, mut dd) = (0.0, 0.0);
    for (grp, xg) in cache.groups.iter().zip(&x) {
        let d = -xg;
        dg += d.dot(&grp.gp);
        dd += d
            .iter()
            .zip(grp.dp.iter())
            .map(|(v, p)| p * v * v)
            .sum::<f64>();
        out.extend((0..d.len() / 3).map(|k| Vector3::new(d[3 * k], d[3 * k + 1], d[3 * k + 2])));
    }
    Some((out, dg, dd))
}
