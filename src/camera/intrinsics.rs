//! Pinhole intrinsics `K = [[fx, s, cx], [0, fy, cy], [0, 0, 1]]`.
//!
//! # Example
//!
//! ```
//! use gcpose::camera::Intrinsics;
//! use gcpose::nalgebra::{Matrix3, Vector2};
//!
//! let k = Intrinsics::new(1000.0, 960.0, 540.0);
//! assert!((k.matrix() * k.inverse_matrix() - Matrix3::identity()).norm() < 1e-12);
//! assert_eq!(Intrinsics::from_matrix(&k.matrix()), Some(k));
//! assert_eq!(Intrinsics::from_array(&k.to_array()), k);
//! let xn = Vector2::new(0.1, -0.05);
//! let px = k.to_pixel(&xn);
//! assert!((px - Vector2::new(1060.0, 490.0)).norm() < 1e-9);
//! assert!((k.to_normalized(&px) - xn).norm() < 1e-12);
//! // The pixel is linear in xn and in the parameters: the Jacobians reproduce it exactly.
//! assert!((k.d_pixel_d_normalized() * xn + Vector2::new(k.cx, k.cy) - px).norm() < 1e-9);
//! let p = gcpose::nalgebra::Vector5::from(k.to_array());
//! assert!((k.d_pixel_d_params(&xn) * p - px).norm() < 1e-9);
//! ```

use nalgebra::{Matrix2, Matrix2x5, Matrix3, Vector2};

/// Pinhole intrinsics in pixels. Parameter order wherever a vector of them appears
/// (Jacobians, solver blocks): `[fx, fy, cx, cy, skew]`.
///
/// Example: [the module's](crate::camera::intrinsics#example).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Intrinsics {
    /// Focal length along x, px.
    pub fx: f64,
    /// Focal length along y, px.
    pub fy: f64,
    /// Principal point x, px.
    pub cx: f64,
    /// Principal point y, px.
    pub cy: f64,
    /// Skew `s` (the `K[0][1]` entry), px; 0 for real cameras.
    pub skew: f64,
}

impl Intrinsics {
    /// Square pixels, no skew.
    ///
    /// Example: [the module's](crate::camera::intrinsics#example).
    pub fn new(f: f64, cx: f64, cy: f64) -> Self {
        Self {
            fx: f,
            fy: f,
            cx,
            cy,
            skew: 0.0,
        }
    }

    /// The matrix `K`.
    ///
    /// Example: [the module's](crate::camera::intrinsics#example).
    pub fn matrix(&self) -> Matrix3<f64> {
        Matrix3::new(
            self.fx, self.skew, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0,
        )
    }

    /// `K^-1`, in closed form.
    ///
    /// Example: [the module's](crate::camera::intrinsics#example).
    pub fn inverse_matrix(&self) -> Matrix3<f64> {
        let (fx, fy, s, cx, cy) = (self.fx, self.fy, self.skew, self.cx, self.cy);
        Matrix3::new(
            1.0 / fx,
            -s / (fx * fy),
            (s * cy - cx * fy) / (fx * fy),
            0.0,
            1.0 / fy,
            -cy / fy,
            0.0,
            0.0,
            1.0,
        )
    }

    /// Intrinsics from an upper-triangular `K` (scaled so that `K[2][2] = 1`). `None` when `K`
    /// is not upper triangular or has a non-positive focal length.
    ///
    /// Example: [the module's](crate::camera::intrinsics#example).
    pub fn from_matrix(k: &Matrix3<f64>) -> Option<Self> {
        let k = k / k[(2, 2)];
        let lower = k[(1, 0)].abs() + k[(2, 0)].abs() + k[(2, 1)].abs();
        if !k.iter().all(|v| v.is_finite()) || lower > 1e-9 * k.amax() {
            return None;
        }
        let me = Self {
            fx: k[(0, 0)],
            fy: k[(1, 1)],
            cx: k[(0, 2)],
            cy: k[(1, 2)],
            skew: k[(0, 1)],
        };
        (me.fx > 0.0 && me.fy > 0.0).then_some(me)
    }

