//! Radial-tangential lens distortion with five coefficients `k1, k2, p1, p2, k3`, in two
//! models: OpenCV's (Brown-Conrady) and the Human3.6M dataset's.
//!
//! # Example
//!
//! ```
//! use gcpose::camera::distortion::{Distortion, DistortionModel};
//! use gcpose::nalgebra::Vector2;
//!
//! let d = Distortion::from_array(&[-0.2, 0.05, 1e-3, -5e-4, 0.0]);
//! assert_eq!(d.to_array(), [-0.2, 0.05, 1e-3, -5e-4, 0.0]);
//! assert!(!d.is_zero() && Distortion::none().is_zero());
//! assert_eq!(d.with_model(DistortionModel::H36m).model, DistortionModel::H36m);
//! // A barrel k1 alone folds back at r² = -1 / (3 k1).
//! let barrel = Distortion::from_array(&[-0.2, 0.0, 0.0, 0.0, 0.0]);
//! assert!(barrel.radially_monotonic(1.0) && !barrel.radially_monotonic(2.0));
//! let xn = Vector2::new(0.3, -0.2);
//! let xd = d.distort(&xn);
//! assert!((d.undistort(&xd).expect("invertible here") - xn).norm() < 1e-10);
//! // The Jacobians against central differences.
//! let h = 1e-6;
//! let e = Vector2::new(h, 0.0);
//! let fd = (d.distort(&(xn + e)) - d.distort(&(xn - e))) / (2.0 * h);
//! assert!((d.d_distort_d_point(&xn).column(0) - fd).norm() < 1e-7);
//! let mut p = d.to_array();
//! p[0] += h;
//! let up = Distortion::from_array(&p).distort(&xn);
//! p[0] -= 2.0 * h;
//! let down = Distortion::from_array(&p).distort(&xn);
//! assert!((d.d_distort_d_params(&xn).column(0) - (up - down) / (2.0 * h)).norm() < 1e-7);
//! ```

use nalgebra::{Matrix2, Matrix2x5, Vector2};

/// Which polynomial the five coefficients feed. With `r² = x² + y²` on normalized coordinates
/// and `radial = 1 + k1 r² + k2 r⁴ + k3 r⁶`:
///
/// Example: [the module's](crate::camera::distortion#example).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum DistortionModel {
    /// OpenCV: `x_d = x radial + 2 p1 x y + p2 (r² + 2x²)`,
    /// `y_d = y radial + p1 (r² + 2y²) + 2 p2 x y`.
    #[default]
    OpenCv,
    /// Human3.6M (3d-pose-baseline's `project_point_radial`), with `p1 = p_a`, `p2 = p_b` as
    /// listed in the dataset's `cameras.pkl`: `g = radial + p_a y + p_b x`,
    /// `x_d = x g + p_b r²`, `y_d = y g + p_a r²`. Not expressible in OpenCV's model.
    H36m,
}

/// Distortion coefficients. Parameter order wherever a vector of them appears:
/// `[k1, k2, p1, p2, k3]`, which is OpenCV's own order; the formulas are those of `model`.
///
/// Example: [the module's](crate::camera::distortion#example).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Distortion {
    /// Radial, r².
    pub k1: f64,
    /// Radial, r⁴.
    pub k2: f64,
    /// Tangential.
    pub p1: f64,
    /// Tangential.
    pub p2: f64,
    /// Radial, r⁶.
    pub k3: f64,
    /// Which polynomial the coefficients feed.
    pub model: DistortionModel,
}

/// Undistortion stops when the distorted point is reproduced to this, in normalized units
/// (1e-12 is about 1e-9 px at f = 1000 px, far below the 1e-6 px that callers need).
const UNDISTORT_TOL: f64 = 1e-12;
const UNDISTORT_MAX_ITERS: usize = 50;

impl Distortion {
    /// No distortion.
    ///
    /// Example: [the module's](crate::camera::distortion#example).
    pub fn none() -> Self {
        Self::default()
    }

    /// Coefficients as `[k1, k2, p1, p2, k3]`.
    ///
    /// Example: [the module's](crate::camera::distortion#example).
    pub fn to_array(&self) -> [f64; 5] {
        [self.k1, self.k2, self.p1, self.p2, self.k3]
    }

    /// Inverse of [`Distortion::to_array`], in the OpenCV model.
    ///
    /// Example: [the module's](crate::camera::distortion#example).
    pub fn from_array(p: &[f64; 5]) -> Self {
        Self {
            k1: p[0],
            k2: p[1],
            p1: p[2],
            p2: p[3],
            k3: p[4],
            model: DistortionModel::OpenCv,
        }
    }

    /// The same coefficients under another model.
    ///
    /// Example: [the module's](crate::camera::distortion#example).
    pub fn with_model(self, model: DistortionModel) -> Self {
        Self { model, ..self }
    }

    /// Whether every coefficient is exactly zero.
    ///
    /// Example: [the module's](crate::camera::distortion#example).
    pub fn is_zero(&self) -> bool {
        self.to_array().iter().all(|&c| c == 0.0)
    }

