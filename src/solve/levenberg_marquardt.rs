//! Levenberg-Marquardt with a Ceres-style trust region (Ceres `LevenbergMarquardtStrategy`,
//! Madsen, Nielsen & Tingleff, "Methods for non-linear least squares problems", 2004, eq. 3.15):
//! the step solves `(JᵀJ + D/μ) δ = -Jᵀr`, `D = diag(JᵀJ)` clamped to `[1e-6, 1e32]`, through
//! the Schur complement (`schur.rs`). With the gain ratio `ρ` (actual over predicted
//! decrease), a step is accepted when `ρ > min_relative_decrease`, and then
//! `μ ← μ / max(1/3, 1 - (2ρ - 1)³)`, `ν ← 2` (Nielsen's rule); else `μ ← μ / ν`, `ν ← 2ν`.
//!
//! # Example
//!
//! A solve from the truth stops at once with a converged termination (a solve from a
//! perturbed start is in [the problem's example](crate::solve::problem#example)):
//!
//! ```
//! use gcpose::solve::levenberg_marquardt::{Termination, solve};
//! use gcpose::solve::synthetic::{Scene, SceneSpec, problem};
//! use gcpose::solve::{ProblemOptions, SolverOptions};
//!
//! let scene = Scene::generate(&SceneSpec { frames: 2, joints: 12, sigma_px: 0.0, ..SceneSpec::standard() }, 11);
//! let (p, mut state) = problem(&scene, &scene.rig, &scene.points, &ProblemOptions::default())?;
//! let summary = solve(&p, &mut state, &SolverOptions::default());
//! assert!(summary.termination.converged() && summary.final_cost < 1e-12);
//! assert!(!Termination::MaxIterations.converged());
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::options::{LinearSolver, SolverOptions};
use super::problem::{Problem, State};
use super::schur::{self, clamp_diagonal};
use super::schur_banded;
use nalgebra::{DMatrix, DVector};
use serde::Serialize;
use std::time::Instant;

/// Why the solver stopped.
///
/// Example: [the module's](crate::solve::problem#example).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Termination {
    /// An accepted step changed the cost by less than `function_tolerance` (relative).
    FunctionTolerance,
    /// The largest gradient entry fell below `gradient_tolerance`.
    GradientTolerance,
    /// The step fell below `parameter_tolerance` relative to the parameters.
    ParameterTolerance,
    /// `max_iterations` reached.
    MaxIterations,
    /// The trust region shrank below `min_trust_region_radius` without an acceptable step.
    TrustRegionTooSmall,
    /// The cost is not finite at the initial state.
    NonFiniteInitialCost,
    /// Nothing to optimize (no free parameter).
    NothingToOptimize,
}

impl Termination {
    /// Whether the solver met one of its convergence tolerances.
    ///
    /// Example: [the module's](crate::solve::problem#example).
    pub fn converged(&self) -> bool {
        matches!(
            self,
            Termination::FunctionTolerance
                | Termination::GradientTolerance
                | Termination::ParameterTolerance
        )
    }
}

/// What one solve did.
///
/// Example: [the module's](crate::solve::problem#example).
#[derive(Clone, Debug, Serialize)]
pub struct SolveSummary {
    /// Cost `½ Σ w ρ(||r||²)` at the start.
    pub initial_cost: f64,
    /// Cost at the end.
    pub final_cost: f64,
    /// Iterations (accepted plus rejected steps).
    pub iterations: usize,
    /// Accepted steps.
    pub accepted_steps: usize,
    /// Rejected steps.
    pub rejected_steps: usize,
    /// Why it stopped.
    pub termination: Termination,
    /// Wall time, seconds.
    pub time_s: f64,
    /// Size of the reduced camera system.
    pub num_reduced_parameters: usize,
    /// Unknowns in all (reduced plus 3 per point).
    pub num_parameters: usize,
    /// The factorization used for the reduced system.
    pub linear_solver: LinearSolver,
}

/// Solves `(S + λ D_c) x = -rhs`; `None` when not positive definite.
fn solve_reduced(s: DMatrix<f64>, rhs: &DVector<f64>, kind: LinearSolver) -> Option<DVector<f64>> {
    if s.nrows() == 0 {
        return Some(DVector::zeros(0));
    }
    match kind {
        LinearSolver::Sparse => super::sparse::solve(&s, rhs),
        LinearSolver::Dense | LinearSolver::Auto => {
            let chol = s.cholesky()?;
            let x = -chol.solve(rhs);
            x.iter().all(|v| v.is_finite()).then_some(x)
        }
    }
}

fn parameter_norm(state: &State) -> f64 {
    let mut s: f64 = state.points.iter().map(|p| p.norm_squared()).sum();
    for c in &state.rig.cameras {
        s += c.pose.t.norm_squared() + 9.0; // 9: a rotation matrix's squared norm.
        s += c.intrinsics.to_array().iter().map(|v| v * v).sum::<f64>();
        s += c.distortion.to_array().iter().map(|v| v * v).sum::<f64>();
    }
    s += state.bone_lengths.iter().map(|v| v * v).sum::<f64>();
    s.sqrt()
}

