//! `gcpose refine`: refine an existing calibration on 2D detections by bundle adjustment
//! (initial joints by weighted DLT, then [`super::solve`]), with optional Anipose-style
//! iterative outlier rejection, and a report with per-camera reprojection statistics.
//!
//! # Example
//!
//! Two outlier rounds on the synthetic scene of [`super::synthetic`] with one wild detection,
//! then a warm start from the result:
//!
//! ```
//! use gcpose::solve::refine::{CameraStats, Detection, DetectionGrid, RefineReport, Refinement, Round, refine, refine_from};
//! use gcpose::solve::synthetic::{Scene, SceneSpec};
//! use gcpose::solve::RefineOptions;
//!
//! let scene = Scene::generate(&SceneSpec { frames: 4, joints: 12, sigma_px: 0.5, ..SceneSpec::standard() }, 4);
//! let mut det: DetectionGrid = scene.detections.clone();
//! let (pixel, confidence): Detection = det[1][2][3].expect("seen");
//! det[1][2][3] = Some((pixel + gcpose::nalgebra::Vector2::new(80.0, -60.0), confidence));
//! let mut start = scene.rig.clone();
//! start.cameras[3].intrinsics.fx *= 1.02;
//! start.cameras[3].intrinsics.fy *= 1.02;
//! let options = RefineOptions { outlier_thresholds_px: vec![20.0, 5.0], ..RefineOptions::default() };
//! let out: Refinement = refine(&start, &det, &options)?;
//! let report: &RefineReport = &out.report;
//! let rounds: &[Round] = &report.rounds;
//! assert_eq!((rounds.len(), rounds[0].threshold_px, rounds[1].threshold_px), (3, None, Some(20.0)));
//! assert!(rounds[1].dropped >= 1 && out.inliers[1][2][3].is_none());
//! let cam: &CameraStats = &report.cameras[1];
//! assert!(cam.median_px.expect("observations") < 1.5 && report.rms_px < 1.5);
//! // Four frames hold the focal length loosely, but it moves towards the truth.
//! let focal_error = |rig: &gcpose::camera::Rig| (rig.cameras[3].intrinsics.fx / scene.rig.cameras[3].intrinsics.fx - 1.0).abs();
//! assert!(focal_error(&out.rig) < 0.7 * focal_error(&start));
//! assert_eq!((out.points.len(), out.points[0].len()), (4, 12));
//! // From the refined joints, the same optimum in fewer iterations.
//! let warm = refine_from(&start, &det, &options, Some(&out.points))?;
//! assert!(warm.report.iterations <= report.iterations);
//! assert!((warm.report.final_cost - report.final_cost).abs() <= 1e-3 * report.final_cost);
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::levenberg_marquardt::{SolveSummary, Termination, solve};
use super::options::{Gauge, RefineOptions};
use super::problem::{Observation, PointBlock, Problem, State};
use super::sampson::SampsonFamily;
use crate::camera::Rig;
use crate::{Error, Result};
use nalgebra::{Vector2, Vector3};
use rayon::prelude::*;
use serde::Serialize;

/// Initial joint from `(camera, pixel, confidence)` views: the confidence-weighted algebraic
/// triangulation of [`crate::triangulation::algebraic`], kept only in front of every camera.
fn triangulate(views: &[(&crate::camera::Camera, Vector2<f64>, f64)]) -> Option<Vector3<f64>> {
    let cams: Vec<&crate::camera::Camera> = views.iter().map(|v| v.0).collect();
    let px: Vec<Vector2<f64>> = views.iter().map(|v| v.1).collect();
    let w: Vec<f64> = views.iter().map(|v| v.2).collect();
    let x = crate::triangulation::algebraic::triangulate_weighted(&cams, &px, &w, 0.0).ok()?;
    cams.iter().all(|c| c.depth(&x) > 0.0).then_some(x)
}

/// Per-camera reprojection statistics over the observations kept by the last round.
///
/// Example: [the module's](self#example).
#[derive(Clone, Debug, Serialize)]
pub struct CameraStats {
    /// Camera name.
    pub name: String,
    /// Observations used.
    pub count: usize,
    /// Median reprojection error, px (`None` without observations).
    pub median_px: Option<f64>,
    /// RMS reprojection error, px.
    pub rms_px: Option<f64>,
}

/// One solve of the outlier-rejection sequence.
///
/// Example: [the module's](self#example).
#[derive(Clone, Debug, Serialize)]
pub struct Round {
    /// Threshold that selected this round's observations (`None` for the first round).
    pub threshold_px: Option<f64>,
    /// Observations dropped before this round.
    pub dropped: usize,
    /// Observations used.
    pub observations: usize,
    /// 3D joints estimated.
    pub points: usize,
    /// The solve.
    pub summary: SolveSummary,
}

