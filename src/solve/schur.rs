//! The Schur complement on the point blocks (Triggs et al. 2000, section 6.1; Ceres'
//! `SchurEliminator`): with the damped normal equations
//! `[[H_cc, H_cp], [H_pc, H_pp]] [δc; δp] = -[g_c; g_p]`, the points are eliminated group by
//! group, `S = H_cc - H_cp H_pp⁻¹ H_pc`, `S δc = -(g_c - H_cp H_pp⁻¹ g_p)`, then
//! `δp = -H_pp⁻¹ (g_p + H_pc δc)`.
//!
//! A group is one point (a 3x3 block of `H_pp`) when only reprojection touches points, or one
//! frame (a 3J x 3J block) when bone-length residuals couple the joints of a frame; the bone
//! lengths are reduced-system parameters like the cameras, so `H_pp` stays block diagonal.
//! Groups are linearized in parallel (rayon) with per-thread partial sums of `S`. Jacobians
//! are evaluated on the fly and not stored, so the memory is that of `S` and the state.

use super::bone_length;
use super::parameterization::{ColumnMap, FULL_CAMERA_PARAMS, PROJECTION_PARAMS};
use super::problem::{Problem, State};
use super::reprojection;
use super::robust_scaling::Corrector;
use nalgebra::{DMatrix, DVector, Vector3};
use rayon::prelude::*;

/// Ceres' bounds on the Levenberg-Marquardt diagonal `D = diag(JᵀJ)`.
const MIN_DIAGONAL: f64 = 1e-6;
const MAX_DIAGONAL: f64 = 1e32;

pub(crate) fn clamp_diagonal(d: f64) -> f64 {
    d.clamp(MIN_DIAGONAL, MAX_DIAGONAL)
}

/// The normal equations of one point group, over its points and the `cols` reduced
/// parameters it touches.
struct GroupSystem {
    hpp: DMatrix<f64>,
    gp: DVector<f64>,
    /// `H_pc`, `3n x m`.
    w: DMatrix<f64>,
    hcc: DMatrix<f64>,
    gc: DVector<f64>,
    cols: Vec<usize>,
}

