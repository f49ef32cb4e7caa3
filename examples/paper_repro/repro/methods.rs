//! The methods of the tables, each a function from a scene to a rig (and, where the method
//! makes them, 3D joints), all built from the library's stages.

use super::bench::Scene;
use gcpose::calibrate::InitialRigReport;
use gcpose::calibrate::intrinsics::estimate_focals;
use gcpose::calibrate::pairwise::{Correspondences, PairGeometry, correspondences};
use gcpose::calibrate::pipeline::{CalibrateOptions, InitializationReport, calibrate};
use gcpose::calibrate::structure::{observation, triangulate_all};
use gcpose::calibrate::world_frame::BodyModel;
use gcpose::camera::{Intrinsics, Rig};
use gcpose::eval::{Similarity, compare_rigs, mpjpe};
use gcpose::robust::fundamental::{FundamentalOptions, SampleSolver, estimate_fundamental_with};
use gcpose::robust::loss::Loss;
use gcpose::robust::ransac::RansacOptions;
use gcpose::solve::{
    FamilyOptions, Freedom, GcOptions, RefineOptions, ReprojectionOptions, refine,
};
use nalgebra::{Vector2, Vector3};
use std::time::Instant;

/// Joints `[frame][keypoint]`.
pub type Points = Vec<Vec<Option<Vector3<f64>>>>;

/// Confidence threshold of every method (as `gcpose calibrate`'s default).
pub const CONFIDENCE: f64 = 0.3;
/// Robust loss of every objective: soft-L1 at 5 px (`gcpose calibrate`'s default).
pub const LOSS: Loss = Loss::SoftL1(5.0);
/// Outlier threshold of the triangulation and the bundle adjustment's rejection round, px
/// (`gcpose calibrate`'s default).
pub const OUTLIER_PX: f64 = 30.0;

/// What a method returns.
#[derive(Clone, Debug)]
pub struct Estimate {
    /// The rig, in the method's own frame.
    pub rig: Rig,
    /// The method's own joints (its bundle adjustment's or its motion pass's), same frame.
    pub points: Option<Points>,
    /// Wall time from the detections, seconds.
    pub time_s: f64,
}

/// The 8-point initialization every classical row starts from.
pub struct Init {
    /// The rig.
    pub rig: Rig,
    /// Per pair, the geometry.
    pub pairs: Vec<PairGeometry>,
    /// Per pair, the correspondences.
    pub corr: Vec<Correspondences>,
    /// The inlier observations of the robust triangulation on the rig, `[camera][frame][joint]`.
    pub detections: gcpose::solve::DetectionGrid,
    /// The robust triangulation's joints.
    pub points: Points,
    /// Wall time, seconds.
    pub time_s: f64,
}

/// One person per camera and frame (the synthetic scenes have one).
pub fn subjects(scene: &Scene) -> Vec<Vec<Option<usize>>> {
    vec![vec![Some(0); scene.det.frames.len()]; scene.det.num_cameras()]
}

fn sizes(scene: &Scene) -> Vec<[f64; 2]> {
    scene.truth.cameras.iter().map(|c| c.image_size).collect()
}

/// The triangulation threshold: [`OUTLIER_PX`], at least 1% of the image diagonal.
fn threshold(scene: &Scene) -> f64 {
    let [w, h] = scene.truth.cameras[0].image_size;
    OUTLIER_PX.max(0.01 * (w * w + h * h).sqrt())
}

/// The subject's confident observations `[camera][frame][joint]`, only the inliers when a mask
/// is given.
pub fn gather(scene: &Scene, inliers: Option<&[Vec<Vec<bool>>]>) -> gcpose::solve::DetectionGrid {
    let subj = subjects(scene);
    let det = &scene.det;
    (0..det.num_cameras())
        .map(|c| {
            (0..det.frames.len())
                .map(|f| {
                    (0..det.num_keypoints)
                        .map(|j| {
                            if inliers.is_none_or(|m| m[c][f][j]) {
                                observation(det, &subj, c, f, j, CONFIDENCE)
                            } else {
                                None
                            }
                        })
                        .collect()
                })
                .collect()
        })
        .collect()
}

/// Per-frame robust triangulation of the detections with `rig` (the same triangulator for
/// every row, so that the MPJPE column compares rigs).
pub fn triangulate(scene: &Scene, rig: &Rig) -> (Points, Vec<Vec<Vec<bool>>>) {
    let (p, inl, _) = triangulate_all(
        rig,
        &scene.det,
        &subjects(scene),
        CONFIDENCE,
        threshold(scene),
    );
    (p, inl)
}