/// The report of [`refine`].
///
/// Example: [the module's](self#example).
#[derive(Clone, Debug, Serialize)]
pub struct RefineReport {
    /// Cost of the first round at the start.
    pub initial_cost: f64,
    /// Cost of the last round at the end.
    pub final_cost: f64,
    /// Iterations over all rounds.
    pub iterations: usize,
    /// Accepted steps over all rounds.
    pub accepted_steps: usize,
    /// Rejected steps over all rounds.
    pub rejected_steps: usize,
    /// Termination of the last round.
    pub termination: Termination,
    /// Wall time of everything, seconds.
    pub time_s: f64,
    /// Overall RMS reprojection error of the last round, px.
    pub rms_px: f64,
    /// Per camera, in rig order.
    pub cameras: Vec<CameraStats>,
    /// Every round.
    pub rounds: Vec<Round>,
    /// The gauge, in words.
    pub gauge: String,
    /// How well the last round's solution determines each camera parameter (one σ, relative
    /// to the gauge); `None` when the reduced system is singular there.
    pub uncertainty: Option<super::covariance::Uncertainty>,
}

/// A detection: the pixel (distorted, as in the image) and its confidence.
///
/// Example: [the module's](self#example).
pub type Detection = (Vector2<f64>, f64);

/// Detections indexed `[camera][frame][joint]` (the solver's input grid; [`crate::io::openpose::Detections`] is the reader's).
///
/// Example: [the module's](self#example).
pub type DetectionGrid = Vec<Vec<Vec<Option<Detection>>>>;

/// The result of [`refine`].
///
/// Example: [the module's](self#example).
#[derive(Clone, Debug)]
pub struct Refinement {
    /// The refined rig.
    pub rig: Rig,
    /// The 3D joints `[frame][joint]`, `None` where fewer than `min_views` cameras saw it.
    pub points: Vec<Vec<Option<Vector3<f64>>>>,
    /// Bone lengths, metres, when the bone-length family is on.
    pub bone_lengths: Vec<f64>,
    /// Each camera's time offset, frames, with [`super::ProblemOptions::time_offsets`]
    /// (empty without).
    pub time_offsets: Vec<f64>,
    /// The detections the last round used, indexed as the input (`[camera][frame][joint]`):
    /// the input's, less those at or below `min_confidence`, those of joints seen by fewer
    /// than `min_views` cameras, and the outliers the rounds dropped.
    pub inliers: DetectionGrid,
    /// The report.
    pub report: RefineReport,
}

/// The largest distance between two camera centres of `rig`.
fn centre_spread(rig: &Rig) -> f64 {
    let centres: Vec<Vector3<f64>> = rig.cameras.iter().map(|c| c.pose.center()).collect();
    centres
        .iter()
        .flat_map(|a| centres.iter().map(move |b| (a - b).norm()))
        .fold(0.0, f64::max)
}

/// Refines `rig` on `detections[camera][frame][joint] = Some((pixel, confidence))`.
///
/// Errors: invalid options; detections for a different number of cameras, or cameras with
/// different numbers of frames; a non-finite pixel or confidence (naming camera, frame and
/// joint); a degenerate rig (camera centres that coincide, or joints seen by `min_views`
/// cameras of which none triangulates); no joint seen by `min_views` cameras; a camera that
/// sees no estimated joint.
///
/// # Examples
///
/// A ring of four cameras with the second one's focal length 4% off, refined on exact
/// projections of 60 joints: the reprojection error falls from pixels to nothing. On real
/// detections: `tests/refine_cli.rs` (`gcpose refine`) and `tests/solve_standard.rs`.
///
/// ```
/// use gcpose::nalgebra::Vector3;
/// use gcpose::rigs::{Lens, ring};
/// use gcpose::solve::{DetectionGrid, RefineOptions, refine};
/// let lens = Lens { image_size: [1000.0, 1000.0], focal_px: 1150.0 };
/// let truth = ring(4, 5.0, 1.5, &Vector3::new(0.0, 0.0, 1.0), &lens)?;
/// // 4 frames of 15 joints, inside a 1 x 1 x 1.6 m box.
/// let joint = |f: usize, j: usize| {
///     let a = (15 * f + j) as f64;
///     Vector3::new(0.4 * (0.7 * a).sin(), 0.4 * (1.3 * a).cos(), 0.2 + 1.6 * ((0.37 * a).sin() + 1.0) / 2.0)
/// };
/// let det: DetectionGrid = truth
///     .cameras
///     .iter()
///     .map(|c| (0..4).map(|f| (0..15).map(|j| Some((c.project(&joint(f, j)), 1.0))).collect()).collect())
///     .collect();
/// let mut start = truth.clone();
/// start.cameras[1].intrinsics.fx *= 1.04;
/// start.cameras[1].intrinsics.fy *= 1.04;
/// let out = refine(&start, &det, &RefineOptions::default())?;
/// assert!(out.report.final_cost < 1e-6 * out.report.initial_cost);
/// assert!(out.report.rms_px < 1e-3);
/// // Detections of three cameras for a rig of four: an error, not a panic.
/// assert!(refine(&start, &det[..3], &RefineOptions::default()).is_err());
/// # Ok::<(), gcpose::Error>(())
/// ```
pub fn refine(
    rig: &Rig,
    detections: &[Vec<Vec<Option<Detection>>>],
    options: &RefineOptions,
) -> Result<Refinement> {
    refine_from(rig, detections, options, None)
}

