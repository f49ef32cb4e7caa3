//! # gcpose
//!
//! Recover a whole camera rig (intrinsics `K`, rotations `R`, translations `t`) and 3D human
//! poses from 2D human keypoints seen by several synchronized, uncalibrated cameras.
//!
//! The crate follows the multi-view algebra of Qin et al., *Unconstrained Multi-view Human Pose
//! Estimation with Algebraic Priors* (the "paper"): the Gröbner-basis residuals GB-2, GB-3 and
//! GB-4 (paper eqs. 16-25) are available both as scalar losses and as residual vectors with
//! analytic Jacobians, next to the classical tools of multi-view geometry.
//!
//! ## Worked examples, one per user
//!
//! **From the command line**: `gcpose calibrate --keypoints DIR --layout body25b
//! --image-size 1088x1920 --out OUT` (README "Quick start"); every command is a thin layer
//! over a library function below.
//!
//! **Calibrating from keypoints in code** (a lab's own tooling): read or build
//! [`io::openpose::Detections`], then [`calibrate::pipeline::calibrate`] with the command
//! line's defaults ([`calibrate::pipeline::CalibrateOptions::for_layout`]); a failure is a
//! [`calibrate::pipeline::CalibrationFailure`] that `?` carries:
//!
//! ```no_run
//! use gcpose::prelude::*;
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let det = read_folder("data/pose2sim-demo/pose".as_ref(), Some(Layout::Body25b))?;
//! let opts = CalibrateOptions::for_layout(Layout::Body25b, vec![[1088.0, 1920.0]; det.num_cameras()]);
//! let cal = calibrate(&det, &opts)?;
//! gcpose::io::calibration::write("calibration.toml".as_ref(), &cal.rig)?;
//! # Ok(()) }
//! ```
//!
//! **Inside a structure-from-motion pipeline**: the numerical core on the pipeline's own data
//! (`&[Vector2]` slices, a rig and camera indices, a `(camera, point, pixel)` list). A robust
//! `F` from matches with outliers:
//!
//! ```
//! use gcpose::prelude::*;
//! use gcpose::synth::scene::ReferenceScene;
//! let scene = ReferenceScene::standard(1); // σ = 2 px, 10% outliers per view
//! let m = scene.pair(0, 1);
//! let (_f, report) = estimate_fundamental(&m.x1, &m.x2, &RansacOptions::default())?;
//! let good = m.bad.iter().filter(|b| !**b).count();
//! assert!(report.num_inliers >= good * 9 / 10 && report.num_inliers <= m.x1.len());
//! # Ok::<(), gcpose::Error>(())
//! ```
//!
//! then [`triangulation::robust::triangulate_robust`], bundle adjustment of the pipeline's
//! observations ([`solve::observations::BundleAdjustment`]) and the GB residuals on cameras and
//! raw pixels ([`gc::calibrated`]); `examples/sfm_pipeline.rs` runs all six steps on the demo.
//!
//! **Research on the multi-view residuals**: GB-2/3/4 on normalized cameras with analytic
//! Jacobians ([`gc::bilinear::Gb2`], [`gc::trilinear::Gb3`], [`gc::quadrilinear::Gb4`]),
//! `L_GC` ([`gc::corrector::gc_loss`]), as bundle-adjustment families ([`solve::GcOptions`]),
//! and, with the feature `argmin`, any [`solve::Problem`] through argmin's solvers
//! (`solve::argmin_adapter`).
//!
//! **From Python**: the bindings under `python/` (README "Python") wrap these same calls.
//!
//! ## Module map
//!
//! One concept per file, named after the math. The pipeline, top down:
//! - [`calibrate`]: the whole calibration from keypoints (`gcpose calibrate`) as stages, each a
//!   library function with its report ([`calibrate::pipeline::calibrate`]).
//! - [`check`]: how well a calibration explains a set of detections (`gcpose check`).
//! - [`solve`]: sparse bundle adjustment (Levenberg-Marquardt with the Schur complement) of
//!   reprojection, Sampson, GB-2/3/4, bone-length and smoothness residuals (`gcpose refine`).
//! - [`global`]: rotation averaging (chordal SDP with a dual certificate) and translation
//!   averaging (LUD).
//!
//! The geometry underneath:
//! - [`camera`]: pinhole intrinsics, OpenCV distortion, poses on SO(3), projection with
//!   Jacobians, the rig.
//! - [`geometry`]: fundamental matrix (7- and 8-point), essential matrix, focal from `F`,
//!   trifocal and quadrifocal tensors.
//! - [`gc`]: the Gröbner-basis corrector residuals GB-2, GB-3, GB-4 and `L_GC`.
//! - [`triangulation`]: DLT, confidence-weighted algebraic triangulation, refinement, robust.
//! - [`robust`]: generic RANSAC with MSAC scoring, the fundamental-matrix estimator, robust
//!   losses.
//!
//! Data in and out:
//! - [`io`]: Pose2Sim/Anipose calibration TOML, OpenPose JSON, TRC and 3D points.
//! - [`layout`]: keypoint layouts (COCO-17, Human3.6M-17, BODY_25, BODY_25B, COCO-19,
//!   HALPE-26): names, bones, left/right pairs.
//! - [`datasets`]: readers for Human3.6M (`.npz`) and CMU Panoptic 3D bodies.
//! - [`rigs`]: the Human3.6M rig, Panoptic calibrations, procedural rigs (ring, dome, random).
//! - [`motion`]: BVH motion capture, forward kinematics, resampling, the Butterworth filter.
//! - [`synth`]: seeded synthetic scenes and detector-like noise.
//! - [`figure`]: the rig and skeleton as SVG.
//!
//! Evaluation and the learned half:
//! - [`eval`]: MPJPE, PA-MPJPE, N-MPJPE and rig-against-rig errors after alignment.
//! - [`learned`]: the TTR and TER networks and the GC loss on libtorch (feature `learned`;
//!   without it the module holds only what needs no libtorch).
//! - [`numdiff`]: the central-difference checker every analytic Jacobian is tested against.
//! - [`error`]: the crate's [`Error`]; every message names the file, camera, frame or field.
//!
//! [`prelude`] gathers the names a caller uses most, and [`nalgebra`] is re-exported, so a
//! caller need not pin the same nalgebra version: `use gcpose::nalgebra::Vector2;`.
//!
//! ## Where the examples are
//!
//! The entry points carry runnable `# Examples` (`cargo test --doc`; with the feature `argmin`
//! for its adapter). Every module's use, in a tested program:
//! - reading, `F`, triangulation, bundle adjustment, calibration and GB residuals in one
//!   pipeline: `examples/sfm_pipeline.rs` (run by `tests/sfm_pipeline_example.rs`);
//! - [`calibrate`] and [`check`] on the Pose2Sim demo: `examples/readme_library.rs` (run by
//!   `tests/readme_library.rs`); on synthetic rigs against their truth:
//!   `tests/calibrate_synthetic.rs`;
//! - [`solve`]: `tests/solve_standard.rs` (the 4-camera problem), `tests/solve_gc.rs` (the GB
//!   families), `tests/solve_ceres_fixture.rs` (against Ceres), `examples/solve_scale.rs`;
//!   `solve::argmin_adapter`: its unit tests and `benches/argmin.rs`;
//! - [`global`], [`geometry`], [`triangulation`] and [`robust`] as the calibration's stages
//!   use them (`src/calibrate/`), with their unit tests beside them; [`numdiff`] in every
//!   Jacobian test (`tests/solve_gc.rs`);
//! - [`io`], [`layout`], [`motion`], [`datasets`], [`rigs`] and [`synth`]: `tests/reader_fuzz.rs`,
//!   `tests/datasets.rs`, `tests/synth_noise.rs` and the command-line tests (`tests/*_cli.rs`,
//!   one per command of README);
//! - [`eval`]: `tests/eval_cli.rs`, `examples/calibrate_demo.rs`; [`figure`] and [`learned`]:
//!   `examples/paper_repro/`, `examples/ter_figure.rs`, `tests/ter_weights.rs`.
#![warn(missing_docs)]

