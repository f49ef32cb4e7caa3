//! The Schur complement on the point blocks (Triggs et al. 2000, section 6.1; Ceres'
//! `SchurEliminator`): with the damped normal equations
//! `[[H_cc, H_cp], [H_pc, H_pp]] [δc; δp] = -[g_c; g_p]`, the points are eliminated group by
//! group, `S = H_cc - H_cp H_pp⁻¹ H_pc`, `S δc = -(g_c - H_cp H_pp⁻¹ g_p)`, then
//! `δp = -H_pp⁻¹ (g_p + H_pc δc)`.
//!
//! A group is one point (a 3x3 block of `H_pp`) when only reprojection touches points, or one
//! frame (a 3J x 3J block) when bone-length residuals couple the joints of a frame; the bone
//! lengths are reduced-system parameters like the cameras, so `H_pp` stays block diagonal.
//! Groups are linearized in parallel (rayon) in a fixed number of chunks, whose partial sums of
//! `S` are added in chunk order (the same bits on any number of threads), with per-chunk
//! scratch buffers (no allocation per group). Jacobians are evaluated on the fly
//! and not stored, so the memory is that of `S` and the state; the back-substitution
//! re-evaluates them.

use super::bone_length;
use super::parameterization::{ColumnMap, FULL_CAMERA_PARAMS, PROJECTION_PARAMS};
use super::problem::{Problem, State};
use super::robust_scaling::Corrector;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{cholesky_in_place, cholesky_in_place_scratch};
use faer::linalg::triangular_solve::{
    solve_lower_triangular_in_place, solve_upper_triangular_in_place,
};
use faer::{MatMut, MatRef, Par};
use nalgebra::{DMatrix, DVector, Vector3};
use rayon::prelude::*;

/// Ceres' bounds on the Levenberg-Marquardt diagonal `D = diag(JᵀJ)`.
const MIN_DIAGONAL: f64 = 1e-6;
const MAX_DIAGONAL: f64 = 1e32;

pub(crate) fn clamp_diagonal(d: f64) -> f64 {
    d.clamp(MIN_DIAGONAL, MAX_DIAGONAL)
}

/// The normal equations of one point group over its `n3 = 3 n` point unknowns and the `m`
/// reduced parameters `cols` it touches, column-major, in reusable buffers.
#[derive(Default)]
pub(super) struct GroupSystem {
    pub(super) n3: usize,
    pub(super) cols: Vec<usize>,
    pub(super) cam_offset: Vec<(usize, usize)>,
    pub(super) bone_offset: Vec<(usize, usize)>,
    /// `H_pp` (`n3 x n3`), then its damped Cholesky factor (lower).
    pub(super) hpp: Vec<f64>,
    /// `clamp(diag H_pp)`.
    pub(super) dp: Vec<f64>,
    pub(super) gp: Vec<f64>,
    /// `H_pc` (`n3 x m`), then `L⁻¹ H_pc`.
    pub(super) w: Vec<f64>,
    /// `H_cc` (`m x m`).
    pub(super) hcc: Vec<f64>,
    pub(super) gc: Vec<f64>,
    pub(super) jac: Vec<f64>,
    /// faer's scratch for the Cholesky factorization, and the order it was sized for.
    scratch: Option<(usize, MemBuffer)>,
}

impl GroupSystem {
    /// Linearizes group `g`. Without `camera_side`, `H_cc` and `g_c` are not accumulated.
    pub(super) fn build(
        &mut self,
        problem: &Problem,
        state: &State,
        maps: &[ColumnMap],
        g: usize,
        camera_side: bool,
    ) {
        let range = problem.groups[g].clone();
        let n3 = 3 * range.len();
        self.n3 = n3;
        self.cols.clear();
        self.cam_offset.clear();
        self.bone_offset.clear();
        for i in range.clone() {
            for o in problem.observations(i) {
                if !self.cam_offset.iter().any(|&(c, _)| c == o.camera) {
                    self.cam_offset.push((o.camera, self.cols.len()));
                    self.cols.extend_from_slice(&maps[o.camera].cols);
                }
            }
        }
        let bones = &problem.bone_terms[problem.bone_start[g]..problem.bone_start[g + 1]];
        for t in bones {
            if let Some(gl) = problem.layout.bones[t.bone] {
                if !self.bone_offset.iter().any(|&(b, _)| b == t.bone) {
                    self.bone_offset.push((t.bone, self.cols.len()));
                    self.cols.push(gl);
                }
            }
        }
        let m = self.cols.len();
        reset(&mut self.hpp, n3 * n3);
        reset(&mut self.gp, n3);
        reset(&mut self.w, n3 * m);
        if camera_side {
            reset(&mut self.hcc, m * m);
            reset(&mut self.gc, m);
        }
        let loss = problem.reprojection.loss;
        for (li, i) in range.clone().enumerate() {
            let p = 3 * li;
            for o in problem.observations(i) {
                let lin = problem.linearize_observation(state, i, o);
                let map = &maps[o.camera];
                let nc = map.cols.len();
                // [E | F], 2 rows, column-major.
                reset(&mut self.jac, 2 * (3 + nc));
                self.jac[..6].copy_from_slice(&lin.d_point);
                map.apply(&lin.d_camera, 2, FULL_CAMERA_PARAMS, &mut self.jac[6..]);
                let mut r = lin.r;
                let sq = r[0] * r[0] + r[1] * r[1];
                Corrector::new(sq, loss.evaluate(sq), problem.obs_weight(o))
                    .apply(&mut r, &mut self.jac);
                let off = self
                    .cam_offset
                    .iter()
                    .find(|&&(c, _)| c == o.camera)
                    .map_or(0, |&(_, k)| k);
                let j = &self.jac;
                let dot = |a: usize, b: usize| j[2 * a] * j[2 * b] + j[2 * a + 1] * j[2 * b + 1];
                for a in 0..3 {
                    self.gp[p + a] += j[2 * a] * r[0] + j[2 * a + 1] * r[1];
                    for b in 0..3 {
                        self.hpp[(p + a) + n3 * (p + b)] += dot(a, b);
                    }
                }
                for b in 0..nc {
                    let col = off + b;
                    for a in 0..3 {
                        self.w[(p + a) + n3 * col] += dot(a, 3 + b);
                    }
                }
                if camera_side {
                    for a in 0..nc {
                        self.gc[off + a] += j[2 * (3 + a)] * r[0] + j[2 * (3 + a) + 1] * r[1];
                        for b in 0..=a {
                            let v = dot(3 + a, 3 + b);
                            self.hcc[(off + a) + m * (off + b)] += v;
                            if a != b {
                                self.hcc[(off + b) + m * (off + a)] += v;
                            }
                        }
                    }
                }
            }
        }
        if let Some(bs) = &problem.bones {
            let base = range.start;
            for t in bones {
                let lin = bone_length::linearize(
                    &state.points[t.a],
                    &state.points[t.b],
                    state.bone_lengths[t.bone],
                    bs.sigma,
                );
                let free = self
                    .bone_offset
                    .iter()
                    .find(|&&(b, _)| b == t.bone)
                    .map(|&(_, k)| k);
                // Jacobian [d_a (3), d_b (3), d_L (1)].
                let mut jac = [0.0; 7];
                for k in 0..3 {
                    jac[k] = lin.d_a[k];
                    jac[3 + k] = -lin.d_a[k];
                }
                jac[6] = lin.d_length;
                let mut r = [lin.r];
                let sq = lin.r * lin.r;
                Corrector::new(sq, bs.loss.evaluate(sq), bs.weight).apply(&mut r, &mut jac);
                let rows = [3 * (t.a - base), 3 * (t.b - base)];
                for (ka, &pa) in rows.iter().enumerate() {
                    for x in 0..3 {
                        let ja = jac[3 * ka + x];
                        self.gp[pa + x] += ja * r[0];
                        for (kb, &pb) in rows.iter().enumerate() {
                            for y in 0..3 {
                                self.hpp[(pa + x) + n3 * (pb + y)] += ja * jac[3 * kb + y];
                            }
                        }
                        if let Some(f) = free {
                            self.w[(pa + x) + n3 * f] += ja * jac[6];
                        }
                    }
                }
                if let (Some(f), true) = (free, camera_side) {
                    self.hcc[f + m * f] += jac[6] * jac[6];
                    self.gc[f] += jac[6] * r[0];
                }
            }
        }
    }

