//! gcpose's bundle adjustment against Ceres on the same problem. The fixtures
//! `paper-repro/ceres_ba_*_1thread.json` come from `paper-repro/ceres_ba.py` (Ceres through
//! pycolmap 4.2.1, DENSE_SCHUR) on the problem that `examples/export_ba_problem.rs` writes;
//! this test rebuilds that problem (same seeds) and compares the final costs.

use gcpose::robust::loss::Loss;
use gcpose::solve::synthetic::{Scene, SceneSpec, perturb_points, perturb_rig, problem};
use gcpose::solve::{ProblemOptions, ReprojectionOptions, SolverOptions, solve};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn check(loss: Loss, fixture: &str) {
    let text = std::fs::read_to_string(format!(
        "{}/paper-repro/{fixture}",
        env!("CARGO_MANIFEST_DIR")
    ))
    .expect("fixture");
    let f: serde_json::Value = serde_json::from_str(&text).expect("json");
    let scene = Scene::generate(&SceneSpec::standard(), 7);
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
    let (prob, mut state) = problem(&scene, &rig, &pts, &opts).expect("valid");
    let ceres_initial = f["ceres_initial_cost"].as_f64().expect("number");
    let ours_initial = prob.cost(&state);
    assert!(
        (ours_initial - ceres_initial).abs() < 1e-9 * ceres_initial,
        "not the same problem: {ours_initial} vs {ceres_initial}"
    );
    let s = solve(&prob, &mut state, &SolverOptions::default());
    assert!(s.termination.converged(), "{:?}", s.termination);
    let n = prob.num_observations() as f64;
    let ours = (2.0 * s.final_cost / n).sqrt();
    let ceres = f["ceres_final_rms_px"].as_f64().expect("number");
    assert!(
        (ours - ceres).abs() < 1e-4,
        "{loss}: gcpose {ours} px vs Ceres {ceres} px"
    );
}

#[test]
fn least_squares_matches_ceres() {
    check(Loss::Trivial, "ceres_ba_trivial_1thread.json");
}

#[test]
fn huber_matches_ceres() {
    check(Loss::Huber(5.0), "ceres_ba_huber5_1thread.json");
}
