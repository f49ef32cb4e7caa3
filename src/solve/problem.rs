//! The bundle-adjustment problem: parameter blocks (cameras, 3D joints, bone lengths), the
//! residual families that tie them, and its cost `½ Σ w ρ(||r||²)` (Ceres' convention).
//!
//! # Example
//!
//! The lower-level path on a small synthetic scene (4 cameras, 4 frames of 12 joints): the
//! problem from point blocks, a camera-only family plugged in, one Levenberg-Marquardt solve
//! from a perturbed start, and the uncertainty at the optimum.
//!
//! ```
//! use gcpose::solve::gc_family::{EXHAUSTIVE_UP_TO, GcFamily, SAMPLED_SUBSETS};
//! use gcpose::solve::parameterization::{FULL_CAMERA_PARAMS, PROJECTION_PARAMS};
//! use gcpose::solve::sampson::SampsonPair;
//! use gcpose::solve::synthetic::{self, Scene, SceneSpec, perturb_points, perturb_rig};
//! use gcpose::solve::{
//!     CameraBlock, CameraResidualFamily, CameraUncertainty, FamilyOptions, Observation, PointBlock, Problem,
//!     ProblemOptions, SampsonFamily, SolveSummary, SolverOptions, State, Termination, Uncertainty, solve, uncertainty,
//! };
//! use rand::SeedableRng;
//!
//! let spec = SceneSpec { frames: 4, joints: 12, sigma_px: 0.5, ..SceneSpec::standard() };
//! let scene = Scene::generate(&spec, 1);
//! let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
//! let start_rig = perturb_rig(&scene.rig, &mut rng, 0.5, 0.03, 0.02);
//! let start_points = perturb_points(&scene.points, &mut rng, 0.02);
//!
//! // One block per joint seen by two cameras or more.
//! let mut blocks = Vec::new();
//! for (f, frame) in start_points.iter().enumerate() {
//!     for (j, x) in frame.iter().enumerate() {
//!         let observations: Vec<Observation> = (0..scene.rig.len())
//!             .filter_map(|c| scene.detections[c][f][j].map(|(pixel, confidence)| Observation { camera: c, pixel, confidence }))
//!             .collect();
//!         if observations.len() >= 2 {
//!             blocks.push(PointBlock { frame: f, joint: j, position: *x, observations });
//!         }
//!     }
//! }
//! let options = ProblemOptions::default();
//! let (mut problem, mut state): (Problem, State) = Problem::new(&start_rig, blocks, &options)?;
//! let (same, _) = synthetic::problem(&scene, &start_rig, &start_points, &options)?;
//! assert_eq!(problem.cost(&state), same.cost(&state));
//! let n = problem.num_points();
//! assert_eq!((n, problem.point_ids()[0]), (48, (0, 0)));
//! assert_eq!(problem.num_observations(), (0..n).map(|i| problem.observations(i).len()).sum::<usize>());
//! assert_eq!(problem.num_parameters(), problem.num_reduced_parameters() + 3 * n);
//!
//! // Camera-only families: the Sampson error over every pair, GB-3 over every triple.
//! let sampson = SampsonFamily::from_problem(&problem, &state.rig);
//! let pair: &SampsonPair = &sampson.pairs()[0];
//! assert_eq!((sampson.pairs().len(), pair.x1.len()), (6, pair.x2.len()));
//! assert_eq!(SampsonFamily::new(sampson.pairs().to_vec()).pairs().len(), 6);
//! let gb3 = GcFamily::from_problem(&problem, &scene.rig, 3, 7).expect("4 cameras");
//! let joints: Vec<&[Observation]> = (0..n).map(|i| problem.observations(i)).collect();
//! assert_eq!(GcFamily::from_observations(&joints, &scene.rig, 3, 7).expect("4 cameras").num_blocks(), gb3.num_blocks());
//! // 4 cameras: all 4 triples (up to EXHAUSTIVE_UP_TO cameras; SAMPLED_SUBSETS drawn above).
//! assert!(4 <= EXHAUSTIVE_UP_TO && gb3.num_blocks() <= 4 * n && 4 < SAMPLED_SUBSETS);
//! let evaluated: Vec<CameraBlock> = gb3.evaluate(&scene.rig, true);
//! let b = &evaluated[0];
//! assert_eq!((b.cameras.len(), b.jacobians[0].ncols()), (3, PROJECTION_PARAMS));
//! // The reprojection Jacobians add distortion (5) and the time offset (1).
//! assert_eq!(FULL_CAMERA_PARAMS, PROJECTION_PARAMS + 6);
//! problem.add_camera_family(Box::new(sampson), FamilyOptions::default())?;
//!
//! let summary: SolveSummary = solve(&problem, &mut state, &SolverOptions::default());
//! assert!(summary.termination.converged() && summary.termination != Termination::MaxIterations);
//! assert!(summary.final_cost < 0.01 * summary.initial_cost);
//! assert!((problem.cost(&state) - summary.final_cost).abs() <= 1e-9 * summary.final_cost);
//! let focal_error = (state.rig.cameras[2].intrinsics.fx - scene.rig.cameras[2].intrinsics.fx).abs();
//! let u: Uncertainty = uncertainty(&problem, &state).expect("a regular system");
//! let c2: &CameraUncertainty = &u.cameras[2];
//! // Camera 0's pose is the gauge; camera 2's focal length is known to a few sigma.
//! assert!(u.cameras[0].rotation_deg.is_none() && focal_error < 5.0 * c2.fx_px.expect("free"));
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::camera_residual::CameraResidualFamily;
use super::options::{FamilyOptions, Gauge, ProblemOptions, ReprojectionOptions};
use super::parameterization::Layout;
use super::time_offset::{self, Motion};
use super::{bone_length, reprojection, smoothness};
use crate::camera::Rig;
use crate::robust::loss::Loss;
use crate::{Error, Result};
use nalgebra::{Vector2, Vector3};
use rayon::prelude::*;
use std::ops::Range;

