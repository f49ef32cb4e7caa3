//! A [`Problem`] through argmin's traits (feature `argmin`), for callers who drive their
//! optimization with argmin: [`CostFunction`] and [`Gradient`] (L-BFGS, conjugate gradients,
//! steepest descent) on every problem, [`Operator`] and [`Jacobian`] (Gauss-Newton, with or
//! without line search) on least-squares problems.
//!
//! **Parameters.** argmin moves a flat vector `x` by vector-space steps; the bundle adjustment's
//! unknowns include rotations on SO(3) and, in the default gauge, a camera centre on a
//! sphere. `x` is the chart of the problem's own update at a fixed base state: the state at
//! `x` is `plus(base, x)` ([`Problem`]'s update, reduced parameters first, then 3 per point),
//! so `x = 0` is the base and `R(x) = exp(x_r) R_0`. The points enter additively, and their
//! derivatives are the analytic reprojection Jacobians; the few reduced (camera and
//! bone-length) columns are central differences of the same chart (step 1e-6), because the
//! chart's derivative of `exp(x_r) R_0` is not the solver's local perturbation once `x_r` is
//! not zero.
//!
//! **Scope.** The bone-length and smoothness families couple points and are refused by
//! [`ArgminProblem::new`]. The cost is the problem's `½ Σ w ρ(||r||²)` with every robust
//! loss; [`Operator`] (the residual vector `√w r`) needs trivial losses, since a robust cost
//! is not a sum of squares.
//!
//! **When to use which.** Our Levenberg-Marquardt ([`super::solve()`]) eliminates the points by
//! the Schur complement and solves a camera-sized system: it is the solver for bundle
//! adjustment, at any size. argmin's Gauss-Newton forms and inverts the dense normal matrix
//! over every unknown, so it fits problems of a few hundred points; its L-BFGS needs only
//! gradients and scales in memory, but converges slowly on the ill-conditioned bundle
//! adjustment (focal lengths in pixels next to rotations in radians). Use the adapter to put
//! a gcpose problem inside an argmin-driven pipeline, to compare solvers, or to try argmin's
//! other methods; `benches/argmin.rs` measures the ratios.
//!
//! # Example
//!
//! Gauss-Newton from argmin on a small synthetic problem (2 frames of 12 joints, a perturbed
//! start):
//!
//! ```
//! use argmin::core::{CostFunction, Executor, Gradient, State as _};
//! use argmin::solver::gaussnewton::GaussNewtonLS;
//! use argmin::solver::linesearch::BacktrackingLineSearch;
//! use argmin::solver::linesearch::condition::ArmijoCondition;
//! use gcpose::nalgebra::DVector;
//! use gcpose::solve::argmin_adapter::ArgminProblem;
//! use gcpose::solve::synthetic::{Scene, SceneSpec, perturb_points, perturb_rig, problem};
//! use gcpose::solve::ProblemOptions;
//! use rand::SeedableRng;
//!
//! let scene = Scene::generate(&SceneSpec { frames: 2, joints: 12, ..SceneSpec::standard() }, 5);
//! let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
//! let rig = perturb_rig(&scene.rig, &mut rng, 0.5, 0.02, 0.01);
//! let points = perturb_points(&scene.points, &mut rng, 0.01);
//! let (p, base) = problem(&scene, &rig, &points, &ProblemOptions::default())?;
//! let a = ArgminProblem::new(&p, &base)?;
//! let x0 = DVector::zeros(a.num_parameters());
//! // `x = 0` is the base state.
//! assert!((a.cost(&x0).expect("finite") - p.cost(&base)).abs() < 1e-9 * p.cost(&base));
//! assert_eq!(a.gradient(&x0).expect("finite").len(), p.num_parameters());
//! let scaled = ArgminProblem::new(&p, &base)?.with_jacobi_scaling();
//! assert!((p.cost(&scaled.state(&x0)?) - p.cost(&base)).abs() < 1e-9 * p.cost(&base));
//! let ls = BacktrackingLineSearch::new(ArmijoCondition::new(1e-4).expect("a valid constant"));
//! let run = Executor::new(a, GaussNewtonLS::new(ls))
//!     .configure(|c| c.param(x0).max_iters(10))
//!     .run()
//!     .expect("Gauss-Newton runs");
//! let best = run.state.get_best_param().expect("a result");
//! let a = ArgminProblem::new(&p, &base)?;
//! assert!(p.cost(&a.state(best)?) < 0.1 * p.cost(&base));
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::problem::{Problem, State};
use super::reprojection;
use crate::{Error, Result};
use argmin::core::{CostFunction, Error as ArgminError, Gradient, Jacobian, Operator};
use nalgebra::{DMatrix, DVector, Vector3};