fn group_system(problem: &Problem, state: &State, maps: &[ColumnMap], g: usize) -> GroupSystem {
    let range = problem.groups[g].clone();
    let n3 = 3 * range.len();
    // Columns: every camera that sees a point of the group, then the bone lengths.
    let mut cam_offset: Vec<(usize, usize)> = Vec::new();
    let mut cols = Vec::new();
    for i in range.clone() {
        for o in problem.observations(i) {
            if !cam_offset.iter().any(|&(c, _)| c == o.camera) {
                cam_offset.push((o.camera, cols.len()));
                cols.extend_from_slice(&maps[o.camera].cols);
            }
        }
    }
    let bones = &problem.bone_terms[problem.bone_start[g]..problem.bone_start[g + 1]];
    let mut bone_offset: Vec<(usize, usize)> = Vec::new();
    for t in bones {
        if let Some(gl) = problem.layout.bones[t.bone] {
            if !bone_offset.iter().any(|&(b, _)| b == t.bone) {
                bone_offset.push((t.bone, cols.len()));
                cols.push(gl);
            }
        }
    }
    let m = cols.len();
    let mut s = GroupSystem {
        hpp: DMatrix::zeros(n3, n3),
        gp: DVector::zeros(n3),
        w: DMatrix::zeros(n3, m),
        hcc: DMatrix::zeros(m, m),
        gc: DVector::zeros(m),
        cols,
    };
    let loss = problem.reprojection.loss;
    let mut jac = Vec::new();
    for (li, i) in range.clone().enumerate() {
        let p = 3 * li;
        for o in problem.observations(i) {
            let cam = &state.rig.cameras[o.camera];
            let lin = reprojection::linearize(cam, &state.points[i], &o.pixel);
            let map = &maps[o.camera];
            let nc = map.cols.len();
            // [E | F] column-major, 2 rows.
            jac.clear();
            jac.resize(2 * (3 + nc), 0.0);
            jac[..6].copy_from_slice(&lin.d_point);
            map.apply(&lin.d_camera, 2, FULL_CAMERA_PARAMS, &mut jac[6..]);
            let mut r = lin.r;
            let sq = r[0] * r[0] + r[1] * r[1];
            Corrector::new(sq, loss.evaluate(sq), problem.obs_weight(o)).apply(&mut r, &mut jac);
            let off = cam_offset
                .iter()
                .find(|&&(c, _)| c == o.camera)
                .map_or(0, |&(_, k)| k);
            let col = |k: usize| [jac[2 * k], jac[2 * k + 1]];
            for a in 0..3 + nc {
                let ja = col(a);
                let ga = ja[0] * r[0] + ja[1] * r[1];
                let (ra, is_point_a) = if a < 3 {
                    (p + a, true)
                } else {
                    (off + a - 3, false)
                };
                if is_point_a {
                    s.gp[ra] += ga;
                } else {
                    s.gc[ra] += ga;
                }
                for b in 0..=a {
                    let jb = col(b);
                    let v = ja[0] * jb[0] + ja[1] * jb[1];
                    match (is_point_a, b < 3) {
                        (true, true) => {
                            s.hpp[(ra, p + b)] += v;
                            if b != a {
                                s.hpp[(p + b, ra)] += v;
                            }
                        }
                        (false, true) => s.w[(p + b, ra)] += v,
                        (false, false) => {
                            let rb = off + b - 3;
                            s.hcc[(ra, rb)] += v;
                            if rb != ra {
                                s.hcc[(rb, ra)] += v;
                            }
                        }
                        (true, false) => unreachable!("b <= a"),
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
            let free = bone_offset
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
                    s.gp[pa + x] += ja * r[0];
                    for (kb, &pb) in rows.iter().enumerate() {
                        for y in 0..3 {
                            s.hpp[(pa + x, pb + y)] += ja * jac[3 * kb + y];
                        }
                    }
                    if let Some(f) = free {
                        s.w[(pa + x, f)] += ja * jac[6];
                    }
                }
            }
            if let Some(f) = free {
                s.hcc[(f, f)] += jac[6] * jac[6];
                s.gc[f] += jac[6] * r[0];
            }
        }
    }
    s
}

/// `H_pp + λ D_p` and its Cholesky factor; `None` when not positive definite.
fn damped_cholesky(
    hpp: &DMatrix<f64>,
    lambda: f64,
) -> Option<(nalgebra::Cholesky<f64, nalgebra::Dyn>, DVector<f64>)> {
    let dp = DVector::from_iterator(
        hpp.nrows(),
        (0..hpp.nrows()).map(|i| clamp_diagonal(hpp[(i, i)])),
    );
    let mut h = hpp.clone();
    for i in 0..h.nrows() {
        h[(i, i)] += lambda * dp[i];
    }
    h.cholesky().map(|c| (c, dp))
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
    fn zeros(n: usize) -> Self {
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

    /// Adds a local `m x m` block and gradient over the global columns `cols`.
    fn scatter(
        &mut self,
        cols: &[usize],
        h: &DMatrix<f64>,
        hcc_diag: &DMatrix<f64>,
        g: &DVector<f64>,
        rhs: &DVector<f64>,
    ) {
        for (a, &ga) in cols.iter().enumerate() {
            self.gc[ga] += g[a];
            self.rhs[ga] += rhs[a];
            self.diag[ga] += hcc_diag[(a, a)];
            for (b, &gb) in cols.iter().enumerate() {
                self.s[(ga, gb)] += h[(a, b)];
            }
        }
    }
}

/// Linearizes every family at `state` and eliminates the points with damping `λ`.
pub(crate) fn reduce(problem: &Problem, state: &State, maps: &[ColumnMap], lambda: f64) -> Reduced {
    let n = problem.layout.num_reduced;
    let mut red = (0..problem.groups.len())
        .into_par_iter()
        .fold(
            || Reduced::zeros(n),
            |mut acc, g| {
                let sys = group_system(problem, state, maps, g);
                acc.gradient_max = acc.gradient_max.max(sys.gp.amax());
                let Some((chol, _)) = damped_cholesky(&sys.hpp, lambda) else {
                    acc.ok = false;
                    return acc;
                };
                let l = chol.l();
                let y = l
                    .solve_lower_triangular(&sys.w)
                    .unwrap_or_else(|| DMatrix::zeros(0, 0));
                let z = l
                    .solve_lower_triangular(&sys.gp)
                    .unwrap_or_else(|| DVector::zeros(0));
                if y.nrows() != sys.w.nrows() || z.len() != sys.gp.len() {
                    acc.ok = false;
                    return acc;
                }
                let local = &sys.hcc - y.transpose() * &y;
                let rhs = &sys.gc - y.transpose() * z;
                acc.scatter(&sys.cols, &local, &sys.hcc, &sys.gc, &rhs);
                acc
            },
        )
        .reduce(|| Reduced::zeros(n), Reduced::add);
    // Camera-only families: straight into the reduced system.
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
            red.scatter(&cols, &h, &h, &g, &g);
        }
    }
    red.gradient_max = red.gradient_max.max(red.gc.amax());
    red
}

