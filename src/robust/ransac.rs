//! Generic RANSAC with MSAC scoring, adaptive stopping and local optimization (LO-RANSAC).
//!
//! References: Fischler & Bolles 1981 (RANSAC); Torr & Zisserman 2000 (MSAC: the truncated
//! quadratic cost `sum_i min(r_i², τ²)`); Chum, Matas & Kittler 2003 (LO-RANSAC); the estimator
//! contract follows PoseLib's `ransac_impl.h`, written here as a trait.
//!
//! # Example
//!
//! ```
//! use gcpose::robust::ransac::{Estimator, RansacOptions, RansacReport, Termination, adaptive_iterations, inlier_mask, msac_score, ransac};
//!
//! /// Points on the line `y = a x + b`, a fifth of them gross outliers.
//! struct Line(Vec<[f64; 2]>);
//!
//! impl Estimator for Line {
//!     type Model = [f64; 2];
//!     fn sample_size(&self) -> usize {
//!         2
//!     }
//!     fn num_data(&self) -> usize {
//!         self.0.len()
//!     }
//!     fn generate(&self, s: &[usize], models: &mut Vec<[f64; 2]>) {
//!         let ([x0, y0], [x1, y1]) = (self.0[s[0]], self.0[s[1]]);
//!         if (x1 - x0).abs() > 1e-12 {
//!             let a = (y1 - y0) / (x1 - x0);
//!             models.push([a, y0 - a * x0]);
//!         }
//!     }
//!     fn residual_squared(&self, [a, b]: &[f64; 2], i: usize) -> f64 {
//!         let [x, y] = self.0[i];
//!         (y - a * x - b).powi(2)
//!     }
//!     fn refine(&self, m: &[f64; 2], _inliers: &[usize]) -> Option<[f64; 2]> {
//!         Some(*m)
//!     }
//! }
//!
//! let line = Line((0..100).map(|i| {
//!     let x = i as f64;
//!     [x, if i % 5 == 0 { 500.0 - x } else { 2.0 * x + 1.0 }]
//! }).collect());
//! let opts = RansacOptions { threshold: 0.5, ..RansacOptions::default() };
//! assert!(opts.validate().is_ok());
//! let (model, report): (Option<[f64; 2]>, RansacReport) = ransac(&line, &opts)?;
//! let [a, b] = model.expect("a line");
//! assert!((a - 2.0).abs() < 1e-9 && (b - 1.0).abs() < 1e-9);
//! assert_eq!(report.num_inliers, 80);
//! assert_eq!(report.termination, Termination::Confident);
//! assert!(report.inlier_indices().iter().all(|i| i % 5 != 0));
//! assert_eq!(inlier_mask(&line, &[a, b], 0.25), (report.inlier_mask.clone(), 80));
//! // MSAC: each outlier costs τ², each exact inlier nothing.
//! assert!((msac_score(&line, &[a, b], 0.25, f64::INFINITY) - 20.0 * 0.25).abs() < 1e-9);
//! // More inliers, fewer samples needed.
//! assert!(adaptive_iterations(0.8, 2, 0.999) < adaptive_iterations(0.5, 2, 0.999));
//! # Ok::<(), gcpose::Error>(())
//! ```

use crate::{Error, Result};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// What RANSAC needs from a problem. Data are addressed by index `0..num_data()`.
///
/// Example: [the module's](crate::robust::ransac#example).
pub trait Estimator {
    /// The model (for example a fundamental matrix).
    type Model: Clone;
    /// Number of data in a minimal sample.
    fn sample_size(&self) -> usize;
    /// Number of data.
    fn num_data(&self) -> usize;
    /// Pushes every model consistent with the sample (distinct indices, `sample_size()` of
    /// them) into `models`, which the caller has cleared; pushes nothing for a degenerate
    /// sample.
    fn generate(&self, sample: &[usize], models: &mut Vec<Self::Model>);
    /// Squared residual of datum `i` under `model`, in the units of the threshold squared.
    fn residual_squared(&self, model: &Self::Model, i: usize) -> f64;
    /// Local optimization: a better model near `model`, whose inliers (more than a minimal
    /// sample) are `inliers`; for example least squares on them, or an iteratively
    /// reweighted fit that re-selects inliers as it goes. `None` if it fails. RANSAC keeps the
    /// result only if its MSAC score is lower.
    fn refine(&self, model: &Self::Model, inliers: &[usize]) -> Option<Self::Model>;
}