/// The decrease of the cost that the linear model predicts for the step `(δc, δp)`:
/// `-δᵀg - ½δᵀHδ = -½δᵀg + ½λδᵀDδ`, from `(H + λD)δ = -g`. The camera side comes from `δc`,
/// the gradient `g_c` and the clamped diagonal `D_c`; the point side from the
/// back-substitution's `δpᵀg_p` and `Σ D_p δp²`.
pub(crate) fn model_decrease(
    delta_c: &DVector<f64>,
    gc: &DVector<f64>,
    dc: &DVector<f64>,
    dg_p: f64,
    dd_p: f64,
    lambda: f64,
) -> f64 {
    let dg = delta_c.dot(gc) + dg_p;
    let dd = delta_c
        .iter()
        .zip(dc.iter())
        .map(|(v, d)| d * v * v)
        .sum::<f64>()
        + dd_p;
    -0.5 * dg + 0.5 * lambda * dd
}

/// Minimizes the problem's cost from `state` (updated in place).
///
/// Example: [the module's](crate::solve::problem#example).
pub fn solve(problem: &Problem, state: &mut State, options: &SolverOptions) -> SolveSummary {
    let start = Instant::now();
    let n = problem.layout.num_reduced;
    let linear_solver = match options.linear_solver {
        LinearSolver::Auto if n >= options.sparse_threshold => LinearSolver::Sparse,
        LinearSolver::Auto => LinearSolver::Dense,
        k => k,
    };
    let mut cost = problem.cost(state);
    let mut summary = SolveSummary {
        initial_cost: cost,
        final_cost: cost,
        iterations: 0,
        accepted_steps: 0,
        rejected_steps: 0,
        termination: Termination::MaxIterations,
        time_s: 0.0,
        num_reduced_parameters: n,
        num_parameters: problem.num_parameters(),
        linear_solver,
    };
    let finish = |mut s: SolveSummary, t: Termination, cost: f64| {
        s.termination = t;
        s.final_cost = cost;
        s.time_s = start.elapsed().as_secs_f64();
        s
    };
    if !cost.is_finite() {
        return finish(summary, Termination::NonFiniteInitialCost, cost);
    }
    if problem.num_parameters() == 0 {
        return finish(summary, Termination::NothingToOptimize, cost);
    }
    let mut radius = options.initial_trust_region_radius;
    let mut decrease_factor = 2.0;
    let mut maps = problem.layout.column_maps(&state.rig);
    let mut cache = Vec::new();
    let mut banded_cache = schur_banded::BandedCache::default();
    let banded = problem.smoothness.is_some();
    while summary.iterations < options.max_iterations {
        summary.iterations += 1;
        let lambda = 1.0 / radius;
        let red = if banded {
            schur_banded::reduce(problem, state, &maps, lambda, &mut banded_cache)
        } else {
            schur::reduce(problem, state, &maps, lambda, &mut cache)
        };
        if red.gradient_max <= options.gradient_tolerance {
            summary.iterations -= 1;
            return finish(summary, Termination::GradientTolerance, cost);
        }
        let mut step = None;
        if red.ok {
            let dc: DVector<f64> = red.diag.map(clamp_diagonal);
            let mut s = red.s;
            for i in 0..n {
                s[(i, i)] += lambda * dc[i];
            }
            if let Some(delta_c) = solve_reduced(s, &red.rhs, linear_solver) {
                let back = if banded {
                    schur_banded::back_substitute(&banded_cache, delta_c.as_slice())
                } else {
                    schur::back_substitute(
                        problem,
                        state,
                        &maps,
                        lambda,
                        delta_c.as_slice(),
                        &cache,
                    )
                };
                if let Some((delta_p, dg_p, dd_p)) = back {
                    let model = model_decrease(&delta_c, &red.gc, &dc, dg_p, dd_p, lambda);
                    let step_norm = (delta_c.norm_squared()
                        + delta_p.iter().map(|p| p.norm_squared()).sum::<f64>())
                    .sqrt();
                    step = Some((delta_c, delta_p, model, step_norm));
                }
            }
        }
        let Some((delta_c, delta_p, model, step_norm)) = step else {
            summary.rejected_steps += 1;
            radius /= decrease_factor;
            decrease_factor *= 2.0;
            if radius < options.min_trust_region_radius {
                return finish(summary, Termination::TrustRegionTooSmall, cost);
            }
            continue;
        };
        let xnorm = parameter_norm(state);
        if step_norm <= options.parameter_tolerance * (xnorm + options.parameter_tolerance) {
            return finish(summary, Termination::ParameterTolerance, cost);
        }
        let trial = problem.plus(state, delta_c.as_slice(), &delta_p);
        let new_cost = problem.cost(&trial);
        let rho = if model > 0.0 && new_cost.is_finite() {
            (cost - new_cost) / model
        } else {
            -1.0
        };
        if rho > options.min_relative_decrease {
            summary.accepted_steps += 1;
            let change = cost - new_cost;
            *state = trial;
            let old = cost;
            cost = new_cost;
            maps = problem.layout.column_maps(&state.rig);
            radius = (radius / (1.0f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3)))
                .min(options.max_trust_region_radius);
            decrease_factor = 2.0;
            if change.abs() <= options.function_tolerance * old {
                return finish(summary, Termination::FunctionTolerance, cost);
            }
        } else {
            summary.rejected_steps += 1;
            radius /= decrease_factor;
            decrease_factor *= 2.0;
            if radius < options.min_trust_region_radius {
                return finish(summary, Termination::TrustRegionTooSmall, cost);
            }
        }
    }
    finish(summary, Termination::MaxIterations, cost)
}
