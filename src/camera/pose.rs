//! Camera pose: the world-to-camera rigid transform `x_cam = R X + t`.
//!
//! # Example
//!
//! ```
//! use gcpose::camera::Pose;
//! use gcpose::nalgebra::{Vector3, Vector4};
//!
//! let eye = Vector3::new(3.0, 0.0, 1.0);
//! let a = Pose::look_at(&eye, &Vector3::zeros(), &Vector3::z()).expect("eye is off the target");
//! assert!((a.center() - eye).norm() < 1e-12);
//! // The target lies on the optical axis, in front of the camera.
//! let on_axis = a.transform(&Vector3::zeros());
//! assert!(on_axis.z > 0.0 && on_axis.x.abs() < 1e-12 && on_axis.y.abs() < 1e-12);
//! // `[R | t]` acts as `transform` on homogeneous points.
//! let x = Vector3::new(0.2, -0.4, 0.7);
//! assert!((a.matrix() * Vector4::new(x.x, x.y, x.z, 1.0) - a.transform(&x)).norm() < 1e-12);
//!
//! let rvec = Vector3::new(0.1, -0.2, 0.3);
//! let b = Pose::from_rodrigues(&rvec, Vector3::new(0.5, 0.0, 1.0));
//! assert!((b.rodrigues() - rvec).norm() < 1e-12);
//! assert!((Pose::from_center(b.r, &b.center()).t - b.t).norm() < 1e-12);
//! assert!((Pose::new(b.r, b.t).r - b.r).norm() < 1e-12);
//! // A pose composed with its inverse is the identity; relative poses chain.
//! let id = b.compose(&b.inverse());
//! assert!((id.r - Pose::identity().r).norm() < 1e-12 && id.t.norm() < 1e-12);
//! let rel = a.relative_to(&b);
//! assert!((rel.transform(&a.transform(&x)) - b.transform(&x)).norm() < 1e-12);
//! // The manifold update and its inverse.
//! let (dr, dt) = (Vector3::new(1e-3, 0.0, -2e-3), Vector3::new(0.0, 0.01, 0.0));
//! let (dr2, dt2) = b.plus(&dr, &dt).minus(&b);
//! assert!((dr2 - dr).norm() < 1e-12 && (dt2 - dt).norm() < 1e-12);
//! ```

use super::so3;
use nalgebra::{Matrix3, Matrix3x4, Vector3};

/// World-to-camera rigid transform `x_cam = R X + t`. `r` must be a rotation (orthonormal,
/// `det = +1`); the constructors guarantee it.
///
/// Example: [the module's](crate::camera::pose#example).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Rotation `R` (world to camera).
    pub r: Matrix3<f64>,
    /// Translation `t`, in world units (metres in files).
    pub t: Vector3<f64>,
}

impl Default for Pose {
    fn default() -> Self {
        Self::identity()
    }
}

impl Pose {
    /// The identity pose.
    ///
    /// Example: [the module's](crate::camera::pose#example).
    pub fn identity() -> Self {
        Self {
            r: Matrix3::identity(),
            t: Vector3::zeros(),
        }
    }

    /// A pose from a rotation (projected onto SO(3) to remove rounding) and a translation.
    ///
    /// Example: [the module's](crate::camera::pose#example).
    pub fn new(r: Matrix3<f64>, t: Vector3<f64>) -> Self {
        Self {
            r: so3::project_to_so3(&r),
            t,
        }
    }

    /// A pose from a Rodrigues rotation vector and a translation (the Pose2Sim file form).
    ///
    /// Example: [the module's](crate::camera::pose#example).
    pub fn from_rodrigues(rvec: &Vector3<f64>, t: Vector3<f64>) -> Self {
        Self {
            r: so3::exp(rvec),
            t,
        }
    }

    /// The pose of a camera with rotation `r` whose optical centre is at `c` in the world.
    ///
    /// Example: [the module's](crate::camera::pose#example).
    pub fn from_center(r: Matrix3<f64>, c: &Vector3<f64>) -> Self {
        let r = so3::project_to_so3(&r);
        Self { r, t: -(r * c) }
    }

    /// A camera at `eye` looking at `target`, with image "up" closest to world `up`.
    /// `None` if `eye == target` or the viewing direction is parallel to `up`.
    ///
    /// Example: [the module's](crate::camera::pose#example).
    pub fn look_at(eye: &Vector3<f64>, target: &Vector3<f64>, up: &Vector3<f64>) -> Option<Self> {
        let z = (target - eye).try_normalize(1e-12)?;
        // Image y points down, so the camera's x axis is z × up... chosen so that y ≈ -up.
        let x = z.cross(up).try_normalize(1e-12)?;
        let y = z.cross(&x);
        let r = Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
        Some(Self::from_center(r, eye))
    }

