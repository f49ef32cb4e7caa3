//! Robust loss functions on the squared residual norm `s = ||r||²` (Ceres' `LossFunction`
//! convention): each returns `[ρ(s), ρ'(s), ρ''(s)]` with `ρ(0) = 0` and `ρ'(0) = 1`, so a
//! robust cost `½ Σ ρ(||r_i||²)` equals the plain least-squares cost for small residuals.
//!
//! The scale `a` is in the residual's units (pixels for reprojection errors): residuals much
//! smaller than `a` are treated as inliers.
//!
//! # Example
//!
//! ```
//! use gcpose::robust::loss::Loss;
//!
//! for loss in [Loss::Trivial, Loss::Huber(2.0), Loss::Cauchy(2.0), Loss::SoftL1(2.0), Loss::Tukey(2.0)] {
//!     assert!(loss.validate().is_ok());
//!     // ρ(0) = 0, ρ'(0) = 1: small residuals cost what they cost in least squares.
//!     let [rho, d1, _] = loss.evaluate(0.0);
//!     assert!(rho == 0.0 && (d1 - 1.0).abs() < 1e-12);
//!     // ρ' against a central difference.
//!     let (s, h) = (3.0, 1e-6);
//!     let fd = (loss.evaluate(s + h)[0] - loss.evaluate(s - h)[0]) / (2.0 * h);
//!     assert!((loss.evaluate(s)[1] - fd).abs() < 1e-6, "{loss}");
//!     // The CLI's spelling round-trips.
//!     assert_eq!(loss.to_string().parse::<Loss>(), Ok(loss));
//! }
//! assert_eq!(Loss::SoftL1(5.0).scale(), Some(5.0));
//! assert_eq!(Loss::Trivial.scale(), None);
//! assert!(Loss::Huber(-1.0).validate().is_err());
//! ```

use std::fmt;
use std::str::FromStr;

/// A robust loss with its scale `a > 0`.
///
/// Example: [the module's](crate::robust::loss#example).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Loss {
    /// `ρ(s) = s`.
    Trivial,
    /// Huber: `ρ(s) = s` for `s <= a²`, `2 a sqrt(s) - a²` beyond.
    Huber(f64),
    /// Cauchy: `ρ(s) = a² ln(1 + s / a²)`.
    Cauchy(f64),
    /// Soft L1 (pseudo-Huber): `ρ(s) = 2 a² (sqrt(1 + s / a²) - 1)`.
    SoftL1(f64),
    /// Tukey's biweight: `ρ(s) = a²/3 (1 - (1 - s/a²)³)` for `s <= a²`, `a²/3` beyond.
    /// Redescending: gross outliers get zero weight. Scaled here so that `ρ'(0) = 1`.
    Tukey(f64),
}

impl Loss {
    /// `[ρ(s), ρ'(s), ρ''(s)]` at the squared residual norm `s >= 0`.
    ///
    /// Example: [the module's](crate::robust::loss#example).
    #[inline]
    pub fn evaluate(&self, s: f64) -> [f64; 3] {
        match *self {
            Loss::Trivial => [s, 1.0, 0.0],
            Loss::Huber(a) => {
                let b = a * a;
                if s <= b {
                    [s, 1.0, 0.0]
                } else {
                    let r = s.sqrt();
                    [2.0 * a * r - b, a / r, -0.5 * a / (s * r)]
                }
            }
            Loss::Cauchy(a) => {
                let b = a * a;
                let sum = 1.0 + s / b;
                let inv = 1.0 / sum;
                [b * sum.ln(), inv, -inv * inv / b]
            }
            Loss::SoftL1(a) => {
                let b = a * a;
                let sum = 1.0 + s / b;
                let tmp = sum.sqrt();
                [2.0 * b * (tmp - 1.0), 1.0 / tmp, -0.5 / (b * sum * tmp)]
            }
            Loss::Tukey(a) => {
                let b = a * a;
                if s <= b {
                    let v = 1.0 - s / b;
                    [b / 3.0 * (1.0 - v * v * v), v * v, -2.0 * v / b]
                } else {
                    [b / 3.0, 0.0, 0.0]
                }
            }
        }
    }

    /// The scale `a` (`None` for [`Loss::Trivial`]).
    ///
    /// Example: [the module's](crate::robust::loss#example).
    pub fn scale(&self) -> Option<f64> {
        match *self {
            Loss::Trivial => None,
            Loss::Huber(a) | Loss::Cauchy(a) | Loss::SoftL1(a) | Loss::Tukey(a) => Some(a),
        }
    }