/// One detection of a 3D joint in one camera.
///
/// Example: [the module's](crate::solve::problem#example).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Observation {
    /// Camera index in the rig.
    pub camera: usize,
    /// Detected pixel (distorted, as in the image).
    pub pixel: Vector2<f64>,
    /// Detection confidence in `(0, 1]` (weights the reprojection cost when
    /// [`ReprojectionOptions::use_confidence`]).
    pub confidence: f64,
}

/// A 3D joint to estimate, with its initial position and its detections.
///
/// Example: [the module's](crate::solve::problem#example).
#[derive(Clone, Debug, PartialEq)]
pub struct PointBlock {
    /// Frame index.
    pub frame: usize,
    /// Joint index.
    pub joint: usize,
    /// Initial position.
    pub position: Vector3<f64>,
    /// Its detections, at most one per camera.
    pub observations: Vec<Observation>,
}

/// The unknowns: the rig, the 3D joints (in the order given to [`Problem::new`]) and the bone
/// lengths (in the order of [`crate::solve::BoneLengthOptions::bones`]).
///
/// Example: [the module's](crate::solve::problem#example).
#[derive(Clone, Debug)]
pub struct State {
    /// The cameras.
    pub rig: Rig,
    /// The 3D joints.
    pub points: Vec<Vector3<f64>>,
    /// The bone lengths, metres (empty without the bone-length family).
    pub bone_lengths: Vec<f64>,
    /// Each camera's time offset, frames ([`super::time_offset`]; empty without
    /// [`ProblemOptions::time_offsets`]).
    pub time_offsets: Vec<f64>,
}

/// Checks that every camera has finite parameters and positive focal lengths.
pub(crate) fn validate_rig(rig: &Rig) -> Result<()> {
    for c in &rig.cameras {
        let ok = c
            .pose
            .r
            .iter()
            .chain(c.pose.t.iter())
            .all(|v| v.is_finite())
            && c.intrinsics
                .to_array()
                .iter()
                .chain(c.distortion.to_array().iter())
                .all(|v| v.is_finite())
            && c.intrinsics.fx > 0.0
            && c.intrinsics.fy > 0.0;
        if !ok {
            return Err(Error::Invalid(format!(
                "camera `{}`: parameters are not finite or the focal length is not positive",
                c.name
            )));
        }
    }
    Ok(())
}

/// A camera-only family with its weight and loss.
pub(crate) struct CameraTerm {
    pub family: Box<dyn CameraResidualFamily>,
    pub options: FamilyOptions,
}

/// A bone residual between two points of one frame.
#[derive(Clone, Copy, Debug)]
pub(crate) struct BoneTerm {
    pub a: usize,
    pub b: usize,
    pub bone: usize,
}