/// RANSAC settings.
///
/// Example: [the module's](crate::robust::ransac#example).
#[derive(Clone, Debug, PartialEq)]
pub struct RansacOptions {
    /// Inlier threshold `τ` on the residual (for `F`: the Sampson distance, px). Default 6 px:
    /// three standard deviations of the Sampson distance under 2 px keypoint noise (the
    /// Sampson distance of a correspondence with isotropic noise `σ` per coordinate is
    /// distributed as `|N(0, σ²)|`). Set it to about three times the keypoint noise.
    pub threshold: f64,
    /// Probability of drawing at least one all-inlier sample, for the adaptive number of
    /// iterations `N = log(1 - p) / log(1 - w^s)` (`w` the best inlier ratio, `s` the sample
    /// size). Default 0.999.
    pub confidence: f64,
    /// Iterations (samples) drawn at least. Default 20.
    pub min_iterations: usize,
    /// Iterations drawn at most. Default 10 000.
    pub max_iterations: usize,
    /// Seed of the `ChaCha8Rng` sampler: same seed and data, same result. Default 0.
    pub seed: u64,
    /// Run local optimization ([`Estimator::refine`] on the inliers) whenever a sample gives a
    /// new best model. Default true.
    pub local_optimization: bool,
    /// Rounds of local optimization per new best model: refine, re-score, repeat while the
    /// score improves. Default 2.
    pub lo_rounds: usize,
}

impl Default for RansacOptions {
    fn default() -> Self {
        Self {
            threshold: 6.0,
            confidence: 0.999,
            min_iterations: 20,
            max_iterations: 10_000,
            seed: 0,
            local_optimization: true,
            lo_rounds: 2,
        }
    }
}

impl RansacOptions {
    /// `Err(Invalid)` naming the field when a setting is out of range.
    ///
    /// Example: [the module's](crate::robust::ransac#example).
    pub fn validate(&self) -> Result<()> {
        if !(self.threshold.is_finite() && self.threshold > 0.0) {
            return Err(Error::Invalid(format!(
                "ransac: threshold must be finite and > 0, got {}",
                self.threshold
            )));
        }
        if !(self.confidence > 0.0 && self.confidence < 1.0) {
            return Err(Error::Invalid(format!(
                "ransac: confidence must lie in (0, 1), got {}",
                self.confidence
            )));
        }
        if self.max_iterations == 0 || self.min_iterations > self.max_iterations {
            return Err(Error::Invalid(format!(
                "ransac: need 0 < max_iterations ({}) and min_iterations ({}) <= max_iterations",
                self.max_iterations, self.min_iterations
            )));
        }
        Ok(())
    }
}

/// Why RANSAC stopped.
///
/// Example: [the module's](crate::robust::ransac#example).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Termination {
    /// The adaptive number of iterations for the requested confidence was reached.
    Confident,
    /// `max_iterations` were drawn before reaching the requested confidence.
    MaxIterations,
    /// Fewer data than a minimal sample: nothing was tried.
    TooFewData,
    /// No sample produced a model.
    NoModel,
}

/// Statistics returned with the model.
///
/// Example: [the module's](crate::robust::ransac#example).
#[derive(Clone, Debug, PartialEq)]
pub struct RansacReport {
    /// `inlier_mask[i]`: datum `i` has `r_i < τ` under the returned model.
    pub inlier_mask: Vec<bool>,
    /// Number of inliers.
    pub num_inliers: usize,
    /// MSAC score `sum_i min(r_i², τ²)` of the returned model (lower is better).
    pub score: f64,
    /// Samples drawn.
    pub iterations: usize,
    /// Local optimizations run (calls to [`Estimator::refine`] in the loop).
    pub lo_runs: usize,
    /// Why the loop stopped.
    pub termination: Termination,
}

impl RansacReport {
    /// The indices of the inliers, ascending.
    ///
    /// Example: [the module's](crate::robust::ransac#example).
    pub fn inlier_indices(&self) -> Vec<usize> {
        inliers_of(&self.inlier_mask)
    }

    fn empty(n: usize, termination: Termination) -> Self {
        Self {
            inlier_mask: vec![false; n],
            num_inliers: 0,
            score: f64::INFINITY,
            iterations: 0,
            lo_runs: 0,
            termination,
        }
    }
}

fn inliers_of(mask: &[bool]) -> Vec<usize> {
    mask.iter()
        .enumerate()
        .filter_map(|(i, m)| m.then_some(i))
        .collect()
}

/// MSAC score `sum_i min(r_i², τ²)` of `model`, or `f64::INFINITY` as soon as the partial sum
/// exceeds `bail` (the model cannot beat the best one).
///
/// Example: [the module's](crate::robust::ransac#example).
pub fn msac_score<E: Estimator>(est: &E, model: &E::Model, tau_sq: f64, bail: f64) -> f64 {
    let n = est.num_data();
    let mut score = 0.0;
    let mut i = 0;
    while i < n {
        let end = (i + 256).min(n);
        for j in i..end {
            score += est.residual_squared(model, j).min(tau_sq);
        }
        if score > bail {
            return f64::INFINITY;
        }
        i = end;
    }
    score
}

