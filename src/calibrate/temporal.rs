//! The temporal filter at the end of the motion pass (`calibrate --temporal`): the 3D joints,
//! once refined on the settled rig, are filtered along time, either by Pose2Sim's zero-phase
//! Butterworth low-pass ([`crate::motion::butterworth`]) or by the learned Temporal Equivariant
//! Rectifier (TER, paper section 3.5; cargo feature `learned`).
//!
//! # Example
//!
//! ```
//! use gcpose::calibrate::temporal::{Temporal, TemporalReport, validate, validate_keypoints};
//! use gcpose::nalgebra::Vector3;
//!
//! // One joint with 1 cm of jitter on a slow sway, 60 frames at 30 Hz.
//! let points: Vec<Vec<Option<Vector3<f64>>>> = (0..60)
//!     .map(|f| {
//!         let t = f as f64 / 30.0;
//!         let jitter = if f % 2 == 0 { 0.01 } else { -0.01 };
//!         vec![Some(Vector3::new((0.5 * t).sin() + jitter, 0.0, 1.0))]
//!     })
//!     .collect();
//! let filter = Temporal::Butterworth { cutoff_hz: 6.0, frame_rate_hz: 30.0 };
//! validate(&filter)?;
//! validate_keypoints(&filter, 1)?;
//! let (smooth, report): (_, TemporalReport) = filter.apply(&points)?;
//! assert_eq!(report.method, "butterworth");
//! // The 15 Hz jitter is removed: each joint moves by about its 1 cm.
//! assert!((report.mean_shift_m - 0.01).abs() < 0.003, "{}", report.mean_shift_m);
//! let truth = (0.5 * 30.0f64 / 30.0).sin();
//! assert!((smooth[30][0].unwrap().x - truth).abs() < 0.002);
//! assert!(validate(&Temporal::Butterworth { cutoff_hz: 20.0, frame_rate_hz: 30.0 }).is_err());
//! assert!(validate(&Temporal::Ter { weights: "no/such/ter.safetensors".into() }).is_err());
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::structure::Points;
use crate::{Error, Result};
use serde::Serialize;
use std::path::PathBuf;

/// Which temporal filter runs on the motion pass's joints.
///
/// Example: [the module's](crate::calibrate::temporal#example).
#[derive(Clone, Debug, PartialEq)]
pub enum Temporal {
    /// The zero-phase fourth-order Butterworth low-pass of Pose2Sim at `cutoff_hz`, at the
    /// cameras' frame rate `frame_rate_hz`.
    Butterworth {
        /// Cut-off, Hz (Pose2Sim: 6).
        cutoff_hz: f64,
        /// Frame rate, Hz.
        frame_rate_hz: f64,
    },
    /// The TER with the weights in `weights` (safetensors, with its manifest `weights.json`
    /// beside it). Needs the cargo feature `learned`; without it the filter is an error.
    Ter {
        /// The weights file.
        weights: PathBuf,
    },
}

/// What the temporal filter did.
///
/// Example: [the module's](crate::calibrate::temporal#example).
#[derive(Clone, Debug, Serialize)]
pub struct TemporalReport {
    /// `butterworth` or `ter`.
    pub method: String,
    /// The TER's weights file.
    pub weights: Option<String>,
    /// Mean distance the filter moved a joint, m.
    pub mean_shift_m: f64,
    /// Wall time, seconds.
    pub time_s: f64,
}

impl Temporal {
    /// Filters `points` (metres, the world frame of the calibration).
    ///
    /// Example: [the module's](crate::calibrate::temporal#example).
    pub fn apply(&self, points: &Points) -> Result<(Points, TemporalReport)> {
        let start = std::time::Instant::now();
        let (out, method, weights) = match self {
            Temporal::Butterworth {
                cutoff_hz,
                frame_rate_hz,
            } => {
                let f =
                    crate::motion::butterworth::Butterworth::low_pass(*cutoff_hz, *frame_rate_hz)?;
                (
                    crate::motion::butterworth::smooth_trajectories(&f, points)?,
                    "butterworth",
                    None,
                )
            }
            Temporal::Ter { weights } => (
                ter(weights, points)?,
                "ter",
                Some(weights.display().to_string()),
            ),
        };
        let (mut sum, mut n) = (0.0, 0usize);
        for (a, b) in points.iter().flatten().zip(out.iter().flatten()) {
            if let (Some(a), Some(b)) = (a, b) {
                sum += (a - b).norm();
                n += 1;
            }
        }
        Ok((
            out,
            TemporalReport {
                method: method.into(),
                weights,
                mean_shift_m: sum / n.max(1) as f64,
                time_s: start.elapsed().as_secs_f64(),
            },
        ))
    }
}

#[cfg(feature = "learned")]
fn ter(weights: &std::path::Path, points: &Points) -> Result<Points> {
    let (_vs, model) = crate::learned::ter_train::load_with_manifest(weights)?;
    crate::learned::ter_train::rectify(&model, points)
}

#[cfg(not(feature = "learned"))]
fn ter(_: &std::path::Path, _: &Points) -> Result<Points> {
    Err(Error::Invalid(
        "the TER (--temporal ter) needs the cargo feature `learned`: build with --features learned"
            .into(),
    ))
}

/// Errors unless the filter fits detections of `num_keypoints` keypoints: the TER reads the
/// joint count it was trained for (its manifest's `config.num_joints`).
///
/// Example: [the module's](crate::calibrate::temporal#example).
pub fn validate_keypoints(t: &Temporal, num_keypoints: usize) -> Result<()> {
    #[cfg(feature = "learned")]
    if let Temporal::Ter { weights } = t {
        let (_vs, model) = crate::learned::ter_train::load_with_manifest(weights)?;
        let j = model.config().num_joints;
        if j != num_keypoints {
            return Err(Error::Invalid(format!(
                "--ter-weights {}: the TER was trained for {j} joints, the detections have {num_keypoints} keypoints",
                weights.display()
            )));
        }
    }
    let _ = (t, num_keypoints);
    Ok(())
}

/// Errors unless the filter can run: the Butterworth's cut-off below half the frame rate; for
/// the TER, the feature `learned` and weights (with their manifest) that load.
///
/// Example: [the module's](crate::calibrate::temporal#example).
pub fn validate(t: &Temporal) -> Result<()> {
    match t {
        Temporal::Butterworth {
            cutoff_hz,
            frame_rate_hz,
        } => crate::motion::butterworth::Butterworth::low_pass(*cutoff_hz, *frame_rate_hz)
            .map(|_| ()),
        Temporal::Ter { weights } => {
            if !weights.is_file() {
                return Err(Error::Invalid(format!(
                    "--ter-weights {}: no such file",
                    weights.display()
                )));
            }
            // Loading is cheap: a bad weights file or manifest stops the run before it starts.
            #[cfg(feature = "learned")]
            crate::learned::ter_train::load_with_manifest(weights)?;
            #[cfg(not(feature = "learned"))]
            ter(weights, &Vec::new())?;
            Ok(())
        }
    }
}