/// Row 1: RANSAC with 8-point samples on every camera pair (MSAC on the Sampson distance, no
/// local optimization, no refinement of `F`), focal lengths from the `F`s (Bougnoux, median
/// per camera, principal points at the image centres), relative poses from `E` with
/// cheirality, chained into a rig by rotation averaging (chordal SDP) and translation
/// averaging (LUD) (`gcpose::calibrate::initial_rig`).
///
/// With `sampson`, each pair's `F` is refined by Levenberg-Marquardt on the truncated Sampson
/// error over every correspondence before the chaining (the "8-point + Sampson" row).
pub fn eight_point(scene: &Scene, seed: u64, sampson: bool) -> Result<Init, String> {
    let start = Instant::now();
    let det = &scene.det;
    let subj = subjects(scene);
    let n = det.num_cameras();
    let sizes = sizes(scene);
    let diag: Vec<f64> = sizes
        .iter()
        .map(|s| (s[0] * s[0] + s[1] * s[1]).sqrt())
        .collect();
    let mut pairs = Vec::new();
    let mut corr = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            let c = correspondences(det, &subj, i, j, CONFIDENCE);
            let opts = RansacOptions {
                threshold: 0.006 * 0.5 * (diag[i] + diag[j]),
                seed,
                local_optimization: false,
                ..RansacOptions::default()
            };
            let fopts = FundamentalOptions {
                solver: SampleSolver::EightPoint,
                lo_iterations: 0,
                final_iterations: if sampson { 50 } else { 0 },
                ..FundamentalOptions::default()
            };
            let mut g = PairGeometry {
                i,
                j,
                correspondences: c.x1.len(),
                inliers: 0,
                inlier_rms_sampson_px: f64::NAN,
                f: None,
                inlier_mask: vec![false; c.x1.len()],
                failure: None,
            };
            match estimate_fundamental_with(&c.x1, &c.x2, &opts, &fopts) {
                Ok((f, rep)) if rep.num_inliers >= 30 => {
                    g.f = Some(f);
                    g.inliers = rep.num_inliers;
                    g.inlier_mask = rep.inlier_mask;
                }
                Ok((_, rep)) => g.failure = Some(format!("{} inliers", rep.num_inliers)),
                Err(e) => g.failure = Some(e.to_string()),
            }
            pairs.push(g);
            corr.push(c);
        }
    }
    let k = bougnoux_intrinsics(scene, &pairs);
    let names: Vec<String> = scene.truth.cameras.iter().map(|c| c.name.clone()).collect();
    let (rig, _) = gcpose::calibrate::initial_rig(&names, &sizes, &k, &pairs, &corr)
        .map_err(|e| format!("8-point rig: {e}"))?;
    let (points, inliers) = triangulate(scene, &rig);
    let detections = gather(scene, Some(&inliers));
    Ok(Init {
        rig,
        pairs,
        corr,
        detections,
        points,
        time_s: start.elapsed().as_secs_f64(),
    })
}

/// Focal lengths from the pairs' `F` (Bougnoux, median per camera), principal points at the
/// image centres.
fn bougnoux_intrinsics(scene: &Scene, pairs: &[PairGeometry]) -> Vec<Intrinsics> {
    let sizes = sizes(scene);
    let centres: Vec<Vector2<f64>> = sizes
        .iter()
        .map(|s| Vector2::new(s[0] / 2.0, s[1] / 2.0))
        .collect();
    let focals = estimate_focals(pairs, &sizes, &centres, &vec![None; sizes.len()]);
    (0..sizes.len())
        .map(|c| Intrinsics::new(focals[c].focal_px, centres[c].x, centres[c].y))
        .collect()
}

/// Median reprojection error (px) of the observations of the robust triangulation with `rig`
/// (outliers counted at the triangulation threshold), over at most 100 evenly spaced frames:
/// how well a rig explains all views at once, the quantity a bundle adjustment lowers.
pub fn score(scene: &Scene, rig: &Rig) -> Option<f64> {
    let nf = scene.det.frames.len();
    let subj = subjects(scene);
    let step = nf.div_ceil(100).max(1);
    let mut errs = Vec::new();
    for f in (0..nf).step_by(step) {
        for (j, t) in gcpose::calibrate::structure::triangulate_frame(
            rig,
            &scene.det,
            &subj,
            f,
            CONFIDENCE,
            threshold(scene),
        ) {
            let Some(p) = t.point else { continue };
            for (c, inlier) in t.views {
                if let Some((px, _)) = observation(&scene.det, &subj, c, f, j, CONFIDENCE) {
                    let e = (rig.cameras[c].project(&p) - px).norm();
                    errs.push(if inlier { e } else { e.max(threshold(scene)) });
                }
            }
        }
    }
    gcpose::check::median(&mut errs)
}