/// [`refine`] warm-started: each joint starts at `start_points[frame][joint]` (such as the joints of
/// an earlier solve of the same detections, [`Refinement::points`]) where that is given and in
/// front of every camera that sees it, instead of at its triangulation on `rig`; the others
/// are triangulated as in [`refine`]. `None` is [`refine`]. The optimum is the same; a start
/// near it takes fewer iterations to reach it (the warm-started and the cold solve agree to
/// the solver's tolerance: `tests/calibrate_scale.rs`, `a_warm_start_reaches_the_cold_optimum`).
///
/// Example: [the module's](self#example).
pub fn refine_from(
    rig: &Rig,
    detections: &[Vec<Vec<Option<Detection>>>],
    options: &RefineOptions,
    start_points: Option<&[Vec<Option<Vector3<f64>>>]>,
) -> Result<Refinement> {
    let start = std::time::Instant::now();
    if detections.len() != rig.len() {
        return Err(Error::Invalid(format!(
            "detections are given for {} cameras but the rig has {}",
            detections.len(),
            rig.len()
        )));
    }
    super::problem::validate_rig(rig)?;
    // Cameras that share one centre triangulate nothing: without this, a rig of identical
    // cameras "refines" at an unchanged cost.
    rig.check_baselines()?;
    let frames = detections.first().map_or(0, |d| d.len());
    for (c, d) in detections.iter().enumerate() {
        if d.len() != frames {
            return Err(Error::Invalid(format!(
                "camera `{}` has {} frames of detections, camera `{}` has {frames}",
                rig.cameras[c].name,
                d.len(),
                rig.cameras[0].name
            )));
        }
    }
    let joints = detections
        .iter()
        .flatten()
        .map(|f| f.len())
        .max()
        .unwrap_or(0);
    options.validate(rig.len(), joints)?;
    for (c, d) in detections.iter().enumerate() {
        for (f, frame) in d.iter().enumerate() {
            for (j, det) in frame.iter().enumerate() {
                if let Some((px, conf)) = det {
                    if !(px.iter().all(|v| v.is_finite()) && conf.is_finite()) {
                        return Err(Error::Invalid(format!(
                            "camera `{}` frame {f} joint {j}: detection ({}, {}) with confidence {conf} is not finite",
                            rig.cameras[c].name, px.x, px.y
                        )));
                    }
                }
            }
        }
    }
    // Observations per (frame, joint), confidences clamped to (0, 1].
    let mut all: Vec<((usize, usize), Vec<Observation>)> = Vec::new();
    #[allow(clippy::needless_range_loop)] // f and j index every camera's detections.
    for f in 0..frames {
        for j in 0..joints {
            let obs: Vec<Observation> = (0..rig.len())
                .filter_map(|c| {
                    let (px, conf) = detections[c][f].get(j).copied().flatten()?;
                    (conf > options.min_confidence && conf > 0.0).then(|| Observation {
                        camera: c,
                        pixel: px,
                        confidence: conf.min(1.0),
                    })
                })
                .collect();
            if obs.len() >= options.min_views {
                all.push(((f, j), obs));
            }
        }
    }
    let mut rig_now = rig.clone();
    let mut positions: Vec<Option<Vector3<f64>>> = all
        .par_iter()
        .map(|((f, j), obs)| {
            let (f, j) = (*f, *j);
            let warm = start_points
                .and_then(|s| s.get(f))
                .and_then(|row| row.get(j).copied().flatten())
                .filter(|x| {
                    x.iter().all(|v| v.is_finite())
                        && obs.iter().all(|o| rig_now.cameras[o.camera].depth(x) > 0.0)
                });
            if warm.is_some() {
                return warm;
            }
            let views: Vec<_> = obs
                .iter()
                .map(|o| (&rig_now.cameras[o.camera], o.pixel, o.confidence))
                .collect();
            triangulate(&views)
        })
        .collect();
    let thresholds: Vec<Option<f64>> = std::iter::once(None)
        .chain(options.outlier_thresholds_px.iter().map(|&t| Some(t)))
        .collect();
    let mut rounds = Vec::new();
    // The joints' ids, and their observations (moved, not copied: the dome has a million).
    let (ids, mut kept): (Vec<(usize, usize)>, Vec<Vec<Observation>>) = all.into_iter().unzip();
    let mut last: Option<(Problem, State, Vec<usize>)> = None;
    let mut bone_lengths = Vec::new();
    // With time offsets, each joint's displacement per camera at the last solve's offsets
    // (indexed as `kept`): the outlier rounds measure and triangulate through it.
    let mut shifts: Vec<Option<Vec<Vector3<f64>>>> = Vec::new();
    fn view_camera<'a>(
        shifts: &[Option<Vec<Vector3<f64>>>],
        k: usize,
        c: usize,
        rig: &'a Rig,
    ) -> std::borrow::Cow<'a, crate::camera::Camera> {
        match shifts.get(k).and_then(|s| s.as_ref()) {
            Some(s) => {
                std::borrow::Cow::Owned(super::time_offset::moved_camera(&rig.cameras[c], &s[c]))
            }
            None => std::borrow::Cow::Borrowed(&rig.cameras[c]),
        }
    }
    for threshold in thresholds {
        let mut dropped = 0;
        if let Some(t) = threshold {
            // Per joint, drop the worst observation above the threshold and re-triangulate
            // the rest, until every remaining one is within it: a gross error in one view
            // drags the joint and would otherwise push its good views over the threshold too.
            for (kk, (obs, pos)) in kept.iter_mut().zip(positions.iter_mut()).enumerate() {
                let Some(mut x) = *pos else { continue };
                loop {
                    let worst = obs
                        .iter()
                        .enumerate()
                        .map(|(k, o)| {
                            let cam = view_camera(&shifts, kk, o.camera, &rig_now);
                            (k, (cam.project(&x) - o.pixel).norm())
                        })
                        .max_by(|a, b| a.1.total_cmp(&b.1));
                    let Some((k, e)) = worst else { break };
                    if e <= t || obs.len() < options.min_views {
                        break;
                    }
                    obs.remove(k);
                    dropped += 1;
                    let cams: Vec<_> = obs
                        .iter()
                        .map(|o| view_camera(&shifts, kk, o.camera, &rig_now))
                        .collect();
                    let views: Vec<_> = obs
                        .iter()
                        .zip(&cams)
                        .map(|(o, cam)| (cam.as_ref(), o.pixel, o.confidence))
                        .collect();
                    match triangulate(&views) {
                        Some(y) => x = y,
                        None => break,
                    }
                }
                *pos = Some(x);
            }
        }
        let mut blocks = Vec::new();
        let mut index = Vec::new();
        for (k, ((f, j), obs)) in ids.iter().zip(&kept).enumerate() {
            if let (Some(x), true) = (positions[k], obs.len() >= options.min_views) {
                blocks.push(PointBlock {
                    frame: *f,
                    joint: *j,
                    position: x,
                    observations: obs.clone(),
                });
                index.push(k);
            }
        }
        if blocks.is_empty() {
            let seen = kept.iter().filter(|o| o.len() >= options.min_views).count();
            if seen > 0 {
                // Seen, yet no ray pair meets: the rig, not the detections, is at fault.
                let spread = centre_spread(&rig_now);
                return Err(Error::Degenerate(format!(
                    "the rig is degenerate: {seen} joints are seen by at least {} cameras, but \
                     none triangulates (the camera centres are at most {spread:.3e} apart)",
                    options.min_views,
                )));
            }
            return Err(Error::Degenerate(format!(
                "no joint is seen by at least {} cameras{}",
                options.min_views,
                threshold.map_or(String::new(), |t| format!(
                    " after dropping observations above {t} px"
                ))
            )));
        }
        let (mut problem, mut state) = Problem::new(&rig_now, blocks, &options.problem)?;
        if let Some(s) = options.problem.sampson {
            problem.add_camera_family(
                Box::new(SampsonFamily::from_problem(&problem, &state.rig)),
                s,
            )?;
        }
        if let Some(g) = &options.problem.gc {
            for &order in &g.orders {
                if let Some(fam) =
                    super::gc_family::GcFamily::from_problem(&problem, &state.rig, order, 0)
                {
                    problem.add_camera_family(Box::new(fam), g.family)?;
                }
            }
        }
        let unseen = problem.unobserved_cameras(&state);
        if !unseen.is_empty() {
            let names: Vec<&str> = unseen
                .iter()
                .map(|&c| rig.cameras[c].name.as_str())
                .collect();
            return Err(Error::Degenerate(format!(
                "camera(s) {} see no joint that {} cameras see: they cannot be refined",
                names.join(", "),
                options.min_views
            )));
        }
        let summary = solve(&problem, &mut state, &options.solver);
        rounds.push(Round {
            threshold_px: threshold,
            dropped,
            observations: problem.num_observations(),
            points: problem.num_points(),
            summary,
        });
        for p in positions.iter_mut() {
            *p = None;
        }
        for (i, &k) in index.iter().enumerate() {
            positions[k] = Some(state.points[i]);
        }
        rig_now = state.rig.clone();
        bone_lengths = state.bone_lengths.clone();
        if problem.motion.is_some() {
            shifts = vec![None; ids.len()];
            for (i, &k) in index.iter().enumerate() {
                shifts[k] = Some(
                    (0..rig.len())
                        .map(|c| {
                            problem
                                .time_shift(&state, i, c)
                                .map_or(Vector3::zeros(), |s| s.0)
                        })
                        .collect(),
                );
            }
        }
        last = Some((problem, state, index));
    }
    let (problem, state, index) =
        last.ok_or_else(|| Error::Degenerate("no solve was run".into()))?;
    let mut inliers: DetectionGrid = vec![vec![vec![None; joints]; frames]; rig.len()];
    for (i, &k) in index.iter().enumerate() {
        let (f, j) = ids[k];
        for o in problem.observations(i) {
            inliers[o.camera][f][j] = detections[o.camera][f].get(j).copied().flatten();
        }
    }
    let uncertainty = super::covariance::uncertainty(&problem, &state);
    let mut errors: Vec<Vec<f64>> = vec![Vec::new(); rig.len()];
    for i in 0..problem.num_points() {
        for o in problem.observations(i) {
            let r = problem.observation_residual(&state, i, o);
            errors[o.camera].push((r[0] * r[0] + r[1] * r[1]).sqrt());
        }
    }
    let cameras: Vec<CameraStats> = errors
        .iter_mut()
        .zip(&state.rig.cameras)
        .map(|(e, cam)| {
            e.sort_by(f64::total_cmp);
            let n = e.len();
            CameraStats {
                name: cam.name.clone(),
                count: n,
                median_px: (n > 0).then(|| {
                    if n % 2 == 1 {
                        e[n / 2]
                    } else {
                        0.5 * (e[n / 2 - 1] + e[n / 2])
                    }
                }),
                rms_px: (n > 0).then(|| (e.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt()),
            }
        })
        .collect();
    let total: usize = errors.iter().map(|e| e.len()).sum();
    let rms_px = (errors.iter().flatten().map(|v| v * v).sum::<f64>() / total.max(1) as f64).sqrt();
    let mut points = vec![vec![None; joints]; frames];
    for ((f, j), p) in ids.iter().zip(&positions) {
        points[*f][*j] = *p;
    }
    let gauge = match options.problem.gauge {
        Gauge::CameraBaseline { second } => format!(
            "camera `{}` pose held; distance between the centres of `{}` and `{}` held",
            rig.cameras[0].name, rig.cameras[0].name, rig.cameras[second].name
        ),
        Gauge::BoneLength { bone, length_m } => {
            format!(
                "camera `{}` pose held; bone {bone} held at {length_m} m",
                rig.cameras[0].name
            )
        }
        Gauge::Rig => "every camera pose held".to_string(),
    };
    let first = &rounds[0].summary;
    let lastr = &rounds[rounds.len() - 1].summary;
    let report = RefineReport {
        initial_cost: first.initial_cost,
        final_cost: lastr.final_cost,
        iterations: rounds.iter().map(|r| r.summary.iterations).sum(),
        accepted_steps: rounds.iter().map(|r| r.summary.accepted_steps).sum(),
        rejected_steps: rounds.iter().map(|r| r.summary.rejected_steps).sum(),
        termination: lastr.termination,
        time_s: start.elapsed().as_secs_f64(),
        rms_px,
        cameras,
        rounds,
        gauge,
        uncertainty,
    };
    Ok(Refinement {
        rig: state.rig,
        points,
        bone_lengths,
        time_offsets: state.time_offsets,
        inliers,
        report,
    })
}
