//! A full camera: intrinsics, distortion, pose and image size, with projection and its
//! analytic Jacobians.
//!
//! # Example
//!
//! ```
//! use gcpose::camera::{Camera, Distortion, Intrinsics, Pose, ProjectionJacobians};
//! use gcpose::nalgebra::{Vector2, Vector3, Vector4};
//!
//! let pose = Pose::look_at(&Vector3::new(0.0, -4.0, 1.5), &Vector3::new(0.0, 0.0, 1.0), &Vector3::z())
//!     .expect("a valid view");
//! let mut cam = Camera::new("cam1", Intrinsics::new(1000.0, 960.0, 540.0), pose, [1920.0, 1080.0]);
//! let x = Vector3::new(0.2, 0.1, 1.2);
//! assert!((cam.center() - Vector3::new(0.0, -4.0, 1.5)).norm() < 1e-12);
//! assert!(cam.depth(&x) > 0.0);
//! // Without distortion, `project` is the projection matrix.
//! let px = cam.project(&x);
//! let h = cam.projection_matrix() * Vector4::new(x.x, x.y, x.z, 1.0);
//! assert!((px - Vector2::new(h.x / h.z, h.y / h.z)).norm() < 1e-9);
//! assert!(cam.in_image(&px) && !cam.in_image(&Vector2::new(-1.0, 0.0)));
//! // With distortion: undistorting the pixel gives the pinhole pixel, and the ray.
//! cam.distortion = Distortion::from_array(&[-0.1, 0.01, 0.0, 0.0, 0.0]);
//! let pd = cam.project(&x);
//! assert!((cam.undistort_pixel(&pd).expect("invertible") - px).norm() < 1e-6);
//! let ray = cam.normalized_ray(&pd).expect("invertible");
//! let xc = cam.pose.transform(&x);
//! assert!((ray - Vector2::new(xc.x / xc.z, xc.y / xc.z)).norm() < 1e-9);
//! // The analytic Jacobians against a central difference.
//! let j: ProjectionJacobians = cam.project_with_jacobians(&x);
//! assert!((j.pixel - pd).norm() < 1e-12);
//! let e = Vector3::new(1e-6, 0.0, 0.0);
//! let fd = (cam.project(&(x + e)) - cam.project(&(x - e))) / 2e-6;
//! assert!((j.d_point.column(0) - fd).norm() < 1e-4);
//! let dp = cam.projection_matrix_jacobian();
//! let mut wider = cam.clone();
//! wider.intrinsics.fx += 1e-3;
//! let fd_p = (wider.projection_matrix() - cam.projection_matrix()) / 1e-3;
//! assert!((dp[6] - fd_p).norm() < 1e-6, "index 6 is fx");
//! ```

use super::{Distortion, Intrinsics, Pose, so3};
use nalgebra::{Matrix2, Matrix2x3, Matrix2x5, Matrix3x4, Vector2, Vector3};

/// One camera of a rig.
///
/// Example: [the module's](crate::camera::pinhole#example).
#[derive(Clone, Debug, PartialEq)]
pub struct Camera {
    /// Name, as in the calibration file (for example `cam_01`).
    pub name: String,
    /// Pinhole intrinsics.
    pub intrinsics: Intrinsics,
    /// Lens distortion (OpenCV model).
    pub distortion: Distortion,
    /// World-to-camera pose.
    pub pose: Pose,
    /// Image width and height in px.
    pub image_size: [f64; 2],
}

/// A projection and its derivatives. Rotation derivatives are with respect to the left
/// perturbation `R' = exp(δ) R` at `δ = 0` (see [`so3::plus`]).
///
/// Example: [the module's](crate::camera::pinhole#example).
#[derive(Clone, Copy, Debug)]
pub struct ProjectionJacobians {
    /// The projected pixel.
    pub pixel: Vector2<f64>,
    /// `d pixel / d X` (world point).
    pub d_point: Matrix2x3<f64>,
    /// `d pixel / d δ_r`.
    pub d_rotation: Matrix2x3<f64>,
    /// `d pixel / d t`.
    pub d_translation: Matrix2x3<f64>,
    /// `d pixel / d [fx, fy, cx, cy, skew]`.
    pub d_intrinsics: Matrix2x5<f64>,
    /// `d pixel / d [k1, k2, p1, p2, k3]`.
    pub d_distortion: Matrix2x5<f64>,
}

impl Camera {
    /// An undistorted camera.
    ///
    /// Example: [the module's](crate::camera::pinhole#example).
    pub fn new(
        name: impl Into<String>,
        intrinsics: Intrinsics,
        pose: Pose,
        image_size: [f64; 2],
    ) -> Self {
        Self {
            name: name.into(),
            intrinsics,
            distortion: Distortion::none(),
            pose,
            image_size,
        }
    }