    /// The Rodrigues vector of `R`.
    ///
    /// Example: [the module's](crate::camera::pose#example).
    pub fn rodrigues(&self) -> Vector3<f64> {
        so3::log(&self.r)
    }

    /// The camera centre `C = -R^T t` in world coordinates.
    ///
    /// Example: [the module's](crate::camera::pose#example).
    pub fn center(&self) -> Vector3<f64> {
        -(self.r.transpose() * self.t)
    }

    /// `R X + t`.
    ///
    /// Example: [the module's](crate::camera::pose#example).
    pub fn transform(&self, x: &Vector3<f64>) -> Vector3<f64> {
        self.r * x + self.t
    }

    /// `[R | t]`.
    ///
    /// Example: [the module's](crate::camera::pose#example).
    pub fn matrix(&self) -> Matrix3x4<f64> {
        let mut m = Matrix3x4::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.r);
        m.set_column(3, &self.t);
        m
    }

    /// The inverse transform (camera-to-world).
    ///
    /// Example: [the module's](crate::camera::pose#example).
    pub fn inverse(&self) -> Self {
        let rt = self.r.transpose();
        Self {
            r: rt,
            t: -(rt * self.t),
        }
    }

    /// `self ∘ other`: first `other`, then `self`.
    ///
    /// Example: [the module's](crate::camera::pose#example).
    pub fn compose(&self, other: &Pose) -> Self {
        Self {
            r: self.r * other.r,
            t: self.r * other.t + self.t,
        }
    }

    /// The relative pose taking camera `self`'s coordinates to camera `other`'s:
    /// `x_other = R_rel x_self + t_rel`.
    ///
    /// Example: [the module's](crate::camera::pose#example).
    pub fn relative_to(&self, other: &Pose) -> Self {
        other.compose(&self.inverse())
    }

    /// Manifold update: `R' = exp(δ_r) R` (see [`so3::plus`]) and `t' = t + δ_t`.
    ///
    /// Example: [the module's](crate::camera::pose#example).
    pub fn plus(&self, delta_r: &Vector3<f64>, delta_t: &Vector3<f64>) -> Self {
        Self {
            r: so3::plus(&self.r, delta_r),
            t: self.t + delta_t,
        }
    }

    /// Inverse of [`Pose::plus`]: `(δ_r, δ_t)` with `other.plus(δ_r, δ_t) = self`.
    ///
    /// Example: [the module's](crate::camera::pose#example).
    pub fn minus(&self, other: &Pose) -> (Vector3<f64>, Vector3<f64>) {
        (so3::minus(&self.r, &other.r), self.t - other.t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn center_inverse_compose_and_relative() {
        let p = Pose::from_rodrigues(&Vector3::new(0.3, -1.1, 0.4), Vector3::new(0.2, 0.5, 3.0));
        let c = p.center();
        assert!(p.transform(&c).norm() < 1e-14);
        let id = p.compose(&p.inverse());
        assert!((id.r - Matrix3::identity()).amax() < 1e-14 && id.t.norm() < 1e-14);
        let q = Pose::from_rodrigues(&Vector3::new(-0.7, 0.2, 0.1), Vector3::new(-1.0, 0.0, 4.0));
        let rel = p.relative_to(&q);
        let x = Vector3::new(0.3, 0.7, -0.2);
        assert!((rel.transform(&p.transform(&x)) - q.transform(&x)).norm() < 1e-13);
        assert!((Pose::from_center(p.r, &c).t - p.t).norm() < 1e-14);
        assert!((p.rodrigues() - Vector3::new(0.3, -1.1, 0.4)).norm() < 1e-14);
    }

    #[test]
    fn look_at_points_the_optical_axis_at_the_target() {
        let eye = Vector3::new(4.0, 1.0, 1.5);
        let target = Vector3::new(0.0, 0.0, 1.0);
        let p = Pose::look_at(&eye, &target, &Vector3::z()).expect("not parallel");
        let tc = p.transform(&target);
        assert!(tc.x.abs() < 1e-12 && tc.y.abs() < 1e-12 && tc.z > 0.0);
        // A point above the target appears higher in the image (smaller y).
        let above = p.transform(&(target + Vector3::z()));
        assert!(above.y / above.z < 0.0);
        assert!((p.r.determinant() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn plus_minus_laws() {
        let p = Pose::from_rodrigues(&Vector3::new(2.0, -0.1, 0.4), Vector3::new(0.2, 0.5, 3.0));
        let (dr, dt) = (Vector3::new(0.01, -0.3, 0.2), Vector3::new(1.0, 2.0, -3.0));
        let q = p.plus(&dr, &dt);
        let (er, et) = q.minus(&p);
        assert!((er - dr).norm() < 1e-13 && (et - dt).norm() < 1e-14);
    }
}