    /// Whether the radial part `r (1 + k1 r² + k2 r⁴ + k3 r⁶)` still grows at every radius up to
    /// `sqrt(r2)`, i.e. `1 + 3 k1 s + 5 k2 s² + 7 k3 s³ > 0` for `s` in `[0, r2]`. Beyond the
    /// first radius where it stops growing the lens model folds back (a barrel `k1 < 0` alone
    /// folds at `s = -1 / (3 k1)`): a real lens does not image such rays where the model puts
    /// them, and undistortion cannot recover them.
    ///
    /// Example: [the module's](crate::camera::distortion#example).
    pub fn radially_monotonic(&self, r2: f64) -> bool {
        // The cubic's sign on [0, r2], sampled finely enough that a root pair between two
        // samples would need a dip narrower than r2 / 256 (no webcam-like coefficients have
        // one).
        const SAMPLES: usize = 256;
        (0..=SAMPLES).all(|i| {
            let s = r2 * i as f64 / SAMPLES as f64;
            1.0 + s * (3.0 * self.k1 + s * (5.0 * self.k2 + s * 7.0 * self.k3)) > 0.0
        })
    }

    /// Distorts a normalized point.
    ///
    /// Example: [the module's](crate::camera::distortion#example).
    #[inline]
    pub fn distort(&self, xn: &Vector2<f64>) -> Vector2<f64> {
        let (x, y) = (xn.x, xn.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        match self.model {
            DistortionModel::OpenCv => Vector2::new(
                x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
                y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
            ),
            DistortionModel::H36m => {
                let g = radial + self.p1 * y + self.p2 * x;
                Vector2::new(x * g + self.p2 * r2, y * g + self.p1 * r2)
            }
        }
    }

    /// `d distort / d xn`.
    ///
    /// Example: [the module's](crate::camera::distortion#example).
    #[inline]
    pub fn d_distort_d_point(&self, xn: &Vector2<f64>) -> Matrix2<f64> {
        let (x, y) = (xn.x, xn.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        // d radial / d r².
        let dr = self.k1 + r2 * (2.0 * self.k2 + 3.0 * r2 * self.k3);
        match self.model {
            DistortionModel::OpenCv => Matrix2::new(
                radial + 2.0 * x * x * dr + 2.0 * self.p1 * y + 6.0 * self.p2 * x,
                2.0 * x * y * dr + 2.0 * self.p1 * x + 2.0 * self.p2 * y,
                2.0 * x * y * dr + 2.0 * self.p1 * x + 2.0 * self.p2 * y,
                radial + 2.0 * y * y * dr + 6.0 * self.p1 * y + 2.0 * self.p2 * x,
            ),
            DistortionModel::H36m => {
                let (pa, pb) = (self.p1, self.p2);
                let g = radial + pa * y + pb * x;
                let (gx, gy) = (2.0 * x * dr + pb, 2.0 * y * dr + pa);
                Matrix2::new(
                    g + x * gx + 2.0 * pb * x,
                    x * gy + 2.0 * pb * y,
                    y * gx + 2.0 * pa * x,
                    g + y * gy + 2.0 * pa * y,
                )
            }
        }
    }

    /// `d distort / d [k1, k2, p1, p2, k3]`.
    ///
    /// Example: [the module's](crate::camera::distortion#example).
    #[inline]
    pub fn d_distort_d_params(&self, xn: &Vector2<f64>) -> Matrix2x5<f64> {
        let (x, y) = (xn.x, xn.y);
        let r2 = x * x + y * y;
        let (r4, r6) = (r2 * r2, r2 * r2 * r2);
        let (dp1, dp2) = match self.model {
            DistortionModel::OpenCv => (
                [2.0 * x * y, r2 + 2.0 * y * y],
                [r2 + 2.0 * x * x, 2.0 * x * y],
            ),
            DistortionModel::H36m => ([x * y, y * y + r2], [x * x + r2, x * y]),
        };
        Matrix2x5::new(
            x * r2,
            x * r4,
            dp1[0],
            dp2[0],
            x * r6,
            y * r2,
            y * r4,
            dp1[1],
            dp2[1],
            y * r6,
        )
    }

    /// Inverts [`Distortion::distort`] by Newton's method on the analytic Jacobian, started at
    /// the distorted point. `None` when it does not converge (a point outside the region where
    /// the polynomial model is invertible).
    ///
    /// Example: [the module's](crate::camera::distortion#example).
    pub fn undistort(&self, xd: &Vector2<f64>) -> Option<Vector2<f64>> {
        if self.is_zero() {
            return Some(*xd);
        }
        let mut x = *xd;
        for _ in 0..UNDISTORT_MAX_ITERS {
            let r = self.distort(&x) - xd;
            if r.norm() <= UNDISTORT_TOL * (1.0 + xd.norm()) {
                return Some(x);
            }
            let step = self.d_distort_d_point(&x).try_inverse()? * r;
            x -= step;
            if !x.iter().all(|v| v.is_finite()) {
                return None;
            }
        }
        let r = self.distort(&x) - xd;
        (r.norm() <= 1e3 * UNDISTORT_TOL * (1.0 + xd.norm())).then_some(x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::numdiff::assert_jacobian;
    use nalgebra::{DMatrix, DVector};

    fn strong() -> Distortion {
        Distortion {
            k1: -0.21,
            k2: 0.25,
            p1: -0.0014,
            p2: -0.00098,
            k3: -0.003,
            ..Distortion::none()
        }
    }

    fn models() -> [Distortion; 2] {
        [strong(), strong().with_model(DistortionModel::H36m)]
    }

    #[test]
    fn zero_distortion_is_identity() {
        let p = Vector2::new(0.3, -0.2);
        assert_eq!(Distortion::none().distort(&p), p);
        assert_eq!(Distortion::none().undistort(&p), Some(p));
    }

    #[test]
    fn undistort_inverts_distort_to_a_micro_pixel() {
        let f = 1150.0;
        for d in models() {
            for i in 0..21 {
                for j in 0..21 {
                    // Normalized points over a 1000 px image at f = 1150 px.
                    let xn = Vector2::new((i as f64 - 10.0) * 0.043, (j as f64 - 10.0) * 0.043);
                    let back = d
                        .undistort(&d.distort(&xn))
                        .expect("converges inside the image");
                    assert!((back - xn).norm() * f < 1e-6, "{:?} {xn}: {back}", d.model);
                }
            }
        }
    }

    #[test]
    fn jacobians_match_central_differences() {
        for d in models() {
            let xn = Vector2::new(0.23, -0.17);
            let f = |x: &DVector<f64>| {
                DVector::from_column_slice(d.distort(&Vector2::new(x[0], x[1])).as_slice())
            };
            let a = d.d_distort_d_point(&xn);
            let x0 = DVector::from_row_slice(&[xn.x, xn.y]);
            assert_jacobian(
                f,
                &x0,
                &DMatrix::from_column_slice(2, 2, a.as_slice()),
                1e-7,
            );
            let g = |p: &DVector<f64>| {
                let d = Distortion::from_array(&[p[0], p[1], p[2], p[3], p[4]]).with_model(d.model);
                DVector::from_column_slice(d.distort(&xn).as_slice())
            };
            let a = d.d_distort_d_params(&xn);
            let p0 = DVector::from_row_slice(&d.to_array());
            assert_jacobian(
                g,
                &p0,
                &DMatrix::from_column_slice(2, 5, a.as_slice()),
                1e-7,
            );
        }
    }

    #[test]
    fn tangential_terms_follow_opencv() {
        // One point by hand: x = 0.1, y = 0.2, only p1 = 0.01:
        // x_d = x + 2 p1 x y, y_d = y + p1 (r² + 2y²).
        let d = Distortion {
            p1: 0.01,
            ..Distortion::none()
        };
        let out = d.distort(&Vector2::new(0.1, 0.2));
        assert!((out.x - (0.1 + 2.0 * 0.01 * 0.02)).abs() < 1e-15);
        assert!((out.y - (0.2 + 0.01 * (0.05 + 0.08))).abs() < 1e-15);
    }

    #[test]
    fn h36m_model_one_point_by_hand() {
        // x = 0.1, y = -0.2: r² = 0.05, radial = 1 + k1 r² = 0.99 (k1 = -0.2 only),
        // p_a = 0.01, p_b = 0.02: g = 0.99 + 0.01 (-0.2) + 0.02 (0.1) = 0.99,
        // x_d = 0.1 * 0.99 + 0.02 * 0.05 = 0.1, y_d = -0.2 * 0.99 + 0.01 * 0.05 = -0.1975.
        let d = Distortion {
            k1: -0.2,
            p1: 0.01,
            p2: 0.02,
            model: DistortionModel::H36m,
            ..Distortion::none()
        };
        let out = d.distort(&Vector2::new(0.1, -0.2));
        assert!(
            (out.x - 0.1).abs() < 1e-15 && (out.y + 0.1975).abs() < 1e-15,
            "{out}"
        );
        // The OpenCV model with the same numbers differs: x_d = 0.099 + 2 p1 x y + p2 (r² + 2x²).
        let o = d
            .with_model(DistortionModel::OpenCv)
            .distort(&Vector2::new(0.1, -0.2));
        assert!((o.x - (0.099 + 2.0 * 0.01 * 0.1 * -0.2 + 0.02 * (0.05 + 0.02))).abs() < 1e-15);
    }

    #[test]
    fn a_barrel_lens_folds_at_the_radius_where_the_radial_map_stops_growing() {
        let d = Distortion {
            k1: -0.35,
            ..Distortion::none()
        };
        let fold = 1.0 / (3.0 * 0.35);
        assert!(d.radially_monotonic(0.999 * fold));
        assert!(!d.radially_monotonic(1.001 * fold));
        // The radius it reaches there is the largest the model can image.
        let r = |s: f64| s.sqrt() * (1.0 + d.k1 * s);
        assert!(r(fold) > r(0.9 * fold) && r(fold) > r(1.1 * fold));
        assert!(Distortion::none().radially_monotonic(100.0));
        let pincushion = Distortion {
            k1: 0.15,
            ..Distortion::none()
        };
        assert!(pincushion.radially_monotonic(100.0));
    }
}