    /// The projection matrix `P = K [R | t]` of the pinhole part (distortion is not linear and
    /// is left out; undistort pixels with [`Camera::undistort_pixel`] before using `P`).
    ///
    /// Example: [the module's](crate::camera::pinhole#example).
    pub fn projection_matrix(&self) -> Matrix3x4<f64> {
        self.intrinsics.matrix() * self.pose.matrix()
    }

    /// Derivatives of `P = K [R | t]` with respect to the camera's parameters, in the order
    /// `[δr (3), t (3), fx, fy, cx, cy, skew]` (rotation by left perturbation, see
    /// [`so3::plus`]). Distortion does not enter `P`.
    ///
    /// Example: [the module's](crate::camera::pinhole#example).
    pub fn projection_matrix_jacobian(&self) -> [Matrix3x4<f64>; 11] {
        let k = self.intrinsics.matrix();
        let rt = self.pose.matrix();
        let mut out = [Matrix3x4::zeros(); 11];
        for i in 0..3 {
            let e = Vector3::ith(i, 1.0);
            let mut d = Matrix3x4::zeros();
            d.fixed_view_mut::<3, 3>(0, 0)
                .copy_from(&(so3::hat(&e) * self.pose.r));
            out[i] = k * d;
            let mut d = Matrix3x4::zeros();
            d.set_column(3, &e);
            out[3 + i] = k * d;
        }
        // dK entries: fx (0,0), fy (1,1), cx (0,2), cy (1,2), skew (0,1).
        for (j, (r, c)) in [(0, 0), (1, 1), (0, 2), (1, 2), (0, 1)]
            .into_iter()
            .enumerate()
        {
            let mut dk = nalgebra::Matrix3::zeros();
            dk[(r, c)] = 1.0;
            out[6 + j] = dk * rt;
        }
        out
    }

    /// The camera centre in world coordinates.
    ///
    /// Example: [the module's](crate::camera::pinhole#example).
    pub fn center(&self) -> Vector3<f64> {
        self.pose.center()
    }

    /// Depth of a world point along the optical axis (positive in front of the camera).
    ///
    /// Example: [the module's](crate::camera::pinhole#example).
    pub fn depth(&self, x: &Vector3<f64>) -> f64 {
        self.pose.transform(x).z
    }

    /// Projects a world point to a pixel, through the distortion. No cheirality test: check
    /// [`Camera::depth`] when the point may lie behind the camera.
    ///
    /// Example: [the module's](crate::camera::pinhole#example).
    #[inline]
    pub fn project(&self, x: &Vector3<f64>) -> Vector2<f64> {
        let xc = self.pose.transform(x);
        let xn = Vector2::new(xc.x / xc.z, xc.y / xc.z);
        self.intrinsics.to_pixel(&self.distortion.distort(&xn))
    }

    /// Projects a world point and returns every analytic derivative.
    ///
    /// Example: [the module's](crate::camera::pinhole#example).
    #[inline]
    pub fn project_with_jacobians(&self, x: &Vector3<f64>) -> ProjectionJacobians {
        let rx = self.pose.r * x;
        let xc = rx + self.pose.t;
        let iz = 1.0 / xc.z;
        let xn = Vector2::new(xc.x * iz, xc.y * iz);
        let xd = self.distortion.distort(&xn);
        let pixel = self.intrinsics.to_pixel(&xd);
        let d_xn_d_xc = Matrix2x3::new(iz, 0.0, -xc.x * iz * iz, 0.0, iz, -xc.y * iz * iz);
        let d_px_d_xd: Matrix2<f64> = self.intrinsics.d_pixel_d_normalized();
        let d_px_d_xn = d_px_d_xd * self.distortion.d_distort_d_point(&xn);
        let d_px_d_xc = d_px_d_xn * d_xn_d_xc;
        ProjectionJacobians {
            pixel,
            d_point: d_px_d_xc * self.pose.r,
            d_rotation: -(d_px_d_xc * so3::hat(&rx)),
            d_translation: d_px_d_xc,
            d_intrinsics: self.intrinsics.d_pixel_d_params(&xd),
            d_distortion: d_px_d_xd * self.distortion.d_distort_d_params(&xn),
        }
    }

    /// Removes lens distortion from a pixel: the pixel at which the ideal pinhole camera `P`
    /// would see the same ray. `None` where the distortion model cannot be inverted.
    ///
    /// Example: [the module's](crate::camera::pinhole#example).
    pub fn undistort_pixel(&self, px: &Vector2<f64>) -> Option<Vector2<f64>> {
        let xd = self.intrinsics.to_normalized(px);
        let xn = self.distortion.undistort(&xd)?;
        Some(self.intrinsics.to_pixel(&xn))
    }

    /// The undistorted normalized image point (ray direction `(x, y, 1)` in camera
    /// coordinates) of a pixel.
    ///
    /// Example: [the module's](crate::camera::pinhole#example).
    pub fn normalized_ray(&self, px: &Vector2<f64>) -> Option<Vector2<f64>> {
        self.distortion
            .undistort(&self.intrinsics.to_normalized(px))
    }

