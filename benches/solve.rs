//! Bundle adjustment on the standard scene (4 cameras, 17 joints x 500 frames, σ = 2 px,
//! start 2° / 5 cm / 5% focal / 3 cm points off the truth): `solve/standard_4cam` (least
//! squares) and `solve/standard_4cam_huber5` (Huber, 5 px). Accuracy is printed beside the
//! time: final RMS reprojection error and iterations.
//!
//! `solve/held_rig_bones_500f`: the motion pass's problem (`calibrate` stage 8) on the same
//! scene, every camera held and bone-length constancy on, one dense `3J x 3J` block per frame;
//! the joints' MPJPE against the truth is printed beside it. `solve/held_rig_bones_smooth_500f`
//! adds temporal smoothness (σ of the second difference 1 cm), which takes the banded path
//! (block tridiagonal `H_pp` over two-frame groups).

use criterion::{Criterion, criterion_group, criterion_main};
use gcpose::robust::loss::Loss;
use gcpose::solve::synthetic::{Scene, SceneSpec, perturb_points, perturb_rig, problem};
use gcpose::solve::{
    BoneLengthOptions, Freedom, Gauge, ProblemOptions, RefineOptions, ReprojectionOptions,
    SmoothnessOptions, SolverOptions, refine, solve,
};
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
    let mut opts = RefineOptions::default();
    opts.problem.gauge = Gauge::Rig;
    opts.problem.intrinsics.focal = Freedom::Fixed;
    opts.problem.bone_length = Some(BoneLengthOptions::new(scene.bones.clone()));
    let mut smooth = opts.clone();
    smooth.problem.smoothness = Some(SmoothnessOptions::default());
    for (name, opts) in [
        ("held_rig_bones_500f", opts),
        ("held_rig_bones_smooth_500f", smooth),
    ] {
        let out = refine(&scene.rig, &scene.detections, &opts).expect("valid scene");
        let (mut sum, mut n) = (0.0, 0usize);
        for (est, gt) in out.points.iter().zip(&scene.points) {
            for (e, g) in est.iter().zip(gt) {
                if let Some(e) = e {
                    sum += (e - g).norm();
                    n += 1;
                }
            }
        }
        eprintln!(
            "solve/{name}: {} iterations, MPJPE {:.3} mm over {n} joints",
            out.report.iterations,
            1e3 * sum / n as f64
        );
        group.bench_function(name, |b| {
            b.iter(|| black_box(refine(&scene.rig, &scene.detections, &opts).expect("valid")))
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