/// A second difference of one joint over frames `t-1, t, t+1` (point indices), with the
/// groups of its first and last point (equal, or neighbours).
#[derive(Clone, Copy, Debug)]
pub(crate) struct SmoothTerm {
    pub p: [usize; 3],
    pub groups: [usize; 2],
}

/// The smoothness family's settings.
#[derive(Clone, Copy, Debug)]
pub(crate) struct SmoothSettings {
    pub sigma: f64,
    pub weight: f64,
    pub loss: Loss,
}

/// The bone-length family's settings.
#[derive(Clone, Copy, Debug)]
pub(crate) struct BoneSettings {
    pub sigma: f64,
    pub weight: f64,
    pub loss: Loss,
}

/// A bundle-adjustment problem. Points are grouped for the Schur elimination: one point a
/// group when only reprojection couples them to the cameras (3x3 blocks), one frame a group
/// when bone-length residuals tie the joints of a frame (3J x 3J blocks), two consecutive
/// frames a group when smoothness residuals tie frames (then neighbouring groups are coupled
/// and eliminated as a block-tridiagonal chain, see `schur_banded`).
///
/// Example: [the module's](crate::solve::problem#example).
pub struct Problem {
    pub(crate) meta: Vec<(usize, usize)>,
    pub(crate) obs: Vec<Observation>,
    pub(crate) obs_start: Vec<usize>,
    pub(crate) groups: Vec<Range<usize>>,
    pub(crate) bone_terms: Vec<BoneTerm>,
    pub(crate) bone_start: Vec<usize>,
    pub(crate) smooth_terms: Vec<SmoothTerm>,
    /// CSR over groups of the smoothness terms touching each group.
    pub(crate) smooth_start: Vec<usize>,
    pub(crate) smooth_index: Vec<usize>,
    pub(crate) smoothness: Option<SmoothSettings>,
    pub(crate) reprojection: ReprojectionOptions,
    pub(crate) bones: Option<BoneSettings>,
    pub(crate) camera_terms: Vec<CameraTerm>,
    pub(crate) layout: Layout,
    /// The points' velocities and accelerations with time offsets on (held in one solve).
    pub(crate) motion: Option<Motion>,
    /// Global index of each camera's time offset.
    pub(crate) time_columns: Vec<Option<usize>>,
}