    /// Whether a pixel lies inside the image.
    ///
    /// Example: [the module's](crate::camera::pinhole#example).
    pub fn in_image(&self, px: &Vector2<f64>) -> bool {
        px.x >= 0.0 && px.y >= 0.0 && px.x < self.image_size[0] && px.y < self.image_size[1]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::numdiff::assert_jacobian;
    use nalgebra::{DMatrix, DVector};

    fn camera() -> Camera {
        Camera {
            name: "c".into(),
            intrinsics: Intrinsics {
                fx: 1145.0,
                fy: 1143.8,
                cx: 512.5,
                cy: 515.4,
                skew: 0.7,
            },
            distortion: Distortion {
                k1: -0.2,
                k2: 0.24,
                p1: -0.0014,
                p2: -0.001,
                k3: -0.003,
                ..Distortion::none()
            },
            pose: Pose::from_rodrigues(&Vector3::new(1.2, -0.4, 0.3), Vector3::new(0.1, -0.3, 5.0)),
            image_size: [1000.0, 1002.0],
        }
    }

    fn dm<const C: usize>(m: &nalgebra::SMatrix<f64, 2, C>) -> DMatrix<f64> {
        DMatrix::from_column_slice(2, C, m.as_slice())
    }

    #[test]
    fn projection_matrix_agrees_with_projection_without_distortion() {
        let mut cam = camera();
        cam.distortion = Distortion::none();
        let x = Vector3::new(0.3, -0.2, 0.9);
        let h = cam.projection_matrix() * x.push(1.0);
        assert!((h.xy() / h.z - cam.project(&x)).norm() < 1e-9);
    }

    #[test]
    fn undistort_pixel_recovers_the_pinhole_pixel() {
        let cam = camera();
        let x = Vector3::new(0.5, 0.4, 1.0);
        let px = cam.project(&x);
        let h = cam.projection_matrix() * x.push(1.0);
        let ideal = cam.undistort_pixel(&px).expect("invertible");
        assert!((ideal - h.xy() / h.z).norm() < 1e-6);
    }

    #[test]
    fn every_jacobian_matches_central_differences() {
        let cam = camera();
        let x = Vector3::new(0.3, -0.2, 0.9);
        let j = cam.project_with_jacobians(&x);
        assert!((j.pixel - cam.project(&x)).norm() < 1e-12);
        let px = |c: &Camera, x: &Vector3<f64>| DVector::from_column_slice(c.project(x).as_slice());

        let f = |p: &DVector<f64>| px(&cam, &Vector3::new(p[0], p[1], p[2]));
        assert_jacobian(
            f,
            &DVector::from_column_slice(x.as_slice()),
            &dm(&j.d_point),
            1e-7,
        );

        let f = |d: &DVector<f64>| {
            let mut c = cam.clone();
            c.pose = c
                .pose
                .plus(&Vector3::new(d[0], d[1], d[2]), &Vector3::zeros());
            px(&c, &x)
        };
        assert_jacobian(f, &DVector::zeros(3), &dm(&j.d_rotation), 1e-7);

        let f = |d: &DVector<f64>| {
            let mut c = cam.clone();
            c.pose.t += Vector3::new(d[0], d[1], d[2]);
            px(&c, &x)
        };
        assert_jacobian(f, &DVector::zeros(3), &dm(&j.d_translation), 1e-7);

        let f = |p: &DVector<f64>| {
            let mut c = cam.clone();
            c.intrinsics = Intrinsics::from_array(&[p[0], p[1], p[2], p[3], p[4]]);
            px(&c, &x)
        };
        assert_jacobian(
            f,
            &DVector::from_row_slice(&cam.intrinsics.to_array()),
            &dm(&j.d_intrinsics),
            1e-7,
        );

        let f = |p: &DVector<f64>| {
            let mut c = cam.clone();
            c.distortion = Distortion::from_array(&[p[0], p[1], p[2], p[3], p[4]]);
            px(&c, &x)
        };
        assert_jacobian(
            f,
            &DVector::from_row_slice(&cam.distortion.to_array()),
            &dm(&j.d_distortion),
            1e-7,
        );
    }

    #[test]
    fn projection_matrix_jacobian_matches_central_differences() {
        let cam = camera();
        let analytic = cam.projection_matrix_jacobian();
        let f = |d: &DVector<f64>| {
            let mut c = cam.clone();
            c.pose = c.pose.plus(
                &Vector3::new(d[0], d[1], d[2]),
                &Vector3::new(d[3], d[4], d[5]),
            );
            let mut k = c.intrinsics.to_array();
            for j in 0..5 {
                k[j] += d[6 + j];
            }
            c.intrinsics = Intrinsics::from_array(&k);
            DVector::from_column_slice(c.projection_matrix().as_slice())
        };
        let mut a = DMatrix::zeros(12, 11);
        for (j, m) in analytic.iter().enumerate() {
            a.set_column(j, &DVector::from_column_slice(m.as_slice()));
        }
        assert_jacobian(f, &DVector::zeros(11), &a, 1e-7);
    }
}
