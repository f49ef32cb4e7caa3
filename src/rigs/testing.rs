//! Fixtures shared by the unit tests of several modules.

use crate::camera::{Camera, Distortion};
use nalgebra::Vector3;

/// The test ring: `n` cameras 5 m around the z axis, 1.5 m high, looking at `(0, 0, 1)`,
/// f = 1150 px, 1000 x 1000 images ([`super::ring`]), each with the radial distortion
/// `k1`, `k2` (strong for these tests: `k1 = -0.25, k2 = 0.1` moves a pixel at the image
/// corner by about 57 px).
pub fn distorted_ring(n: usize, k1: f64, k2: f64) -> Vec<Camera> {
    let lens = super::Lens {
        image_size: [1000.0, 1000.0],
        focal_px: 1150.0,
    };
    let mut cams = super::ring(n, 5.0, 1.5, &Vector3::new(0.0, 0.0, 1.0), &lens)
        .expect("valid ring")
        .cameras;
    for c in &mut cams {
        c.distortion = Distortion {
            k1,
            k2,
            ..Distortion::none()
        };
    }
    cams
}
