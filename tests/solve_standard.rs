//! End-to-end tests of the bundle adjustment (`gcpose::solve`) on synthetic scenes.

mod common;

use gcpose::camera::Rig;
use gcpose::eval::Similarity;
use gcpose::eval::{compare_rigs, mpjpe};
use gcpose::robust::loss::Loss;
use gcpose::solve::synthetic::{DetectionGrid, Scene, SceneSpec, perturb_rig};
use gcpose::solve::{
    BoneLengthOptions, CameraResidualFamily, FamilyOptions, Freedom, Gauge, LinearSolver, Problem,
    ProblemOptions, RefineOptions, ReprojectionOptions, SampsonFamily, SampsonPair,
    SmoothnessOptions, SolverOptions, refine, solve,
};
use nalgebra::{Vector2, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The standard start: every camera rotated by 2°, its centre moved by 5 cm, its focal off by
/// 5%; the scene with `frames` frames and noise `sigma`.
fn perturbed(spec: &SceneSpec, seed: u64) -> (Scene, Rig) {
    let scene = Scene::generate(spec, seed);
    let mut rng = ChaCha8Rng::seed_from_u64(seed + 1000);
    let rig = perturb_rig(&scene.rig, &mut rng, 2.0, 0.05, 0.05);
    (scene, rig)
}

fn gt_points(scene: &Scene) -> Vec<Vec<Option<Vector3<f64>>>> {
    scene
        .points
        .iter()
        .map(|f| f.iter().map(|p| Some(*p)).collect())
        .collect()
}

/// MPJPE after mapping the estimate into the truth's world by the rig alignment (the gauge
/// holds camera 0 at its perturbed pose, so the worlds differ by a similarity).
fn aligned_mpjpe(est_rig: &Rig, est: &[Vec<Option<Vector3<f64>>>], scene: &Scene) -> f64 {
    let a = compare_rigs(est_rig, &scene.rig)
        .expect("same size")
        .alignment;
    let s = Similarity {
        scale: a.scale,
        r: gcpose::camera::so3::exp(&Vector3::from(a.rotation)),
        t: Vector3::from(a.translation),
    };
    let mapped: Vec<Vec<Option<Vector3<f64>>>> = est
        .iter()
        .map(|f| f.iter().map(|p| p.map(|x| s.apply(&x))).collect())
        .collect();
    mpjpe(&mapped, &gt_points(scene)).expect("points")
}

#[test]
fn standard_scene_converges_to_the_noise_floor() {
    let spec = SceneSpec::standard();
    let (scene, start) = perturbed(&spec, 11);
    let out = refine(&start, &scene.detections, &RefineOptions::default()).expect("valid input");
    let r = &out.report;
    assert!(r.termination.converged(), "{:?}", r.termination);
    let s = &r.rounds[0].summary;
    // Expected RMS of the 2D error at the optimum: σ √2 √(1 - p / 2N).
    let n2 = 2.0 * s.num_parameters as f64;
    let nobs = r.rounds[0].observations as f64;
    let expected = spec.sigma_px * 2f64.sqrt() * (1.0 - n2 / 2.0 / (2.0 * nobs)).sqrt();
    assert!(
        (r.rms_px / expected - 1.0).abs() < 0.02,
        "rms {} vs expected {expected}",
        r.rms_px
    );
    for c in &r.cameras {
        assert_eq!(c.count, 500 * 17, "{}", c.name);
        assert!(c.rms_px.expect("observed") < 1.1 * expected, "{}", c.name);
    }
    // The same minimum as from the ground truth.
    let from_gt =
        refine(&scene.rig, &scene.detections, &RefineOptions::default()).expect("valid input");
    let (a, b) = (r.final_cost, from_gt.report.final_cost);
    assert!(
        (a - b).abs() < 1e-6 * b,
        "final cost {a} from the perturbed start, {b} from the truth"
    );
    assert!(r.initial_cost > 10.0 * a);
    // Noise-level agreement with the truth.
    let e = compare_rigs(&out.rig, &scene.rig).expect("same size");
    assert!(
        e.rotation_deg.expect("cameras").max < 0.05,
        "{:?}",
        e.rotation_deg
    );
    assert!(e.focal_pct.expect("cameras").max < 0.5, "{:?}", e.focal_pct);
    let err = aligned_mpjpe(&out.rig, &out.points, &scene);
    assert!(err < 0.01, "MPJPE {err} m");
}

#[test]
fn gauge_holds_and_rig_error_vanishes_without_noise() {
    let spec = SceneSpec {
        frames: 60,
        sigma_px: 0.0,
        ..SceneSpec::standard()
    };
    let (scene, start) = perturbed(&spec, 12);
    let mut opts = RefineOptions::default();
    opts.solver.function_tolerance = 1e-14;
    opts.solver.parameter_tolerance = 1e-14;
    let out = refine(&start, &scene.detections, &opts).expect("valid input");
    assert_eq!(
        out.rig.cameras[0].pose, start.cameras[0].pose,
        "camera 0 pose must not move"
    );
    let d0 = (start.cameras[1].center() - start.cameras[0].center()).norm();
    let d1 = (out.rig.cameras[1].center() - out.rig.cameras[0].center()).norm();
    assert!((d0 - d1).abs() < 1e-12 * d0, "baseline {d0} -> {d1}");
    assert!(out.report.rms_px < 1e-6, "rms {}", out.report.rms_px);
    let e = compare_rigs(&out.rig, &scene.rig).expect("same size");
    let before = compare_rigs(&start, &scene.rig).expect("same size");
    assert!(before.rotation_deg.expect("cameras").max > 1.0);
    assert!(
        e.rotation_deg.expect("cameras").max < 1e-6,
        "{:?}",
        e.rotation_deg
    );
    assert!(e.relative_rotation_deg.expect("pairs").max < 1e-6);
    assert!(
        e.centre_pct.expect("cameras").max < 1e-6,
        "{:?}",
        e.centre_pct
    );
    assert!(
        e.focal_pct.expect("cameras").max < 1e-6,
        "{:?}",
        e.focal_pct
    );
}

fn with_outliers(
    det: &DetectionGrid,
    rng: &mut ChaCha8Rng,
    fraction: f64,
) -> (DetectionGrid, usize) {
    let mut out = det.clone();
    let mut n = 0;
    for cam in out.iter_mut() {
        for frame in cam.iter_mut() {
            for d in frame.iter_mut().flatten() {
                if rng.random_range(0.0..1.0) < fraction {
                    d.0 += Vector2::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0))
                        .normalize()
                        * 60.0;
                    n += 1;
                }
            }
        }
    }
    (out, n)
}

