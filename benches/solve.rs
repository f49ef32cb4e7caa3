//! Bundle adjustment on the standard scene (4 cameras, 17 joints x 500 frames, σ = 2 px,
//! start 2° / 5 cm / 5% focal / 3 cm points off the truth): `solve/standard_4cam` (least
//! squares) and `solve/standard_4cam_huber5` (Huber, 5 px). Accuracy is printed beside the
//! time: final RMS reprojection error and iterations.

use criterion::{Criterion, criterion_group, criterion_main};
use gcpose::robust::loss::Loss;
use gcpose::solve::synthetic::{Scene, SceneSpec, perturb_points, perturb_rig, problem};
use gcpose::solve::{ProblemOptions, ReprojectionOptions, SolverOptions, solve};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let scene = Scene::generate(&SceneSpec::standard(), 7);
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let rig = perturb_rig(&scene.rig, &mut rng, 2.0, 0.05, 0.05);
    let pts = perturb_points(&scene.points, &mut rng, 0.03);
    let mut group = c.benchmark_group("solve");
    group.sample_size(20);
    for (name, loss) in [
        ("standard_4cam", Loss::Trivial),
        ("standard_4cam_huber5", Loss::Huber(5.0)),
    ] {
        let opts = ProblemOptions {
            reprojection: Some(ReprojectionOptions {
                loss,
                ..Default::default()
            }),
            ..Default::default()
        };
        let (prob, start) = problem(&scene, &rig, &pts, &opts).expect("valid scene");
        let mut s = start.clone();
        let summary = solve(&prob, &mut s, &SolverOptions::default());
        eprintln!(
            "solve/{name}: {} iterations, {:?}, cost {:.6e} -> {:.6e}, RMS {:.6} px over {} observations",
            summary.iterations,
            summary.termination,
            summary.initial_cost,
            summary.final_cost,
            (2.0 * summary.final_cost / prob.num_observations() as f64).sqrt(),
            prob.num_observations()
        );
        group.bench_function(name, |b| {
            b.iter(|| {
                let mut s = start.clone();
                black_box(solve(&prob, &mut s, &SolverOptions::default()))
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