impl Problem {
    /// Sets up the problem on `rig` with the 3D joints `points` and returns it with the
    /// initial state. Points must come sorted by frame when the bone-length family is on.
    /// With [`Gauge::BoneLength`], the initial scene is scaled about camera 0's centre so that
    /// the held bone has the given mean length.
    ///
    /// Errors: invalid options; an observation of a camera outside the rig, a non-finite
    /// pixel or a confidence outside `(0, 1]`, or a repeated camera within a point; a
    /// non-finite camera or point; points not sorted by frame when bones are on.
    ///
    /// Example: [the module's](crate::solve::problem#example).
    pub fn new(
        rig: &Rig,
        points: Vec<PointBlock>,
        options: &ProblemOptions,
    ) -> Result<(Self, State)> {
        let num_joints = points.iter().map(|p| p.joint + 1).max().unwrap_or(0);
        if rig.len() < 2 {
            return Err(Error::Invalid(format!(
                "bundle adjustment needs at least 2 cameras, the rig has {}",
                rig.len()
            )));
        }
        options.validate(
            rig.len(),
            num_joints.max(
                options
                    .bone_length
                    .as_ref()
                    .map_or(0, |b| b.bones.iter().flatten().max().map_or(0, |m| m + 1)),
            ),
        )?;
        validate_rig(rig)?;
        let reprojection = options.reprojection.unwrap_or(ReprojectionOptions {
            weight: 0.0,
            ..ReprojectionOptions::default()
        });
        let points = if options.reprojection.is_some() {
            points
        } else {
            Vec::new()
        };
        let mut meta = Vec::with_capacity(points.len());
        let mut obs = Vec::new();
        let mut obs_start = vec![0];
        let mut positions = Vec::with_capacity(points.len());
        for p in &points {
            let name = |c: usize| {
                rig.cameras
                    .get(c)
                    .map_or("?", |c| c.name.as_str())
                    .to_string()
            };
            if !p.position.iter().all(|v| v.is_finite()) {
                return Err(Error::Invalid(format!(
                    "frame {} joint {}: initial 3D position is not finite",
                    p.frame, p.joint
                )));
            }
            for (k, o) in p.observations.iter().enumerate() {
                if o.camera >= rig.len() {
                    return Err(Error::Invalid(format!(
                        "frame {} joint {}: observation of camera {} but the rig has {} cameras",
                        p.frame,
                        p.joint,
                        o.camera,
                        rig.len()
                    )));
                }
                if !o.pixel.iter().all(|v| v.is_finite()) {
                    return Err(Error::Invalid(format!(
                        "camera `{}` frame {} joint {}: pixel is not finite ({}, {})",
                        name(o.camera),
                        p.frame,
                        p.joint,
                        o.pixel.x,
                        o.pixel.y
                    )));
                }
                if !(o.confidence > 0.0 && o.confidence <= 1.0) {
                    return Err(Error::Invalid(format!(
                        "camera `{}` frame {} joint {}: confidence {} is outside (0, 1]",
                        name(o.camera),
                        p.frame,
                        p.joint,
                        o.confidence
                    )));
                }
                if p.observations[..k].iter().any(|q| q.camera == o.camera) {
                    return Err(Error::Invalid(format!(
                        "camera `{}` frame {} joint {}: observed twice",
                        name(o.camera),
                        p.frame,
                        p.joint
                    )));
                }
            }
            meta.push((p.frame, p.joint));
            obs.extend_from_slice(&p.observations);
            obs_start.push(obs.len());
            positions.push(p.position);
        }
        let mut groups = Vec::new();
        let mut bone_terms = Vec::new();
        let mut bone_start = vec![0];
        let mut bone_lengths = Vec::new();
        let mut smooth_terms = Vec::new();
        let mut smooth_start = vec![0];
        let mut smooth_index = Vec::new();
        let bones = options.bone_length.as_ref();
        let smooth = options.smoothness.as_ref();
        if bones.is_some() || smooth.is_some() {
            if meta
                .windows(2)
                .any(|w| w[1].0 < w[0].0 || (w[1].0 == w[0].0 && w[1].1 == w[0].1))
            {
                return Err(Error::Invalid(
                    "points must be sorted by frame, without repeats, when the bone-length or smoothness family is on"
                        .into(),
                ));
            }
            // Groups: one frame, or two consecutive frames (2k, 2k+1) with smoothness, whose
            // second differences then couple only neighbouring groups.
            let key = |f: usize| if smooth.is_some() { f / 2 } else { f };
            let mut start = 0;
            while start < meta.len() {
                let k = key(meta[start].0);
                let mut end = start;
                while end < meta.len() && key(meta[end].0) == k {
                    end += 1;
                }
                if let Some(b) = bones {
                    let mut fs = start;
                    while fs < end {
                        let mut fe = fs;
                        while fe < end && meta[fe].0 == meta[fs].0 {
                            fe += 1;
                        }
                        for (bi, [ja, jb]) in b.bones.iter().enumerate() {
                            let find = |j: usize| (fs..fe).find(|&i| meta[i].1 == j);
                            if let (Some(a), Some(c)) = (find(*ja), find(*jb)) {
                                bone_terms.push(BoneTerm { a, b: c, bone: bi });
                            }
                        }
                        fs = fe;
                    }
                }
                bone_start.push(bone_terms.len());
                groups.push(start..end);
                start = end;
            }
            if smooth.is_some() {
                let index: std::collections::HashMap<(usize, usize), usize> =
                    meta.iter().enumerate().map(|(i, &fj)| (fj, i)).collect();
                let mut point_group = vec![0; meta.len()];
                for (g, r) in groups.iter().enumerate() {
                    for i in r.clone() {
                        point_group[i] = g;
                    }
                }
                for (i, &(f, j)) in meta.iter().enumerate() {
                    if f == 0 {
                        continue;
                    }
                    if let (Some(&a), Some(&c)) = (index.get(&(f - 1, j)), index.get(&(f + 1, j))) {
                        smooth_terms.push(SmoothTerm {
                            p: [a, i, c],
                            groups: [point_group[a], point_group[c]],
                        });
                    }
                }
                // Terms touching each group (a term spans one group or two neighbours).
                for g in 0..groups.len() {
                    for (t, term) in smooth_terms.iter().enumerate() {
                        if term.groups[0] == g || term.groups[1] == g {
                            smooth_index.push(t);
                        }
                    }
                    smooth_start.push(smooth_index.len());
                }
            }
            if let Some(b) = bones {
                let mut sum = vec![0.0; b.bones.len()];
                let mut count = vec![0usize; b.bones.len()];
                for t in &bone_terms {
                    sum[t.bone] += (positions[t.a] - positions[t.b]).norm();
                    count[t.bone] += 1;
                }
                for (i, (s, n)) in sum.iter().zip(&count).enumerate() {
                    if *n == 0 {
                        return Err(Error::Degenerate(format!(
                            "bone {i} ({:?}) is never seen: both joints are estimated in no frame",
                            b.bones[i]
                        )));
                    }
                    bone_lengths.push(s / *n as f64);
                }
            }
        } else {
            groups = (0..meta.len()).map(|i| i..i + 1).collect();
            bone_start = vec![0; meta.len() + 1];
        }
        let mut rig = rig.clone();
        if let Gauge::BoneLength { bone, length_m } = options.gauge {
            // Scale the world about camera 0's centre: camera 0 sees the same image.
            if bone_lengths[bone].is_nan() || bone_lengths[bone] <= 0.0 {
                return Err(Error::Degenerate(format!(
                    "gauge: bone {bone} has zero triangulated length, it cannot set the scale"
                )));
            }
            let s = length_m / bone_lengths[bone];
            let c0 = rig.cameras[0].center();
            for cam in rig.cameras.iter_mut() {
                let c = c0 + (cam.center() - c0) * s;
                cam.pose.t = -(cam.pose.r * c);
            }
            for p in positions.iter_mut() {
                *p = c0 + (*p - c0) * s;
            }
            for l in bone_lengths.iter_mut() {
                *l *= s;
            }
        }
        let mut layout = Layout::new(
            &rig,
            &options.intrinsics,
            &options.gauge,
            bone_lengths.len(),
        );
        let (motion, time_columns, time_offsets) = match &options.time_offsets {
            Some(t) => (
                Some(Motion::new(&meta, &positions, t.max_abs_frames)),
                if t.free {
                    layout.add_time_offsets()
                } else {
                    Vec::new()
                },
                t.initial_frames.clone(),
            ),
            None => (None, Vec::new(), Vec::new()),
        };
        let problem = Self {
            meta,
            obs,
            obs_start,
            groups,
            bone_terms,
            bone_start,
            smooth_terms,
            smooth_start,
            smooth_index,
            smoothness: smooth.map(|m| SmoothSettings {
                sigma: m.sigma_m,
                weight: m.weight,
                loss: m.loss,
            }),
            reprojection,
            bones: bones.map(|b| BoneSettings {
                sigma: b.sigma_rel,
                weight: b.weight,
                loss: b.loss,
            }),
            camera_terms: Vec::new(),
            layout,
            motion,
            time_columns,
        };
        let state = State {
            rig,
            points: positions,
            bone_lengths,
            time_offsets,
        };
        Ok((problem, state))
    }