#[test]
fn huber_loss_and_outlier_rounds_resist_gross_errors() {
    let spec = SceneSpec {
        frames: 150,
        ..SceneSpec::standard()
    };
    let (scene, start) = perturbed(&spec, 13);
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let (det, n_out) = with_outliers(&scene.detections, &mut rng, 0.05);
    assert!(n_out > 300);
    // Distance to the solution on the clean detections.
    let clean = refine(&start, &scene.detections, &RefineOptions::default()).expect("valid input");
    let focal = |o: &RefineOptions| {
        let out = refine(&start, &det, o).expect("valid input");
        let e = compare_rigs(&out.rig, &clean.rig).expect("same size");
        (
            e.focal_pct.expect("cameras").max + e.rotation_deg.expect("cameras").max,
            out,
        )
    };
    let (plain, _) = focal(&RefineOptions::default());
    let mut huber = RefineOptions::default();
    huber.problem.reprojection = Some(ReprojectionOptions {
        loss: Loss::Huber(5.0),
        ..Default::default()
    });
    let (robust, _) = focal(&huber);
    let rounds = RefineOptions {
        outlier_thresholds_px: vec![15.0, 10.0, 6.0],
        ..RefineOptions::default()
    };
    let (dropped, out) = focal(&rounds);
    assert!(
        robust < 0.5 * plain,
        "Huber error {robust} vs least squares {plain}"
    );
    assert!(
        dropped < 0.5 * plain,
        "outlier rounds {dropped} vs least squares {plain}"
    );
    let total: usize = out.report.rounds.iter().map(|r| r.dropped).sum();
    assert!(
        total >= n_out * 9 / 10 && total < n_out * 11 / 10 + 50,
        "dropped {total} of {n_out} outliers"
    );
    // What is kept fits to the noise floor σ √2 √(1 - p / 2N) of the kept observations.
    let last = &out.report.rounds[out.report.rounds.len() - 1];
    let expected = spec.sigma_px
        * 2f64.sqrt()
        * (1.0 - last.summary.num_parameters as f64 / (2.0 * last.observations as f64)).sqrt();
    assert!(
        (out.report.rms_px / expected - 1.0).abs() < 0.05,
        "rms {} vs {expected}",
        out.report.rms_px
    );
}

