//! Rig specifications as the command line writes them (`gcpose synth --rig`): a bundled,
//! file-based or procedural rig named in one short string.
//!
//! | spec | rig |
//! |---|---|
//! | `h36m`, `h36m:S9` | the Human3.6M rig of a subject ([`super::h36m_rig`], default S1) |
//! | `toml:PATH` | a Pose2Sim/Anipose calibration file ([`crate::io::calibration::read`]) |
//! | `panoptic:PATH` | the HD cameras of a CMU Panoptic calibration file ([`super::read_panoptic_rig`]) |
//! | `ring:N` | [`super::ring`]: `N` cameras on a circle of radius [`RING_RADIUS_M`] at height [`RING_HEIGHT_M`], looking at the default target, default [`super::Lens`] |
//! | `dome:N` | [`super::dome`] with `N` cameras and otherwise default [`super::DomeOptions`] and [`super::Lens`] |
//! | `webcam` | [`super::webcam_rig`]: four 1280 × 720 webcams, f 600 to 900 px, 2.5 to 4 m away, k1 −0.35, −0.2, +0.15, 0 (issue 15) |
//!
//! # Example
//!
//! ```
//! use gcpose::rigs::spec::{FORMS, RING_HEIGHT_M, RING_RADIUS_M, RigSpec, axes_convergence, mean_camera_up};
//! use gcpose::nalgebra::Vector3;
//!
//! let spec: RigSpec = "ring:4".parse()?;
//! assert_eq!(spec, RigSpec::Ring(4));
//! assert!(spec.source().contains("4 cameras"));
//! let rig = spec.rig()?;
//! let c = rig.cameras[0].center();
//! assert!((c.xy().norm() - RING_RADIUS_M).abs() < 1e-9 && (c.z - RING_HEIGHT_M).abs() < 1e-9);
//! assert!("ring:1".parse::<RigSpec>().unwrap_err().to_string().contains(FORMS));
//! // The ring's axes meet at its target, and its cameras are upright.
//! let x = axes_convergence(&rig.cameras).expect("the axes are not parallel");
//! assert!((x - Vector3::new(0.0, 0.0, 1.0)).norm() < 1e-9);
//! assert!(mean_camera_up(&rig.cameras).expect("cameras").z > 0.9);
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::{DomeOptions, Lens, dome, h36m_rig, read_panoptic_rig, ring};
use crate::camera::{Camera, Rig};
use crate::{Error, Result};
use nalgebra::{Matrix3, Vector3};
use std::path::PathBuf;
use std::str::FromStr;

/// Radius of the `ring:N` rig, m.
///
/// Example: [the module's](crate::rigs::spec#example).
pub const RING_RADIUS_M: f64 = 3.0;
/// Camera height of the `ring:N` rig, m (above the pelvis-height target, looking slightly
/// down, as wall-mounted cameras do).
///
/// Example: [the module's](crate::rigs::spec#example).
pub const RING_HEIGHT_M: f64 = 1.5;

/// A parsed rig specification.
///
/// Example: [the module's](crate::rigs::spec#example).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum RigSpec {
    /// The Human3.6M rig of a subject (`S1` ... `S11`).
    H36m(String),
    /// A Pose2Sim/Anipose TOML calibration file.
    Toml(PathBuf),
    /// A CMU Panoptic calibration file (HD cameras).
    Panoptic(PathBuf),
    /// A ring of `n` cameras.
    Ring(usize),
    /// A dome of `n` cameras.
    Dome(usize),
    /// The four distorted webcams of [`super::webcam`].
    Webcam,
}

/// The accepted forms, for error messages.
///
/// Example: [the module's](crate::rigs::spec#example).
pub const FORMS: &str = "h36m, h36m:SUBJECT, toml:PATH, panoptic:PATH, ring:N, dome:N, webcam";

impl FromStr for RigSpec {
    type Err = Error;

    /// Parses the forms of the module documentation.
    fn from_str(s: &str) -> Result<Self> {
        let (kind, arg) = match s.split_once(':') {
            Some((k, a)) => (k, Some(a)),
            None => (s, None),
        };
        let bad = |why: &str| Error::Invalid(format!("rig `{s}`: {why} (expected {FORMS})"));
        let count = |a: Option<&str>| -> Result<usize> {
            let a = a.ok_or_else(|| bad("needs a camera count"))?;
            match a.parse::<usize>() {
                Ok(n) if n >= 2 => Ok(n),
                _ => Err(bad("the camera count must be an integer >= 2")),
            }
        };
        let path = |a: Option<&str>| -> Result<PathBuf> {
            match a {
                Some(p) if !p.is_empty() => Ok(PathBuf::from(p)),
                _ => Err(bad("needs a file path")),
            }
        };
        match kind {
            "h36m" => Ok(RigSpec::H36m(
                arg.unwrap_or(super::H36M_DEFAULT_SUBJECT).to_string(),
            )),
            "toml" => Ok(RigSpec::Toml(path(arg)?)),
            "panoptic" => Ok(RigSpec::Panoptic(path(arg)?)),
            "ring" => Ok(RigSpec::Ring(count(arg)?)),
            "dome" => Ok(RigSpec::Dome(count(arg)?)),
            "webcam" if arg.is_none() => Ok(RigSpec::Webcam),
            _ => Err(bad("unknown rig kind")),
        }
    }
}