    /// Replaces `H_pp` by the Cholesky factor of `H_pp + λ D_p` (lower triangle, column-major);
    /// `false` when not positive definite.
    pub(super) fn factor(&mut self, lambda: f64) -> bool {
        let n = self.n3;
        reset(&mut self.dp, n);
        for i in 0..n {
            self.dp[i] = clamp_diagonal(self.hpp[i + n * i]);
            self.hpp[i + n * i] += lambda * self.dp[i];
        }
        if self.scratch.as_ref().is_none_or(|(m, _)| *m != n) {
            let req = cholesky_in_place_scratch::<f64>(n, Par::Seq, Default::default());
            self.scratch = Some((n, MemBuffer::new(req)));
        }
        let Some((_, buffer)) = self.scratch.as_mut() else {
            return false;
        };
        let a = MatMut::from_column_major_slice_mut(&mut self.hpp[..n * n], n, n);
        cholesky_in_place(
            a,
            Default::default(),
            Par::Seq,
            MemStack::new(buffer),
            Default::default(),
        )
        .is_ok()
            && (0..n).all(|i| self.hpp[i + n * i].is_finite())
    }

    /// The factor `L` of [`GroupSystem::factor`], as a faer view.
    fn factor_ref(&self) -> MatRef<'_, f64> {
        MatRef::from_column_major_slice(&self.hpp[..self.n3 * self.n3], self.n3, self.n3)
    }

    /// `X ← L⁻¹ X` for the `n3 x k` column-major block `X` (`x.len() = k n3`).
    pub(super) fn forward_columns(&self, x: &mut [f64]) {
        let n = self.n3;
        if n == 0 || x.is_empty() {
            return;
        }
        let k = x.len() / n;
        let rhs = MatMut::from_column_major_slice_mut(&mut x[..n * k], n, k);
        solve_lower_triangular_in_place(self.factor_ref(), rhs, Par::Seq);
    }
}

fn reset(v: &mut Vec<f64>, n: usize) {
    v.clear();
    v.resize(n, 0.0);
}

/// The reduced system at one linearization.
pub(crate) struct Reduced {
    /// `S` without the camera-side damping (add `λ D_c`).
    pub s: DMatrix<f64>,
    /// `g_c - H_cp (H_pp + λ D_p)⁻¹ g_p`.
    pub rhs: DVector<f64>,
    /// `g_c`, the undamped gradient of the reduced parameters.
    pub gc: DVector<f64>,
    /// `diag(H_cc)`.
    pub diag: DVector<f64>,
    /// Largest gradient entry, points included.
    pub gradient_max: f64,
    /// Whether every point block was positive definite.
    pub ok: bool,
}

impl Reduced {
    pub(super) fn zeros(n: usize) -> Self {
        Self {
            s: DMatrix::zeros(n, n),
            rhs: DVector::zeros(n),
            gc: DVector::zeros(n),
            diag: DVector::zeros(n),
            gradient_max: 0.0,
            ok: true,
        }
    }

    fn add(mut self, o: Self) -> Self {
        self.s += o.s;
        self.rhs += o.rhs;
        self.gc += o.gc;
        self.diag += o.diag;
        self.gradient_max = self.gradient_max.max(o.gradient_max);
        self.ok &= o.ok;
        self
    }

    /// Adds a symmetric local block `h` (`m x m`, column-major; only its lower triangle is
    /// read) into the lower triangle of `S`, with `g_c`, `rhs` and `diag(H_cc)` entries.
    pub(super) fn scatter(
        &mut self,
        cols: &[usize],
        h: &[f64],
        hcc: &[f64],
        g: &[f64],
        rhs: &[f64],
    ) {
        let m = cols.len();
        for (a, &ga) in cols.iter().enumerate() {
            self.gc[ga] += g[a];
            self.rhs[ga] += rhs[a];
            self.diag[ga] += hcc[a + m * a];
            for (b, &gb) in cols[..=a].iter().enumerate() {
                let v = h[a + m * b];
                let (i, j) = if ga >= gb { (ga, gb) } else { (gb, ga) };
                // Two local entries (a, b) and (b, a) land on one diagonal entry when shared
                // parameters make ga == gb.
                self.s[(i, j)] += if a != b && ga == gb { 2.0 * v } else { v };
            }
        }
    }

