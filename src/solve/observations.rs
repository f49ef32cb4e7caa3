//! Bundle adjustment from a pipeline's own observation list: `(camera, point, pixel)` triples
//! over a rig and a set of 3D points, as structure-from-motion pipelines keep their tracks
//! (COLMAP's `Image::Points2D`, OpenSfM's tracks). [`BundleAdjustment`] turns the list into a
//! [`Problem`] and its [`State`], solves it with [`solve()`] and hands the points back in the
//! caller's order.

use super::levenberg_marquardt::{SolveSummary, solve};
use super::options::{ProblemOptions, SolverOptions};
use super::problem::{Observation, PointBlock, Problem, State};
use crate::camera::Rig;
use crate::{Error, Result};
use nalgebra::{Vector2, Vector3};

/// One observation of the list: camera `camera` of the rig sees point `point` at `pixel`
/// (distorted, as in the image).
///
/// Example: [`BundleAdjustment`'s](BundleAdjustment#example).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PixelObservation {
    /// Index into the rig's cameras.
    pub camera: usize,
    /// Index into the points.
    pub point: usize,
    /// The detection, px.
    pub pixel: Vector2<f64>,
}

/// A bundle adjustment set up from an observation list.
///
/// # Example
///
/// ```
/// use gcpose::nalgebra::Vector3;
/// use gcpose::rigs::{Lens, ring};
/// use gcpose::solve::observations::{BundleAdjustment, PixelObservation};
/// use gcpose::solve::{ProblemOptions, SolverOptions};
///
/// let lens = Lens { image_size: [1000.0, 1000.0], focal_px: 1150.0 };
/// let truth = ring(3, 5.0, 1.5, &Vector3::new(0.0, 0.0, 1.0), &lens).unwrap();
/// // A non-planar cloud: with free focal lengths, a planar one has more than one exact fit.
/// let points: Vec<Vector3<f64>> = (0..40)
///     .map(|i| Vector3::new(0.3 * (1.3 * i as f64).sin(), 0.3 * (0.7 * i as f64).cos(), 0.2 + 0.04 * i as f64))
///     .collect();
/// let mut observations = Vec::new();
/// for (c, cam) in truth.cameras.iter().enumerate() {
///     for (i, x) in points.iter().enumerate() {
///         observations.push(PixelObservation { camera: c, point: i, pixel: cam.project(x) });
///     }
/// }
/// // Start from points 2 cm off and refine them (and the rig) on the exact pixels.
/// let start: Vec<Vector3<f64>> = points.iter().map(|x| x + Vector3::new(0.02, -0.01, 0.01)).collect();
/// let mut ba = BundleAdjustment::new(&truth, &start, &observations, &ProblemOptions::default()).unwrap();
/// let summary = ba.solve(&SolverOptions::default());
/// assert!(summary.final_cost < 1e-8 * summary.initial_cost);
/// let refined = ba.points();
/// assert!((refined[7] - points[7]).norm() < 1e-4);
/// assert_eq!((ba.state().points.len(), ba.problem().num_points()), (40, 40));
/// assert!((ba.rig().cameras[2].intrinsics.fx - truth.cameras[2].intrinsics.fx).abs() < 1e-3);
/// // A point seen by one camera only is refused, naming the observation.
/// let lone = [PixelObservation { camera: 0, point: 0, pixel: observations[0].pixel }];
/// assert!(BundleAdjustment::new(&truth, &start[..1], &lone, &ProblemOptions::default()).is_err());
/// ```
pub struct BundleAdjustment {
    problem: Problem,
    state: State,
    /// The caller's number of points.
    num_points: usize,
}

impl BundleAdjustment {
    /// Sets up the problem. Every point must be seen by at least two cameras.
    ///
    /// Errors ([`Error::Invalid`], naming the observation's index): a camera or point index
    /// out of range, a non-finite pixel, a camera that sees one point twice, a point seen by
    /// fewer than two cameras, and options with the bone-length or smoothness family (they
    /// need frames and joints, which a plain list does not have); then everything
    /// [`Problem::new`] refuses.
    ///
    /// Example: [`BundleAdjustment`'s](BundleAdjustment#example).
    pub fn new(
        rig: &Rig,
        points: &[Vector3<f64>],
        observations: &[PixelObservation],
        options: &ProblemOptions,
    ) -> Result<Self> {
        if options.bone_length.is_some() || options.smoothness.is_some() {
            return Err(Error::Invalid(
                "bundle adjustment from an observation list: the bone-length and smoothness families need frames and joints; use solve::refine".into(),
            ));
        }
        let mut per_point: Vec<Vec<Observation>> = vec![Vec::new(); points.len()];
        for (k, o) in observations.iter().enumerate() {
            if o.camera >= rig.len() {
                return Err(Error::Invalid(format!(
                    "observation {k}: camera {} but the rig has {} cameras",
                    o.camera,
                    rig.len()
                )));
            }
            let Some(list) = per_point.get_mut(o.point) else {
                return Err(Error::Invalid(format!(
                    "observation {k}: point {} but there are {} points",
                    o.point,
                    points.len()
                )));
            };
            if !(o.pixel.x.is_finite() && o.pixel.y.is_finite()) {
                return Err(Error::Invalid(format!(
                    "observation {k} (camera {}, point {}): pixel ({}, {}) is not finite",
                    rig.cameras[o.camera].name, o.point, o.pixel.x, o.pixel.y
                )));
            }
            if list.iter().any(|q| q.camera == o.camera) {
                return Err(Error::Invalid(format!(
                    "observation {k}: camera {} sees point {} twice",
                    rig.cameras[o.camera].name, o.point
                )));
            }
            list.push(Observation {
                camera: o.camera,
                pixel: o.pixel,
                confidence: 1.0,
            });
        }
        if let Some(i) = per_point.iter().position(|l| l.len() < 2) {
            return Err(Error::Invalid(format!(
                "point {i}: seen by {} camera(s), bundle adjustment needs two",
                per_point[i].len()
            )));
        }
        let blocks = per_point
            .into_iter()
            .zip(points)
            .enumerate()
            .map(|(i, (observations, x))| PointBlock {
                frame: i,
                joint: 0,
                position: *x,
                observations,
            })
            .collect();
        let (problem, state) = Problem::new(rig, blocks, options)?;
        Ok(Self {
            problem,
            state,
            num_points: points.len(),
        })
    }

    /// Runs Levenberg-Marquardt ([`solve()`]) from the current state.
    ///
    /// Example: [`BundleAdjustment`'s](BundleAdjustment#example).
    pub fn solve(&mut self, options: &SolverOptions) -> SolveSummary {
        solve(&self.problem, &mut self.state, options)
    }

    /// The problem (for [`Problem::cost`], or the argmin adapter).
    ///
    /// Example: [`BundleAdjustment`'s](BundleAdjustment#example).
    pub fn problem(&self) -> &Problem {
        &self.problem
    }

    /// The current state: rig, points (in the caller's order) and bone lengths.
    ///
    /// Example: [`BundleAdjustment`'s](BundleAdjustment#example).
    pub fn state(&self) -> &State {
        &self.state
    }

    /// The rig of the current state.
    ///
    /// Example: [`BundleAdjustment`'s](BundleAdjustment#example).
    pub fn rig(&self) -> &Rig {
        &self.state.rig
    }

    /// The points of the current state, in the caller's order.
    ///
    /// Example: [`BundleAdjustment`'s](BundleAdjustment#example).
    pub fn points(&self) -> &[Vector3<f64>] {
        &self.state.points[..self.num_points]
    }
}