pub mod calibrate;
pub mod camera;
pub mod check;
pub mod datasets;
pub mod error;
pub mod eval;
pub mod figure;
pub mod gc;
pub mod geometry;
pub mod global;
pub mod io;
pub mod layout;
pub mod learned;
pub mod motion;
pub mod numdiff;
pub mod rigs;
pub mod robust;
pub mod solve;
/// Synthetic data: seeded scenes and detector-like noise for tests and benchmarks.
pub mod synth;
pub mod triangulation;

pub use error::{Error, Result};
/// The linear algebra crate of every public type (`Vector2`, `Matrix3x4`, ...), re-exported
/// so that callers use the same version.
pub use nalgebra;

/// The names a caller uses most: `use gcpose::prelude::*;`.
///
/// # Example
///
/// The three triangulators of the prelude agree on exact projections:
///
/// ```
/// use gcpose::prelude::*;
///
/// let lens = gcpose::rigs::Lens { image_size: [1000.0, 1000.0], focal_px: 1150.0 };
/// let rig: Rig = gcpose::rigs::ring(3, 5.0, 1.5, &Vector3::new(0.0, 0.0, 1.0), &lens)?;
/// let cams: Vec<&Camera> = rig.cameras.iter().collect();
/// let x = Vector3::new(0.1, -0.2, 1.1);
/// let px: Vec<Vector2<f64>> = cams.iter().map(|c| c.project(&x)).collect();
/// let p: Vec<Matrix3x4<f64>> = rig.projection_matrices();
/// assert!((triangulate_dlt(&p, &px, None)? - x).norm() < 1e-9);
/// assert!((triangulate_weighted(&cams, &px, &[1.0; 3], 0.3)? - x).norm() < 1e-9);
/// assert!((triangulate_robust(&cams, &px, &RobustOptions::default())?.point - x).norm() < 1e-9);
/// let k: Matrix3<f64> = cams[0].intrinsics.matrix();
/// assert_eq!(Intrinsics::from_matrix(&k), Some(cams[0].intrinsics));
/// assert_eq!(Layout::from_name("coco17")?.keypoint_names().len(), 17);
/// # Ok::<(), Error>(())
/// ```
pub mod prelude {
    pub use crate::calibrate::pipeline::{
        CalibrateOptions, Calibration, CalibrationFailure, calibrate,
    };
    pub use crate::camera::{Camera, Distortion, Intrinsics, Pose, Rig};
    pub use crate::check::{CheckOptions, CheckReport, check};
    pub use crate::io::openpose::{Detections, read_folder};
    pub use crate::layout::Layout;
    pub use crate::robust::fundamental::estimate_fundamental;
    pub use crate::robust::ransac::RansacOptions;
    pub use crate::solve::{RefineOptions, Refinement, refine};
    pub use crate::triangulation::algebraic::triangulate_weighted;
    pub use crate::triangulation::dlt::triangulate_dlt;
    pub use crate::triangulation::robust::{RobustOptions, triangulate_robust};
    // `Error` but not `Result`: a glob import must not shadow `std::result::Result`.
    pub use crate::Error;
    pub use nalgebra::{Matrix3, Matrix3x4, Vector2, Vector3};
}