impl RigSpec {
    /// Builds (or reads) the rig. Errors name the file or the subject.
    ///
    /// Example: [the module's](crate::rigs::spec#example).
    pub fn rig(&self) -> Result<Rig> {
        match self {
            RigSpec::H36m(subject) => h36m_rig(subject),
            RigSpec::Toml(p) => crate::io::calibration::read(p),
            RigSpec::Panoptic(p) => read_panoptic_rig(p, None),
            RigSpec::Ring(n) => ring(
                *n,
                RING_RADIUS_M,
                RING_HEIGHT_M,
                &super::procedural::default_target(),
                &Lens::default(),
            ),
            RigSpec::Dome(n) => dome(
                &DomeOptions {
                    n: *n,
                    ..DomeOptions::default()
                },
                &Lens::default(),
            ),
            RigSpec::Webcam => super::webcam_rig(),
        }
    }

    /// Where the rig comes from, in words (for manifests).
    ///
    /// Example: [the module's](crate::rigs::spec#example).
    pub fn source(&self) -> String {
        match self {
            RigSpec::H36m(s) => format!("Human3.6M subject {s}, {}", super::h36m::BUNDLED_PATH),
            RigSpec::Toml(p) => p.display().to_string(),
            RigSpec::Panoptic(p) => p.display().to_string(),
            RigSpec::Ring(n) => format!(
                "procedural ring of {n} cameras, radius {RING_RADIUS_M} m, height {RING_HEIGHT_M} m"
            ),
            RigSpec::Dome(n) => format!("procedural dome of {n} cameras (default DomeOptions)"),
            RigSpec::Webcam => {
                "four distorted 1280x720 webcams (gcpose::rigs::webcam, issue 15)".to_string()
            }
        }
    }
}

/// The point nearest to every camera's optical axis in the least-squares sense:
/// `argmin_X Σ_c ||(I - a_c a_cᵀ)(X - C_c)||²` with `C_c` the centre and `a_c` the unit optical
/// axis (`Rᵀ e_z`) of camera `c`, i.e. `X = (Σ P_c)⁻¹ Σ P_c C_c`, `P_c = I - a_c a_cᵀ`. Where the
/// cameras of a capture rig converge, the subject is seen by all of them. `None` when the axes
/// are all parallel (or there is no camera).
///
/// Example: [the module's](crate::rigs::spec#example).
pub fn axes_convergence(cameras: &[Camera]) -> Option<Vector3<f64>> {
    let mut a = Matrix3::zeros();
    let mut b = Vector3::zeros();
    for cam in cameras {
        let axis = cam.pose.r.transpose() * Vector3::z();
        let p = Matrix3::identity() - axis * axis.transpose();
        let c = cam.pose.center();
        a += p;
        b += p * c;
    }
    let x = a.try_inverse()? * b;
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// The mean of the cameras' up directions in the world, normalized: camera `c`'s image `y` axis
/// points down, so its up is `-Rᵀ e_y`. Capture rigs are mounted roughly upright, so this is
/// the world's vertical to within a few degrees of tilt. `None` without cameras or when the
/// directions cancel.
///
/// Example: [the module's](crate::rigs::spec#example).
pub fn mean_camera_up(cameras: &[Camera]) -> Option<Vector3<f64>> {
    let sum: Vector3<f64> = cameras
        .iter()
        .map(|c| -(c.pose.r.transpose() * Vector3::y()))
        .sum();
    sum.try_normalize(1e-9)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_every_form_and_names_bad_ones() {
        assert_eq!(
            "h36m".parse::<RigSpec>().unwrap(),
            RigSpec::H36m("S1".into())
        );
        assert_eq!(
            "h36m:S9".parse::<RigSpec>().unwrap(),
            RigSpec::H36m("S9".into())
        );
        assert_eq!("ring:6".parse::<RigSpec>().unwrap(), RigSpec::Ring(6));
        assert_eq!("dome:31".parse::<RigSpec>().unwrap(), RigSpec::Dome(31));
        assert_eq!("webcam".parse::<RigSpec>().unwrap(), RigSpec::Webcam);
        assert_eq!(
            "toml:a/b.toml".parse::<RigSpec>().unwrap(),
            RigSpec::Toml("a/b.toml".into())
        );
        for bad in [
            "sphere:4", "ring", "ring:x", "ring:1", "toml:", "panoptic", "webcam:2",
        ] {
            let e = bad.parse::<RigSpec>().unwrap_err().to_string();
            assert!(e.contains(bad) && e.contains("ring:N"), "{e}");
        }
    }

    #[test]
    fn procedural_rigs_converge_on_their_target() {
        for spec in [RigSpec::Ring(5), RigSpec::Dome(12)] {
            let rig = spec.rig().unwrap();
            let x = axes_convergence(&rig.cameras).unwrap();
            assert!(
                (x - super::super::procedural::default_target()).norm() < 1e-9,
                "{x}"
            );
        }
    }

    #[test]
    fn cameras_of_z_up_rigs_point_up() {
        for spec in [
            RigSpec::Ring(4),
            RigSpec::Dome(31),
            RigSpec::H36m("S9".into()),
        ] {
            let up = mean_camera_up(&spec.rig().unwrap().cameras).unwrap();
            let angle = up.z.clamp(-1.0, 1.0).acos().to_degrees();
            assert!(angle < 10.0, "{spec:?}: {angle} deg");
        }
        // Upside-down cameras say so.
        let mut rig = RigSpec::Ring(4).rig().unwrap();
        for c in &mut rig.cameras {
            c.pose.r = nalgebra::Matrix3::from_diagonal(&Vector3::new(-1.0, -1.0, 1.0)) * c.pose.r;
        }
        assert!(mean_camera_up(&rig.cameras).unwrap().z < -0.9);
    }

    #[test]
    fn unknown_h36m_subject_is_named() {
        let e = RigSpec::H36m("S42".into()).rig().unwrap_err().to_string();
        assert!(e.contains("S42"), "{e}");
    }
}
