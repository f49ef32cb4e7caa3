//! Bone-length constancy over frames: `r = (||X_a - X_b|| - L) / σ`, with one unknown length
//! `L` per bone shared by every frame, and its analytic Jacobians.

use nalgebra::Vector3;

/// A bone residual and its Jacobians.
#[derive(Clone, Copy, Debug)]
pub(crate) struct BoneResidual {
    /// `(||X_a - X_b|| - L) / σ`.
    pub r: f64,
    /// `d r / d X_a` (`d r / d X_b` is its negative).
    pub d_a: Vector3<f64>,
    /// `d r / d L`.
    pub d_length: f64,
}

/// The residual alone.
pub(crate) fn residual(xa: &Vector3<f64>, xb: &Vector3<f64>, length: f64, sigma: f64) -> f64 {
    ((xa - xb).norm() - length) / sigma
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
    let d_a = if n > 0.0 {
        d / (n * sigma)
    } else {
        Vector3::zeros()
    };
    BoneResidual {
        r: (n - length) / sigma,
        d_a,
        d_length: -1.0 / sigma,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::numdiff::assert_jacobian;
    use nalgebra::{DMatrix, DVector};

    #[test]
    fn jacobians_match_central_differences() {
        let (xa, xb, l, s) = (
            Vector3::new(0.1, 0.4, 1.2),
            Vector3::new(-0.1, 0.3, 0.9),
            0.35,
            0.01,
        );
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
}
