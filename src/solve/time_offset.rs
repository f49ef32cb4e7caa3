//! Continuous time offsets of the cameras in the bundle adjustment (issue 15, `--sync
//! subframe`): camera `c` samples the motion at camera 0's frame `f + τ_c`, so it observes
//! joint `j` of frame `f` at
//!
//! `m = π_c(X_j(f + τ_c)) ≈ π_c(X_j(f) + τ_c V_j(f) + ½ τ_c² A_j(f))`,
//!
//! the second-order Taylor expansion in time, with `V` and `A` the joint's velocity and
//! acceleration (per frame) from the current 3D estimate: the Savitzky-Golay derivatives of a
//! quadratic fitted over the frames `f - 2 ..= f + 2` where the joint has all five (exact on a
//! quadratic motion; a fifth of the central difference's noise variance in `V`, a twentieth in
//! `A`: the noise of `V` attenuates the estimated offsets, as in any errors-in-variables
//! regression; on the synthetic webcam scene of `tests/sync_cli.rs` the offsets' errors fell
//! from 0.055, 0.023, 0.020 frames with central differences to 0.013, 0.004, 0.007), else central differences over `f - 1, f, f + 1` (one-sided at the ends of a
//! joint's track, zero for a joint seen in one frame). A point whose speed exceeds
//! [`SPEED_OUTLIER_FACTOR`] times the upper quartile of the points' speeds is taken as next to
//! a mis-triangulated one and given no motion (its acceleration alone where that exceeds the
//! same multiple of its quartile) (its displacement would move its observations by
//! metres). `V` and `A` are held within one Levenberg-Marquardt solve and computed again
//! when the next solve's problem is set up (every outlier round and pass of
//! [`crate::solve::refine()`]), so the points stay independent given the cameras and the
//! Schur elimination keeps its blocks: `τ_c` is one more camera parameter, whose Jacobian
//! column is `∂π/∂X · (V + τ_c A)`.
//!
//! The expansion holds within about a frame: the integer part of an offset is applied by
//! re-indexing the frames before ([`crate::calibrate::sync`]), and the cost is infinite
//! beyond [`TimeOffsetOptions::max_abs_frames`], so that no step leaves the model's domain.
//! Camera 0 is the reference (no offset).
//!
//! # Example
//!
//! On a synchronized synthetic scene the estimated offsets stay at zero:
//!
//! ```
//! use gcpose::solve::synthetic::{Scene, SceneSpec};
//! use gcpose::solve::time_offset::{MAX_ABS_FRAMES, SPEED_OUTLIER_FACTOR, TimeOffsetOptions};
//! use gcpose::solve::{RefineOptions, refine};
//!
//! let offsets = TimeOffsetOptions::zeros(4);
//! offsets.validate(4)?;
//! assert_eq!((offsets.max_abs_frames, offsets.free), (MAX_ABS_FRAMES, true));
//! assert!(offsets.validate(3).is_err());
//! let late = TimeOffsetOptions { initial_frames: vec![0.0, 0.5, 2.0, 0.0], ..offsets.clone() };
//! assert!(late.validate(4).unwrap_err().to_string().contains("camera 2"));
//!
//! // A walking-speed motion over 8 frames; no joint is faster than SPEED_OUTLIER_FACTOR times
//! // the upper quartile of the speeds, so every joint keeps its velocity in the model.
//! let scene = Scene::generate(&SceneSpec { frames: 8, joints: 12, sigma_px: 0.3, ..SceneSpec::standard() }, 8);
//! let mut options = RefineOptions::default();
//! options.problem.time_offsets = Some(offsets);
//! let out = refine(&scene.rig, &scene.detections, &options)?;
//! assert_eq!((out.time_offsets.len(), out.time_offsets[0]), (4, 0.0));
//! assert!(out.time_offsets.iter().all(|t| t.abs() < 0.2 * MAX_ABS_FRAMES), "{:?}", out.time_offsets);
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::parameterization::FULL_CAMERA_PARAMS;
use super::reprojection::Reprojection;
use crate::camera::Camera;
use crate::{Error, Result};
use nalgebra::{Vector2, Vector3};
use serde::Serialize;

/// The default [`TimeOffsetOptions::max_abs_frames`].
///
/// Example: [the module's](crate::solve::time_offset#example).
pub const MAX_ABS_FRAMES: f64 = 1.0;