    /// Adds a camera-only residual family (Sampson, GB-2/3/4) with its weight and loss.
    ///
    /// Example: [the module's](crate::solve::problem#example).
    pub fn add_camera_family(
        &mut self,
        family: Box<dyn CameraResidualFamily>,
        options: FamilyOptions,
    ) -> Result<()> {
        if !(options.weight.is_finite() && options.weight > 0.0) {
            return Err(Error::Invalid(format!(
                "family `{}`: weight must be positive, got {}",
                family.name(),
                options.weight
            )));
        }
        options
            .loss
            .validate()
            .map_err(|e| Error::Invalid(format!("family `{}`: {e}", family.name())))?;
        self.camera_terms.push(CameraTerm { family, options });
        Ok(())
    }

    /// Number of 3D joints.
    ///
    /// Example: [the module's](crate::solve::problem#example).
    pub fn num_points(&self) -> usize {
        self.meta.len()
    }

    /// Frame and joint of each 3D joint, in order.
    ///
    /// Example: [the module's](crate::solve::problem#example).
    pub fn point_ids(&self) -> &[(usize, usize)] {
        &self.meta
    }

    /// Observations of point `i`.
    ///
    /// Example: [the module's](crate::solve::problem#example).
    pub fn observations(&self, i: usize) -> &[Observation] {
        &self.obs[self.obs_start[i]..self.obs_start[i + 1]]
    }

