//! A rig: an ordered set of named cameras.

use super::Camera;
use nalgebra::Matrix3x4;

/// An ordered set of named cameras. The order is the order of the calibration file's sections
/// and of the keypoint folders.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Rig {
    /// The cameras, in order.
    pub cameras: Vec<Camera>,
}

impl Rig {
    /// A rig from cameras in order.
    pub fn new(cameras: Vec<Camera>) -> Self {
        Self { cameras }
    }

    /// Number of cameras.
    pub fn len(&self) -> usize {
        self.cameras.len()
    }

    /// Whether the rig has no camera.
    pub fn is_empty(&self) -> bool {
        self.cameras.is_empty()
    }

    /// The camera named `name`.
    pub fn get(&self, name: &str) -> Option<&Camera> {
        self.cameras.iter().find(|c| c.name == name)
    }

    /// The camera names, in order.
    pub fn names(&self) -> Vec<&str> {
        self.cameras.iter().map(|c| c.name.as_str()).collect()
    }

    /// The pinhole projection matrices `K [R | t]`, in order.
    pub fn projection_matrices(&self) -> Vec<Matrix3x4<f64>> {
        self.cameras.iter().map(Camera::projection_matrix).collect()
    }
}