    /// Adds `g_c`, `rhs` and `diag(H_cc)` of a group over its global columns.
    pub(super) fn scatter_vectors(&mut self, cols: &[usize], g: &[f64], rhs: &[f64], hcc: &[f64]) {
        let m = cols.len();
        for (a, &ga) in cols.iter().enumerate() {
            self.gc[ga] += g[a];
            self.rhs[ga] += rhs[a];
            self.diag[ga] += hcc[a + m * a];
        }
    }

    /// Adds the diagonal block `h[off..off+len, off..off+len]` of a local `m x m` matrix
    /// (`m = cols.len()`) into the lower triangle of `S`.
    pub(super) fn scatter_block(&mut self, cols: &[usize], h: &[f64], off: usize, len: usize) {
        let m = cols.len();
        for a in off..off + len {
            let ga = cols[a];
            for b in off..=a {
                let gb = cols[b];
                let v = h[a + m * b];
                let (i, j) = if ga >= gb { (ga, gb) } else { (gb, ga) };
                self.s[(i, j)] += if a != b && ga == gb { 2.0 * v } else { v };
            }
        }
    }

    /// Copies the lower triangle of `S` to the upper.
    pub(super) fn symmetrize(&mut self) {
        let n = self.s.nrows();
        for j in 0..n {
            for i in j + 1..n {
                self.s[(j, i)] = self.s[(i, j)];
            }
        }
    }
}

/// Rows of `Y = L⁻¹ H_pc` of several groups, spread over the global columns, so that their
/// contribution `-YᵀY` to `S` is one matrix product (SIMD, cache friendly) instead of a
/// scatter of every group's `m x m` block.
#[derive(Default)]
struct RowBuffer {
    b: DMatrix<f64>,
    used: usize,
}

/// Reduced-system size from which the flush uses faer's triangular product (below, the
/// call overhead dominates and nalgebra's full product is faster; measured on the standard
/// scene, n = 21, and the dome, n = 210).
const FAER_FROM: usize = 64;

/// Rows per flush of the [`RowBuffer`].
const ROW_BLOCK: usize = 192;

impl RowBuffer {
    /// Adds the `n3` rows of `y` (`n3 x cols.len()`, column-major); flushes first if full.
    /// The buffer holds `Bᵀ` (`n x rows`), so that each row of `Y` is one contiguous column.
    fn push(&mut self, cols: &[usize], y: &[f64], n3: usize, s: &mut DMatrix<f64>) {
        let n = s.nrows();
        if self.b.nrows() != n || self.b.ncols() < n3 {
            self.flush(s);
            self.b = DMatrix::zeros(n, ROW_BLOCK.max(n3));
        }
        if self.used + n3 > self.b.ncols() {
            self.flush(s);
        }
        let buf = self.b.as_mut_slice();
        for r in 0..n3 {
            let col = &mut buf[(self.used + r) * n..(self.used + r + 1) * n];
            for (a, &ga) in cols.iter().enumerate() {
                col[ga] += y[r + n3 * a];
            }
        }
        self.used += n3;
    }

    /// `S -= BᵀB` over the used rows (lower triangle only with faer's triangular product for
    /// large systems), then clears them.
    fn flush(&mut self, s: &mut DMatrix<f64>) {
        use faer::linalg::matmul::triangular::{BlockStructure, matmul};
        if self.used == 0 {
            return;
        }
        let n = s.nrows();
        if n < FAER_FROM {
            let bt = self.b.columns(0, self.used);
            s.gemm(-1.0, &bt, &bt.transpose(), 1.0);
        } else {
            let bt = faer::MatRef::from_column_major_slice(self.b.as_slice(), n, self.b.ncols())
                .subcols(0, self.used);
            let dst = faer::MatMut::from_column_major_slice_mut(s.as_mut_slice(), n, n);
            matmul(
                dst,
                BlockStructure::TriangularLower,
                faer::Accum::Add,
                bt,
                BlockStructure::Rectangular,
                bt.transpose(),
                BlockStructure::Rectangular,
                -1.0,
                faer::Par::Seq,
            );
        }
        self.b.columns_mut(0, self.used).fill(0.0);
        self.used = 0;
    }
}

/// Per-chunk scratch of the reduction.
#[derive(Default)]
struct Scratch {
    sys: GroupSystem,
    rhs: Vec<f64>,
    rows: RowBuffer,
}

/// What the back-substitution needs of each group, kept from the reduction when it fits in
/// [`CACHE_BUDGET`]: per group `[L (n3²) | D_p (n3) | g_p (n3) | z = L⁻¹ g_p (n3) |
/// Y = L⁻¹ H_pc (n3 m)]`, so that `δp = -L⁻ᵀ (z + Y δc)`.
#[derive(Default)]
pub(crate) struct ChunkCache {
    data: Vec<f64>,
    cols: Vec<usize>,
    /// `(data offset, cols offset, n3, m)` per group.
    entries: Vec<(usize, usize, usize, usize)>,
}

/// Most `f64`s kept for the back-substitution (128 MiB); above, it re-linearizes instead.
const CACHE_BUDGET: usize = 16 << 20;

/// Parallel chunks of groups, whatever the number of threads: each chunk's partial sums are
/// added in chunk order, so the reduced system is the same to the bit on any machine (chunks
/// that followed the thread count made a run on 2 threads round differently from one on 16).
/// 64 chunks keep 16 threads busy with 4 each.
const CHUNKS: usize = 64;

/// Groups per parallel chunk.
fn chunk_len(groups: usize) -> usize {
    groups.div_ceil(CHUNKS).max(1)
}

/// Most free parameters of one camera (the columns of a [`ColumnMap`]).
const MAX_CAMERA_COLS: usize = FULL_CAMERA_PARAMS;

/// One camera's `J_cᵀ J_c` (lower triangle, `MAX_CAMERA_COLS` leading dimension) and
/// `J_cᵀ r`, summed over the observations of a chunk before they go into `S`.
#[derive(Clone)]
struct CameraBlockSums {
    h: [f64; MAX_CAMERA_COLS * MAX_CAMERA_COLS],
    g: [f64; MAX_CAMERA_COLS],
}