    /// Parameters as `[fx, fy, cx, cy, skew]`.
    ///
    /// Example: [the module's](crate::camera::intrinsics#example).
    pub fn to_array(&self) -> [f64; 5] {
        [self.fx, self.fy, self.cx, self.cy, self.skew]
    }

    /// Inverse of [`Intrinsics::to_array`].
    ///
    /// Example: [the module's](crate::camera::intrinsics#example).
    pub fn from_array(p: &[f64; 5]) -> Self {
        Self {
            fx: p[0],
            fy: p[1],
            cx: p[2],
            cy: p[3],
            skew: p[4],
        }
    }

    /// Pixel of a (distorted) normalized image point.
    ///
    /// Example: [the module's](crate::camera::intrinsics#example).
    #[inline]
    pub fn to_pixel(&self, xn: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(
            self.fx * xn.x + self.skew * xn.y + self.cx,
            self.fy * xn.y + self.cy,
        )
    }

    /// Normalized image point of a pixel (inverse of [`Intrinsics::to_pixel`]).
    ///
    /// Example: [the module's](crate::camera::intrinsics#example).
    pub fn to_normalized(&self, px: &Vector2<f64>) -> Vector2<f64> {
        let y = (px.y - self.cy) / self.fy;
        Vector2::new((px.x - self.cx - self.skew * y) / self.fx, y)
    }

    /// `d pixel / d xn`.
    ///
    /// Example: [the module's](crate::camera::intrinsics#example).
    #[inline]
    pub fn d_pixel_d_normalized(&self) -> Matrix2<f64> {
        Matrix2::new(self.fx, self.skew, 0.0, self.fy)
    }

    /// `d pixel / d [fx, fy, cx, cy, skew]` at the normalized point `xn`.
    ///
    /// Example: [the module's](crate::camera::intrinsics#example).
    #[inline]
    pub fn d_pixel_d_params(&self, xn: &Vector2<f64>) -> Matrix2x5<f64> {
        Matrix2x5::new(xn.x, 0.0, 1.0, 0.0, xn.y, 0.0, xn.y, 0.0, 1.0, 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::numdiff::assert_jacobian;
    use nalgebra::{DMatrix, DVector};

    fn sample() -> Intrinsics {
        Intrinsics {
            fx: 1150.0,
            fy: 1130.0,
            cx: 512.0,
            cy: 498.0,
            skew: 2.5,
        }
    }

    #[test]
    fn matrix_inverse_and_round_trips() {
        let k = sample();
        assert!((k.matrix() * k.inverse_matrix() - Matrix3::identity()).amax() < 1e-14);
        assert_eq!(
            Intrinsics::from_matrix(&(k.matrix() * 3.0)).map(|k| k.to_array()),
            Some(k.to_array())
        );
        let px = Vector2::new(100.0, 900.0);
        assert!((k.to_pixel(&k.to_normalized(&px)) - px).norm() < 1e-12);
        let h = k.matrix() * nalgebra::Vector3::new(0.1, -0.2, 1.0);
        assert!((k.to_pixel(&Vector2::new(0.1, -0.2)) - h.xy()).norm() < 1e-12);
        assert!(
            Intrinsics::from_matrix(&Matrix3::new(1.0, 0.0, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0, 1.0))
                .is_none()
        );
    }

    #[test]
    fn jacobians_match_central_differences() {
        let k = sample();
        let xn = Vector2::new(0.13, -0.31);
        let f = |p: &DVector<f64>| {
            let k = Intrinsics::from_array(&[p[0], p[1], p[2], p[3], p[4]]);
            DVector::from_column_slice(k.to_pixel(&xn).as_slice())
        };
        let a = k.d_pixel_d_params(&xn);
        assert_jacobian(
            f,
            &DVector::from_row_slice(&k.to_array()),
            &DMatrix::from_column_slice(2, 5, a.as_slice()),
            1e-7,
        );
        let g = |x: &DVector<f64>| {
            DVector::from_column_slice(k.to_pixel(&Vector2::new(x[0], x[1])).as_slice())
        };
        let a = k.d_pixel_d_normalized();
        assert_jacobian(
            g,
            &DVector::from_row_slice(&[xn.x, xn.y]),
            &DMatrix::from_column_slice(2, 2, a.as_slice()),
            1e-7,
        );
    }
}