/// Central-difference step of the reduced columns.
const STEP: f64 = 1e-6;

/// A [`Problem`] with a base state, as argmin sees it (see the module documentation).
///
/// Example: [the module's](crate::solve::argmin_adapter#example).
pub struct ArgminProblem<'a> {
    problem: &'a Problem,
    base: State,
    num_reduced: usize,
    least_squares: bool,
    /// argmin's parameter `y` is `x = scale ∘ y` (ones unless [`ArgminProblem::with_jacobi_scaling`]).
    scale: DVector<f64>,
}

impl<'a> ArgminProblem<'a> {
    /// The adapter of `problem` at the base state `base` (for example the state
    /// [`Problem::new`] returns). Errors when the bone-length or smoothness family is on, or
    /// `base` does not fit the problem.
    ///
    /// Example: [the module's](crate::solve::argmin_adapter#example).
    pub fn new(problem: &'a Problem, base: &State) -> Result<Self> {
        if problem.bones.is_some() || problem.smoothness.is_some() {
            return Err(Error::Invalid(
                "argmin adapter: the bone-length and smoothness families are not supported (they couple the points)".into(),
            ));
        }
        if base.points.len() != problem.num_points() {
            return Err(Error::Invalid(format!(
                "argmin adapter: the state has {} points, the problem {}",
                base.points.len(),
                problem.num_points()
            )));
        }
        let least_squares = problem.reprojection.loss == crate::robust::loss::Loss::Trivial
            && problem
                .camera_terms
                .iter()
                .all(|t| t.options.loss == crate::robust::loss::Loss::Trivial);
        Ok(Self {
            problem,
            base: base.clone(),
            num_reduced: problem.num_reduced_parameters(),
            least_squares,
            scale: DVector::from_element(problem.num_parameters(), 1.0),
        })
    }

    /// The same problem in scaled coordinates `y`, `x = D y` with `D_k = 1 / ||J_k||` (the
    /// Jacobi preconditioner: each column of the residual Jacobian at the base scaled to unit
    /// norm). A first-order method such as L-BFGS otherwise sees focal lengths in pixels beside
    /// rotations in radians, a condition number of about 1e8. The optimum is the same; only
    /// argmin's coordinates change ([`ArgminProblem::state`] maps them back).
    ///
    /// Example: [the module's](crate::solve::argmin_adapter#example).
    pub fn with_jacobi_scaling(mut self) -> Self {
        let zero = DVector::zeros(self.num_parameters());
        let mut norms = DVector::zeros(self.num_parameters());
        let s = &self.base;
        for i in 0..self.problem.num_points() {
            for o in self.problem.observations(i) {
                let l = reprojection::linearize(&s.rig.cameras[o.camera], &s.points[i], &o.pixel);
                let w = self.problem.obs_weight(o);
                for a in 0..3 {
                    norms[self.num_reduced + 3 * i + a] +=
                        w * (l.d_point[2 * a].powi(2) + l.d_point[2 * a + 1].powi(2));
                }
            }
        }
        let mut xk = zero.clone();
        for k in 0..self.num_reduced {
            xk[k] = STEP;
            let plus = self.state_x(&xk).map(|s| self.residuals(&s));
            xk[k] = -STEP;
            let minus = self.state_x(&xk).map(|s| self.residuals(&s));
            xk[k] = 0.0;
            if let (Ok(p), Ok(m)) = (plus, minus) {
                norms[k] = ((p - m) / (2.0 * STEP)).norm_squared();
            }
        }
        self.scale = norms.map(|n: f64| {
            if n > 0.0 && n.is_finite() {
                1.0 / n.sqrt()
            } else {
                1.0
            }
        });
        self
    }

    /// Length of `x`: [`Problem::num_parameters`].
    ///
    /// Example: [the module's](crate::solve::argmin_adapter#example).
    pub fn num_parameters(&self) -> usize {
        self.problem.num_parameters()
    }