impl Default for CameraBlockSums {
    fn default() -> Self {
        Self {
            h: [0.0; MAX_CAMERA_COLS * MAX_CAMERA_COLS],
            g: [0.0; MAX_CAMERA_COLS],
        }
    }
}

impl CameraBlockSums {
    /// Adds the sums into `red` over the camera's global columns `cols` (two local entries
    /// on one global diagonal entry when shared parameters make them equal).
    fn scatter(&self, cols: &[usize], red: &mut Reduced) {
        for (b, &gb) in cols.iter().enumerate() {
            red.gc[gb] += self.g[b];
            red.rhs[gb] += self.g[b];
            red.diag[gb] += self.h[b + MAX_CAMERA_COLS * b];
            for (a, &ga) in cols.iter().enumerate().skip(b) {
                let v = self.h[a + MAX_CAMERA_COLS * b];
                let (ri, rj) = if ga >= gb { (ga, gb) } else { (gb, ga) };
                red.s[(ri, rj)] += if a != b && ga == gb { 2.0 * v } else { v };
            }
        }
    }
}

/// Eliminates one point (a group of one, no bone terms) into `red`, fixed-size throughout:
/// the camera blocks `J_cᵀ J_c` go straight into `S`, `Y = L⁻¹ H_pc` and `z = L⁻¹ g_p` are
/// written into the cache entry (`data`, `[L | D_p | g_p | z | Y]` as for the general
/// groups) or into `scratch` when nothing is kept. `false` on a block that is not positive
/// definite.
#[allow(clippy::too_many_arguments)]
fn eliminate_point(
    problem: &Problem,
    state: &State,
    maps: &[ColumnMap],
    i: usize,
    lambda: f64,
    red: &mut Reduced,
    blocks: &mut [CameraBlockSums],
    cols: &mut Vec<usize>,
    data: &mut Vec<f64>,
) -> bool {
    let loss = problem.reprojection.loss;
    let obs = problem.observations(i);
    cols.clear();
    for o in obs {
        cols.extend_from_slice(&maps[o.camera].cols);
    }
    let m = cols.len();
    let start = data.len();
    data.resize(start + 18 + 3 * m, 0.0);
    let (head, y) = data[start..].split_at_mut(18);
    let mut h = [0.0f64; 6]; // lower triangle of H_pp: 00, 10, 20, 11, 21, 22
    let mut gp = [0.0f64; 3];
    let mut off = 0;
    let mut jac = [0.0f64; 2 * (3 + MAX_CAMERA_COLS)];
    for o in obs {
        let lin = problem.linearize_observation(state, i, o);
        let map = &maps[o.camera];
        let nc = map.cols.len();
        let jac = &mut jac[..2 * (3 + nc)];
        jac[..6].copy_from_slice(&lin.d_point);
        map.apply(&lin.d_camera, 2, FULL_CAMERA_PARAMS, &mut jac[6..]);
        let mut r = lin.r;
        let sq = r[0] * r[0] + r[1] * r[1];
        Corrector::new(sq, loss.evaluate(sq), problem.obs_weight(o)).apply(&mut r, jac);
        let (jp, jc) = jac.split_at(6);
        let dot = |a: &[f64], b: &[f64]| a[0] * b[0] + a[1] * b[1];
        let p = [&jp[0..2], &jp[2..4], &jp[4..6]];
        for a in 0..3 {
            gp[a] += dot(p[a], &r);
        }
        h[0] += dot(p[0], p[0]);
        h[1] += dot(p[1], p[0]);
        h[2] += dot(p[2], p[0]);
        h[3] += dot(p[1], p[1]);
        h[4] += dot(p[2], p[1]);
        h[5] += dot(p[2], p[2]);
        for b in 0..nc {
            let cb = &jc[2 * b..2 * b + 2];
            let col = &mut y[3 * (off + b)..3 * (off + b) + 3];
            for a in 0..3 {
                col[a] = dot(p[a], cb);
            }
        }
        let blk = &mut blocks[o.camera];
        for b in 0..nc {
            let cb = &jc[2 * b..2 * b + 2];
            blk.g[b] += dot(cb, &r);
            for a in b..nc {
                blk.h[a + MAX_CAMERA_COLS * b] += dot(&jc[2 * a..2 * a + 2], cb);
            }
        }
        off += nc;
    }
    red.gradient_max = gp.iter().fold(red.gradient_max, |a, v| a.max(v.abs()));
    // Cholesky of H_pp + λ D_p, 3 x 3.
    let dp = [
        clamp_diagonal(h[0]),
        clamp_diagonal(h[3]),
        clamp_diagonal(h[5]),
    ];
    let (a00, a11, a22) = (
        h[0] + lambda * dp[0],
        h[3] + lambda * dp[1],
        h[5] + lambda * dp[2],
    );
    let l00 = a00.sqrt();
    let l10 = h[1] / l00;
    let l20 = h[2] / l00;
    let d1 = a11 - l10 * l10;
    let l11 = d1.sqrt();
    let l21 = (h[4] - l20 * l10) / l11;
    let d2 = a22 - l20 * l20 - l21 * l21;
    let l22 = d2.sqrt();
    if !(a00 > 0.0 && d1 > 0.0 && d2 > 0.0 && l00.is_finite() && l11.is_finite() && l22.is_finite())
    {
        data.truncate(start);
        return false;
    }
    let forward = |v: &mut [f64]| {
        v[0] /= l00;
        v[1] = (v[1] - l10 * v[0]) / l11;
        v[2] = (v[2] - l20 * v[0] - l21 * v[1]) / l22;
    };
    let mut z = gp;
    forward(&mut z);
    for (a, col) in y.chunks_exact_mut(3).enumerate() {
        forward(col);
        red.rhs[cols[a]] -= col[0] * z[0] + col[1] * z[1] + col[2] * z[2];
    }
    // [L (3 x 3, column-major lower) | D_p | g_p | z].
    head[..9].copy_from_slice(&[l00, l10, l20, 0.0, l11, l21, 0.0, 0.0, l22]);
    head[9..12].copy_from_slice(&dp);
    head[12..15].copy_from_slice(&gp);
    head[15..18].copy_from_slice(&z);
    true
}