#[test]
fn bone_length_gauge_fixes_metric_scale() {
    let spec = SceneSpec {
        frames: 80,
        ..SceneSpec::standard()
    };
    let (scene, start) = perturbed(&spec, 14);
    let bones = scene.bones.clone();
    let truth: Vec<f64> = bones
        .iter()
        .map(|[a, b]| (scene.points[0][*a] - scene.points[0][*b]).norm())
        .collect();
    // Start at a wrong scale: the baseline gauge cannot fix it, the bone prior can.
    let mut scaled = start.clone();
    for c in scaled.cameras.iter_mut() {
        c.pose.t *= 1.3;
    }
    let mut opts = RefineOptions::default();
    // A strong prior (0.3% of the length costs 1 px) so that its effect on the joints is
    // visible.
    opts.problem.bone_length = Some(BoneLengthOptions {
        sigma_rel: 0.003,
        ..BoneLengthOptions::new(bones.clone())
    });
    opts.problem.gauge = Gauge::BoneLength {
        bone: 1,
        length_m: truth[1],
    };
    let out = refine(&scaled, &scene.detections, &opts).expect("valid input");
    assert!(
        out.report.termination.converged(),
        "{:?}",
        out.report.termination
    );
    assert!((out.bone_lengths[1] - truth[1]).abs() < 1e-12);
    let e = compare_rigs(&out.rig, &scene.rig).expect("same size");
    assert!(
        (e.alignment.scale - 1.0).abs() < 0.01,
        "scale {}",
        e.alignment.scale
    );
    for (k, (l, t)) in out.bone_lengths.iter().zip(&truth).enumerate() {
        assert!((l - t).abs() < 0.01, "bone {k}: {l} vs {t}");
    }
    // Bones make the joints of a frame consistent: lengths vary less than without them.
    let spread = |pts: &Vec<Vec<Option<Vector3<f64>>>>| {
        let [a, b] = bones[2];
        let l: Vec<f64> = pts
            .iter()
            .map(|f| (f[a].expect("seen") - f[b].expect("seen")).norm())
            .collect();
        let m = l.iter().sum::<f64>() / l.len() as f64;
        (l.iter().map(|v| (v - m).powi(2)).sum::<f64>() / l.len() as f64).sqrt()
    };
    let plain = refine(&start, &scene.detections, &RefineOptions::default()).expect("valid input");
    let (with, without) = (spread(&out.points), spread(&plain.points));
    assert!(
        with < 0.5 * without,
        "bone length spread {with} with the family, {without} without"
    );
}

/// Smoothness improves the per-frame pose (PA-MPJPE) and vanishes in the weak-prior limit.
/// It also biases the rig along the weakly observed focal-depth direction (a smoother,
/// slightly contracted scene costs less), so the rig-aligned MPJPE is not asserted.
#[test]
fn smoothness_improves_poses_and_vanishes_when_weak() {
    let spec = SceneSpec::standard();
    let (scene, start) = perturbed(&spec, 18);
    let gt = gt_points(&scene);
    let plain = refine(&start, &scene.detections, &RefineOptions::default()).expect("valid input");
    let mut opts = RefineOptions::default();
    opts.problem.smoothness = Some(SmoothnessOptions::default());
    let smooth = refine(&start, &scene.detections, &opts).expect("valid input");
    assert!(
        smooth.report.termination.converged(),
        "{:?}",
        smooth.report.termination
    );
    let e0 = gcpose::eval::pa_mpjpe(&plain.points, &gt).expect("points");
    let e1 = gcpose::eval::pa_mpjpe(&smooth.points, &gt).expect("points");
    assert!(
        e1 < 0.9 * e0,
        "PA-MPJPE {e1} m with smoothness, {e0} m without"
    );
    assert!(smooth.report.rms_px > plain.report.rms_px);
    opts.problem.smoothness = Some(SmoothnessOptions {
        sigma_m: 1e3,
        ..Default::default()
    });
    let weak = refine(&start, &scene.detections, &opts).expect("valid input");
    let (a, b) = (weak.report.final_cost, plain.report.final_cost);
    assert!((a - b).abs() < 1e-6 * b, "weak prior cost {a} vs {b}");
}

