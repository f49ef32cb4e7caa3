//! Confidence-weighted algebraic triangulation (Iskakov et al., "Learnable Triangulation of
//! Human Pose", ICCV 2019, sec. 3.1), the triangulation the paper applies after TTR.
//!
//! Iskakov et al. multiply each view's two DLT rows by the detector's confidence `w_c` and take
//! the smallest right singular vector of `(w ∘ A)`. Here the rows are also scaled to unit norm
//! first (see [`super::dlt`]), which removes the dependence on the scale of each camera matrix;
//! pixels go through each camera's undistortion before entering `P`.

use super::dlt;
use crate::camera::Camera;
use crate::{Error, Result};
use nalgebra::{Matrix3x4, Vector2, Vector3};

/// Triangulates one joint from its detections in several cameras: `pixels[i]` (raw, distorted)
/// with confidence `confidences[i]` in `cameras[i]`. Views with confidence `<= min_confidence`
/// or whose pixel cannot be undistorted are left out.
///
/// Errors: [`Error::Invalid`] when the three slices differ in length;
/// [`Error::Degenerate`] when fewer than two views remain (naming how many were below the
/// confidence and how many could not be undistorted) or the rays do not determine a point
/// ([`dlt::triangulate_dlt`]).
///
/// # Examples
///
/// ```
/// use gcpose::camera::Camera;
/// use gcpose::nalgebra::{Vector2, Vector3};
/// use gcpose::rigs::{Lens, ring};
/// use gcpose::triangulation::algebraic::triangulate_weighted;
/// let lens = Lens { image_size: [1000.0, 1000.0], focal_px: 1150.0 };
/// let rig = ring(3, 5.0, 1.5, &Vector3::new(0.0, 0.0, 1.0), &lens)?;
/// let cams: Vec<&Camera> = rig.cameras.iter().collect();
/// let x = Vector3::new(0.1, -0.2, 1.1);
/// let mut px: Vec<Vector2<f64>> = cams.iter().map(|c| c.project(&x)).collect();
/// px[2] += Vector2::new(200.0, 0.0); // a wrong detection, with a low confidence
/// let y = triangulate_weighted(&cams, &px, &[0.9, 0.8, 0.1], 0.3)?;
/// assert!((y - x).norm() < 1e-9); // the view below the threshold is left out
/// // Two views below the threshold leave one: not enough, and the error says why.
/// assert!(triangulate_weighted(&cams, &px, &[0.9, 0.1, 0.1], 0.3).is_err());
/// # Ok::<(), gcpose::Error>(())
/// ```
pub fn triangulate_weighted(
    cameras: &[&Camera],
    pixels: &[Vector2<f64>],
    confidences: &[f64],
    min_confidence: f64,
) -> Result<Vector3<f64>> {
    if cameras.len() != pixels.len() || cameras.len() != confidences.len() {
        return Err(Error::Invalid(format!(
            "triangulation: {} cameras, {} pixels, {} confidences: one of each per view",
            cameras.len(),
            pixels.len(),
            confidences.len()
        )));
    }
    let mut ps: Vec<Matrix3x4<f64>> = Vec::with_capacity(cameras.len());
    let mut xs = Vec::with_capacity(cameras.len());
    let mut ws = Vec::with_capacity(cameras.len());
    let (mut unconfident, mut not_undistorted) = (0, 0);
    for ((cam, px), &c) in cameras.iter().zip(pixels).zip(confidences) {
        if c.is_nan() || c <= min_confidence {
            unconfident += 1;
            continue;
        }
        let Some(u) = cam.undistort_pixel(px) else {
            not_undistorted += 1;
            continue;
        };
        ps.push(cam.projection_matrix());
        xs.push(u);
        ws.push(c);
    }
    if ps.len() < 2 {
        return Err(Error::Degenerate(format!(
            "triangulation: {} usable view(s) of {} ({unconfident} at or below confidence {min_confidence}, {not_undistorted} not undistortable), need two",
            ps.len(),
            cameras.len()
        )));
    }
    dlt::triangulate_dlt(&ps, &xs, Some(&ws))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Distortion, Intrinsics, Pose};

    fn cameras() -> Vec<Camera> {
        (0..4)
            .map(|i| {
                let a = 0.4 + i as f64 * 1.3;
                let eye = Vector3::new(4.5 * a.cos(), 4.5 * a.sin(), 1.6);
                let pose = Pose::look_at(&eye, &Vector3::new(0.0, 0.0, 1.0), &Vector3::z())
                    .expect("generic");
                let mut c = Camera::new(
                    format!("c{i}"),
                    Intrinsics::new(1100.0, 520.0, 480.0),
                    pose,
                    [1000.0, 1000.0],
                );
                c.distortion = Distortion {
                    k1: -0.15,
                    k2: 0.1,
                    ..Distortion::none()
                };
                c
            })
            .collect()
    }

    #[test]
    fn exact_distorted_detections_are_triangulated_exactly() {
        let cams = cameras();
        let refs: Vec<&Camera> = cams.iter().collect();
        let x = Vector3::new(0.2, -0.1, 1.3);
        let px: Vec<Vector2<f64>> = cams.iter().map(|c| c.project(&x)).collect();
        let est =
            triangulate_weighted(&refs, &px, &[0.9, 0.8, 0.7, 0.95], 0.3).expect("four views");
        assert!((est - x).norm() < 1e-9);
    }

    #[test]
    fn low_confidence_views_are_left_out_and_weights_matter() {
        let cams = cameras();
        let refs: Vec<&Camera> = cams.iter().collect();
        let x = Vector3::new(0.2, -0.1, 1.3);
        let mut px: Vec<Vector2<f64>> = cams.iter().map(|c| c.project(&x)).collect();
        px[3] += Vector2::new(60.0, -40.0);
        // View 3 is wrong: below the threshold it is dropped and the point is exact again.
        let dropped =
            triangulate_weighted(&refs, &px, &[0.9, 0.9, 0.9, 0.2], 0.3).expect("three views");
        assert!((dropped - x).norm() < 1e-9);
        // Kept with a low weight it pulls less than with a high one.
        let low =
            triangulate_weighted(&refs, &px, &[0.9, 0.9, 0.9, 0.35], 0.3).expect("four views");
        let high =
            triangulate_weighted(&refs, &px, &[0.9, 0.9, 0.9, 0.9], 0.3).expect("four views");
        assert!((low - x).norm() < (high - x).norm());
        assert!(triangulate_weighted(&refs, &px, &[0.9, 0.1, 0.1, 0.1], 0.3).is_err());
    }
}
