//! Camera pose: the world-to-camera rigid transform `x_cam = R X + t`.

use super::so3;
use nalgebra::{Matrix3, Matrix3x4, Vector3};

/// World-to-camera rigid transform `x_cam = R X + t`. `r` must be a rotation (orthonormal,
/// `det = +1`); the constructors guarantee it.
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
    pub fn identity() -> Self {
        Self {
            r: Matrix3::identity(),
            t: Vector3::zeros(),
        }
    }

    /// A pose from a rotation (projected onto SO(3) to remove rounding) and a translation.
    pub fn new(r: Matrix3<f64>, t: Vector3<f64>) -> Self {
        Self {
            r: so3::project_to_so3(&r),
            t,
        }
    }

    /// A pose from a Rodrigues rotation vector and a translation (the Pose2Sim file form).
    pub fn from_rodrigues(rvec: &Vector3<f64>, t: Vector3<f64>) -> Self {
        Self {
            r: so3::exp(rvec),
            t,
        }
    }

    /// The pose of a camera with rotation `r` whose optical centre is at `c` in the world.
    pub fn from_center(r: Matrix3<f64>, c: &Vector3<f64>) -> Self {
        let r = so3::project_to_so3(&r);
        Self { r, t: -(r * c) }
    }

    /// A camera at `eye` looking at `target`, with image "up" closest to world `up`.
    /// `None` if `eye == target` or the viewing direction is parallel to `up`.
    pub fn look_at(eye: &Vector3<f64>, target: &Vector3<f64>, up: &Vector3<f64>) -> Option<Self> {
        let z = (target - eye).try_normalize(1e-12)?;
        // Image y points down, so the camera's x axis is z × up... chosen so that y ≈ -up.
        let x = z.cross(up).try_normalize(1e-12)?;
        let y = z.cross(&x);
        let r = Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
        Some(Self::from_center(r, eye))
    }

    /// The Rodrigues vector of `R`.
    pub fn rodrigues(&self) -> Vector3<f64> {
        so3::log(&self.r)
    }

    /// The camera centre `C = -R^T t` in world coordinates.
    pub fn center(&self) -> Vector3<f64> {
        -(self.r.transpose() * self.t)
    }

    /// `R X + t`.
    pub fn transform(&self, x: &Vector3<f64>) -> Vector3<f64> {
        self.r * x + self.t
    }

    /// `[R | t]`.
    pub fn matrix(&self) -> Matrix3x4<f64> {
        let mut m = Matrix3x4::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.r);
        m.set_column(3, &self.t);
        m
    }

    /// The inverse transform (camera-to-world).
    pub fn inverse(&self) -> Self {
        let rt = self.r.transpose();
        Self {
            r: rt,
            t: -(rt * self.t),
        }
    }

    /// `self ∘ other`: first `other`, then `self`.
    pub fn compose(&self, other: &Pose) -> Self {
        Self {
            r: self.r * other.r,
            t: self.r * other.t + self.t,
        }
    }

    /// The relative pose taking camera `self`'s coordinates to camera `other`'s:
    /// `x_other = R_rel x_self + t_rel`.
    pub fn relative_to(&self, other: &Pose) -> Self {
        other.compose(&self.inverse())
    }

    /// Manifold update: `R' = exp(δ_r) R` (see [`so3::plus`]) and `t' = t + δ_t`.
    pub fn plus(&self, delta_r: &Vector3<f64>, delta_t: &Vector3<f64>) -> Self {
        Self {
            r: so3::plus(&self.r, delta_r),
            t: self.t + delta_t,
        }
    }

    /// Inverse of [`Pose::plus`]: `(δ_r, δ_t)` with `other.plus(δ_r, δ_t) = self`.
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
