//! The Gröbner-basis families in the bundle adjustment: exact Jacobians, GC alone pulling a
//! perturbed rig back to the truth on exact data, and the GC + reprojection ablation on noisy
//! data (whose outcome is measured, not decided in advance).

use gcpose::camera::Rig;
use gcpose::eval::compare_rigs;
use gcpose::numdiff::central_jacobian;
use gcpose::solve::gc_family::GcFamily;
use gcpose::solve::synthetic::{Scene, SceneSpec, perturb_rig};
use gcpose::solve::{
    CameraResidualFamily, FamilyOptions, Freedom, GcOptions, Observation, PointBlock, Problem,
    ProblemOptions, RefineOptions, SolverOptions, refine, solve,
};
use nalgebra::{DVector, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn points(scene: &Scene) -> Vec<PointBlock> {
    let mut out = Vec::new();
    for (f, frame) in scene.points.iter().enumerate() {
        for (j, x) in frame.iter().enumerate() {
            let observations: Vec<Observation> = (0..scene.rig.len())
                .filter_map(|c| {
                    scene.detections[c][f][j].map(|(pixel, confidence)| Observation {
                        camera: c,
                        pixel,
                        confidence,
                    })
                })
                .collect();
            if observations.len() >= 2 {
                out.push(PointBlock {
                    frame: f,
                    joint: j,
                    position: *x,
                    observations,
                });
            }
        }
    }
    out
}

/// Camera `c`'s parameters moved by `d = [δr (3), δt (3), δfx, δfy, δcx, δcy, δskew]`.
fn moved(rig: &Rig, c: usize, d: &DVector<f64>) -> Rig {
    let mut r = rig.clone();
    let cam = &mut r.cameras[c];
    cam.pose = cam.pose.plus(
        &Vector3::new(d[0], d[1], d[2]),
        &Vector3::new(d[3], d[4], d[5]),
    );
    let mut k = cam.intrinsics.to_array();
    for i in 0..5 {
        k[i] += d[6 + i];
    }
    cam.intrinsics = gcpose::camera::Intrinsics::from_array(&k);
    r
}

#[test]
fn gc_block_jacobians_match_central_differences() {
    let spec = SceneSpec {
        frames: 3,
        sigma_px: 1.0,
        ..SceneSpec::standard()
    };
    let scene = Scene::generate(&spec, 21);
    let (problem, _) =
        Problem::new(&scene.rig, points(&scene), &ProblemOptions::default()).expect("valid");
    for order in [2, 3, 4] {
        let fam = GcFamily::from_problem(&problem, &scene.rig, order, 0).expect("4 cameras");
        assert!(fam.num_blocks() > 0);
        let blocks = fam.evaluate(&scene.rig, true);
        // A few blocks, every camera of each: the analytic 11 columns against central
        // differences of the same block's residuals.
        for b in (0..blocks.len()).step_by(blocks.len() / 5 + 1) {
            for (k, &c) in blocks[b].cameras.iter().enumerate() {
                let f = |d: &DVector<f64>| {
                    fam.evaluate(&moved(&scene.rig, c, d), false)[b]
                        .residuals
                        .clone()
                };
                let num = central_jacobian(f, &DVector::zeros(11), 1e-7);
                let ana = &blocks[b].jacobians[k];
                let scale = num.amax().max(1e-9);
                let d = (ana - &num).amax() / scale;
                assert!(
                    d < 1e-5,
                    "GB-{order} block {b} camera {c}: relative discrepancy {d:.2e}"
                );
            }
        }
    }
}

#[test]
fn gc_alone_pulls_a_perturbed_rig_back_on_exact_data() {
    let spec = SceneSpec {
        frames: 20,
        sigma_px: 0.0,
        ..SceneSpec::standard()
    };
    let scene = Scene::generate(&spec, 22);
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    let start = perturb_rig(&scene.rig, &mut rng, 1.0, 0.03, 0.0);
    let mut opts = ProblemOptions {
        reprojection: None,
        ..Default::default()
    };
    opts.intrinsics.focal = Freedom::Fixed;
    opts.gc = Some(GcOptions::default());
    // A camera-only problem: no 3D points, the GC families read the exact detections.
    let (mut problem, mut state) = Problem::new(&start, Vec::new(), &opts).expect("valid");
    let blocks = points(&scene);
    let joints: Vec<&[Observation]> = blocks.iter().map(|b| b.observations.as_slice()).collect();
    for order in [2, 3, 4] {
        let fam = GcFamily::from_observations(&joints, &start, order, 0).expect("4 cameras");
        problem
            .add_camera_family(Box::new(fam), FamilyOptions::default())
            .expect("valid");
    }
    let before = compare_rigs(&start, &scene.rig).expect("same size");
    let tight = SolverOptions {
        function_tolerance: 1e-14,
        parameter_tolerance: 1e-14,
        ..Default::default()
    };
    let summary = solve(&problem, &mut state, &tight);
    // LM accepts only steps that lower the cost: the GC cost falls monotonically, here by
    // twelve orders of magnitude, to the exact rig.
    assert!(
        summary.accepted_steps > 0 && summary.final_cost < 1e-12 * summary.initial_cost,
        "{summary:?}"
    );
    let after = compare_rigs(&state.rig, &scene.rig).expect("same size");
    let (b, a) = (
        before.relative_rotation_deg.expect("pairs").max,
        after.relative_rotation_deg.expect("pairs").max,
    );
    assert!(
        b > 0.5 && a < 1e-5,
        "relative rotation {b:.3} deg -> {a:.2e} deg"
    );
    assert!(after.translation_direction_deg.expect("pairs").max < 1e-4);
}

/// GC + reprojection against reprojection alone on noisy data, from the same perturbed
/// start: both must converge; which is closer to the truth is printed, not asserted (run with
/// `--nocapture`).
#[test]
fn gc_with_reprojection_ablation_on_noisy_data() {
    let spec = SceneSpec {
        frames: 60,
        sigma_px: 2.0,
        ..SceneSpec::standard()
    };
    let scene = Scene::generate(&spec, 23);
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    let start = perturb_rig(&scene.rig, &mut rng, 2.0, 0.05, 0.05);
    let mut results = Vec::new();
    for (name, gc) in [
        ("reprojection", None),
        ("reprojection + GC", Some(GcOptions::default())),
    ] {
        let mut o = RefineOptions::default();
        o.problem.gc = gc;
        let r = refine(&start, &scene.detections, &o).expect("refines");
        assert!(
            r.report.termination.converged(),
            "{name}: {:?}",
            r.report.termination
        );
        let e = compare_rigs(&r.rig, &scene.rig).expect("same size");
        let (rot, focal) = (
            e.relative_rotation_deg.expect("pairs").median,
            e.focal_pct.expect("cameras").median,
        );
        eprintln!(
            "{name}: median relative rotation {rot:.4} deg, median focal error {focal:.3}%, RMS {:.4} px",
            r.report.rms_px
        );
        results.push((rot, focal, r.report.rms_px));
    }
    // GC does not pull the reprojection fit off its noise floor: the two RMS agree to 1%.
    let (a, b) = (results[0].2, results[1].2);
    assert!((b / a - 1.0).abs() < 0.01, "RMS {a:.4} px vs {b:.4} px");
}