/// Back-substitution `δp = -(H_pp + λ D_p)⁻¹ (g_p + H_pc δc)` for every point, with
/// `Σ δpᵀ g_p` and `Σ D_p δp²` for the model reduction. `None` on a singular block.
pub(crate) fn back_substitute(
    problem: &Problem,
    state: &State,
    maps: &[ColumnMap],
    lambda: f64,
    delta_c: &[f64],
) -> Option<(Vec<Vector3<f64>>, f64, f64)> {
    type Part = (Vec<Vector3<f64>>, f64, f64);
    let parts: Option<Vec<Part>> = (0..problem.groups.len())
        .into_par_iter()
        .map(|g| {
            let sys = group_system(problem, state, maps, g);
            let (chol, dp) = damped_cholesky(&sys.hpp, lambda)?;
            let dc = DVector::from_iterator(sys.cols.len(), sys.cols.iter().map(|&k| delta_c[k]));
            let x = -chol.solve(&(&sys.gp + &sys.w * dc));
            let dg = x.dot(&sys.gp);
            let dd: f64 = x.iter().zip(dp.iter()).map(|(v, d)| d * v * v).sum();
            let pts = (0..x.len() / 3)
                .map(|k| Vector3::new(x[3 * k], x[3 * k + 1], x[3 * k + 2]))
                .collect();
            Some((pts, dg, dd))
        })
        .collect();
    let parts = parts?;
    let mut out = Vec::with_capacity(problem.num_points());
    let (mut dg, mut dd) = (0.0, 0.0);
    for (p, a, b) in parts {
        out.extend(p);
        dg += a;
        dd += b;
    }
    Some((out, dg, dd))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robust::loss::Loss;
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
    fn small_problem(seed: u64) -> (Problem, State) {
        let spec = SceneSpec {
            cameras: 3,
            frames: 3,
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
            bone_length: Some(BoneLengthOptions {
                loss: Loss::Huber(1.0),
                ..BoneLengthOptions::new(scene.bones.clone())
            }),
            ..Default::default()
        };
        opts.intrinsics.principal_point = Freedom::PerCamera;
        opts.intrinsics.k1 = Freedom::Shared;
        let (mut problem, state) = Problem::new(&rig, blocks, &opts).expect("valid problem");
        let fam = SampsonFamily::from_problem(&problem, &state.rig);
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

    /// The reduced gradient `g_c` (every family, robust losses and weights included) against
    /// central differences of the cost through the parameter updates.
    #[test]
    fn reduced_gradient_matches_central_differences_of_the_cost() {
        let (problem, state) = small_problem(41);
        let maps = problem.layout.column_maps(&state.rig);
        let red = reduce(&problem, &state, &maps, 1e-4);
        assert!(red.ok);
        let n = problem.layout.num_reduced;
        let zeros = vec![Vector3::zeros(); problem.num_points()];
        let f = |d: &DVector<f64>| {
            DVector::from_element(1, problem.cost(&problem.plus(&state, d.as_slice(), &zeros)))
        };
        let num = crate::numdiff::central_jacobian(f, &DVector::zeros(n), 1e-6);
        let analytic = DMatrix::from_row_slice(1, n, red.gc.as_slice());
        let d = crate::numdiff::relative_discrepancy(&analytic, &num, 1e-12);
        assert!(
            d < 1e-6,
            "relative discrepancy {d:.3e}\n{analytic:.4e}\n{num:.4e}"
        );
    }

    /// The Schur step solves the full damped system: its predicted decrease matches the
    /// actual decrease of the cost for a small step (gain ratio close to 1).
    #[test]
    fn small_schur_steps_have_gain_ratio_near_one() {
        let (problem, state) = small_problem(42);
        let maps = problem.layout.column_maps(&state.rig);
        let lambda = 1e3; // short step: the quadratic model is accurate.
        let red = reduce(&problem, &state, &maps, lambda);
        let n = problem.layout.num_reduced;
        let dc: DVector<f64> = red.diag.map(clamp_diagonal);
        let mut s = red.s.clone();
        for i in 0..n {
            s[(i, i)] += lambda * dc[i];
        }
        let delta_c = -s.cholesky().expect("positive definite").solve(&red.rhs);
        let (delta_p, dg_p, dd_p) =
            back_substitute(&problem, &state, &maps, lambda, delta_c.as_slice())
                .expect("blocks positive definite");
        let dg = delta_c.dot(&red.gc) + dg_p;
        let dd = delta_c
            .iter()
            .zip(dc.iter())
            .map(|(v, d)| d * v * v)
            .sum::<f64>()
            + dd_p;
        let model = -0.5 * dg + 0.5 * lambda * dd;
        let c0 = problem.cost(&state);
        let c1 = problem.cost(&problem.plus(&state, delta_c.as_slice(), &delta_p));
        let rho = (c0 - c1) / model;
        assert!(
            model > 0.0 && (rho - 1.0).abs() < 0.05,
            "gain ratio {rho}, model {model}, actual {}",
            c0 - c1
        );
    }
}