/// A point moving faster than this many times the upper quartile of the points' speeds gets
/// no motion (a walking person's limbs move up to about four times as fast as the body; the
/// quartile, not the median, so that a person who mostly stands keeps the moving limbs).
///
/// Example: [the module's](crate::solve::time_offset#example).
pub const SPEED_OUTLIER_FACTOR: f64 = 10.0;

/// The full-Jacobian column of the time offset (after the 16 of
/// [`super::parameterization`]'s camera order).
pub(crate) const TIME_COLUMN: usize = 16;

/// A continuous time offset per camera, estimated in the bundle adjustment (module
/// documentation).
///
/// Example: [the module's](crate::solve::time_offset#example).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TimeOffsetOptions {
    /// The starting offset of each camera, frames, in rig order; camera 0's must be 0 (the
    /// reference).
    pub initial_frames: Vec<f64>,
    /// Largest offset the model accepts, frames (the cost is infinite beyond). Default
    /// [`MAX_ABS_FRAMES`].
    pub max_abs_frames: f64,
    /// Whether the offsets are parameters; `false` holds them at `initial_frames` (the
    /// joints are still observed at them). Default `true`.
    pub free: bool,
}

impl TimeOffsetOptions {
    /// Every camera starting at 0.
    ///
    /// Example: [the module's](crate::solve::time_offset#example).
    pub fn zeros(num_cameras: usize) -> Self {
        Self {
            initial_frames: vec![0.0; num_cameras],
            max_abs_frames: MAX_ABS_FRAMES,
            free: true,
        }
    }

    /// Checks the offsets against a rig of `num_cameras` cameras.
    ///
    /// Example: [the module's](crate::solve::time_offset#example).
    pub fn validate(&self, num_cameras: usize) -> Result<()> {
        if !(self.max_abs_frames.is_finite() && self.max_abs_frames > 0.0) {
            return Err(Error::Invalid(format!(
                "time_offsets.max_abs_frames must be positive and finite, got {}",
                self.max_abs_frames
            )));
        }
        if self.initial_frames.len() != num_cameras {
            return Err(Error::Invalid(format!(
                "time_offsets: {} initial offsets for {num_cameras} cameras",
                self.initial_frames.len()
            )));
        }
        for (c, &o) in self.initial_frames.iter().enumerate() {
            if !(o.is_finite() && o.abs() <= self.max_abs_frames) {
                return Err(Error::Invalid(format!(
                    "time_offsets: camera {c}'s initial offset {o} frames is not within ±{}",
                    self.max_abs_frames
                )));
            }
        }
        if self.initial_frames.first().is_some_and(|&o| o != 0.0) {
            return Err(Error::Invalid(format!(
                "time_offsets: camera 0 is the reference, its offset must be 0, got {}",
                self.initial_frames[0]
            )));
        }
        Ok(())
    }
}

/// Each point's velocity and acceleration, per frame, held within one solve.
#[derive(Clone, Debug)]
pub(crate) struct Motion {
    pub velocity: Vec<Vector3<f64>>,
    pub acceleration: Vec<Vector3<f64>>,
    pub max_abs_frames: f64,
}