/// Linearizes every family at `state` and eliminates the points with damping `λ`; with
/// `cache`, keeps the per-group factors for [`back_substitute`] (when they fit).
pub(crate) fn reduce(
    problem: &Problem,
    state: &State,
    maps: &[ColumnMap],
    lambda: f64,
    cache: &mut Vec<ChunkCache>,
) -> Reduced {
    reduce_with(problem, state, maps, lambda, cache, true)
}

/// [`reduce`], with the fixed-size path for groups of one point allowed or not.
fn reduce_with(
    problem: &Problem,
    state: &State,
    maps: &[ColumnMap],
    lambda: f64,
    cache: &mut Vec<ChunkCache>,
    fast: bool,
) -> Reduced {
    let n = problem.layout.num_reduced;
    let ng = problem.groups.len();
    let chunk = chunk_len(ng);
    // Upper bound of the cache size: every point with all its cameras' columns.
    let est: usize = problem
        .groups
        .iter()
        .map(|r| {
            let n3 = 3 * r.len();
            let m: usize = r
                .clone()
                .map(|i| problem.observations(i).len())
                .sum::<usize>()
                * FULL_CAMERA_PARAMS
                + problem.layout.bones.len();
            n3 * (n3 + 3 + m)
        })
        .sum();
    let keep = est <= CACHE_BUDGET;
    // Groups of one point without bone terms take the fixed-size path.
    let single = fast && problem.bones.is_none() && problem.groups.iter().all(|r| r.len() == 1);
    let starts: Vec<usize> = (0..ng).step_by(chunk).collect();
    // One cache per chunk, reused between calls (keeps its capacity: no page faults).
    cache.resize_with(starts.len(), ChunkCache::default);
    cache.truncate(starts.len());
    let parts: Vec<Reduced> = starts
        .par_iter()
        .zip(cache.par_iter_mut())
        .map(|(&g0, cc)| {
            let mut red = Reduced::zeros(n);
            cc.data.clear();
            cc.cols.clear();
            cc.entries.clear();
            let mut sc = Scratch::default();
            if single {
                let mut cols = Vec::new();
                let mut blocks = vec![CameraBlockSums::default(); maps.len()];
                for g in g0..(g0 + chunk).min(ng) {
                    let i = problem.groups[g].start;
                    let at = cc.data.len();
                    if !eliminate_point(
                        problem,
                        state,
                        maps,
                        i,
                        lambda,
                        &mut red,
                        &mut blocks,
                        &mut cols,
                        &mut cc.data,
                    ) {
                        red.ok = false;
                        continue;
                    }
                    let m = cols.len();
                    sc.rows
                        .push(&cols, &cc.data[at + 18..at + 18 + 3 * m], 3, &mut red.s);
                    if keep {
                        cc.entries.push((at, cc.cols.len(), 3, m));
                        cc.cols.extend_from_slice(&cols);
                    } else {
                        cc.data.truncate(at);
                    }
                }
                sc.rows.flush(&mut red.s);
                for (b, map) in blocks.iter().zip(maps) {
                    b.scatter(&map.cols, &mut red);
                }
                return red;
            }
            for g in g0..(g0 + chunk).min(ng) {
                let sys = &mut sc.sys;
                sys.build(problem, state, maps, g, true);
                red.gradient_max = sys.gp.iter().fold(red.gradient_max, |a, v| a.max(v.abs()));
                if !sys.factor(lambda) {
                    red.ok = false;
                    continue;
                }
                let (n3, m) = (sys.n3, sys.cols.len());
                // Y = L⁻¹ W, z = L⁻¹ g_p.
                let mut w = std::mem::take(&mut sys.w);
                sys.forward_columns(&mut w[..n3 * m]);
                let gp = if keep { sys.gp.clone() } else { Vec::new() };
                let mut z = std::mem::take(&mut sys.gp);
                sys.forward_columns(&mut z);
                // rhs = g_c - Yᵀ z; H_cc by camera blocks (it couples no two cameras).
                reset(&mut sc.rhs, m);
                for (a, r) in sc.rhs.iter_mut().enumerate() {
                    let ya = &w[a * n3..(a + 1) * n3];
                    *r = sys.gc[a] - ya.iter().zip(&z).map(|(x, y)| x * y).sum::<f64>();
                }
                red.scatter_vectors(&sys.cols, &sys.gc, &sc.rhs, &sys.hcc);
                for &(cam, off) in &sys.cam_offset {
                    red.scatter_block(&sys.cols, &sys.hcc, off, maps[cam].cols.len());
                }
                for &(_, off) in &sys.bone_offset {
                    red.scatter_block(&sys.cols, &sys.hcc, off, 1);
                }
                // -YᵀY goes through a buffer of rows in global columns, flushed by GEMM.
                sc.rows.push(&sys.cols, &w, n3, &mut red.s);
                if keep {
                    cc.entries.push((cc.data.len(), cc.cols.len(), n3, m));
                    cc.data.extend_from_slice(&sys.hpp);
                    cc.data.extend_from_slice(&sys.dp);
                    cc.data.extend_from_slice(&gp);
                    cc.data.extend_from_slice(&z);
                    cc.data.extend_from_slice(&w);
                    cc.cols.extend_from_slice(&sys.cols);
                }
                sys.w = w;
                sys.gp = z;
            }
            sc.rows.flush(&mut red.s);
            red
        })
        .collect();
    if !keep {
        cache.clear();
    }
    let mut red = Reduced::zeros(n);
    for r in parts {
        red = red.add(r);
    }
    add_camera_terms(problem, state, maps, &mut red);
    red.symmetrize();
    red.gradient_max = red.gradient_max.max(red.gc.amax());
    red
}

