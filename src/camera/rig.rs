//! A rig: an ordered set of named cameras.
//!
//! # Example
//!
//! ```
//! use gcpose::camera::{Rig, rig::MIN_BASELINE_FRACTION};
//! use gcpose::nalgebra::Vector3;
//! use gcpose::rigs::{Lens, ring};
//!
//! let lens = Lens { image_size: [1000.0, 1000.0], focal_px: 1150.0 };
//! let rig = ring(4, 5.0, 1.5, &Vector3::new(0.0, 0.0, 1.0), &lens).expect("a ring of 4");
//! assert_eq!(rig.len(), 4);
//! assert!(!rig.is_empty() && Rig::default().is_empty());
//! let names = rig.names();
//! assert_eq!(rig.get(names[2]).map(|c| &c.name), Some(&rig.cameras[2].name));
//! assert_eq!(rig.cameras_at(&[1])?[0].name, names[1]);
//! assert_eq!(rig.projection_matrices()[0], rig.cameras[0].projection_matrix());
//! assert!(rig.check_baselines().is_ok());
//! // The same camera twice has no baseline.
//! let same = Rig::new(vec![rig.cameras[0].clone(), rig.cameras[0].clone()]);
//! assert!(same.check_baselines().is_err() && MIN_BASELINE_FRACTION > 0.0);
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::Camera;
use crate::{Error, Result};
use nalgebra::Matrix3x4;

/// An ordered set of named cameras. The order is the order of the calibration file's sections
/// and of the keypoint folders.
///
/// Example: [the module's](crate::camera::rig#example).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Rig {
    /// The cameras, in order.
    pub cameras: Vec<Camera>,
}

impl Rig {
    /// A rig from cameras in order.
    ///
    /// Example: [the module's](crate::camera::rig#example).
    pub fn new(cameras: Vec<Camera>) -> Self {
        Self { cameras }
    }

    /// Number of cameras.
    ///
    /// Example: [the module's](crate::camera::rig#example).
    pub fn len(&self) -> usize {
        self.cameras.len()
    }

    /// Whether the rig has no camera.
    ///
    /// Example: [the module's](crate::camera::rig#example).
    pub fn is_empty(&self) -> bool {
        self.cameras.is_empty()
    }

    /// The camera named `name`.
    ///
    /// Example: [the module's](crate::camera::rig#example).
    pub fn get(&self, name: &str) -> Option<&Camera> {
        self.cameras.iter().find(|c| c.name == name)
    }

    /// The cameras at `indices`, in that order, for the functions that take `&[&Camera]` (the
    /// triangulators): a pipeline keeps a rig and camera indices per observation. Errors when
    /// an index is outside the rig, naming it.
    ///
    /// ```
    /// use gcpose::camera::Rig;
    /// use gcpose::nalgebra::Vector3;
    /// use gcpose::rigs::{Lens, ring};
    /// let lens = Lens { image_size: [1000.0, 1000.0], focal_px: 1150.0 };
    /// let rig = ring(4, 5.0, 1.5, &Vector3::new(0.0, 0.0, 1.0), &lens).unwrap();
    /// assert_eq!(rig.cameras_at(&[3, 1]).unwrap()[0].name, rig.cameras[3].name);
    /// assert!(rig.cameras_at(&[0, 4]).is_err());
    /// ```
    pub fn cameras_at(&self, indices: &[usize]) -> Result<Vec<&Camera>> {
        indices
            .iter()
            .map(|&i| {
                self.cameras.get(i).ok_or_else(|| {
                    Error::Invalid(format!(
                        "camera index {i}, but the rig has {} cameras",
                        self.len()
                    ))
                })
            })
            .collect()
    }

    /// The camera names, in order.
    ///
    /// Example: [the module's](crate::camera::rig#example).
    pub fn names(&self) -> Vec<&str> {
        self.cameras.iter().map(|c| c.name.as_str()).collect()
    }

    /// The pinhole projection matrices `K [R | t]`, in order.
    ///
    /// Example: [the module's](crate::camera::rig#example).
    pub fn projection_matrices(&self) -> Vec<Matrix3x4<f64>> {
        self.cameras.iter().map(Camera::projection_matrix).collect()
    }

    /// Checks that the rig can triangulate at all: its camera centres are finite and at least
    /// two of them are apart (by more than [`MIN_BASELINE_FRACTION`] of the centres' distance
    /// from the origin, and 1 µm). Cameras that share one centre see every joint along the
    /// same ray, so no joint has a depth: `Err(Degenerate)` says so, naming the cameras.
    ///
    /// Example: [the module's](crate::camera::rig#example).
    pub fn check_baselines(&self) -> Result<()> {
        let centres: Vec<_> = self.cameras.iter().map(Camera::center).collect();
        for (c, x) in self.cameras.iter().zip(&centres) {
            if !x.iter().all(|v| v.is_finite()) {
                return Err(Error::Degenerate(format!(
                    "camera `{}`: its centre is not finite (a rotation or translation is not)",
                    c.name
                )));
            }
        }
        let apart = |a: usize, b: usize| {
            let d = (centres[a] - centres[b]).norm();
            d > 1e-6 && d > MIN_BASELINE_FRACTION * centres[a].norm().max(centres[b].norm())
        };
        let any_baseline = (0..centres.len()).any(|a| (a + 1..centres.len()).any(|b| apart(a, b)));
        if centres.len() >= 2 && !any_baseline {
            return Err(Error::Degenerate(format!(
                "the rig is degenerate: every camera ({}) has the same centre, so no joint can be triangulated",
                self.names().join(", ")
            )));
        }
        Ok(())
    }
}

/// Two camera centres closer than this fraction of their distance from the origin coincide
/// ([`Rig::check_baselines`]): a baseline of 1e-9 of the rig's size triangulates nothing.
///
/// Example: [the module's](crate::camera::rig#example).
pub const MIN_BASELINE_FRACTION: f64 = 1e-9;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Intrinsics, Pose};
    use nalgebra::{Matrix3, Vector3};

    fn camera(name: &str, t: Vector3<f64>) -> Camera {
        Camera::new(
            name,
            Intrinsics::new(1000.0, 500.0, 500.0),
            Pose::new(Matrix3::identity(), t),
            [1000.0, 1000.0],
        )
    }

    #[test]
    fn a_rig_whose_centres_coincide_is_degenerate() {
        let t = Vector3::new(0.3, -0.2, 4.0);
        let same = Rig::new(vec![
            camera("a", t),
            camera("b", t),
            camera("c", t + Vector3::repeat(1e-15)),
        ]);
        let e = same.check_baselines().unwrap_err().to_string();
        assert!(e.contains("degenerate") && e.contains("a, b, c"), "{e}");
        let one_apart = Rig::new(vec![
            camera("a", t),
            camera("b", t),
            camera("c", t + Vector3::x()),
        ]);
        assert!(one_apart.check_baselines().is_ok());
        let mut bad = one_apart.clone();
        bad.cameras[1].pose.t.y = f64::NAN;
        assert!(
            bad.check_baselines()
                .unwrap_err()
                .to_string()
                .contains("`b`")
        );
    }
}