impl Motion {
    /// The central differences of the points `positions` with ids `meta` (`(frame, joint)`).
    pub fn new(meta: &[(usize, usize)], positions: &[Vector3<f64>], max_abs_frames: f64) -> Self {
        let index: std::collections::HashMap<(usize, usize), usize> =
            meta.iter().enumerate().map(|(i, &fj)| (fj, i)).collect();
        let mut velocity = vec![Vector3::zeros(); meta.len()];
        let mut acceleration = vec![Vector3::zeros(); meta.len()];
        for (i, &(f, j)) in meta.iter().enumerate() {
            let at = |d: i64| {
                usize::try_from(f as i64 + d)
                    .ok()
                    .and_then(|g| index.get(&(g, j)))
                    .map(|&k| positions[k])
            };
            let (before, after) = (at(-1), at(1));
            let x = positions[i];
            if let (Some(b2), Some(b), Some(a), Some(a2)) = (at(-2), before, after, at(2)) {
                velocity[i] = (a - b + (a2 - b2) * 2.0) / 10.0;
                acceleration[i] = ((a2 + b2) * 2.0 - a - b - x * 2.0) / 7.0;
                continue;
            }
            match (before, after) {
                (Some(b), Some(a)) => {
                    velocity[i] = (a - b) * 0.5;
                    acceleration[i] = a - 2.0 * x + b;
                }
                (Some(b), None) => velocity[i] = x - b,
                (None, Some(a)) => velocity[i] = a - x,
                (None, None) => {}
            }
        }
        // The same for the accelerations, whose five-frame fit includes the point itself.
        let quartile = |v: &[Vector3<f64>]| {
            let mut n: Vec<f64> = v.iter().map(|v| v.norm()).collect();
            n.sort_by(f64::total_cmp);
            n.get(3 * n.len() / 4).copied()
        };
        let too_fast = |n: f64, q: f64| n.is_nan() || n > SPEED_OUTLIER_FACTOR * q;
        if let (Some(qv), Some(qa)) = (quartile(&velocity), quartile(&acceleration)) {
            for (v, a) in velocity.iter_mut().zip(acceleration.iter_mut()) {
                if too_fast(v.norm(), qv) {
                    *v = Vector3::zeros();
                    *a = Vector3::zeros();
                } else if too_fast(a.norm(), qa) {
                    *a = Vector3::zeros();
                }
            }
        }
        Self {
            velocity,
            acceleration,
            max_abs_frames,
        }
    }

    /// The displacement `τ V + ½ τ² A` of point `i` at offset `tau` and its derivative.
    #[inline]
    pub fn shift(&self, i: usize, tau: f64) -> (Vector3<f64>, Vector3<f64>) {
        let (v, a) = (&self.velocity[i], &self.acceleration[i]);
        (v * tau + a * (0.5 * tau * tau), v + a * tau)
    }
}

/// The reprojection residual `π(X + s) - m` with the displacement `s` at the point.
#[inline]
pub(crate) fn residual(
    cam: &Camera,
    x: &Vector3<f64>,
    s: &Vector3<f64>,
    m: &Vector2<f64>,
) -> [f64; 2] {
    let p = cam.project(&(x + s)) - m;
    [p.x, p.y]
}

/// The residual with its Jacobians, the time column `∂π/∂X · ds/dτ` in the full column
/// [`TIME_COLUMN`].
#[inline]
pub(crate) fn linearize(
    cam: &Camera,
    x: &Vector3<f64>,
    s: &Vector3<f64>,
    ds: &Vector3<f64>,
    m: &Vector2<f64>,
) -> Reprojection {
    let mut lin = super::reprojection::linearize(cam, &(x + s), m);
    let d = &lin.d_point;
    for r in 0..2 {
        lin.d_camera[2 * TIME_COLUMN + r] = d[r] * ds.x + d[2 + r] * ds.y + d[4 + r] * ds.z;
    }
    const { assert!(TIME_COLUMN < FULL_CAMERA_PARAMS) };
    lin
}