    /// The state at argmin's parameter `y` (`x = scale ∘ y`). Errors when `y` has the wrong
    /// length or is not finite.
    ///
    /// Example: [the module's](crate::solve::argmin_adapter#example).
    pub fn state(&self, y: &DVector<f64>) -> Result<State> {
        if y.len() != self.num_parameters() {
            return Err(Error::Invalid(format!(
                "argmin adapter: {} parameters, the problem has {}",
                y.len(),
                self.num_parameters()
            )));
        }
        self.state_x(&y.component_mul(&self.scale))
    }

    /// The state at the chart coordinates `x`.
    fn state_x(&self, x: &DVector<f64>) -> Result<State> {
        if x.len() != self.num_parameters() {
            return Err(Error::Invalid(format!(
                "argmin adapter: {} parameters, the problem has {}",
                x.len(),
                self.num_parameters()
            )));
        }
        if !x.iter().all(|v| v.is_finite()) {
            return Err(Error::Invalid(
                "argmin adapter: the parameters are not finite".into(),
            ));
        }
        let (xc, xp) = x.as_slice().split_at(self.num_reduced);
        let dp: Vec<Vector3<f64>> = xp
            .chunks_exact(3)
            .map(|c| Vector3::new(c[0], c[1], c[2]))
            .collect();
        Ok(self.problem.plus(&self.base, xc, &dp))
    }

    /// The residual vector `[√w r]`: two rows per observation (points in order), then each
    /// camera-only block's residuals times the square root of its weight.
    fn residuals(&self, s: &State) -> DVector<f64> {
        let mut out = Vec::with_capacity(2 * self.problem.num_observations());
        for i in 0..self.problem.num_points() {
            for o in self.problem.observations(i) {
                let r = reprojection::residual(&s.rig.cameras[o.camera], &s.points[i], &o.pixel);
                let w = self.problem.obs_weight(o).sqrt();
                out.extend([w * r[0], w * r[1]]);
            }
        }
        for t in &self.problem.camera_terms {
            for b in t.family.evaluate(&s.rig, false) {
                let w = (t.options.weight * b.weight).sqrt();
                out.extend(b.residuals.iter().map(|r| w * r));
            }
        }
        DVector::from_vec(out)
    }

    fn require_least_squares(&self) -> std::result::Result<(), ArgminError> {
        if self.least_squares {
            Ok(())
        } else {
            Err(ArgminError::msg(
                "argmin adapter: the residual vector needs trivial losses (a robust cost is not a sum of squares); use the cost and gradient (L-BFGS)",
            ))
        }
    }

    fn state_or_err(&self, x: &DVector<f64>) -> std::result::Result<State, ArgminError> {
        self.state_x(x).map_err(ArgminError::from)
    }

    /// argmin's `y` as chart coordinates `x`, checking the length.
    fn to_x(&self, y: &DVector<f64>) -> std::result::Result<DVector<f64>, ArgminError> {
        if y.len() != self.num_parameters() {
            return Err(ArgminError::msg(format!(
                "argmin adapter: {} parameters, the problem has {}",
                y.len(),
                self.num_parameters()
            )));
        }
        Ok(y.component_mul(&self.scale))
    }

    /// Central differences of `f` over the reduced coordinates of `x`.
    fn reduced_differences<T>(
        &self,
        x: &DVector<f64>,
        f: impl Fn(&State) -> T,
        mut put: impl FnMut(usize, T, T),
    ) -> std::result::Result<(), ArgminError> {
        let mut xk = x.clone();
        for k in 0..self.num_reduced {
            xk[k] = x[k] + STEP;
            let plus = f(&self.state_or_err(&xk)?);
            xk[k] = x[k] - STEP;
            let minus = f(&self.state_or_err(&xk)?);
            xk[k] = x[k];
            put(k, plus, minus);
        }
        Ok(())
    }
}

impl CostFunction for ArgminProblem<'_> {
    type Param = DVector<f64>;
    type Output = f64;

    /// The problem's cost `½ Σ w ρ(||r||²)` ([`Problem::cost`]) at `x`.
    fn cost(&self, y: &Self::Param) -> std::result::Result<f64, ArgminError> {
        Ok(self.problem.cost(&self.state_or_err(&self.to_x(y)?)?))
    }
}