    /// Number of reprojection observations.
    ///
    /// Example: [the module's](crate::solve::problem#example).
    pub fn num_observations(&self) -> usize {
        self.obs.len()
    }

    /// Size of the reduced (camera-side and bone-length) system.
    ///
    /// Example: [the module's](crate::solve::problem#example).
    pub fn num_reduced_parameters(&self) -> usize {
        self.layout.num_reduced
    }

    /// Number of unknowns: reduced parameters plus 3 per point.
    ///
    /// Example: [the module's](crate::solve::problem#example).
    pub fn num_parameters(&self) -> usize {
        self.layout.num_reduced + 3 * self.meta.len()
    }

    /// The displacement of point `i` seen by camera `c` at the state's time offset
    /// ([`super::time_offset`]) and its derivative in the offset; `None` without offsets.
    #[inline]
    pub(crate) fn time_shift(
        &self,
        state: &State,
        i: usize,
        c: usize,
    ) -> Option<(Vector3<f64>, Vector3<f64>)> {
        let m = self.motion.as_ref()?;
        let tau = state.time_offsets.get(c).copied().unwrap_or(0.0);
        Some(m.shift(i, tau))
    }

    /// The reprojection residual of observation `o` of point `i` (px), through the time
    /// offset when it is on.
    #[inline]
    pub(crate) fn observation_residual(
        &self,
        state: &State,
        i: usize,
        o: &Observation,
    ) -> [f64; 2] {
        let cam = &state.rig.cameras[o.camera];
        match self.time_shift(state, i, o.camera) {
            Some((s, _)) => time_offset::residual(cam, &state.points[i], &s, &o.pixel),
            None => reprojection::residual(cam, &state.points[i], &o.pixel),
        }
    }

    /// [`Self::observation_residual`] with its Jacobians.
    #[inline]
    pub(crate) fn linearize_observation(
        &self,
        state: &State,
        i: usize,
        o: &Observation,
    ) -> reprojection::Reprojection {
        let cam = &state.rig.cameras[o.camera];
        match self.time_shift(state, i, o.camera) {
            Some((s, ds)) => time_offset::linearize(cam, &state.points[i], &s, &ds, &o.pixel),
            None => reprojection::linearize(cam, &state.points[i], &o.pixel),
        }
    }

    /// Global index of camera `c`'s time offset in the reduced system (`None` without one).
    pub(crate) fn time_column(&self, c: usize) -> Option<usize> {
        self.time_columns.get(c).copied().flatten()
    }

    /// Observation weight `w` of the cost `½ w ρ(||r||²)`.
    pub(crate) fn obs_weight(&self, o: &Observation) -> f64 {
        let c = if self.reprojection.use_confidence {
            o.confidence
        } else {
            1.0
        };
        self.reprojection.weight * c
    }

    /// Cameras that no observation and no camera-only block sees.
    pub(crate) fn unobserved_cameras(&self, state: &State) -> Vec<usize> {
        let mut seen = vec![false; state.rig.len()];
        for o in &self.obs {
            seen[o.camera] = true;
        }
        for t in &self.camera_terms {
            for b in t.family.evaluate(&state.rig, false) {
                for &c in &b.cameras {
                    if c < seen.len() {
                        seen[c] = true;
                    }
                }
            }
        }
        (0..seen.len()).filter(|&c| !seen[c]).collect()
    }