/// Adds the camera-only families straight into the reduced system (lower triangle).
pub(super) fn add_camera_terms(
    problem: &Problem,
    state: &State,
    maps: &[ColumnMap],
    red: &mut Reduced,
) {
    for t in &problem.camera_terms {
        for b in t.family.evaluate(&state.rig, true) {
            let rows = b.residuals.len();
            let mut cols = Vec::new();
            let mut jac = Vec::new();
            for (k, &c) in b.cameras.iter().enumerate() {
                let (Some(map), Some(jc)) = (maps.get(c), b.jacobians.get(k)) else {
                    continue;
                };
                if jc.nrows() != rows || jc.ncols() != PROJECTION_PARAMS {
                    continue;
                }
                let start = jac.len();
                jac.resize(start + rows * map.cols.len(), 0.0);
                map.apply(jc.as_slice(), rows, PROJECTION_PARAMS, &mut jac[start..]);
                cols.extend_from_slice(&map.cols);
            }
            let mut r: Vec<f64> = b.residuals.iter().copied().collect();
            let sq = b.residuals.norm_squared();
            Corrector::new(sq, t.options.loss.evaluate(sq), t.options.weight * b.weight)
                .apply(&mut r, &mut jac);
            let j = DMatrix::from_column_slice(rows, cols.len(), &jac);
            let rv = DVector::from_vec(r);
            let h = j.transpose() * &j;
            let g = j.transpose() * rv;
            red.scatter(
                &cols,
                h.as_slice(),
                h.as_slice(),
                g.as_slice(),
                g.as_slice(),
            );
        }
    }
}

/// `δp = -L⁻ᵀ (z + Y δc)` for one group from its factor `l`, appended to `out`, with `δpᵀ g_p`
/// and `Σ D_p δp²`; `x` is scratch.
#[allow(clippy::too_many_arguments)]
fn solve_group(
    l: &[f64],
    dp: &[f64],
    gp: &[f64],
    z: &[f64],
    y: &[f64],
    cols: &[usize],
    delta_c: &[f64],
    x: &mut Vec<f64>,
    out: &mut Vec<Vector3<f64>>,
) -> (f64, f64) {
    let n3 = z.len();
    x.clear();
    x.extend_from_slice(z);
    for (c, &k) in cols.iter().enumerate() {
        let d = delta_c[k];
        for (xi, yi) in x.iter_mut().zip(&y[c * n3..(c + 1) * n3]) {
            *xi += yi * d;
        }
    }
    // L⁻ᵀ in place.
    let l = MatRef::from_column_major_slice(&l[..n3 * n3], n3, n3);
    solve_upper_triangular_in_place(
        l.transpose(),
        MatMut::from_column_major_slice_mut(&mut x[..], n3, 1),
        Par::Seq,
    );
    x.iter_mut().for_each(|v| *v = -*v);
    let dg = x.iter().zip(gp).map(|(a, b)| a * b).sum::<f64>();
    let dd: f64 = x.iter().zip(dp).map(|(v, d)| d * v * v).sum();
    out.extend((0..n3 / 3).map(|k| Vector3::new(x[3 * k], x[3 * k + 1], x[3 * k + 2])));
    (dg, dd)
}

/// [`solve_group`] for one point (`n3 = 3`), on the stack.
fn solve_point(
    l: &[f64],
    dp: &[f64],
    gp: &[f64],
    z: &[f64],
    y: &[f64],
    cols: &[usize],
    delta_c: &[f64],
) -> (Vector3<f64>, [f64; 2]) {
    let mut x = [z[0], z[1], z[2]];
    for (yc, &k) in y.chunks_exact(3).zip(cols) {
        let d = delta_c[k];
        x[0] += yc[0] * d;
        x[1] += yc[1] * d;
        x[2] += yc[2] * d;
    }
    // L⁻ᵀ, L lower (column-major 3 x 3).
    x[2] /= l[8];
    x[1] = (x[1] - l[5] * x[2]) / l[4];
    x[0] = (x[0] - l[1] * x[1] - l[2] * x[2]) / l[0];
    let v = Vector3::new(-x[0], -x[1], -x[2]);
    let dg = v.x * gp[0] + v.y * gp[1] + v.z * gp[2];
    let dd = dp[0] * v.x * v.x + dp[1] * v.y * v.y + dp[2] * v.z * v.z;
    (v, [dg, dd])
}

/// Back-substitution `δp = -(H_pp + λ D_p)⁻¹ (g_p + H_pc δc)` for every point, with
/// `Σ δpᵀ g_p` and `Σ D_p δp²` for the model reduction, from the cache of [`reduce`] or by
/// re-linearizing. `None` on a singular block.
pub(crate) fn back_substitute(
    problem: &Problem,
    state: &State,
    maps: &[ColumnMap],
    lambda: f64,
    delta_c: &[f64],
    cache: &[ChunkCache],
) -> Option<(Vec<Vector3<f64>>, f64, f64)> {
    type Part = (Vec<Vector3<f64>>, f64, f64);
    let parts: Option<Vec<Part>> = if !cache.is_empty() || problem.groups.is_empty() {
        Some(
            cache
                .par_iter()
                .map(|cc| {
                    let mut pts = Vec::with_capacity(cc.entries.len());
                    let (mut dg, mut dd) = (0.0, 0.0);
                    let mut x = Vec::new();
                    for &(d, c, n3, m) in &cc.entries {
                        let data = &cc.data[d..];
                        let (l, rest) = data.split_at(n3 * n3);
                        let (dp, rest) = rest.split_at(n3);
                        let (gp, rest) = rest.split_at(n3);
                        let (z, rest) = rest.split_at(n3);
                        let y = &rest[..n3 * m];
                        if n3 == 3 {
                            let (a, b) = solve_point(l, dp, gp, z, y, &cc.cols[c..c + m], delta_c);
                            pts.push(a);
                            dg += b[0];
                            dd += b[1];
                            continue;
                        }
                        let (a, b) = solve_group(
                            l,
                            dp,
                            gp,
                            z,
                            y,
                            &cc.cols[c..c + m],
                            delta_c,
                            &mut x,
                            &mut pts,
                        );
                        dg += a;
                        dd += b;
                    }
                    (pts, dg, dd)
                })
                .collect(),
        )
    } else {
        problem
            .groups
            .par_iter()
            .enumerate()
            .map_init(GroupSystem::default, |sys, (g, _)| {
                sys.build(problem, state, maps, g, false);
                let gp = sys.gp.clone();
                if !sys.factor(lambda) {
                    return None;
                }
                let mut z = gp.clone();
                sys.forward_columns(&mut z);
                let n3 = sys.n3;
                let mut y = std::mem::take(&mut sys.w);
                sys.forward_columns(&mut y[..n3 * sys.cols.len()]);
                let mut pts = Vec::with_capacity(n3 / 3);
                let (a, b) = solve_group(
                    &sys.hpp,
                    &sys.dp,
                    &gp,
                    &z,
                    &y,
                    &sys.cols,
                    delta_c,
                    &mut Vec::new(),
                    &mut pts,
                );
                sys.w = y;
                Some((pts, a, b))
            })
            .collect()
    };
    let parts = parts?;
    let mut out = Vec::with_capacity(problem.num_points());
    let (mut dg, mut dd) = (0.0, 0.0);
    for (p, a, b) in parts {
        out.extend(p);
        dg += a;
        dd += b;
    }
    (out.len() == problem.num_points()).then_some((out, dg, dd))
}

