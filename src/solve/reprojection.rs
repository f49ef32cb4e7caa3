//! The reprojection residual `r = π(K, d, R, t; X) - m` (px) through the full camera model
//! (pinhole, OpenCV distortion), with its analytic Jacobians.

use super::parameterization::FULL_CAMERA_PARAMS;
use crate::camera::Camera;
use nalgebra::{Vector2, Vector3};

/// A reprojection residual and its Jacobians, column-major.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Reprojection {
    /// `π(X) - m`, px.
    pub r: [f64; 2],
    /// `d r / d X` (2 x 3).
    pub d_point: [f64; 6],
    /// `d r / d θ` (2 x 17), full camera order (see [`super::parameterization`]; the time
    /// column is 0 here, [`super::time_offset::linearize`] fills it).
    pub d_camera: [f64; 2 * FULL_CAMERA_PARAMS],
}

/// The residual alone.
#[inline]
pub(crate) fn residual(cam: &Camera, x: &Vector3<f64>, m: &Vector2<f64>) -> [f64; 2] {
    let p = cam.project(x) - m;
    [p.x, p.y]
}

/// The residual with its Jacobians.
#[inline]
pub(crate) fn linearize(cam: &Camera, x: &Vector3<f64>, m: &Vector2<f64>) -> Reprojection {
    let j = cam.project_with_jacobians(x);
    let mut d_camera = [0.0; 2 * FULL_CAMERA_PARAMS];
    d_camera[0..6].copy_from_slice(j.d_rotation.as_slice());
    d_camera[6..12].copy_from_slice(j.d_translation.as_slice());
    d_camera[12..22].copy_from_slice(j.d_intrinsics.as_slice());
    d_camera[22..32].copy_from_slice(j.d_distortion.as_slice());
    let mut d_point = [0.0; 6];
    d_point.copy_from_slice(j.d_point.as_slice());
    let r = j.pixel - m;
    Reprojection {
        r: [r.x, r.y],
        d_point,
        d_camera,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Distortion, Intrinsics, Pose};
    use crate::numdiff::assert_jacobian;
    use nalgebra::{DMatrix, DVector};

    #[test]
    fn jacobians_match_central_differences() {
        let mut cam = Camera::new(
            "c",
            Intrinsics {
                fx: 1150.0,
                fy: 1148.0,
                cx: 505.0,
                cy: 495.0,
                skew: 0.3,
            },
            Pose::from_rodrigues(&Vector3::new(0.3, -1.0, 0.2), Vector3::new(0.1, 0.2, 5.0)),
            [1000.0, 1000.0],
        );
        cam.distortion = Distortion {
            k1: -0.2,
            k2: 0.1,
            p1: 1e-3,
            p2: -2e-3,
            k3: 0.01,
            ..Distortion::none()
        };
        let x = Vector3::new(0.3, 0.1, 0.8);
        let m = Vector2::new(400.0, 600.0);
        let lin = linearize(&cam, &x, &m);
        let r = residual(&cam, &x, &m);
        assert!((lin.r[0] - r[0]).abs() < 1e-9 && (lin.r[1] - r[1]).abs() < 1e-9);
        let f = |p: &DVector<f64>| {
            DVector::from_row_slice(&residual(&cam, &Vector3::new(p[0], p[1], p[2]), &m))
        };
        assert_jacobian(
            f,
            &DVector::from_column_slice(x.as_slice()),
            &DMatrix::from_column_slice(2, 3, &lin.d_point),
            1e-7,
        );
        let f = |d: &DVector<f64>| {
            let mut c = cam.clone();
            c.pose = c.pose.plus(
                &Vector3::new(d[0], d[1], d[2]),
                &Vector3::new(d[3], d[4], d[5]),
            );
            let mut k = c.intrinsics.to_array();
            let mut dist = c.distortion.to_array();
            for i in 0..5 {
                k[i] += d[6 + i];
                dist[i] += d[11 + i];
            }
            c.intrinsics = Intrinsics::from_array(&k);
            c.distortion = Distortion::from_array(&dist);
            DVector::from_row_slice(&residual(&c, &x, &m))
        };
        assert_jacobian(
            f,
            &DVector::zeros(16),
            &DMatrix::from_column_slice(2, 16, &lin.d_camera[..32]),
            1e-7,
        );
    }
}