    /// Checks that the scale is positive and finite.
    ///
    /// Example: [the module's](crate::robust::loss#example).
    pub fn validate(&self) -> Result<(), String> {
        match self.scale() {
            Some(a) if !(a.is_finite() && a > 0.0) => {
                Err(format!("loss scale must be positive, got {a}"))
            }
            _ => Ok(()),
        }
    }
}

impl fmt::Display for Loss {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Loss::Trivial => write!(f, "trivial"),
            Loss::Huber(a) => write!(f, "huber:{a}"),
            Loss::Cauchy(a) => write!(f, "cauchy:{a}"),
            Loss::SoftL1(a) => write!(f, "soft_l1:{a}"),
            Loss::Tukey(a) => write!(f, "tukey:{a}"),
        }
    }
}

impl FromStr for Loss {
    type Err = String;

    /// Parses `trivial`, `huber:A`, `cauchy:A`, `soft_l1:A` (or `softl1:A`), `tukey:A`.
    fn from_str(s: &str) -> Result<Self, String> {
        let (name, scale) = match s.split_once(':') {
            Some((n, a)) => (n, Some(a)),
            None => (s, None),
        };
        let a = || -> Result<f64, String> {
            scale
                .ok_or_else(|| format!("loss `{name}` needs a scale, as in `{name}:5`"))?
                .parse::<f64>()
                .map_err(|_| format!("loss scale in `{s}` is not a number"))
        };
        let loss = match name.to_ascii_lowercase().as_str() {
            "trivial" | "none" | "l2" => Loss::Trivial,
            "huber" => Loss::Huber(a()?),
            "cauchy" => Loss::Cauchy(a()?),
            "soft_l1" | "softl1" => Loss::SoftL1(a()?),
            "tukey" => Loss::Tukey(a()?),
            other => {
                return Err(format!(
                    "unknown loss `{other}`: expected trivial, huber:A, cauchy:A, soft_l1:A or tukey:A"
                ));
            }
        };
        loss.validate()?;
        Ok(loss)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ALL: [Loss; 5] = [
        Loss::Trivial,
        Loss::Huber(2.0),
        Loss::Cauchy(1.5),
        Loss::SoftL1(3.0),
        Loss::Tukey(2.5),
    ];

    #[test]
    fn value_and_slope_at_zero() {
        for l in ALL {
            let [r, d, _] = l.evaluate(0.0);
            assert_eq!(r, 0.0, "{l}");
            assert!((d - 1.0).abs() < 1e-15, "{l}");
        }
    }

    #[test]
    fn derivatives_match_finite_differences() {
        for l in ALL {
            // Points on both sides of every kink (a² = 4, 2.25, 9, 6.25), away from the kinks.
            for s in [0.01f64, 0.5, 2.0, 3.0, 5.0, 8.0, 12.0, 40.0] {
                let h = 1e-6 * s.max(1.0);
                let [_, d, dd] = l.evaluate(s);
                let num_d = (l.evaluate(s + h)[0] - l.evaluate(s - h)[0]) / (2.0 * h);
                let num_dd = (l.evaluate(s + h)[1] - l.evaluate(s - h)[1]) / (2.0 * h);
                assert!(
                    (d - num_d).abs() < 1e-7 * d.abs().max(1.0),
                    "{l} rho' at {s}: {d} vs {num_d}"
                );
                assert!(
                    (dd - num_dd).abs() < 1e-6 * dd.abs().max(1e-3),
                    "{l} rho'' at {s}: {dd} vs {num_dd}"
                );
            }
        }
    }

    #[test]
    fn robust_losses_grow_slower_than_least_squares() {
        for l in &ALL[1..] {
            assert!(l.evaluate(1e4)[0] < 1e3, "{l}");
            assert!(l.evaluate(1e4)[1] < 0.1, "{l}");
        }
        assert_eq!(Loss::Tukey(2.0).evaluate(100.0), [4.0 / 3.0, 0.0, 0.0]);
    }

    #[test]
    fn parses_names_and_rejects_bad_scales() {
        assert_eq!("huber:5".parse::<Loss>(), Ok(Loss::Huber(5.0)));
        assert_eq!("soft_l1:3".parse::<Loss>(), Ok(Loss::SoftL1(3.0)));
        assert_eq!("trivial".parse::<Loss>(), Ok(Loss::Trivial));
        assert!(
            "huber"
                .parse::<Loss>()
                .unwrap_err()
                .contains("needs a scale")
        );
        assert!("huber:-1".parse::<Loss>().is_err());
        assert!("l3:1".parse::<Loss>().unwrap_err().contains("unknown loss"));
        for l in ALL {
            assert_eq!(l.to_string().parse::<Loss>(), Ok(l));
        }
    }
}