/// Inlier mask (`r_i² < τ²`) and count of `model`.
///
/// Example: [the module's](crate::robust::ransac#example).
pub fn inlier_mask<E: Estimator>(est: &E, model: &E::Model, tau_sq: f64) -> (Vec<bool>, usize) {
    let mask: Vec<bool> = (0..est.num_data())
        .map(|i| est.residual_squared(model, i) < tau_sq)
        .collect();
    let count = mask.iter().filter(|m| **m).count();
    (mask, count)
}

/// The number of samples that gives `confidence` of one all-inlier sample of size `s` when a
/// fraction `w` of the data are inliers: `log(1 - p) / log(1 - w^s)`.
///
/// Example: [the module's](crate::robust::ransac#example).
pub fn adaptive_iterations(w: f64, s: usize, confidence: f64) -> usize {
    let ws = w.clamp(0.0, 1.0).powi(s as i32);
    if ws >= 1.0 {
        return 0;
    }
    if ws <= 0.0 {
        return usize::MAX;
    }
    let n = (1.0 - confidence).ln() / (1.0 - ws).ln();
    if n.is_finite() {
        n.ceil().max(0.0) as usize
    } else {
        usize::MAX
    }
}

/// Draws `k` distinct indices of `0..n` into `out` (rejection sampling; `k` is small).
fn draw_sample(rng: &mut ChaCha8Rng, n: usize, k: usize, out: &mut Vec<usize>) {
    out.clear();
    while out.len() < k {
        let i = rng.random_range(0..n);
        if !out.contains(&i) {
            out.push(i);
        }
    }
}

