//! A camera as the GB residuals see it: the image normalization `N`, the normalized camera
//! matrix `P̃ = N P`, normalized homogeneous points `m̃ = N m`, and the derivatives `dP̃/dθ` in
//! which every residual Jacobian is expressed.
//!
//! Why normalize: in pixels the homogeneous point is `(u, v, 1)` with `u, v ~ 10^3`, so the
//! Segre vectors of eqs. 18 and 22 mix entries of size `1` and `10^9` (GB-3) or `10^12` (GB-4)
//! and the polynomials are badly conditioned. The normalization is the fixed similarity
//!
//! ```text
//! N = [s 0 -s w/2; 0 s -s h/2; 0 0 1],   s = 2 / max(w, h),
//! ```
//!
//! built from the image size only (translate to the image centre, scale the longer side to
//! `[-1, 1]`; Hartley's normalization with a data-independent choice). Since `m̃ = N m` and
//! `P̃ = N P` give `P̃ X = N P X`, every multi-view relation that holds for `(P, m)` holds for
//! `(P̃, m̃)`: the residuals vanish exactly where they vanished before (see the test
//! `normalization_keeps_the_zero_set` in `gc::corrector`). `N` does not depend on the camera
//! parameters, so `dP̃/dθ = N dP/dθ`.
//!
//! # Example
//!
//! ```
//! use gcpose::gc::view::{ImageNormalization, NormalizedCamera, entry_index, identity_derivatives};
//! use gcpose::nalgebra::{Matrix3, Vector2, Vector3};
//! use gcpose::rigs::{Lens, ring};
//!
//! let n = ImageNormalization::from_image_size([1920.0, 1080.0])?;
//! assert_eq!(n.center, Vector2::new(960.0, 540.0));
//! assert!((n.scale - 2.0 / 1920.0).abs() < 1e-15 && n.point_derivative_scale() == n.scale);
//! // The image centre goes to the origin, the end of the long side to 1.
//! assert!(n.point(&Vector2::new(960.0, 540.0)).xy().norm() < 1e-15);
//! assert!((n.point(&Vector2::new(1920.0, 540.0)) - Vector3::new(1.0, 0.0, 1.0)).norm() < 1e-12);
//! assert!((n.matrix() * Vector3::new(100.0, 200.0, 1.0) - n.point(&Vector2::new(100.0, 200.0))).norm() < 1e-12);
//! assert!(ImageNormalization::from_image_size([0.0, 1080.0]).is_err());
//! assert_eq!(ImageNormalization::identity().matrix(), Matrix3::identity());
//!
//! let lens = Lens { image_size: [1000.0, 1000.0], focal_px: 1150.0 };
//! let rig = ring(2, 5.0, 1.5, &Vector3::new(0.0, 0.0, 1.0), &lens)?;
//! let cam = &rig.cameras[0];
//! let nc = NormalizedCamera::from_camera(cam)?;
//! assert_eq!(nc, NormalizedCamera::new(&cam.projection_matrix(), cam.image_size)?);
//! assert!((nc.p - nc.normalization.projection(&cam.projection_matrix())).norm() < 1e-15);
//! // `P̃ X = N P X`: the normalized camera sees the normalized pixel.
//! let x = Vector3::new(0.1, -0.2, 1.1);
//! let h = nc.p * x.push(1.0);
//! assert!((h / h.z - nc.normalization.point(&cam.project(&x))).norm() < 1e-12);
//! // `dP̃/dP_ac = N E_ac` (column-major, `entry_index`), and `dP̃/dθ = N dP/dθ`.
//! assert_eq!(entry_index(1, 2, 3), 12 + 3 * 3 + 2);
//! let d = nc.normalization.entry_derivatives();
//! assert!((d[entry_index(0, 2, 3)] - nc.normalization.matrix() * identity_derivatives()[3 * 3 + 2]).norm() < 1e-15);
//! let dtheta = nc.normalization.camera_derivatives(cam);
//! assert!((dtheta[6] - nc.normalization.matrix() * cam.projection_matrix_jacobian()[6]).norm() < 1e-12);
//! # Ok::<(), gcpose::Error>(())
//! ```

use crate::camera::Camera;
use crate::{Error, Result};
use nalgebra::{Matrix3, Matrix3x4, Vector2, Vector3};

/// Index of entry `(row, col)` of camera `view` in the stacked column-major vector
/// `[vec(P1); vec(P2); ...]` used by every `d/dP` Jacobian of the crate (`12 view + 3 col + row`,
/// nalgebra's storage order).
///
/// Example: [the module's](crate::gc::view#example).
#[inline]
pub const fn entry_index(view: usize, row: usize, col: usize) -> usize {
    12 * view + 3 * col + row
}

/// The fixed image normalization `N` of one camera (see the module docs).
///
/// Example: [the module's](crate::gc::view#example).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImageNormalization {
    /// The image centre `(w/2, h/2)`, px.
    pub center: Vector2<f64>,
    /// The scale `s = 2 / max(w, h)`, 1/px.
    pub scale: f64,
}

impl ImageNormalization {
    /// `N` for an image of `size = [w, h]` px. `Err` unless both are finite and positive.
    ///
    /// Example: [the module's](crate::gc::view#example).
    pub fn from_image_size(size: [f64; 2]) -> Result<Self> {
        let [w, h] = size;
        if !(w.is_finite() && h.is_finite() && w > 0.0 && h > 0.0) {
            return Err(Error::Invalid(format!(
                "image size must be finite and positive, got {w} x {h}"
            )));
        }
        Ok(Self {
            center: Vector2::new(w / 2.0, h / 2.0),
            scale: 2.0 / w.max(h),
        })
    }

