//! Bone-length constancy over frames: `r = (||X_a - X_b|| - L) / (σ L)`, with one unknown
//! length `L` per bone shared by every frame and `σ` a fraction of it, and its analytic
//! Jacobians.
//!
//! The residual is relative, so the family's cost does not change when the whole scene is
//! scaled. An absolute residual `(||X_a - X_b|| - L) / σ_m` falls with the scale of the
//! skeleton, and wherever the gauge lets the skeleton shrink against the rig (free focal
//! lengths trade depth for zoom) it pulls the reconstruction there: on the synthetic
//! Human3.6M scene, started from the true rig with the focal lengths free, it drove one focal
//! length 226% off and the bones to 45% of their length.

use nalgebra::Vector3;

/// A bone residual and its Jacobians.
#[derive(Clone, Copy, Debug)]
pub(crate) struct BoneResidual {
    /// `(||X_a - X_b|| - L) / (σ L)`.
    pub r: f64,
    /// `d r / d X_a` (`d r / d X_b` is its negative).
    pub d_a: Vector3<f64>,
    /// `d r / d L`.
    pub d_length: f64,
}

/// The residual alone; `sigma` is relative to `length`.
pub(crate) fn residual(xa: &Vector3<f64>, xb: &Vector3<f64>, length: f64, sigma: f64) -> f64 {
    ((xa - xb).norm() - length) / (sigma * length)
}

/// The residual with its Jacobians. A zero-length bone (`X_a = X_b`) has no direction: its
/// point Jacobian is set to zero.
pub(crate) fn linearize(
    xa: &Vector3<f64>,
    xb: &Vector3<f64>,
    length: f64,
    sigma: f64,
) -> BoneResidual {
    let d = xa - xb;
    let n = d.norm();
    let s = sigma * length;
    let d_a = if n > 0.0 {
        d / (n * s)
    } else {
        Vector3::zeros()
    };
    BoneResidual {
        r: (n - length) / s,
        d_a,
        d_length: -n / (s * length),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::numdiff::assert_jacobian;
    use nalgebra::{DMatrix, DVector};

    /// Two joints 0.37 m apart and a bone length of 0.35 m.
    fn bone() -> (Vector3<f64>, Vector3<f64>, f64) {
        (
            Vector3::new(0.1, 0.4, 1.2),
            Vector3::new(-0.1, 0.3, 0.9),
            0.35,
        )
    }

    #[test]
    fn jacobians_match_central_differences() {
        let ((xa, xb, l), s) = (bone(), 0.01);
        let lin = linearize(&xa, &xb, l, s);
        assert_eq!(lin.r, residual(&xa, &xb, l, s));
        let f = |p: &DVector<f64>| {
            DVector::from_element(
                1,
                residual(
                    &Vector3::new(p[0], p[1], p[2]),
                    &Vector3::new(p[3], p[4], p[5]),
                    p[6],
                    s,
                ),
            )
        };
        let x = DVector::from_vec(vec![xa.x, xa.y, xa.z, xb.x, xb.y, xb.z, l]);
        let mut a = DMatrix::zeros(1, 7);
        for i in 0..3 {
            a[(0, i)] = lin.d_a[i];
            a[(0, 3 + i)] = -lin.d_a[i];
        }
        a[(0, 6)] = lin.d_length;
        assert_jacobian(f, &x, &a, 1e-7);
    }

    /// Scaling both joints and the length leaves the residual unchanged, and the length's
    /// derivative is the one that keeps it so: `d r / d X · X + d r / d L · L = 0`.
    #[test]
    fn the_residual_does_not_change_with_the_scale_of_the_scene() {
        let ((xa, xb, l), s) = (bone(), 0.02);
        let r = residual(&xa, &xb, l, s);
        assert!(r.abs() > 1.0, "a bone off its length: r = {r}");
        for k in [0.01, 0.5, 3.0, 250.0] {
            let rk = residual(&(xa * k), &(xb * k), l * k, s);
            assert!((rk - r).abs() < 1e-12 * r.abs(), "scale {k}: {rk} vs {r}");
        }
        let lin = linearize(&xa, &xb, l, s);
        let radial = lin.d_a.dot(&xa) - lin.d_a.dot(&xb) + lin.d_length * l;
        assert!(radial.abs() < 1e-12 * r.abs(), "{radial}");
    }
}