/// LO-RANSAC with MSAC scoring. Draws minimal samples with a `ChaCha8Rng` seeded from
/// `opts.seed`, scores every model by `sum_i min(r_i², τ²)` (with early bail-out), and on each
/// new best model runs up to `opts.lo_rounds` rounds of [`Estimator::refine`] on its inliers.
/// Stops after `max(min_iterations, min(N, max_iterations))` samples, `N` from
/// [`adaptive_iterations`] on the best inlier ratio. Returns the best model (if any) and the
/// report; never panics on small inputs (see [`Termination::TooFewData`]).
///
/// Errors: `Invalid` from [`RansacOptions::validate`].
///
/// Example: [the module's](crate::robust::ransac#example).
pub fn ransac<E: Estimator>(
    est: &E,
    opts: &RansacOptions,
) -> Result<(Option<E::Model>, RansacReport)> {
    opts.validate()?;
    let n = est.num_data();
    let s = est.sample_size();
    if n < s || s == 0 {
        return Ok((None, RansacReport::empty(n, Termination::TooFewData)));
    }
    let tau_sq = opts.threshold * opts.threshold;
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let mut sample = Vec::with_capacity(s);
    let mut models = Vec::with_capacity(4);
    let mut best: Option<E::Model> = None;
    let mut best_score = f64::INFINITY;
    let mut best_inliers = 0usize;
    let mut needed = opts.max_iterations;
    let mut iterations = 0;
    let mut lo_runs = 0;
    while iterations < opts.max_iterations.min(needed.max(opts.min_iterations)) {
        iterations += 1;
        draw_sample(&mut rng, n, s, &mut sample);
        models.clear();
        est.generate(&sample, &mut models);
        let mut improved = false;
        for m in models.drain(..) {
            let score = msac_score(est, &m, tau_sq, best_score);
            if score < best_score {
                best_score = score;
                best = Some(m);
                improved = true;
            }
        }
        if !improved {
            continue;
        }
        let (mut mask, mut count) = inlier_mask(est, best.as_ref().expect("just set"), tau_sq);
        if opts.local_optimization {
            for _ in 0..opts.lo_rounds {
                if count <= s {
                    break;
                }
                lo_runs += 1;
                let current = best.as_ref().expect("just set");
                let Some(refined) = est.refine(current, &inliers_of(&mask)) else {
                    break;
                };
                let score = msac_score(est, &refined, tau_sq, best_score);
                if score >= best_score {
                    break;
                }
                best_score = score;
                (mask, count) = inlier_mask(est, &refined, tau_sq);
                best = Some(refined);
            }
        }
        if count > best_inliers {
            best_inliers = count;
            needed = adaptive_iterations(count as f64 / n as f64, s, opts.confidence);
        }
    }
    let Some(model) = best else {
        let mut r = RansacReport::empty(n, Termination::NoModel);
        r.iterations = iterations;
        return Ok((None, r));
    };
    let (inlier_mask, num_inliers) = inlier_mask(est, &model, tau_sq);
    let termination = if iterations >= opts.max_iterations && needed > opts.max_iterations {
        Termination::MaxIterations
    } else {
        Termination::Confident
    };
    Ok((
        Some(model),
        RansacReport {
            inlier_mask,
            num_inliers,
            score: best_score,
            iterations,
            lo_runs,
            termination,
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::scene::gaussian;

    /// Line fitting `y = a x + b` from two points: the smallest estimator that exercises the
    /// whole loop.
    struct Line {
        pts: Vec<(f64, f64)>,
    }

    impl Estimator for Line {
        type Model = (f64, f64);
        fn sample_size(&self) -> usize {
            2
        }
        fn num_data(&self) -> usize {
            self.pts.len()
        }
        fn generate(&self, sample: &[usize], models: &mut Vec<(f64, f64)>) {
            let (p, q) = (self.pts[sample[0]], self.pts[sample[1]]);
            if (q.0 - p.0).abs() > 1e-12 {
                let a = (q.1 - p.1) / (q.0 - p.0);
                models.push((a, p.1 - a * p.0));
            }
        }
        fn residual_squared(&self, m: &(f64, f64), i: usize) -> f64 {
            let (x, y) = self.pts[i];
            (y - m.0 * x - m.1).powi(2)
        }
        fn refine(&self, _: &(f64, f64), inliers: &[usize]) -> Option<(f64, f64)> {
            // Least squares on the inliers.
            let n = inliers.len() as f64;
            let (sx, sy, sxx, sxy) = inliers.iter().fold((0.0, 0.0, 0.0, 0.0), |a, &i| {
                let (x, y) = self.pts[i];
                (a.0 + x, a.1 + y, a.2 + x * x, a.3 + x * y)
            });
            let a = (n * sxy - sx * sy) / (n * sxx - sx * sx);
            Some((a, (sy - a * sx) / n))
        }
    }

    fn line_data(seed: u64) -> Line {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let pts = (0..500)
            .map(|i| {
                let x = i as f64 / 50.0;
                if i % 3 == 0 {
                    (x, rng.random_range(-20.0..20.0))
                } else {
                    (x, 0.5 * x - 1.0 + 0.01 * gaussian(&mut rng))
                }
            })
            .collect();
        Line { pts }
    }

    #[test]
    fn ransac_fits_a_line_through_a_third_of_outliers_deterministically() {
        let est = line_data(0x5A_0001);
        let opts = RansacOptions {
            threshold: 0.05,
            ..Default::default()
        };
        let (m, rep) = ransac(&est, &opts).expect("valid options");
        let (a, b) = m.expect("a model");
        assert!((a - 0.5).abs() < 1e-3 && (b + 1.0).abs() < 1e-2, "{a} {b}");
        assert!(
            rep.num_inliers >= 320 && rep.num_inliers <= 340,
            "{}",
            rep.num_inliers
        );
        assert_eq!(rep.termination, Termination::Confident);
        assert!(rep.lo_runs >= 1);
        assert_eq!(rep.inlier_indices().len(), rep.num_inliers);
        let (m2, rep2) = ransac(&est, &opts).expect("valid options");
        assert_eq!((m2, rep2), (Some((a, b)), rep));
    }

    #[test]
    fn too_few_data_and_bad_options_are_outcomes_not_panics() {
        let est = Line {
            pts: vec![(0.0, 1.0)],
        };
        let (m, rep) = ransac(&est, &RansacOptions::default()).expect("valid");
        assert!(m.is_none() && rep.termination == Termination::TooFewData);
        let bad = RansacOptions {
            confidence: 1.0,
            ..Default::default()
        };
        assert!(matches!(ransac(&est, &bad), Err(Error::Invalid(_))));
        let bad = RansacOptions {
            threshold: -1.0,
            ..Default::default()
        };
        assert!(bad.validate().is_err());
        let bad = RansacOptions {
            min_iterations: 5,
            max_iterations: 4,
            ..Default::default()
        };
        assert!(bad.validate().is_err());
        assert!(RansacOptions::default().validate().is_ok());
    }

    #[test]
    fn adaptive_iterations_follow_the_formula() {
        // w = 0.5, s = 2, p = 0.99: log(0.01) / log(0.75) = 16.008 -> 17.
        assert_eq!(adaptive_iterations(0.5, 2, 0.99), 17);
        assert_eq!(adaptive_iterations(1.0, 7, 0.99), 0);
        assert_eq!(adaptive_iterations(0.0, 7, 0.99), usize::MAX);
    }

    #[test]
    fn max_iterations_is_reported() {
        let est = line_data(0x5A_0002);
        let opts = RansacOptions {
            threshold: 1e-9,
            min_iterations: 1,
            max_iterations: 7,
            ..Default::default()
        };
        let (_, rep) = ransac(&est, &opts).expect("valid");
        assert_eq!(
            (rep.iterations, rep.termination),
            (7, Termination::MaxIterations)
        );
    }
}