impl Gradient for ArgminProblem<'_> {
    type Param = DVector<f64>;
    type Gradient = DVector<f64>;

    /// The gradient of the cost: analytic for the points (`Σ w ρ'(s) (∂r/∂X)ᵀ r`), central
    /// differences of the cost for the reduced coordinates.
    fn gradient(&self, y: &Self::Param) -> std::result::Result<DVector<f64>, ArgminError> {
        let x = &self.to_x(y)?;
        let s = self.state_or_err(x)?;
        let mut g = DVector::zeros(self.num_parameters());
        let loss = self.problem.reprojection.loss;
        for i in 0..self.problem.num_points() {
            let mut gi = Vector3::zeros();
            for o in self.problem.observations(i) {
                let l = reprojection::linearize(&s.rig.cameras[o.camera], &s.points[i], &o.pixel);
                let rho = loss.evaluate(l.r[0] * l.r[0] + l.r[1] * l.r[1]);
                let w = self.problem.obs_weight(o) * rho[1];
                for a in 0..3 {
                    gi[a] += w * (l.d_point[2 * a] * l.r[0] + l.d_point[2 * a + 1] * l.r[1]);
                }
            }
            g.fixed_rows_mut::<3>(self.num_reduced + 3 * i)
                .copy_from(&gi);
        }
        self.reduced_differences(
            x,
            |s| self.problem.cost(s),
            |k, p, m| g[k] = (p - m) / (2.0 * STEP),
        )?;
        Ok(g.component_mul(&self.scale))
    }
}

impl Operator for ArgminProblem<'_> {
    type Param = DVector<f64>;
    type Output = DVector<f64>;

    /// The residual vector `[√w r]` at `x` (trivial losses only).
    fn apply(&self, y: &Self::Param) -> std::result::Result<DVector<f64>, ArgminError> {
        self.require_least_squares()?;
        Ok(self.residuals(&self.state_or_err(&self.to_x(y)?)?))
    }
}