#[test]
fn sampson_family_alone_refines_the_poses() {
    // Camera-only problem: no points, Sampson residuals on exact correspondences.
    let spec = SceneSpec {
        frames: 40,
        sigma_px: 0.0,
        ..SceneSpec::standard()
    };
    let (scene, _) = perturbed(&spec, 15);
    let mut rng = ChaCha8Rng::seed_from_u64(15);
    let start = perturb_rig(&scene.rig, &mut rng, 1.0, 0.03, 0.0);
    let mut pairs = Vec::new();
    for i in 0..4 {
        for j in i + 1..4 {
            let mut p = SampsonPair {
                first: i,
                second: j,
                ..Default::default()
            };
            for f in &scene.points {
                for x in f {
                    p.x1.push(scene.rig.cameras[i].project(x));
                    p.x2.push(scene.rig.cameras[j].project(x));
                    p.weights.push(1.0);
                }
            }
            pairs.push(p);
        }
    }
    let mut opts = ProblemOptions {
        reprojection: None,
        sampson: Some(FamilyOptions::default()),
        ..Default::default()
    };
    opts.intrinsics.focal = Freedom::Fixed;
    let (mut problem, mut state) = Problem::new(&start, Vec::new(), &opts).expect("valid");
    let family = SampsonFamily::new(pairs);
    let before = family
        .evaluate(&start, false)
        .iter()
        .map(|b| b.residuals[0].powi(2))
        .sum::<f64>();
    problem
        .add_camera_family(Box::new(family), FamilyOptions::default())
        .expect("valid");
    let tight = SolverOptions {
        function_tolerance: 1e-14,
        parameter_tolerance: 1e-14,
        ..Default::default()
    };
    let summary = solve(&problem, &mut state, &tight);
    assert!(summary.final_cost < 1e-12 * before, "{summary:?}");
    let e = compare_rigs(&state.rig, &scene.rig).expect("same size");
    assert!(
        e.relative_rotation_deg.expect("pairs").max < 1e-5,
        "{:?}",
        e.relative_rotation_deg
    );
    assert!(e.translation_direction_deg.expect("pairs").max < 1e-4);
}

#[test]
fn dome_rig_takes_the_sparse_path_and_reaches_the_noise_floor() {
    let spec = SceneSpec {
        frames: 30,
        ..SceneSpec::dome()
    };
    let (scene, start) = perturbed(&spec, 19);
    let out = refine(&start, &scene.detections, &RefineOptions::default()).expect("valid input");
    let s = &out.report.rounds[0].summary;
    assert_eq!(s.linear_solver, LinearSolver::Sparse);
    assert_eq!(s.num_reduced_parameters, 1 + 6 + 29 * 7);
    assert!(
        out.report.termination.converged(),
        "{:?}",
        out.report.termination
    );
    let nobs = out.report.rounds[0].observations as f64;
    let expected =
        spec.sigma_px * 2f64.sqrt() * (1.0 - s.num_parameters as f64 / (2.0 * nobs)).sqrt();
    assert!(
        (out.report.rms_px / expected - 1.0).abs() < 0.02,
        "rms {} vs {expected}",
        out.report.rms_px
    );
    // Without noise the rig is recovered exactly (alignment-free errors).
    let spec = SceneSpec {
        sigma_px: 0.0,
        ..spec
    };
    let (scene, start) = perturbed(&spec, 19);
    let mut opts = RefineOptions::default();
    opts.solver.function_tolerance = 1e-14;
    opts.solver.parameter_tolerance = 1e-14;
    let out = refine(&start, &scene.detections, &opts).expect("valid input");
    let e = compare_rigs(&out.rig, &scene.rig).expect("same size");
    let rel = e.relative_rotation_deg.expect("pairs");
    assert!(rel.max < 1e-6, "{rel:?}");
    assert!(
        e.focal_pct.expect("cameras").max < 1e-6,
        "{:?}",
        e.focal_pct
    );
}

