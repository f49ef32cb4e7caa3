//! Times the bundle adjustment on a synthetic scene and prints the report as JSON.
//!
//! `cargo run --release --example solve_scale -- [standard|dome] [huber:5] [frames=N] [dense|sparse]`
//! (default: the dome, 31 cameras x 19 joints x 2000 frames). Peak memory:
//! `/usr/bin/time -v target/release/examples/solve_scale dome`.

use gcpose::robust::loss::Loss;
use gcpose::solve::synthetic::{Scene, SceneSpec, perturb_rig};
use gcpose::solve::{LinearSolver, RefineOptions, ReprojectionOptions, refine};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut spec = SceneSpec::dome();
    let mut opts = RefineOptions::default();
    for a in std::env::args().skip(1) {
        if a == "standard" {
            spec = SceneSpec::standard();
        } else if a == "dome" {
            spec = SceneSpec::dome();
        } else if a == "sparse" {
            opts.solver.linear_solver = LinearSolver::Sparse;
        } else if a == "dense" {
            opts.solver.linear_solver = LinearSolver::Dense;
        } else if let Some(n) = a.strip_prefix("frames=") {
            spec.frames = n.parse()?;
        } else {
            let loss: Loss = a.parse()?;
            opts.problem.reprojection = Some(ReprojectionOptions {
                loss,
                ..Default::default()
            });
        }
    }
    let t0 = std::time::Instant::now();
    let scene = Scene::generate(&spec, 7);
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let start = perturb_rig(&scene.rig, &mut rng, 2.0, 0.05, 0.05);
    let gen_s = t0.elapsed().as_secs_f64();
    let out = refine(&start, &scene.detections, &opts)?;
    let r = &out.report;
    eprintln!(
        "{} cameras x {} joints x {} frames: generated in {gen_s:.2} s; refine {:.3} s (solve {:.3} s), {} iterations ({} accepted), {:?}, cost {:.6e} -> {:.6e}, rms {:.6} px, reduced system {} ({:?})",
        spec.cameras,
        spec.joints,
        spec.frames,
        r.time_s,
        r.rounds[0].summary.time_s,
        r.iterations,
        r.accepted_steps,
        r.termination,
        r.initial_cost,
        r.final_cost,
        r.rms_px,
        r.rounds[0].summary.num_reduced_parameters,
        r.rounds[0].summary.linear_solver
    );
    println!("{}", serde_json::to_string_pretty(r)?);
    Ok(())
}
