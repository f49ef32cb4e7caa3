//! Our Levenberg-Marquardt against argmin's Gauss-Newton (backtracking line search) and L-BFGS
//! (More-Thuente) through `solve::argmin_adapter`, on the standard scene (4 cameras on a
//! ring, 17 joints, σ = 2 px, start 2° / 5 cm / 5% focal / 3 cm points off the truth) cut to
//! 20 frames: argmin's Gauss-Newton forms and inverts the dense normal matrix over every
//! unknown (here 1041), which the 500 frames of `solve/standard_4cam` (25 521 unknowns) would
//! make a 5 GB matrix. Accuracy is printed beside the time: each solver's final cost against
//! LM's and its iterations. Run with `cargo bench --profile test --features argmin --bench
//! argmin`.

use argmin::core::{Executor, State as _};
use argmin::solver::gaussnewton::GaussNewtonLS;
use argmin::solver::linesearch::condition::ArmijoCondition;
use argmin::solver::linesearch::{BacktrackingLineSearch, MoreThuenteLineSearch};
use argmin::solver::quasinewton::LBFGS;
use criterion::{Criterion, criterion_group, criterion_main};
use gcpose::solve::argmin_adapter::ArgminProblem;
use gcpose::solve::synthetic::{Scene, SceneSpec, perturb_points, perturb_rig, problem};
use gcpose::solve::{Problem, ProblemOptions, SolverOptions, State, solve};
use nalgebra::DVector;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

const FRAMES: usize = 20;

/// `cargo test --all-targets` runs each bench once without `--bench`: a 3-frame cut then keeps
/// that run short.
fn frames() -> usize {
    if std::env::args().any(|a| a == "--bench") {
        FRAMES
    } else {
        3
    }
}

/// The cost of the problem at argmin's result `x` (the chart of the adapter at `start`).
fn cost_at(p: &Problem, start: &State, x: &DVector<f64>) -> f64 {
    let st = ArgminProblem::new(p, start)
        .expect("supported")
        .state(x)
        .expect("state");
    p.cost(&st)
}

fn bench(c: &mut Criterion) {
    let scene = Scene::generate(
        &SceneSpec {
            frames: frames(),
            ..SceneSpec::standard()
        },
        7,
    );
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let rig = perturb_rig(&scene.rig, &mut rng, 2.0, 0.05, 0.05);
    let pts = perturb_points(&scene.points, &mut rng, 0.03);
    let (prob, start) = problem(&scene, &rig, &pts, &ProblemOptions::default()).expect("valid");
    // One closure per solver, each a whole solve from `start` returning (final cost,
    // iterations): the accuracy line and the timings run the same code.
    let lm = || {
        let mut s = start.clone();
        let r = solve(&prob, &mut s, &SolverOptions::default());
        (r.final_cost, r.iterations as u64)
    };
    let gauss_newton = || {
        let a = ArgminProblem::new(&prob, &start).expect("supported");
        let x0 = DVector::zeros(a.num_parameters());
        let ls = BacktrackingLineSearch::new(ArmijoCondition::new(1e-4).expect("c"));
        let r = Executor::new(a, GaussNewtonLS::new(ls))
            .configure(|c| c.param(x0).max_iters(50))
            .run()
            .expect("Gauss-Newton runs");
        let x = r.state.get_best_param().expect("a result");
        (cost_at(&prob, &start, x), r.state.get_iter())
    };
    let lbfgs = || {
        let a = ArgminProblem::new(&prob, &start).expect("supported");
        let x0 = DVector::zeros(a.num_parameters());
        let solver = LBFGS::new(MoreThuenteLineSearch::new(), 10)
            .with_tolerance_cost(1e-14)
            .expect("tol");
        let r = Executor::new(a, solver)
            .configure(|c| c.param(x0).max_iters(20_000))
            .run()
            .expect("L-BFGS runs");
        let x = r.state.get_best_param().expect("a result");
        (cost_at(&prob, &start, x), r.state.get_iter())
    };
    let (lm_cost, lm_it) = lm();
    let (gn_cost, gn_it) = gauss_newton();
    let (lb_cost, lb_it) = lbfgs();
    eprintln!(
        "argmin/standard_4cam_{}f: {} unknowns; LM cost {lm_cost:.9e} in {lm_it} iterations; Gauss-Newton {gn_cost:.9e} ({:+.1e} relative) in {gn_it}; L-BFGS {lb_cost:.9e} ({:+.1e} relative) in {lb_it}",
        frames(),
        prob.num_parameters(),
        (gn_cost - lm_cost) / lm_cost,
        (lb_cost - lm_cost) / lm_cost,
    );
    let mut group = c.benchmark_group("argmin");
    group.sample_size(10);
    let name = |s: &str| format!("{s}/standard_4cam_{}f", frames());
    group.bench_function(name("lm"), |b| b.iter(|| black_box(lm())));
    group.bench_function(name("gauss_newton_ls"), |b| {
        b.iter(|| black_box(gauss_newton()))
    });
    group.bench_function(name("lbfgs"), |b| b.iter(|| black_box(lbfgs())));
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
