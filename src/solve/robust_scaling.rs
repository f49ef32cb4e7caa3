//! How a robust loss enters the normal equations: Ceres' `Corrector` (Triggs et al., "Bundle
//! Adjustment — A Modern Synthesis", 2000, section 4.3; Ceres `internal/corrector.cc`).
//!
//! A residual block `r` (Jacobian `J`) of cost `½ w ρ(s)`, `s = ||r||²`, has gradient
//! `w ρ' Jᵀ r` and Gauss-Newton Hessian `w Jᵀ (ρ' I + 2 ρ'' r rᵀ) J`. Both are reproduced by
//! a plain least-squares block with the rescaled
//! `r̃ = √(w ρ') / (1 - α) r` and `J̃ = √(w ρ') (I - α r rᵀ / s) J`, where `α` is the smaller
//! root of `½ α² - α - ρ'' s / ρ' = 0`. As in Ceres, the second-order term is used only where
//! `ρ'' > 0`; where `ρ'' <= 0` (every loss of [`crate::robust::loss::Loss`] beyond its kink,
//! whose exact Hessian could be indefinite) `α = 0` and the scaling is plain IRLS:
//! `r̃ = √(w ρ') r`, `J̃ = √(w ρ') J`. In both cases `J̃ᵀ r̃ = w ρ' Jᵀ r` is the exact gradient.
//!
//! # Example
//!
//! ```
//! use gcpose::robust::loss::Loss;
//! use gcpose::solve::robust_scaling::Corrector;
//!
//! let (r0, j0) = ([3.0, -4.0], [1.0, 0.5, -2.0, 0.3]); // r (2), J (2 x 2, column-major)
//! let s = r0[0] * r0[0] + r0[1] * r0[1];
//! let w = 0.7;
//! // Two losses of the crate, and `ρ = s + 0.1 s²` (convex: `ρ'' > 0`, the Triggs correction).
//! let convex = [s + 0.1 * s * s, 1.0 + 0.2 * s, 0.2];
//! for rho in [Loss::Cauchy(2.0).evaluate(s), Loss::Huber(2.0).evaluate(s), convex] {
//!     let c = Corrector::new(s, rho, w);
//!     let (mut r, mut j) = (r0, j0);
//!     c.apply(&mut r, &mut j);
//!     // The rescaled block has the exact gradient `w ρ' Jᵀ r`.
//!     for col in 0..2 {
//!         let exact = w * rho[1] * (j0[2 * col] * r0[0] + j0[2 * col + 1] * r0[1]);
//!         let scaled = j[2 * col] * r[0] + j[2 * col + 1] * r[1];
//!         assert!((scaled - exact).abs() < 1e-12);
//!     }
//!     // Where `ρ'' <= 0` (Cauchy; Huber past its kink) the scaling is plain IRLS.
//!     assert_eq!(c.is_irls(), rho[2] <= 0.0);
//! }
//! ```

/// The rescaling of one residual block.
///
/// Example: [the module's](crate::solve::robust_scaling#example).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Corrector {
    /// Factor on the residual, `√(w ρ') / (1 - α)`.
    pub residual_scale: f64,
    /// Factor on the Jacobian, `√(w ρ')`.
    pub jacobian_scale: f64,
    /// `α / s`: the Jacobian becomes `jacobian_scale (J - alpha_over_s r (rᵀ J))`.
    pub alpha_over_s: f64,
}

impl Corrector {
    /// The corrector for a block of squared norm `s`, loss values `rho = [ρ, ρ', ρ'']` and
    /// weight `w >= 0`.
    ///
    /// Example: [the module's](crate::solve::robust_scaling#example).
    #[inline]
    pub fn new(s: f64, rho: [f64; 3], w: f64) -> Self {
        let sqrt_rho1 = (w * rho[1]).max(0.0).sqrt();
        if s == 0.0 || rho[2] <= 0.0 || rho[1] <= 0.0 {
            return Self {
                residual_scale: sqrt_rho1,
                jacobian_scale: sqrt_rho1,
                alpha_over_s: 0.0,
            };
        }
        let d = 1.0 + 2.0 * s * rho[2] / rho[1];
        let alpha = 1.0 - d.sqrt();
        Self {
            residual_scale: sqrt_rho1 / (1.0 - alpha),
            jacobian_scale: sqrt_rho1,
            alpha_over_s: alpha / s,
        }
    }

    /// Whether the block is a plain IRLS rescaling (`α = 0`).
    ///
    /// Example: [the module's](crate::solve::robust_scaling#example).
    pub fn is_irls(&self) -> bool {
        self.alpha_over_s == 0.0
    }

