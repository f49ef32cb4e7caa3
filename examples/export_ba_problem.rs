//! Exports the standard bundle-adjustment problem (4 cameras, 17 joints x 500 frames, σ = 2 px,
//! start: 2° / 5 cm / 5% focal / 3 cm points off the truth) as JSON for an independent solver
//! (`paper-repro/ceres_ba.py`, Ceres through pycolmap), solves it with gcpose and writes
//! gcpose's result next to it.
//!
//! `cargo run --release --example export_ba_problem -- OUT.json [huber:5]`

use gcpose::robust::loss::Loss;
use gcpose::solve::synthetic::{Scene, SceneSpec, perturb_points, perturb_rig, problem};
use gcpose::solve::{ProblemOptions, ReprojectionOptions, SolverOptions, solve};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::json;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let out = args
        .next()
        .ok_or("usage: export_ba_problem OUT.json [LOSS]")?;
    let loss: Loss = match args.next() {
        Some(l) => l.parse()?,
        None => Loss::Trivial,
    };
    let spec = SceneSpec::standard();
    let scene = Scene::generate(&spec, 7);
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let rig = perturb_rig(&scene.rig, &mut rng, 2.0, 0.05, 0.05);
    let pts = perturb_points(&scene.points, &mut rng, 0.03);
    let opts = ProblemOptions {
        reprojection: Some(ReprojectionOptions {
            loss,
            ..Default::default()
        }),
        ..Default::default()
    };
    let (prob, mut state) = problem(&scene, &rig, &pts, &opts)?;
    let cameras: Vec<_> = rig
        .cameras
        .iter()
        .map(|c| {
            json!({
                "name": c.name, "f": c.intrinsics.fx, "cx": c.intrinsics.cx, "cy": c.intrinsics.cy,
                "width": c.image_size[0], "height": c.image_size[1],
                "R": (0..3).map(|i| (0..3).map(|j| c.pose.r[(i, j)]).collect::<Vec<_>>()).collect::<Vec<_>>(),
                "t": [c.pose.t.x, c.pose.t.y, c.pose.t.z],
            })
        })
        .collect();
    let points: Vec<[f64; 3]> = state.points.iter().map(|p| [p.x, p.y, p.z]).collect();
    let mut observations = Vec::new();
    for i in 0..prob.num_points() {
        for o in prob.observations(i) {
            observations.push(json!([i, o.camera, o.pixel.x, o.pixel.y]));
        }
    }
    let initial_cost = prob.cost(&state);
    let summary = solve(&prob, &mut state, &SolverOptions::default());
    let n = prob.num_observations() as f64;
    let doc = json!({
        "description": "gcpose standard BA scene: 4 cameras, 17 joints x 500 frames, sigma 2 px; SIMPLE_PINHOLE (f free per camera, principal point fixed), camera 0 pose and the camera 0-1 baseline held by gcpose",
        "loss": loss.to_string(),
        "cameras": cameras,
        "points": points,
        "observations": observations,
        "gcpose": {
            "initial_cost": initial_cost,
            "final_cost": summary.final_cost,
            "final_rms_px": (2.0 * summary.final_cost / n).sqrt(),
            "iterations": summary.iterations,
            "termination": format!("{:?}", summary.termination),
            "time_s": summary.time_s,
        },
    });
    std::fs::write(&out, serde_json::to_string(&doc)?)?;
    eprintln!(
        "{out}: {} points, {} observations; gcpose {:?}",
        prob.num_points(),
        prob.num_observations(),
        summary
    );
    Ok(())
}