/// The start of the GC ablation (Table 3) and of the solver comparison (Table 2): the stages
/// 2 to 5 of `gcpose calibrate`, rebuilt from the library: LO-RANSAC 7-point `F` per pair
/// (`estimate_pair`), Bougnoux focal lengths and a search over a common field of view (focal
/// 0.4 to 2.5 times the larger image side, 14 steps), each candidate rig scored by the median
/// reprojection error of the robust triangulation ([`score`]), then the robust triangulation
/// of the best. No bundle adjustment.
pub fn robust_init(scene: &Scene, seed: u64) -> Result<Init, String> {
    let start = Instant::now();
    let det = &scene.det;
    let subj = subjects(scene);
    let n = det.num_cameras();
    let sizes = sizes(scene);
    let mut pairs = Vec::new();
    let mut corr = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            let c = correspondences(det, &subj, i, j, CONFIDENCE);
            let thr = super::peers::pair_threshold(scene, i, j);
            pairs.push(gcpose::calibrate::pairwise::estimate_pair(
                i, j, &c, thr, 30, seed,
            ));
            corr.push(c);
        }
    }
    let names: Vec<String> = scene.truth.cameras.iter().map(|c| c.name.clone()).collect();
    let bougnoux = bougnoux_intrinsics(scene, &pairs);
    let mut candidates = vec![bougnoux.clone()];
    for k in 0..14 {
        let s = 0.4 * (2.5f64 / 0.4).powf(k as f64 / 13.0);
        candidates.push(
            bougnoux
                .iter()
                .zip(&sizes)
                .map(|(b, sz)| Intrinsics::new(s * sz[0].max(sz[1]), b.cx, b.cy))
                .collect(),
        );
    }
    let mut best: Option<(Rig, InitialRigReport, f64)> = None;
    let mut last_err = String::from("no candidate focal length gave a rig");
    for k in candidates {
        match gcpose::calibrate::initial_rig(&names, &sizes, &k, &pairs, &corr) {
            Ok((rig, rep)) => {
                if let Some(sc) = score(scene, &rig) {
                    if best.as_ref().is_none_or(|b| sc < b.2) {
                        best = Some((rig, rep, sc));
                    }
                }
            }
            Err(e) => last_err = e.to_string(),
        }
    }
    let (rig, _, _) = best.ok_or(last_err)?;
    let (points, inliers) = triangulate(scene, &rig);
    let detections = gather(scene, Some(&inliers));
    Ok(Init {
        rig,
        pairs,
        corr,
        detections,
        points,
        time_s: start.elapsed().as_secs_f64(),
    })
}

/// One objective of the nonlinear least squares from the 8-point initialization (focal lengths
/// free per camera, principal points held, soft-L1 at 5 px on every family): the reprojection
/// error (with one outlier round at [`OUTLIER_PX`]) when `reprojection`, the Sampson error over
/// every camera pair when `sampson`, and the Gröbner-basis families of `gc` (2, 3, 4). Without
/// the reprojection error the problem is camera-only.
pub fn objective(
    init: &Init,
    reprojection: bool,
    sampson: bool,
    gc: &[usize],
) -> Result<Estimate, String> {
    let start = Instant::now();
    let mut o = RefineOptions::default();
    o.problem.intrinsics.focal = Freedom::PerCamera;
    o.problem.reprojection = reprojection.then_some(ReprojectionOptions {
        loss: LOSS,
        ..ReprojectionOptions::default()
    });
    let family = FamilyOptions {
        weight: 1.0,
        loss: LOSS,
    };
    o.problem.sampson = sampson.then_some(family);
    o.problem.gc = (!gc.is_empty()).then(|| GcOptions {
        orders: gc.to_vec(),
        family,
    });
    if reprojection {
        o.outlier_thresholds_px = vec![OUTLIER_PX];
    }
    o.min_confidence = CONFIDENCE;
    let r = refine(&init.rig, &init.detections, &o).map_err(|e| e.to_string())?;
    Ok(Estimate {
        rig: r.rig,
        points: reprojection.then_some(r.points),
        time_s: init.time_s + start.elapsed().as_secs_f64(),
    })
}