/// A camera that sees `X` where `cam` sees `X + s`: `R (X + s) + t = R X + (t + R s)`
/// (the outlier rounds triangulate a joint from its observations through these).
pub(crate) fn moved_camera(cam: &Camera, s: &Vector3<f64>) -> Camera {
    let mut out = cam.clone();
    out.pose.t += cam.pose.r * s;
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Distortion, Intrinsics, Pose, Rig};
    use crate::numdiff::assert_jacobian;
    use crate::solve::{DetectionGrid, ProblemOptions, RefineOptions, refine};
    use nalgebra::{DMatrix, DVector};

    fn camera() -> Camera {
        let mut cam = Camera::new(
            "c",
            Intrinsics::new(900.0, 640.0, 360.0),
            Pose::from_rodrigues(&Vector3::new(0.3, -1.0, 0.2), Vector3::new(0.1, 0.2, 4.0)),
            [1280.0, 720.0],
        );
        cam.distortion = Distortion {
            k1: -0.2,
            ..Distortion::none()
        };
        cam
    }

    /// The time column and the point columns of the offset residual against central
    /// differences of `π(X + τ V + ½ τ² A) - m` in `(X, τ)`.
    #[test]
    fn jacobian_matches_central_differences() {
        let cam = camera();
        let meta = [(0, 0), (1, 0), (2, 0)];
        let pos = [
            Vector3::new(0.2, 0.1, 0.9),
            Vector3::new(0.25, 0.08, 0.95),
            Vector3::new(0.32, 0.07, 0.97),
        ];
        let motion = Motion::new(&meta, &pos, 1.0);
        assert!((motion.velocity[1] - (pos[2] - pos[0]) * 0.5).norm() < 1e-15);
        assert!(motion.acceleration[1].norm() > 1e-3);
        let m = Vector2::new(600.0, 300.0);
        for tau in [-0.45, 0.0, 0.7] {
            let (s, ds) = motion.shift(1, tau);
            let lin = linearize(&cam, &pos[1], &s, &ds, &m);
            let r = residual(&cam, &pos[1], &s, &m);
            assert!((lin.r[0] - r[0]).abs() < 1e-9 && (lin.r[1] - r[1]).abs() < 1e-9);
            let mut analytic = DMatrix::zeros(2, 4);
            for row in 0..2 {
                for k in 0..3 {
                    analytic[(row, k)] = lin.d_point[2 * k + row];
                }
                analytic[(row, 3)] = lin.d_camera[2 * TIME_COLUMN + row];
            }
            let f = |p: &DVector<f64>| {
                let (s, _) = motion.shift(1, p[3]);
                DVector::from_row_slice(&residual(&cam, &Vector3::new(p[0], p[1], p[2]), &s, &m))
            };
            let x0 = DVector::from_vec(vec![pos[1].x, pos[1].y, pos[1].z, tau]);
            assert_jacobian(f, &x0, &analytic, 1e-7);
        }
    }

    /// The second-order expansion is exact on a quadratic motion inside a track, and the
    /// moved camera sees `X` where the camera sees `X + s`.
    #[test]
    fn expansion_is_exact_on_quadratic_motion_and_moved_camera_agrees() {
        let path = |t: f64| Vector3::new(0.1 * t * t, 0.3 - 0.05 * t, 0.8 + 0.02 * t * t);
        let meta: Vec<(usize, usize)> = (0..5).map(|f| (f, 3)).collect();
        let pos: Vec<Vector3<f64>> = (0..5).map(|f| path(f as f64)).collect();
        let motion = Motion::new(&meta, &pos, 1.0);
        // Frame 2 has all five frames (the quadratic's fit), frames 1 and 3 three.
        for (i, p) in pos.iter().enumerate().take(4).skip(1) {
            for tau in [-0.8, 0.37] {
                let (s, _) = motion.shift(i, tau);
                assert!((p + s - path(i as f64 + tau)).norm() < 1e-12, "{i} {tau}");
            }
        }
        let cam = camera();
        let s = Vector3::new(0.03, -0.02, 0.05);
        let x = Vector3::new(0.1, 0.2, 0.9);
        let moved = moved_camera(&cam, &s);
        assert!((moved.project(&x) - cam.project(&(x + s))).norm() < 1e-9);
    }

    /// The solver's reduced gradient (Schur complement on the points) with time offsets free,
    /// against central differences of the cost through the solver's own update: the time
    /// columns as the solver assembles them, the cost's `τ` included.
    #[test]
    fn reduced_gradient_with_offsets_matches_central_differences_of_the_cost() {
        use crate::solve::problem::{Observation, PointBlock, Problem};
        let (rig, det) = offset_scene(&[0.0, 0.4, -0.3, 0.25], 6);
        let mut start = rig.clone();
        start.cameras[2].intrinsics.fx *= 1.03;
        start.cameras[3].pose.t.x += 0.05;
        let blocks: Vec<PointBlock> = (0..6)
            .flat_map(|f| (0..12).map(move |j| (f, j)))
            .map(|(f, j)| PointBlock {
                frame: f,
                joint: j,
                position: moving_joint(j, f as f64) + Vector3::new(0.01, -0.02, 0.005),
                observations: (0..4)
                    .filter_map(|c| {
                        det[c][f][j].map(|(px, _)| Observation {
                            camera: c,
                            pixel: px,
                            confidence: 1.0,
                        })
                    })
                    .collect(),
            })
            .collect();
        let opts = ProblemOptions {
            reprojection: Some(crate::solve::ReprojectionOptions {
                loss: crate::robust::loss::Loss::Cauchy(2.0),
                ..Default::default()
            }),
            time_offsets: Some(TimeOffsetOptions {
                initial_frames: vec![0.0, 0.1, -0.2, 0.05],
                max_abs_frames: 1.0,
                free: true,
            }),
            ..ProblemOptions::default()
        };
        let blocks_again = blocks.clone();
        let (problem, state) = Problem::new(&start, blocks, &opts).expect("problem");
        assert_eq!(problem.time_column(0), None);
        assert!((1..4).all(|c| problem.time_column(c).is_some()));
        let gc = super::super::schur::assert_reduced_gradient_matches_the_cost(&problem, &state);
        let amax = gc.iter().fold(0.0f64, |m, g| m.max(g.abs()));
        // The time columns carry gradient (the start is off the true offsets).
        for c in 1..4 {
            let g = problem.time_column(c).expect("column");
            assert!(gc[g].abs() > 1e-6 * amax, "camera {c}");
        }
        // Held offsets: no time columns, the same cost (the joints still seen at them).
        let held = ProblemOptions {
            time_offsets: opts
                .time_offsets
                .clone()
                .map(|t| TimeOffsetOptions { free: false, ..t }),
            ..opts.clone()
        };
        let (fixed, fixed_state) = Problem::new(&start, blocks_again, &held).expect("problem");
        assert!((0..4).all(|c| fixed.time_column(c).is_none()));
        assert_eq!(fixed.layout.num_reduced, problem.layout.num_reduced - 3);
        assert_eq!(fixed.cost(&fixed_state), problem.cost(&state));
        // Beyond the model's domain the cost is infinite.
        let mut far = state.clone();
        far.time_offsets[2] = 1.5;
        assert_eq!(problem.cost(&far), f64::INFINITY);
    }

    /// A mis-triangulated point far off its neighbours gets no motion; the others keep theirs.
    #[test]
    fn a_point_far_off_its_track_gets_no_motion() {
        let meta: Vec<(usize, usize)> = (0..6).flat_map(|f| (0..4).map(move |j| (f, j))).collect();
        let mut pos: Vec<Vector3<f64>> = meta
            .iter()
            .map(|&(f, j)| Vector3::new(0.04 * f as f64, j as f64, 1.0))
            .collect();
        // Frame 3's joint 2 triangulated 40 m away.
        let bad = meta.iter().position(|&m| m == (3, 2)).expect("point");
        pos[bad].z += 40.0;
        let m = Motion::new(&meta, &pos, 1.0);
        let near = meta.iter().position(|&m| m == (2, 2)).expect("point");
        assert_eq!(m.velocity[near], Vector3::zeros());
        assert_eq!(m.acceleration[near], Vector3::zeros());
        // The point itself keeps its velocity (its neighbours are fine), not its acceleration.
        assert!((m.velocity[bad] - Vector3::new(0.04, 0.0, 0.0)).norm() < 1e-12);
        assert_eq!(m.acceleration[bad], Vector3::zeros());
        let fine = meta.iter().position(|&m| m == (2, 1)).expect("point");
        assert!((m.velocity[fine] - Vector3::new(0.04, 0.0, 0.0)).norm() < 1e-12);
    }

    fn validate_refuses(o: TimeOffsetOptions, n: usize, needle: &str) {
        let e = o.validate(n).expect_err("refused").to_string();
        assert!(e.contains(needle), "{e}");
    }

    #[test]
    fn validate_names_the_bad_field() {
        assert!(TimeOffsetOptions::zeros(3).validate(3).is_ok());
        validate_refuses(TimeOffsetOptions::zeros(2), 3, "2 initial offsets for 3");
        let mut o = TimeOffsetOptions::zeros(3);
        o.initial_frames[0] = 0.1;
        validate_refuses(o.clone(), 3, "camera 0 is the reference");
        o.initial_frames = vec![0.0, 1.5, 0.0];
        validate_refuses(o.clone(), 3, "camera 1's initial offset 1.5");
        o.initial_frames[1] = f64::NAN;
        validate_refuses(o, 3, "camera 1's initial offset NaN");
        let mut o = TimeOffsetOptions::zeros(3);
        o.max_abs_frames = 0.0;
        validate_refuses(o, 3, "max_abs_frames");
    }

    /// A ring of four 1280 x 720 cameras around 12 joints moving at up to 5 cm per frame, the
    /// cameras sampling the motion at frames `f + τ_c`; joint `j`'s path at frame time `t`.
    fn moving_joint(j: usize, t: f64) -> Vector3<f64> {
        let a = j as f64;
        Vector3::new(
            0.3 * (0.9 * a).sin() + 0.04 * t,
            0.3 * (1.7 * a).cos() + 0.25 * (0.15 * t + a).sin(),
            1.0 + 0.5 * (0.6 * a).sin() + 0.12 * (0.2 * t + 0.5 * a).cos(),
        )
    }

    fn offset_scene(offsets: &[f64], frames: usize) -> (Rig, DetectionGrid) {
        let lens = crate::rigs::Lens {
            image_size: [1280.0, 720.0],
            focal_px: 800.0,
        };
        let mut rig =
            crate::rigs::ring(4, 3.5, 1.4, &Vector3::new(0.0, 0.0, 1.0), &lens).expect("ring");
        for (i, cam) in rig.cameras.iter_mut().enumerate() {
            cam.intrinsics.fx += 30.0 * i as f64;
            cam.intrinsics.fy = cam.intrinsics.fx;
        }
        let det = rig
            .cameras
            .iter()
            .zip(offsets)
            .map(|(cam, &o)| {
                (0..frames)
                    .map(|f| {
                        (0..12)
                            .map(|j| Some((cam.project(&moving_joint(j, f as f64 + o)), 1.0)))
                            .collect()
                    })
                    .collect()
            })
            .collect();
        (rig, det)
    }

    fn worst_rotation_deg(a: &Rig, b: &Rig) -> f64 {
        a.cameras
            .iter()
            .zip(&b.cameras)
            .map(|(x, y)| {
                crate::camera::so3::log(&(x.pose.r * y.pose.r.transpose()))
                    .norm()
                    .to_degrees()
            })
            .fold(0.0, f64::max)
    }

    /// Convergence from a perturbed start: from offsets of 0, the bundle adjustment recovers
    /// offsets of 0, +0.4, -0.3, +0.25 frames within 0.01 frame with σ from the covariance,
    /// and the rig within 0.01°, where without the offsets the rig is off by far more.
    #[test]
    fn offsets_are_recovered_from_zero_and_the_rig_with_them() {
        let truth = [0.0, 0.4, -0.3, 0.25];
        let (rig, det) = offset_scene(&truth, 40);
        let mut start = rig.clone();
        for cam in start.cameras.iter_mut() {
            cam.intrinsics.fx *= 1.02;
            cam.intrinsics.fy = cam.intrinsics.fx;
        }
        let opts = RefineOptions {
            problem: ProblemOptions {
                time_offsets: Some(TimeOffsetOptions::zeros(4)),
                ..ProblemOptions::default()
            },
            outlier_thresholds_px: vec![10.0, 5.0],
            ..RefineOptions::default()
        };
        let with = refine(&start, &det, &opts).expect("refined");
        for (g, t) in with.time_offsets.iter().zip(truth) {
            assert!(
                (g - t).abs() < 0.01,
                "{:?} against {truth:?}",
                with.time_offsets
            );
        }
        let unc = with.report.uncertainty.as_ref().expect("covariance");
        assert!(unc.cameras[0].time_offset_frames.is_none());
        for c in &unc.cameras[1..] {
            assert!(
                c.time_offset_frames.is_some_and(|s| s > 0.0 && s < 0.01),
                "{c:?}"
            );
        }
        let without = refine(&start, &det, &RefineOptions::default()).expect("refined");
        let (e_with, e_without) = (
            worst_rotation_deg(&with.rig, &rig),
            worst_rotation_deg(&without.rig, &rig),
        );
        eprintln!(
            "offsets {:?} (σ {:?}); worst rotation {e_with:.2e}° with, {e_without:.3}° without; rms {:.3e} px with, {:.3} px without",
            with.time_offsets,
            unc.cameras
                .iter()
                .map(|c| c.time_offset_frames)
                .collect::<Vec<_>>(),
            with.report.rms_px,
            without.report.rms_px
        );
        assert!(e_with < 0.01, "with offsets {e_with}°");
        assert!(
            e_without > 10.0 * e_with.max(1e-3),
            "without {e_without}°, with {e_with}°"
        );
        assert!(
            with.report.rms_px < 0.05 * without.report.rms_px,
            "{} {}",
            with.report.rms_px,
            without.report.rms_px
        );
    }
}