#[test]
fn sparse_and_dense_reduced_solvers_agree() {
    let spec = SceneSpec {
        cameras: 6,
        frames: 40,
        ..SceneSpec::standard()
    };
    let (scene, start) = perturbed(&spec, 16);
    let run = |k: LinearSolver| {
        let mut o = RefineOptions::default();
        o.solver.linear_solver = k;
        o.problem.sampson = Some(FamilyOptions {
            weight: 0.3,
            loss: Loss::Cauchy(3.0),
        });
        refine(&start, &scene.detections, &o)
            .expect("valid input")
            .report
    };
    let (d, s) = (run(LinearSolver::Dense), run(LinearSolver::Sparse));
    assert_eq!(s.rounds[0].summary.linear_solver, LinearSolver::Sparse);
    assert!(d.termination.converged() && s.termination.converged());
    assert!(
        (d.final_cost - s.final_cost).abs() < 1e-9 * d.final_cost,
        "{} vs {}",
        d.final_cost,
        s.final_cost
    );
    assert_eq!(d.iterations, s.iterations);
}

#[test]
fn bad_input_is_an_error_naming_the_culprit() {
    let spec = SceneSpec {
        frames: 10,
        ..SceneSpec::standard()
    };
    let (scene, start) = perturbed(&spec, 17);
    let o = RefineOptions::default();
    // No observations at all.
    let empty: DetectionGrid = vec![vec![vec![None; 17]; 10]; 4];
    let e = refine(&start, &empty, &o).unwrap_err().to_string();
    assert!(e.contains("no joint is seen"), "{e}");
    // A camera with no observation.
    let mut det = scene.detections.clone();
    det[2] = vec![vec![None; 17]; 10];
    let e = refine(&start, &det, &o).unwrap_err().to_string();
    assert!(e.contains("cam_03"), "{e}");
    // A NaN pixel.
    let mut det = scene.detections.clone();
    det[1][4][7] = Some((Vector2::new(f64::NAN, 3.0), 0.9));
    let e = refine(&start, &det, &o).unwrap_err().to_string();
    assert!(
        e.contains("cam_02") && e.contains("frame 4") && e.contains("joint 7"),
        "{e}"
    );
    // DetectionGrid for the wrong number of cameras, and frames that do not line up.
    let e = refine(&start, &scene.detections[..3], &o)
        .unwrap_err()
        .to_string();
    assert!(e.contains("3 cameras"), "{e}");
    let mut det = scene.detections.clone();
    det[3].pop();
    assert!(
        refine(&start, &det, &o)
            .unwrap_err()
            .to_string()
            .contains("cam_04")
    );
    // A non-finite camera.
    let mut bad = start.clone();
    bad.cameras[1].intrinsics.fx = f64::NAN;
    assert!(
        refine(&bad, &scene.detections, &o)
            .unwrap_err()
            .to_string()
            .contains("cam_02")
    );
}

/// With [`Gauge::Rig`] and the intrinsics held, the refinement moves the joints alone: every
/// camera comes back bit for bit, and the joints reach the noise floor of triangulation.
#[test]
fn a_held_rig_refines_the_structure_alone() {
    let spec = SceneSpec {
        frames: 60,
        ..SceneSpec::standard()
    };
    let scene = Scene::generate(&spec, 22);
    let mut opts = RefineOptions::default();
    opts.problem.gauge = Gauge::Rig;
    opts.problem.intrinsics.focal = Freedom::Fixed;
    opts.problem.bone_length = Some(BoneLengthOptions::new(scene.bones.clone()));
    let out = refine(&scene.rig, &scene.detections, &opts).expect("valid input");
    assert!(
        out.report.termination.converged(),
        "{:?}",
        out.report.termination
    );
    common::assert_same_cameras(&out.rig, &scene.rig);
    assert_eq!(out.report.gauge, "every camera pose held");
    assert!(out.report.final_cost < out.report.initial_cost);
    // 2 px at 5 m with f = 1150 px is about 9 mm per view; four views average it down.
    let e = mpjpe(&out.points, &gt_points(&scene)).expect("points");
    assert!(e < 0.01, "MPJPE {:.1} mm", 1e3 * e);
}