    /// The cost `½ Σ w ρ(||r||²)` over every family at `state`. The terms are computed in
    /// parallel and summed in a fixed order, so the cost (and every accept/reject decision of
    /// the solver) does not depend on how rayon splits the work: a parallel `sum` of floats
    /// rounds differently from run to run.
    ///
    /// Example: [the module's](crate::solve::problem#example).
    pub fn cost(&self, state: &State) -> f64 {
        // Outside the parameters' domain (a focal length at or below zero, a non-finite
        // parameter) the cost is infinite, so that the solver rejects the step there rather
        // than accept a rig that projects through a negative focal length.
        if validate_rig(&state.rig).is_err() {
            return f64::INFINITY;
        }
        // The time expansion holds within about a frame ([`super::time_offset`]).
        if let Some(m) = &self.motion {
            if state
                .time_offsets
                .iter()
                .any(|t| !(t.is_finite() && t.abs() <= m.max_abs_frames))
            {
                return f64::INFINITY;
            }
        }
        let loss = self.reprojection.loss;
        let point_costs: Vec<f64> = self
            .groups
            .par_iter()
            .enumerate()
            .map(|(g, range)| {
                let mut c = 0.0;
                for i in range.clone() {
                    for o in self.observations(i) {
                        let r = self.observation_residual(state, i, o);
                        c += 0.5 * self.obs_weight(o) * loss.evaluate(r[0] * r[0] + r[1] * r[1])[0];
                    }
                }
                if let Some(b) = &self.bones {
                    for t in &self.bone_terms[self.bone_start[g]..self.bone_start[g + 1]] {
                        let r = bone_length::residual(
                            &state.points[t.a],
                            &state.points[t.b],
                            state.bone_lengths[t.bone],
                            b.sigma,
                        );
                        c += 0.5 * b.weight * b.loss.evaluate(r * r)[0];
                    }
                }
                c
            })
            .collect();
        let point_cost: f64 = point_costs.iter().sum();
        let smooth_cost: f64 = match &self.smoothness {
            Some(m) => self
                .smooth_terms
                .par_iter()
                .map(|t| {
                    let r = smoothness::residual(
                        &state.points[t.p[0]],
                        &state.points[t.p[1]],
                        &state.points[t.p[2]],
                        m.sigma,
                    );
                    0.5 * m.weight * m.loss.evaluate(r.norm_squared())[0]
                })
                .collect::<Vec<f64>>()
                .iter()
                .sum(),
            None => 0.0,
        };
        let camera_cost: f64 = self
            .camera_terms
            .iter()
            .map(|t| {
                t.family
                    .evaluate(&state.rig, false)
                    .iter()
                    .map(|b| {
                        0.5 * t.options.weight
                            * b.weight
                            * t.options.loss.evaluate(b.residuals.norm_squared())[0]
                    })
                    .sum::<f64>()
            })
            .sum();
        point_cost + smooth_cost + camera_cost
    }

    /// The state moved by `delta` (reduced parameters first, then 3 per point).
    pub(crate) fn plus(&self, state: &State, delta_c: &[f64], delta_p: &[Vector3<f64>]) -> State {
        let mut next = state.clone();
        for (c, cam) in next.rig.cameras.iter_mut().enumerate() {
            self.layout.update_camera(c, cam, delta_c);
        }
        for (p, d) in next.points.iter_mut().zip(delta_p) {
            *p += d;
        }
        for (l, g) in next.bone_lengths.iter_mut().zip(&self.layout.bones) {
            if let Some(g) = g {
                *l += delta_c[*g];
            }
        }
        for (t, g) in next.time_offsets.iter_mut().zip(&self.time_columns) {
            if let Some(g) = g {
                *t += delta_c[*g];
            }
        }
        next
    }
}

#[cfg(test)]
mod tests {
    use crate::solve::ProblemOptions;
    use crate::solve::synthetic::{Scene, SceneSpec, problem};

    /// The solver rejects a step whose cost is not finite, so an infinite cost outside the
    /// parameters' domain keeps every accepted state there: a focal length that crosses zero
    /// would otherwise project every joint through the image centre, mirrored, at a finite
    /// cost (a final pass on the demo with frames missing did that).
    #[test]
    fn the_cost_is_infinite_outside_the_parameters_domain() {
        let scene = Scene::generate(
            &SceneSpec {
                frames: 5,
                ..SceneSpec::standard()
            },
            71,
        );
        let truth: Vec<Vec<_>> = scene.points.clone();
        let (p, state) =
            problem(&scene, &scene.rig, &truth, &ProblemOptions::default()).expect("problem");
        assert!(p.cost(&state).is_finite());
        for bad in [0.0, -1150.0, f64::NAN] {
            let mut s = state.clone();
            s.rig.cameras[2].intrinsics.fx = bad;
            assert_eq!(p.cost(&s), f64::INFINITY, "fx = {bad}");
        }
        let mut s = state.clone();
        s.rig.cameras[1].pose.t.x = f64::INFINITY;
        assert_eq!(p.cost(&s), f64::INFINITY);
    }
}