impl Jacobian for ArgminProblem<'_> {
    type Param = DVector<f64>;
    type Jacobian = DMatrix<f64>;

    /// The dense Jacobian of [`Operator::apply`]: analytic point columns, central differences
    /// for the reduced columns.
    fn jacobian(&self, y: &Self::Param) -> std::result::Result<DMatrix<f64>, ArgminError> {
        self.require_least_squares()?;
        let x = &self.to_x(y)?;
        let s = self.state_or_err(x)?;
        let rows = self.residuals(&s).len();
        let mut j = DMatrix::zeros(rows, self.num_parameters());
        let mut row = 0;
        for i in 0..self.problem.num_points() {
            for o in self.problem.observations(i) {
                let l = reprojection::linearize(&s.rig.cameras[o.camera], &s.points[i], &o.pixel);
                let w = self.problem.obs_weight(o).sqrt();
                for a in 0..3 {
                    let col = self.num_reduced + 3 * i + a;
                    j[(row, col)] = w * l.d_point[2 * a];
                    j[(row + 1, col)] = w * l.d_point[2 * a + 1];
                }
                row += 2;
            }
        }
        self.reduced_differences(
            x,
            |s| self.residuals(s),
            |k, p, m| j.set_column(k, &((p - m) / (2.0 * STEP))),
        )?;
        for (k, mut col) in j.column_iter_mut().enumerate() {
            col *= self.scale[k];
        }
        Ok(j)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::numdiff::{central_jacobian, relative_discrepancy};
    use crate::solve::synthetic::{Scene, SceneSpec, perturb_points, perturb_rig, problem};
    use crate::solve::{ProblemOptions, SolverOptions, solve};
    use argmin::core::{Executor, State as _};
    use argmin::solver::gaussnewton::GaussNewtonLS;
    use argmin::solver::linesearch::condition::ArmijoCondition;
    use argmin::solver::linesearch::{BacktrackingLineSearch, MoreThuenteLineSearch};
    use argmin::solver::quasinewton::LBFGS;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// The standard 4-camera scene cut to `frames` frames, started from a perturbed rig
    /// (1°, 3 cm, 3% focal) and points (2 cm).
    fn small(frames: usize, seed: u64) -> (Problem, State) {
        let scene = Scene::generate(
            &SceneSpec {
                frames,
                ..SceneSpec::standard()
            },
            seed,
        );
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let rig = perturb_rig(&scene.rig, &mut rng, 1.0, 0.03, 0.03);
        let pts = perturb_points(&scene.points, &mut rng, 0.02);
        problem(&scene, &rig, &pts, &ProblemOptions::default()).expect("valid scene")
    }

    /// Away from the base (x ≠ 0, where the chart differs from the local perturbation), the
    /// gradient and the Jacobian match central differences of the cost and the residuals.
    #[test]
    fn gradient_and_jacobian_match_central_differences_away_from_the_base() {
        let (p, s) = small(1, 0xa1);
        for scaled in [false, true] {
            let a = ArgminProblem::new(&p, &s).expect("supported");
            let a = if scaled { a.with_jacobi_scaling() } else { a };
            let n = a.num_parameters();
            // 0.02 in the chart's coordinates (metres, radians, pixels), whatever argmin's scaling.
            let x =
                DVector::from_fn(n, |k, _| 0.02 * ((k as f64) * 1.7).sin()).component_div(&a.scale);
            let g = a.gradient(&x).expect("gradient");
            let num_g = central_jacobian(
                |x| DVector::from_element(1, a.cost(x).expect("cost")),
                &x,
                1e-6,
            );
            let d =
                relative_discrepancy(&DMatrix::from_row_slice(1, n, g.as_slice()), &num_g, 1e-9);
            assert!(d < 1e-5, "gradient discrepancy {d}");
            let j = a.jacobian(&x).expect("jacobian");
            let num_j = central_jacobian(|x| a.apply(x).expect("residuals"), &x, 1e-6);
            let d = relative_discrepancy(&j, &num_j, 1e-9);
            assert!(d < 1e-5, "Jacobian discrepancy {d}");
            // The cost is half the squared residual norm.
            let r = a.apply(&x).expect("residuals");
            assert!(
                (0.5 * r.norm_squared() - a.cost(&x).expect("cost")).abs()
                    < 1e-9 * r.norm_squared()
            );
        }
    }

    /// Gauss-Newton with a backtracking line search and L-BFGS (More-Thuente) reach the cost and
    /// the focal lengths of our Levenberg-Marquardt on a small problem.
    #[test]
    fn gauss_newton_and_lbfgs_reach_the_lm_optimum() {
        let (p, s) = small(3, 0xa2);
        let mut lm_state = s.clone();
        let lm = solve(
            &p,
            &mut lm_state,
            &SolverOptions {
                function_tolerance: 1e-12,
                ..SolverOptions::default()
            },
        );
        assert!(lm.final_cost < 0.1 * lm.initial_cost, "{lm:?}");
        let focal =
            |st: &State| -> Vec<f64> { st.rig.cameras.iter().map(|c| c.intrinsics.fx).collect() };
        let x0 = DVector::zeros(p.num_parameters());

        let a = ArgminProblem::new(&p, &s).expect("supported");
        let ls = BacktrackingLineSearch::new(ArmijoCondition::new(1e-4).expect("c"));
        let gn = Executor::new(a, GaussNewtonLS::new(ls))
            .configure(|c| c.param(x0.clone()).max_iters(50))
            .run()
            .expect("Gauss-Newton runs");
        let x_gn = gn.state.get_best_param().expect("a result").clone();
        let a = ArgminProblem::new(&p, &s).expect("supported");
        let gn_state = a.state(&x_gn).expect("state");
        let gn_cost = p.cost(&gn_state);

        let a = ArgminProblem::new(&p, &s)
            .expect("supported")
            .with_jacobi_scaling();
        let lbfgs = LBFGS::new(MoreThuenteLineSearch::new(), 10)
            .with_tolerance_cost(1e-14)
            .expect("tol");
        let lb = Executor::new(a, lbfgs)
            .configure(|c| c.param(x0.clone()).max_iters(20_000))
            .run()
            .expect("L-BFGS runs");
        let x_lb = lb.state.get_best_param().expect("a result").clone();
        let a = ArgminProblem::new(&p, &s)
            .expect("supported")
            .with_jacobi_scaling();
        let lb_state = a.state(&x_lb).expect("state");
        let lb_cost = p.cost(&lb_state);

        println!(
            "LM {:.9} ({} it), Gauss-Newton {gn_cost:.9} ({} it), L-BFGS {lb_cost:.9} ({} it)",
            lm.final_cost,
            lm.iterations,
            gn.state.get_iter(),
            lb.state.get_iter()
        );
        for (name, cost, st) in [
            ("Gauss-Newton", gn_cost, &gn_state),
            ("L-BFGS", lb_cost, &lb_state),
        ] {
            assert!(
                (cost - lm.final_cost).abs() <= 1e-6 * lm.final_cost,
                "{name}: cost {cost} against LM {}",
                lm.final_cost
            );
            for (f, g) in focal(st).iter().zip(focal(&lm_state)) {
                assert!((f - g).abs() < 0.05, "{name}: focal {f} against LM {g} px");
            }
        }
    }
}