/// The bundle adjustment that pycolmap solves too (Table 2): the same start, the same inlier
/// observations, Huber at 5 px, one round, focal free per camera.
pub fn ba_huber(init: &Init) -> Result<Estimate, String> {
    let start = Instant::now();
    let mut o = RefineOptions::default();
    o.problem.reprojection = Some(ReprojectionOptions {
        loss: Loss::Huber(5.0),
        use_confidence: false,
        ..ReprojectionOptions::default()
    });
    o.min_confidence = CONFIDENCE;
    let r = refine(&init.rig, &init.detections, &o).map_err(|e| e.to_string())?;
    Ok(Estimate {
        rig: r.rig,
        points: Some(r.points),
        time_s: start.elapsed().as_secs_f64(),
    })
}

/// `gcpose calibrate` with its defaults (the motion pass on, bones only), or with the true
/// intrinsics given (the known-intrinsics upper bound).
pub fn calibrate_scene(
    scene: &Scene,
    known_intrinsics: bool,
    seed: u64,
) -> Result<Estimate, String> {
    calibrate_scene_with(scene, known_intrinsics, seed, None).map(|(e, _)| e)
}

/// [`calibrate_scene`] with a candidate initial rig (`gcpose calibrate --init ttr`: scored
/// beside the classical one, the better starts the bundle adjustment); also returns
/// `report.json`'s `initialization` (which won and why).
pub fn calibrate_scene_with(
    scene: &Scene,
    known_intrinsics: bool,
    seed: u64,
    candidate: Option<(String, Rig)>,
) -> Result<(Estimate, Option<InitializationReport>), String> {
    let start = Instant::now();
    let mut opts = CalibrateOptions::for_layout(scene.layout, sizes(scene));
    opts.seed = seed;
    if known_intrinsics {
        opts.intrinsics = Some(scene.truth.cameras.iter().map(|c| c.intrinsics).collect());
    }
    opts.initial_candidate = candidate;
    let cal = calibrate(&scene.det, &opts).map_err(|f| format!("diagnosed: {}", f.error))?;
    Ok((
        Estimate {
            rig: cal.rig,
            points: Some(cal.points),
            time_s: start.elapsed().as_secs_f64(),
        },
        cal.report.initialization,
    ))
}

/// The classical motion pass on the true rig (every camera and intrinsic held): the joints
/// of the robust triangulation refined under bone-length constancy (σ = 2% of each bone),
/// soft-L1 reprojection, as `gcpose calibrate`'s motion pass does on its own rig.
pub fn motion_pass_on_truth(scene: &Scene) -> Result<Points, String> {
    let (_, inliers) = triangulate(scene, &scene.truth);
    let detections = gather(scene, Some(&inliers));
    let body = BodyModel::for_layout(scene.layout, None).ok_or("layout without a body model")?;
    let mut o = RefineOptions::default();
    o.problem.hold_rig();
    o.problem.reprojection = Some(ReprojectionOptions {
        loss: LOSS,
        ..ReprojectionOptions::default()
    });
    o.problem.bone_length = Some(body.bone_length_family());
    o.min_confidence = CONFIDENCE;
    let r = refine(&scene.truth, &detections, &o).map_err(|e| e.to_string())?;
    Ok(r.points)
}

/// The similarity that maps the estimate's world onto the truth's (camera centres, Umeyama).
pub fn alignment(est: &Rig, truth: &Rig) -> Option<Similarity> {
    let e = compare_rigs(est, truth).ok()?;
    let a = &e.alignment;
    Some(Similarity {
        scale: a.scale,
        r: gcpose::camera::so3::exp(&Vector3::from(a.rotation)),
        t: Vector3::from(a.translation),
    })
}

/// The estimate's rig moved into the truth's world by `s`: `R' = R R_s^T`, `t' = s t - R' t_s`.
pub fn aligned_rig(est: &Rig, s: &Similarity) -> Rig {
    let mut out = est.clone();
    for c in &mut out.cameras {
        let r = c.pose.r * s.r.transpose();
        c.pose = gcpose::camera::Pose {
            r,
            t: c.pose.t * s.scale - r * s.t,
        };
    }
    out
}

/// MPJPE (mm) of joints in the estimate's world against the truth, after the rig's
/// similarity alignment `s` (`None`: the joints are in the truth's world already).
pub fn mpjpe_mm(
    points: &Points,
    truth: &[Vec<Vector3<f64>>],
    s: Option<&Similarity>,
) -> Option<f64> {
    let est: Points = points
        .iter()
        .map(|f| {
            f.iter()
                .map(|p| p.map(|p| s.map_or(p, |s| s.apply(&p))))
                .collect()
        })
        .collect();
    let gt: Points = truth
        .iter()
        .map(|f| f.iter().map(|p| Some(*p)).collect())
        .collect();
    mpjpe(&est, &gt).map(|m| 1e3 * m)
}
