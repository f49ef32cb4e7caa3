//! Temporal smoothness of a joint's trajectory: the second difference
//! `r = (X_{t+1} - 2 X_t + X_{t-1}) / σ`. Linear in the points: `d r / d X_{t+k} = c_k I / σ`
//! with `c = (1, -2, 1)` for `k = -1, 0, 1`.

use nalgebra::Vector3;

/// The coefficients `c_k` of `X_{t-1}, X_t, X_{t+1}`.
pub(crate) const COEFFS: [f64; 3] = [1.0, -2.0, 1.0];

/// The residual.
pub(crate) fn residual(
    prev: &Vector3<f64>,
    now: &Vector3<f64>,
    next: &Vector3<f64>,
    sigma: f64,
) -> Vector3<f64> {
    (next - now * 2.0 + prev) / sigma
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::numdiff::assert_jacobian;
    use nalgebra::{DMatrix, DVector};

    #[test]
    fn jacobian_matches_central_differences() {
        let s = 0.02;
        let f = |x: &DVector<f64>| {
            let v = |k: usize| Vector3::new(x[3 * k], x[3 * k + 1], x[3 * k + 2]);
            DVector::from_column_slice(residual(&v(0), &v(1), &v(2), s).as_slice())
        };
        let x = DVector::from_fn(9, |i, _| (i as f64 * 0.7).sin());
        let a = DMatrix::from_fn(
            3,
            9,
            |r, c| if r == c % 3 { COEFFS[c / 3] / s } else { 0.0 },
        );
        assert_jacobian(f, &x, &a, 1e-7);
        let v = Vector3::new(0.1, 0.2, 0.3);
        assert!(residual(&v, &(v * 2.0), &(v * 3.0), s).norm() < 1e-12);
    }
}
