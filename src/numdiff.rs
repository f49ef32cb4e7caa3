//! Central finite differences: the one gradient checker that every analytic Jacobian in the
//! crate is tested against (the role of Ceres' `gradient_checker.h`).
//!
//! # Example
//!
//! ```
//! use gcpose::nalgebra::{DMatrix, DVector};
//! use gcpose::numdiff::{assert_jacobian, central_jacobian, relative_discrepancy};
//!
//! let f = |x: &DVector<f64>| DVector::from_vec(vec![x[0] * x[1], x[0].sin()]);
//! let x: DVector<f64> = DVector::from_vec(vec![0.3, -1.2]);
//! let right = DMatrix::from_row_slice(2, 2, &[x[1], x[0], x[0].cos(), 0.0]);
//! let wrong = DMatrix::from_row_slice(2, 2, &[x[1], -x[0], x[0].cos(), 0.0]);
//! let numeric = central_jacobian(f, &x, 1e-6);
//! assert!(relative_discrepancy(&right, &numeric, 1e-12) < 1e-8);
//! assert!(relative_discrepancy(&wrong, &numeric, 1e-12) > 0.1);
//! assert_jacobian(f, &x, &right, 1e-6);
//! assert!(std::panic::catch_unwind(|| assert_jacobian(f, &x, &wrong, 1e-6)).is_err());
//! ```

use nalgebra::{DMatrix, DVector};

/// Jacobian of `f` at `x` by central differences, with a per-coordinate step
/// `h * max(1, |x_i|)`.
///
/// Example: [the module's](crate::numdiff#example).
pub fn central_jacobian<F>(f: F, x: &DVector<f64>, h: f64) -> DMatrix<f64>
where
    F: Fn(&DVector<f64>) -> DVector<f64>,
{
    let f0 = f(x);
    let mut jac = DMatrix::zeros(f0.len(), x.len());
    let mut xp = x.clone();
    for i in 0..x.len() {
        let step = h * x[i].abs().max(1.0);
        xp[i] = x[i] + step;
        let fp = f(&xp);
        xp[i] = x[i] - step;
        let fm = f(&xp);
        xp[i] = x[i];
        jac.set_column(i, &((fp - fm) / (2.0 * step)));
    }
    jac
}

/// Largest entry-wise discrepancy between two Jacobians, relative to the larger of the
/// largest entry of `numeric` and `floor` (so that all-zero blocks are compared absolutely).
///
/// Example: [the module's](crate::numdiff#example).
pub fn relative_discrepancy(analytic: &DMatrix<f64>, numeric: &DMatrix<f64>, floor: f64) -> f64 {
    assert_eq!(analytic.shape(), numeric.shape(), "Jacobian shapes differ");
    let scale = numeric.amax().max(floor);
    (analytic - numeric).amax() / scale
}

/// Panics with a readable report when `analytic` and the central-difference Jacobian of `f` at
/// `x` differ by more than `tol` relative to the Jacobian's scale.
///
/// Example: [the module's](crate::numdiff#example).
#[track_caller]
pub fn assert_jacobian<F>(f: F, x: &DVector<f64>, analytic: &DMatrix<f64>, tol: f64)
where
    F: Fn(&DVector<f64>) -> DVector<f64>,
{
    let numeric = central_jacobian(f, x, 1e-6);
    let d = relative_discrepancy(analytic, &numeric, 1e-12);
    assert!(
        d <= tol,
        "Jacobian mismatch: relative discrepancy {d:.3e} > {tol:.1e}\nanalytic = {analytic:.6e}\nnumeric = {numeric:.6e}"
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checker_accepts_right_and_rejects_wrong_jacobian() {
        let f = |x: &DVector<f64>| DVector::from_vec(vec![x[0] * x[1], x[0].sin()]);
        let x: DVector<f64> = DVector::from_vec(vec![0.3, -1.2]);
        let right = DMatrix::from_row_slice(2, 2, &[x[1], x[0], x[0].cos(), 0.0]);
        let wrong = DMatrix::from_row_slice(2, 2, &[x[1], -x[0], x[0].cos(), 0.0]);
        let numeric = central_jacobian(f, &x, 1e-6);
        assert!(relative_discrepancy(&right, &numeric, 1e-12) < 1e-8);
        assert!(relative_discrepancy(&wrong, &numeric, 1e-12) > 0.1);
    }
}