/// `Refinement::inliers` is the data the last round solved on: it holds what the rounds kept
/// (as many observations as that round reports), drops the displaced detections and keeps
/// the clean ones, and a refinement on it alone, from the result, ends at the same cost.
#[test]
fn the_inliers_are_the_last_rounds_data() {
    let spec = SceneSpec {
        frames: 100,
        ..SceneSpec::standard()
    };
    let (scene, start) = perturbed(&spec, 17);
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let (det, n_out) = with_outliers(&scene.detections, &mut rng, 0.05);
    let opts = RefineOptions {
        outlier_thresholds_px: vec![15.0, 10.0, 6.0],
        ..RefineOptions::default()
    };
    let out = refine(&start, &det, &opts).expect("valid input");
    let last = out.report.rounds.last().expect("rounds");
    let kept = out.inliers.iter().flatten().flatten().flatten().count();
    assert_eq!(kept, last.observations);
    let (mut outliers_kept, mut clean_dropped, mut clean) = (0, 0, 0);
    for ((d, c), i) in det.iter().zip(&scene.detections).zip(&out.inliers) {
        for ((d, c), i) in d.iter().zip(c).zip(i) {
            for ((d, c), i) in d.iter().zip(c).zip(i) {
                let Some(d) = d else { continue };
                if let Some(i) = i {
                    assert_eq!(i, d, "an inlier is the input's detection");
                }
                if c.is_some_and(|c| c.0 != d.0) {
                    outliers_kept += usize::from(i.is_some());
                } else {
                    clean += 1;
                    clean_dropped += usize::from(i.is_none());
                }
            }
        }
    }
    // As in the rounds' own test: at least 90% of the outliers go (a joint that two cameras
    // see cannot tell which view is wrong when the error lies along the epipolar line).
    assert!(
        outliers_kept * 10 < n_out,
        "{outliers_kept} of {n_out} outliers kept"
    );
    assert!(
        clean_dropped * 50 < clean,
        "{clean_dropped} of {clean} clean ones dropped"
    );
    // (It re-triangulates the joints, so it starts above that optimum and returns to it.)
    let again = refine(&out.rig, &out.inliers, &RefineOptions::default()).expect("valid input");
    assert!(
        (again.report.final_cost - last.summary.final_cost).abs() < 1e-4 * last.summary.final_cost,
        "{} vs {}",
        again.report.final_cost,
        last.summary.final_cost
    );
}

/// The refinement is reproducible to the bit: twice on the same input, and on 1 or 2 threads
/// (rayon's work splitting decides no rounding: partial sums are added in a fixed order).
/// A parallel float `sum` in the cost once made two runs of `calibrate` on the synthetic
/// Human3.6M scene differ by 0.013° of rotation and 0.1% of focal length.
#[test]
fn the_refinement_is_the_same_to_the_bit_on_any_number_of_threads() {
    let spec = SceneSpec {
        frames: 120,
        ..SceneSpec::standard()
    };
    let (scene, start) = perturbed(&spec, 19);
    let mut rng = ChaCha8Rng::seed_from_u64(19);
    let (det, _) = with_outliers(&scene.detections, &mut rng, 0.05);
    let mut opts = RefineOptions {
        outlier_thresholds_px: vec![15.0, 10.0, 6.0],
        ..RefineOptions::default()
    };
    opts.problem.reprojection = Some(ReprojectionOptions {
        loss: Loss::Huber(5.0),
        ..Default::default()
    });
    let on = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("a thread pool")
            .install(|| refine(&start, &det, &opts).expect("valid input"))
    };
    let bits = |r: &gcpose::solve::Refinement| -> Vec<u64> {
        r.rig
            .cameras
            .iter()
            .flat_map(|c| {
                let mut v: Vec<f64> = c.pose.r.iter().chain(c.pose.t.iter()).copied().collect();
                v.extend(c.intrinsics.to_array());
                v
            })
            .chain(
                r.points
                    .iter()
                    .flatten()
                    .flatten()
                    .flat_map(|p| p.iter().copied()),
            )
            .chain([r.report.final_cost])
            .map(f64::to_bits)
            .collect()
    };
    let one = bits(&on(1));
    assert_eq!(one, bits(&on(2)), "1 and 2 threads differ");
    assert_eq!(one, bits(&on(2)), "two runs on 2 threads differ");
}