/// Test support: asserts that the reduced gradient `g_c` of `state` (every family, robust
/// losses and weights included) matches central differences of `problem`'s cost through the
/// parameter updates, to 1e-6 relative; returns `g_c`.
#[cfg(test)]
pub(crate) fn assert_reduced_gradient_matches_the_cost(
    problem: &Problem,
    state: &State,
) -> Vec<f64> {
    use nalgebra::{DMatrix, DVector};
    let maps = problem.layout.column_maps(&state.rig);
    let red = reduce(problem, state, &maps, 1e-4, &mut Vec::new());
    assert!(red.ok);
    let n = problem.layout.num_reduced;
    let zeros = vec![Vector3::zeros(); problem.num_points()];
    let f = |d: &DVector<f64>| {
        DVector::from_element(1, problem.cost(&problem.plus(state, d.as_slice(), &zeros)))
    };
    let num = crate::numdiff::central_jacobian(f, &DVector::zeros(n), 1e-6);
    let analytic = DMatrix::from_row_slice(1, n, red.gc.as_slice());
    let d = crate::numdiff::relative_discrepancy(&analytic, &num, 1e-12);
    assert!(
        d < 1e-6,
        "relative discrepancy {d:.3e}\n{analytic:.4e}\n{num:.4e}"
    );
    red.gc.as_slice().to_vec()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robust::loss::Loss;
    use crate::solve::levenberg_marquardt::model_decrease;
    use crate::solve::options::{
        BoneLengthOptions, FamilyOptions, Freedom, ProblemOptions, ReprojectionOptions,
    };
    use crate::solve::problem::{Observation, PointBlock};
    use crate::solve::sampson::SampsonFamily;
    use crate::solve::synthetic::{Scene, SceneSpec, perturb_points, perturb_rig};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// A small perturbed problem with every family on: reprojection (Cauchy, confidences),
    /// bone lengths (Huber), Sampson (soft L1), free focal, principal point and k1.
    fn small_problem(seed: u64, smooth: bool) -> (Problem, State) {
        small_problem_with(seed, smooth, true)
    }

    fn small_problem_with(seed: u64, smooth: bool, bones: bool) -> (Problem, State) {
        let spec = SceneSpec {
            cameras: 3,
            frames: 5,
            joints: 8,
            sigma_px: 3.0,
            ..SceneSpec::standard()
        };
        let scene = Scene::generate(&spec, seed);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let rig = perturb_rig(&scene.rig, &mut rng, 2.0, 0.05, 0.05);
        let pts = perturb_points(&scene.points, &mut rng, 0.05);
        let mut blocks = Vec::new();
        for (f, frame) in pts.iter().enumerate() {
            for (j, x) in frame.iter().enumerate() {
                let observations = (0..3)
                    .filter_map(|c| {
                        scene.detections[c][f][j].map(|(px, _)| Observation {
                            camera: c,
                            pixel: px,
                            confidence: 0.5 + 0.1 * c as f64,
                        })
                    })
                    .collect();
                blocks.push(PointBlock {
                    frame: f,
                    joint: j,
                    position: *x,
                    observations,
                });
            }
        }
        let mut opts = ProblemOptions {
            reprojection: Some(ReprojectionOptions {
                weight: 1.0,
                loss: Loss::Cauchy(2.0),
                use_confidence: true,
            }),
            bone_length: bones.then(|| BoneLengthOptions {
                loss: Loss::Huber(1.0),
                ..BoneLengthOptions::new(scene.bones.clone())
            }),
            ..Default::default()
        };
        if smooth {
            opts.smoothness = Some(crate::solve::options::SmoothnessOptions {
                sigma_m: 0.005,
                weight: 0.7,
                loss: Loss::Cauchy(1.0),
            });
        }
        opts.intrinsics.principal_point = Freedom::PerCamera;
        opts.intrinsics.k1 = Freedom::Shared;
        let (mut problem, state) = Problem::new(&rig, blocks, &opts).expect("valid problem");
        let fam = SampsonFamily::from_problem(&problem, &state.rig);
        problem
            .add_camera_family(
                Box::new(crate::solve::camera_residual::ToyTriples {
                    triples: vec![[2, 0, 1], [1, 2, 0]],
                }),
                FamilyOptions {
                    weight: 2.0,
                    loss: Loss::Cauchy(0.5),
                },
            )
            .expect("valid family");
        problem
            .add_camera_family(
                Box::new(fam),
                FamilyOptions {
                    weight: 0.5,
                    loss: Loss::SoftL1(1.0),
                },
            )
            .expect("valid family");
        (problem, state)
    }

    /// The fixed-size path for groups of one point gives the general path's reduced system
    /// and back-substitution.
    #[test]
    fn single_point_path_matches_the_general_groups() {
        let (problem, state) = small_problem_with(4, false, false);
        assert!(problem.groups.iter().all(|r| r.len() == 1));
        let maps = problem.layout.column_maps(&state.rig);
        let (mut c1, mut c2) = (Vec::new(), Vec::new());
        let lambda = 1e-3;
        let fast = reduce_with(&problem, &state, &maps, lambda, &mut c1, true);
        let general = reduce_with(&problem, &state, &maps, lambda, &mut c2, false);
        assert!(fast.ok && general.ok);
        let close = |a: &[f64], b: &[f64], what: &str| {
            let scale = b.iter().fold(1.0f64, |m, v| m.max(v.abs()));
            for (k, (x, y)) in a.iter().zip(b).enumerate() {
                assert!((x - y).abs() <= 1e-12 * scale, "{what}[{k}]: {x} vs {y}");
            }
        };
        close(fast.s.as_slice(), general.s.as_slice(), "S");
        close(fast.rhs.as_slice(), general.rhs.as_slice(), "rhs");
        close(fast.gc.as_slice(), general.gc.as_slice(), "g_c");
        close(fast.diag.as_slice(), general.diag.as_slice(), "diag");
        assert!((fast.gradient_max - general.gradient_max).abs() <= 1e-12 * general.gradient_max);
        let delta_c: Vec<f64> = (0..problem.layout.num_reduced)
            .map(|k| 1e-3 * ((k as f64) * 0.7).sin())
            .collect();
        let a = back_substitute(&problem, &state, &maps, lambda, &delta_c, &c1).expect("fast");
        let b = back_substitute(&problem, &state, &maps, lambda, &delta_c, &c2).expect("general");
        let flat = |v: &[Vector3<f64>]| v.iter().flat_map(|p| [p.x, p.y, p.z]).collect::<Vec<_>>();
        close(&flat(&a.0), &flat(&b.0), "δp");
        close(&[a.1, a.2], &[b.1, b.2], "model terms");
        // Without a cache the back-substitution re-linearizes through the general groups.
        let c = back_substitute(&problem, &state, &maps, lambda, &delta_c, &[]).expect("no cache");
        close(&flat(&a.0), &flat(&c.0), "δp, re-linearized");
        close(&[a.1, a.2], &[c.1, c.2], "model terms, re-linearized");
    }

    /// The reduced gradient `g_c` (every family, robust losses and weights included) against
    /// central differences of the cost through the parameter updates.
    #[test]
    fn reduced_gradient_matches_central_differences_of_the_cost() {
        let (problem, state) = small_problem(41, false);
        assert_reduced_gradient_matches_the_cost(&problem, &state);
    }

    /// The Schur step solves the full damped system: its predicted decrease matches the
    /// actual decrease of the cost for a small step (gain ratio close to 1).
    #[test]
    fn small_schur_steps_have_gain_ratio_near_one() {
        let (problem, state) = small_problem(42, false);
        let maps = problem.layout.column_maps(&state.rig);
        let lambda = 1e3; // short step: the quadratic model is accurate.
        let mut cache = Vec::new();
        let red = reduce(&problem, &state, &maps, lambda, &mut cache);
        let n = problem.layout.num_reduced;
        let dc: DVector<f64> = red.diag.map(clamp_diagonal);
        let mut s = red.s.clone();
        for i in 0..n {
            s[(i, i)] += lambda * dc[i];
        }
        let delta_c = -s.cholesky().expect("positive definite").solve(&red.rhs);
        let (delta_p, dg_p, dd_p) =
            back_substitute(&problem, &state, &maps, lambda, delta_c.as_slice(), &cache)
                .expect("blocks positive definite");
        let model = model_decrease(&delta_c, &red.gc, &dc, dg_p, dd_p, lambda);
        let c0 = problem.cost(&state);
        let c1 = problem.cost(&problem.plus(&state, delta_c.as_slice(), &delta_p));
        let rho = (c0 - c1) / model;
        // The back-substitution without the cache (re-linearizing) gives the same step.
        let (again, _, _) =
            back_substitute(&problem, &state, &maps, lambda, delta_c.as_slice(), &[])
                .expect("positive definite");
        assert!(!cache.is_empty());
        for (a, b) in delta_p.iter().zip(&again) {
            assert!((a - b).norm() <= 1e-12 * a.norm().max(1e-12));
        }
        assert!(
            model > 0.0 && (rho - 1.0).abs() < 0.05,
            "gain ratio {rho}, model {model}, actual {}",
            c0 - c1
        );
    }

    /// The banded elimination (smoothness on): the reduced gradient against central
    /// differences, and the gain ratio of a short step (the step solves the full damped
    /// system, neighbouring groups' coupling included).
    #[test]
    fn banded_elimination_gradient_and_gain_ratio() {
        use crate::solve::schur_banded;
        let (problem, state) = small_problem(43, true);
        assert!(!problem.smooth_terms.is_empty());
        assert!(
            problem
                .smooth_terms
                .iter()
                .any(|t| t.groups[0] != t.groups[1])
        );
        let maps = problem.layout.column_maps(&state.rig);
        let mut cache = schur_banded::BandedCache::default();
        let red = schur_banded::reduce(&problem, &state, &maps, 1e-4, &mut cache);
        assert!(red.ok);
        let n = problem.layout.num_reduced;
        let zeros = vec![Vector3::zeros(); problem.num_points()];
        let f = |d: &DVector<f64>| {
            DVector::from_element(1, problem.cost(&problem.plus(&state, d.as_slice(), &zeros)))
        };
        let num = crate::numdiff::central_jacobian(f, &DVector::zeros(n), 1e-6);
        let analytic = DMatrix::from_row_slice(1, n, red.gc.as_slice());
        let d = crate::numdiff::relative_discrepancy(&analytic, &num, 1e-12);
        assert!(d < 1e-6, "relative discrepancy {d:.3e}");
        // The point gradient: d cost / d X for every point, through a zero camera step.
        let lambda = 1e3;
        let red = schur_banded::reduce(&problem, &state, &maps, lambda, &mut cache);
        let dc: DVector<f64> = red.diag.map(clamp_diagonal);
        let mut s = red.s.clone();
        for i in 0..n {
            s[(i, i)] += lambda * dc[i];
        }
        let delta_c = -s.cholesky().expect("positive definite").solve(&red.rhs);
        let (delta_p, dg_p, dd_p) =
            schur_banded::back_substitute(&cache, delta_c.as_slice()).expect("solvable");
        assert_eq!(delta_p.len(), problem.num_points());
        let model = model_decrease(&delta_c, &red.gc, &dc, dg_p, dd_p, lambda);
        let c0 = problem.cost(&state);
        let c1 = problem.cost(&problem.plus(&state, delta_c.as_slice(), &delta_p));
        let rho = (c0 - c1) / model;
        assert!(model > 0.0 && (rho - 1.0).abs() < 0.05, "gain ratio {rho}");
    }
}
