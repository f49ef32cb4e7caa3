//! The webcam rig of issue 15: four USB webcams at 1280 × 720 around a room, of different
//! focal lengths and strong radial distortion, as people without a motion-capture system own.
//!
//! | camera | azimuth | distance to the target | height | f (px) | k1 |
//! |---|---|---|---|---|---|
//! | 0 | 0° | 2.5 m | 1.9 m | 600 | −0.35 |
//! | 1 | 95° | 3.0 m | 2.1 m | 700 | −0.20 |
//! | 2 | 190° | 3.5 m | 1.7 m | 800 | +0.15 |
//! | 3 | 275° | 4.0 m | 2.0 m | 900 | 0 |
//!
//! Distances are horizontal, from the target (pelvis height, [`super::procedural::default_target`]);
//! every camera looks at it with no roll, the principal point at the image centre, OpenCV's
//! radial model with `k2 = 0`. The wider lenses carry the stronger barrel distortion, as cheap
//! wide-angle webcams do. A lens with `k1 < 0` and no higher term folds back beyond the
//! normalized radius `1 / sqrt(−3 k1)` (0.98 at −0.35): `gcpose synth` treats a point past the
//! fold as outside the image.
//!
//! # Example
//!
//! ```
//! use gcpose::rigs::webcam::{WEBCAMS, WEBCAM_IMAGE_SIZE, webcam_rig};
//!
//! let rig = webcam_rig()?;
//! assert_eq!(rig.len(), WEBCAMS.len());
//! for (cam, [_, _, height, f, k1]) in rig.cameras.iter().zip(WEBCAMS) {
//!     assert_eq!((cam.image_size, cam.intrinsics.fx, cam.distortion.k1), (WEBCAM_IMAGE_SIZE, f, k1));
//!     assert!((cam.center().z - height).abs() < 1e-9);
//! }
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::procedural::default_target;
use crate::camera::{Camera, Distortion, Intrinsics, Pose, Rig};
use crate::{Error, Result};
use nalgebra::Vector3;

/// Image size of every webcam, px.
///
/// Example: [the module's](crate::rigs::webcam#example).
pub const WEBCAM_IMAGE_SIZE: [f64; 2] = [1280.0, 720.0];

/// `[azimuth (deg), distance (m), height (m), f (px), k1]` of each webcam.
///
/// Example: [the module's](crate::rigs::webcam#example).
pub const WEBCAMS: [[f64; 5]; 4] = [
    [0.0, 2.5, 1.9, 600.0, -0.35],
    [95.0, 3.0, 2.1, 700.0, -0.20],
    [190.0, 3.5, 1.7, 800.0, 0.15],
    [275.0, 4.0, 2.0, 900.0, 0.0],
];

/// The webcam rig (see the module documentation). Cameras are named `cam_00` ... `cam_03`.
///
/// Example: [the module's](crate::rigs::webcam#example).
pub fn webcam_rig() -> Result<Rig> {
    let target = default_target();
    WEBCAMS
        .iter()
        .enumerate()
        .map(|(i, &[az, d, h, f, k1])| {
            let a = az.to_radians();
            let eye = Vector3::new(d * a.cos(), d * a.sin(), h);
            let pose = Pose::look_at(&eye, &target, &Vector3::z())
                .ok_or_else(|| Error::Invalid(format!("webcam {i}: cannot look at the target")))?;
            let [w, hh] = WEBCAM_IMAGE_SIZE;
            let mut c = Camera::new(
                format!("cam_{i:02}"),
                Intrinsics::new(f, w / 2.0, hh / 2.0),
                pose,
                WEBCAM_IMAGE_SIZE,
            );
            c.distortion = Distortion {
                k1,
                ..Distortion::none()
            };
            Ok(c)
        })
        .collect::<Result<Vec<_>>>()
        .map(Rig::new)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_webcam_sees_the_target_at_its_distance_with_its_lens() {
        let rig = webcam_rig().unwrap();
        assert_eq!(rig.len(), 4);
        let t = default_target();
        for (c, w) in rig.cameras.iter().zip(&WEBCAMS) {
            let horizontal = (c.center() - t).xy().norm();
            assert!((horizontal - w[1]).abs() < 1e-9, "{horizontal}");
            let p = c.project(&t);
            assert!(
                (p.x - 640.0).abs() < 1e-6 && (p.y - 360.0).abs() < 1e-6,
                "{p}"
            );
            assert_eq!(c.intrinsics.fx, w[3]);
            assert_eq!(c.distortion.k1, w[4]);
        }
    }
}