    /// Rescales a residual `r` (length `m`) and its Jacobian `jac` (column-major, `m` rows),
    /// in place.
    ///
    /// Example: [the module's](crate::solve::robust_scaling#example).
    #[inline]
    pub fn apply(&self, r: &mut [f64], jac: &mut [f64]) {
        let m = r.len();
        debug_assert_eq!(jac.len() % m.max(1), 0);
        if !self.is_irls() {
            for col in jac.chunks_exact_mut(m) {
                let rt_j: f64 = r.iter().zip(col.iter()).map(|(a, b)| a * b).sum();
                for (c, ri) in col.iter_mut().zip(r.iter()) {
                    *c -= self.alpha_over_s * ri * rt_j;
                }
            }
        }
        for c in jac.iter_mut() {
            *c *= self.jacobian_scale;
        }
        for ri in r.iter_mut() {
            *ri *= self.residual_scale;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robust::loss::Loss;
    use nalgebra::{DMatrix, DVector};

    fn block() -> (DVector<f64>, DMatrix<f64>) {
        let r = DVector::from_vec(vec![3.0, -4.5]);
        let j = DMatrix::from_row_slice(2, 3, &[1.0, 0.5, -2.0, 0.3, -1.2, 0.7]);
        (r, j)
    }

    fn corrected(
        c: &Corrector,
        r: &DVector<f64>,
        j: &DMatrix<f64>,
    ) -> (DVector<f64>, DMatrix<f64>) {
        let (mut r2, mut j2) = (r.clone(), j.clone());
        c.apply(r2.as_mut_slice(), j2.as_mut_slice());
        (r2, j2)
    }

    #[test]
    fn gradient_is_exact_for_every_loss() {
        // The gradient of ½ w ρ(||r(x)||²) with r(x) = r0 + J x, at x = 0, by central differences.
        let (r, j) = block();
        let w = 0.7;
        for loss in [
            Loss::Trivial,
            Loss::Huber(2.0),
            Loss::Cauchy(2.0),
            Loss::SoftL1(2.0),
            Loss::Tukey(8.0),
        ] {
            let s = r.norm_squared();
            let c = Corrector::new(s, loss.evaluate(s), w);
            let (rt, jt) = corrected(&c, &r, &j);
            let g = jt.transpose() * rt;
            let cost = |x: &DVector<f64>| {
                DVector::from_element(1, 0.5 * w * loss.evaluate((&r + &j * x).norm_squared())[0])
            };
            let num = crate::numdiff::central_jacobian(cost, &DVector::zeros(3), 1e-6);
            let d = crate::numdiff::relative_discrepancy(
                &DMatrix::from_row_slice(1, 3, g.as_slice()),
                &num,
                1e-12,
            );
            assert!(d < 1e-7, "{loss}: gradient {g} vs {num}");
        }
    }

    #[test]
    fn triggs_correction_reproduces_the_second_order_hessian() {
        // A convex-beyond-the-origin loss (ρ'' > 0) takes the corrected branch:
        // J̃ᵀJ̃ = w Jᵀ(ρ' I + 2ρ'' r rᵀ)J.
        let (r, j) = block();
        let s = r.norm_squared();
        let rho = [0.0, 0.8, 0.01];
        let w = 1.3;
        let c = Corrector::new(s, rho, w);
        assert!(!c.is_irls());
        let (rt, jt) = corrected(&c, &r, &j);
        let want = (j.transpose()
            * (DMatrix::identity(2, 2) * rho[1] + &r * r.transpose() * (2.0 * rho[2]))
            * &j)
            * w;
        assert!((jt.transpose() * &jt - &want).amax() < 1e-12 * want.amax());
        let g = jt.transpose() * rt;
        assert!((g - j.transpose() * &r * (w * rho[1])).amax() < 1e-12);
    }

    #[test]
    fn concave_losses_use_irls_weights() {
        // Huber beyond its kink: ρ'' < 0, so J̃ = √(ρ') J and r̃ = √(ρ') r.
        let (r, j) = block();
        let s = r.norm_squared();
        let rho = Loss::Huber(1.0).evaluate(s);
        let c = Corrector::new(s, rho, 1.0);
        assert!(c.is_irls());
        let (rt, jt) = corrected(&c, &r, &j);
        assert!((jt - &j * rho[1].sqrt()).amax() < 1e-15);
        assert!((rt - &r * rho[1].sqrt()).amax() < 1e-15);
        // Tukey beyond its scale: zero weight, the block drops out.
        let rho = Loss::Tukey(1.0).evaluate(s);
        let c = Corrector::new(s, rho, 1.0);
        let (rt, jt) = corrected(&c, &r, &j);
        assert_eq!(rt.amax(), 0.0);
        assert_eq!(jt.amax(), 0.0);
    }
}