    /// The identity normalization (work directly in pixels).
    ///
    /// Example: [the module's](crate::gc::view#example).
    pub fn identity() -> Self {
        Self {
            center: Vector2::zeros(),
            scale: 1.0,
        }
    }

    /// The matrix `N`.
    ///
    /// Example: [the module's](crate::gc::view#example).
    pub fn matrix(&self) -> Matrix3<f64> {
        let s = self.scale;
        Matrix3::new(
            s,
            0.0,
            -s * self.center.x,
            0.0,
            s,
            -s * self.center.y,
            0.0,
            0.0,
            1.0,
        )
    }

    /// The normalized homogeneous point `m̃ = N (u, v, 1)`.
    ///
    /// Example: [the module's](crate::gc::view#example).
    #[inline]
    pub fn point(&self, px: &Vector2<f64>) -> Vector3<f64> {
        let c = (px - self.center) * self.scale;
        Vector3::new(c.x, c.y, 1.0)
    }

    /// `d m̃ / d (u, v)`: the columns `(s, 0, 0)` and `(0, s, 0)`, i.e. the scale `s`.
    ///
    /// Example: [the module's](crate::gc::view#example).
    pub fn point_derivative_scale(&self) -> f64 {
        self.scale
    }

    /// The normalized camera matrix `P̃ = N P`.
    ///
    /// Example: [the module's](crate::gc::view#example).
    pub fn projection(&self, p: &Matrix3x4<f64>) -> Matrix3x4<f64> {
        self.matrix() * p
    }

    /// `dP̃ / dP_{ac} = N E_{ac}` for the 12 entries of `P` in column-major order
    /// (`3 c + a`, see [`entry_index`]): the derivatives to pass to the GB Jacobians to get
    /// them with respect to the entries of the pixel camera matrix `P`.
    ///
    /// Example: [the module's](crate::gc::view#example).
    pub fn entry_derivatives(&self) -> [Matrix3x4<f64>; 12] {
        let n = self.matrix();
        std::array::from_fn(|k| {
            let mut e = Matrix3x4::zeros();
            e[(k % 3, k / 3)] = 1.0;
            n * e
        })
    }

    /// `dP̃ / dθ = N dP/dθ` for the camera parameters in the order of
    /// [`Camera::projection_matrix_jacobian`]: `[δr (3), t (3), fx, fy, cx, cy, skew]`.
    ///
    /// Example: [the module's](crate::gc::view#example).
    pub fn camera_derivatives(&self, camera: &Camera) -> [Matrix3x4<f64>; 11] {
        let n = self.matrix();
        camera.projection_matrix_jacobian().map(|d| n * d)
    }
}

/// The identity basis `E_{ac}` (column-major order): derivatives of `P̃` with respect to its
/// own entries, for Jacobians with respect to the normalized camera matrix itself.
///
/// Example: [the module's](crate::gc::view#example).
pub fn identity_derivatives() -> [Matrix3x4<f64>; 12] {
    ImageNormalization::identity().entry_derivatives()
}

/// One camera ready for the GB residuals: `P̃ = N P` and `N`.
///
/// Example: [the module's](crate::gc::view#example).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NormalizedCamera {
    /// `P̃ = N P`.
    pub p: Matrix3x4<f64>,
    /// The normalization `N` of this camera's images.
    pub normalization: ImageNormalization,
}

impl NormalizedCamera {
    /// From a pixel camera matrix and its image size `[w, h]`.
    ///
    /// Example: [the module's](crate::gc::view#example).
    pub fn new(p: &Matrix3x4<f64>, image_size: [f64; 2]) -> Result<Self> {
        let normalization = ImageNormalization::from_image_size(image_size)?;
        Ok(Self {
            p: normalization.projection(p),
            normalization,
        })
    }

    /// From a camera (its pinhole `P = K [R | t]` and image size).
    ///
    /// Example: [the module's](crate::gc::view#example).
    pub fn from_camera(camera: &Camera) -> Result<Self> {
        Self::new(&camera.projection_matrix(), camera.image_size)
            .map_err(|e| Error::Invalid(format!("camera {}: {e}", camera.name)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalization_maps_the_image_to_the_unit_square_and_commutes_with_projection() {
        let n = ImageNormalization::from_image_size([1000.0, 800.0]).expect("valid size");
        assert_eq!(
            n.point(&Vector2::new(500.0, 400.0)),
            Vector3::new(0.0, 0.0, 1.0)
        );
        assert_eq!(
            n.point(&Vector2::new(1000.0, 0.0)),
            Vector3::new(1.0, -0.8, 1.0)
        );
        assert!(
            (n.matrix() * Vector3::new(250.0, 100.0, 1.0) - n.point(&Vector2::new(250.0, 100.0)))
                .amax()
                < 1e-15
        );
        let p = Matrix3x4::new(
            1150.0, 0.0, 500.0, 30.0, 0.0, 1150.0, 400.0, -20.0, 0.0, 0.0, 1.0, 5.0,
        );
        let x = nalgebra::Vector4::new(0.2, -0.4, 0.8, 1.0);
        let h = p * x;
        let m = n.point(&(h.xy() / h.z));
        let ht = n.projection(&p) * x;
        assert!((ht / ht.z - m).amax() < 1e-14);
        assert!(ImageNormalization::from_image_size([0.0, 10.0]).is_err());
        assert!(ImageNormalization::from_image_size([f64::NAN, 10.0]).is_err());
        let e = n.entry_derivatives();
        assert_eq!(e[entry_index(0, 2, 3)][(2, 3)], 1.0);
        assert_eq!(e[entry_index(0, 0, 1)][(0, 1)], n.scale);
    }
}
