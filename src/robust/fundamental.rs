//! Robust estimation of the fundamental matrix: LO-RANSAC over seven- (or eight-) point
//! samples, local optimization and a final refinement that minimize the Sampson error over a
//! rank-2 parameterization of `F`.
//!
//! All work happens in image coordinates translated to each image's centroid and scaled by
//! one common factor `s` (mean distance `sqrt(2)` over both images). A common scale keeps the
//! Sampson distance a distance (it is invariant to translations and scales with `s`), so the
//! threshold and the cost are those of pixels times `s`.
//!
//! # Example
//!
//! ```
//! use gcpose::geometry::fundamental::{normalized, sampson_squared};
//! use gcpose::nalgebra::{SVector, Vector2};
//! use gcpose::robust::fundamental::{
//!     FundamentalOptions, FundamentalRefineReport, Rank2Fundamental, SampleSolver,
//!     estimate_fundamental_with, refine_fundamental, sampson_residual_and_gradient,
//! };
//! use gcpose::robust::ransac::RansacOptions;
//! use gcpose::synth::scene::ReferenceScene;
//!
//! let m = ReferenceScene::standard(1).pair(0, 1);
//! let eight = FundamentalOptions { solver: SampleSolver::EightPoint, ..FundamentalOptions::default() };
//! assert!(eight.validate().is_ok());
//! assert!(FundamentalOptions { lo_points: 3, ..eight.clone() }.validate().is_err());
//! let (f, report) = estimate_fundamental_with(&m.x1, &m.x2, &RansacOptions::default(), &eight)?;
//! let good = m.bad.iter().filter(|b| !**b).count();
//! assert!(report.num_inliers >= good * 9 / 10);
//! // Refinement on the clean matches lowers the Sampson cost to about zero.
//! let (g, r): (_, FundamentalRefineReport) = refine_fundamental(&f, &m.clean1, &m.clean2, None, 50)?;
//! assert!(r.final_cost <= r.initial_cost && r.final_cost < 1e-6); // px², over every match
//! assert!((g.norm() - 1.0).abs() < 1e-12);
//! // The signed Sampson residual squares to the Sampson distance; its gradient is d r / d F.
//! let (x1, x2) = (m.x1[3], m.x2[3] + Vector2::new(0.0, 2.0));
//! let (res, grad) = sampson_residual_and_gradient(&g, &x1, &x2).expect("off both epipoles");
//! assert!((res * res - sampson_squared(&g, &x1, &x2)).abs() < 1e-9 * res * res);
//! // Entries of a pixel F differ by orders of magnitude: the step is relative to the entry.
//! let h = 1e-5 * g[(0, 1)].abs();
//! let mut up = g;
//! up[(0, 1)] += h;
//! let mut down = g;
//! down[(0, 1)] -= h;
//! let fd = (sampson_residual_and_gradient(&up, &x1, &x2).unwrap().0 - sampson_residual_and_gradient(&down, &x1, &x2).unwrap().0) / (2.0 * h);
//! assert!((grad[(0, 1)] - fd).abs() < 1e-6 * grad[(0, 1)].abs(), "{} vs {fd}", grad[(0, 1)]);
//! // The rank-2 manifold: its matrix is F (up to scale), and `jacobian` is d F / d δ.
//! let rank2 = Rank2Fundamental::from_matrix(&g);
//! assert!((normalized(&rank2.matrix()) - normalized(&g)).norm() < 1e-9);
//! let mut d = SVector::<f64, 7>::zeros();
//! d[6] = 1e-6;
//! let fd = (rank2.plus(&d).matrix() - rank2.plus(&-d).matrix()) / 2e-6;
//! assert!((rank2.jacobian()[6] - fd).norm() < 1e-8);
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::ransac::{Estimator, RansacOptions, RansacReport, ransac};
use crate::camera::so3;
use crate::geometry::eight_point::fundamental_8pt;
use crate::geometry::fundamental::{normalized, sampson_squared};
use crate::geometry::normalize::{apply, similarity};
use crate::geometry::seven_point::fundamental_7pt;
use crate::{Error, Result};
use nalgebra::{Matrix3, SMatrix, SVector, Vector2, Vector3};

/// The minimal solver that generates RANSAC hypotheses.
///
/// Example: [the module's](crate::robust::fundamental#example).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SampleSolver {
    /// Seven-point samples, up to three `F` each ([`fundamental_7pt`]). The default.
    SevenPoint,
    /// Eight-point samples, one `F` each ([`fundamental_8pt`]).
    EightPoint,
}

/// Settings of [`estimate_fundamental_with`] beyond the RANSAC loop.
///
/// Example: [the module's](crate::robust::fundamental#example).
#[derive(Clone, Debug, PartialEq)]
pub struct FundamentalOptions {
    /// Hypothesis generator. Default [`SampleSolver::SevenPoint`].
    pub solver: SampleSolver,
    /// Levenberg-Marquardt iterations of each local optimization: truncated Sampson cost
    /// (inliers re-selected every iteration) from a new best model. Default 4.
    pub lo_iterations: usize,
    /// Correspondences the local optimization uses at most (an evenly strided subset, so it
    /// costs a bounded pass whatever the data size; the final refinement uses all). Default
    /// 2000.
    pub lo_points: usize,
    /// Levenberg-Marquardt iterations at most in the final refinement (truncated Sampson error
    /// over all correspondences, inliers re-evaluated every iteration). Default 50.
    pub final_iterations: usize,
}

impl Default for FundamentalOptions {
    fn default() -> Self {
        Self {
            solver: SampleSolver::SevenPoint,
            lo_iterations: 4,
            lo_points: 2000,
            final_iterations: 50,
        }
    }
}

impl FundamentalOptions {
    /// `Err(Invalid)` naming the field when a setting is out of range.
    ///
    /// Example: [the module's](crate::robust::fundamental#example).
    pub fn validate(&self) -> Result<()> {
        if self.lo_points < 8 {
            return Err(Error::Invalid(format!(
                "fundamental: lo_points must be >= 8, got {}",
                self.lo_points
            )));
        }
        Ok(())
    }
}

/// `F` from pixel correspondences (`x2^T F x1 = 0`) by [`estimate_fundamental_with`] with
/// default [`FundamentalOptions`].
///
/// # Examples
///
/// Matches of two views with 2 px noise and 10% outliers per view; `examples/sfm_pipeline.rs`
/// (step 2, run by `tests/sfm_pipeline_example.rs`) does the same on the Pose2Sim demo's
/// keypoints.
///
/// ```
/// use gcpose::robust::fundamental::estimate_fundamental;
/// use gcpose::robust::ransac::RansacOptions;
/// use gcpose::synth::scene::ReferenceScene;
/// let m = ReferenceScene::standard(1).pair(0, 1);
/// let (f, report) = estimate_fundamental(&m.x1, &m.x2, &RansacOptions::default())?;
/// assert!((f.norm() - 1.0).abs() < 1e-12);
/// // Most good matches are inliers, and few outliers are.
/// let kept = |bad: bool| (0..m.bad.len()).filter(|&i| report.inlier_mask[i] && m.bad[i] == bad).count();
/// let good = m.bad.iter().filter(|b| !**b).count();
/// assert!(kept(false) >= good * 9 / 10);
/// assert!(kept(true) * 4 < m.bad.len() - good);
/// # Ok::<(), gcpose::Error>(())
/// ```
pub fn estimate_fundamental(
    x1: &[Vector2<f64>],
    x2: &[Vector2<f64>],
    opts: &RansacOptions,
) -> Result<(Matrix3<f64>, RansacReport)> {
    estimate_fundamental_with(x1, x2, opts, &FundamentalOptions::default())
}

/// `F` from pixel correspondences (`x2^T F x1 = 0`) with outliers: LO-RANSAC with MSAC scoring
/// on the Sampson distance (threshold `opts.threshold` px), local optimization of each new
/// best model by Levenberg-Marquardt on the truncated Sampson cost over an evenly strided
/// subset of at most `fopts.lo_points` correspondences (inliers re-selected every
/// iteration), then a final
/// refinement minimizing the truncated Sampson cost `sum_i min(d_i², τ²)` over all
/// correspondences ([`refine_fundamental`]). `F` is returned with unit norm
/// ([`normalized`]); the report's mask, inlier count and score (px²) are those of the
/// returned `F`, its iteration and LO counts those of the RANSAC loop.
///
/// Errors: `Invalid` for slices of different lengths, non-finite points or invalid options;
/// `Degenerate` with fewer correspondences than a sample, coincident points, or when no
/// sample yields a model.
///
/// Example: [the module's](crate::robust::fundamental#example).
pub fn estimate_fundamental_with(
    x1: &[Vector2<f64>],
    x2: &[Vector2<f64>],
    opts: &RansacOptions,
    fopts: &FundamentalOptions,
) -> Result<(Matrix3<f64>, RansacReport)> {
    opts.validate()?;
    fopts.validate()?;
    let frame = Frame::new(x1, x2)?;
    let sample = match fopts.solver {
        SampleSolver::SevenPoint => 7,
        SampleSolver::EightPoint => 8,
    };
    if x1.len() < sample {
        return Err(Error::Degenerate(format!(
            "fundamental: {} correspondences, need at least {sample}",
            x1.len()
        )));
    }
    let scaled = RansacOptions {
        threshold: opts.threshold * frame.scale,
        ..opts.clone()
    };
    let stride = x1.len().div_ceil(fopts.lo_points);
    let est = FundamentalEstimator {
        x1: frame.apply(x1, 0),
        x2: frame.apply(x2, 1),
        solver: fopts.solver,
        lo_iterations: fopts.lo_iterations,
        lo_subset: (0..x1.len()).step_by(stride).collect(),
        tau_sq: scaled.threshold * scaled.threshold,
    };
    let (model, mut report) = ransac(&est, &scaled)?;
    let Some(f_n) = model else {
        return Err(Error::Degenerate(format!(
            "fundamental: no sample of {} correspondences gave a model ({:?})",
            x1.len(),
            report.termination
        )));
    };
    let tau_n = scaled.threshold * scaled.threshold;
    let all: Vec<usize> = (0..x1.len()).collect();
    let (f_n, _) = levenberg_marquardt(
        &f_n,
        &est.x1,
        &est.x2,
        &all,
        Some(tau_n),
        fopts.final_iterations,
    );
    let f = normalized(&frame.to_pixels(&f_n));
    let tau_sq = opts.threshold * opts.threshold;
    let mut score = 0.0;
    for (i, (a, b)) in x1.iter().zip(x2).enumerate() {
        let d2 = sampson_squared(&f, a, b);
        report.inlier_mask[i] = d2 < tau_sq;
        score += d2.min(tau_sq);
    }
    report.num_inliers = report.inlier_mask.iter().filter(|m| **m).count();
    report.score = score;
    Ok((f, report))
}

/// What [`refine_fundamental`] did.
///
/// Example: [the module's](crate::robust::fundamental#example).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FundamentalRefineReport {
    /// Truncated Sampson cost `sum_i min(d_i², τ²)` at the start, px².
    pub initial_cost: f64,
    /// The same cost at the end, px².
    pub final_cost: f64,
    /// Levenberg-Marquardt iterations run.
    pub iterations: usize,
}

/// Refines `F` by Levenberg-Marquardt on the Sampson distance over the rank-2 manifold
/// `F = U diag(cos θ, sin θ, 0) V^T` ([`Rank2Fundamental`]), minimizing the truncated cost
/// `sum_i min(d_i², τ²)` (`τ = threshold` px; `None` for plain least squares), whose
/// Gauss-Newton step is least squares on the current inliers. Returns the refined `F` (unit
/// norm) and the costs in px².
///
/// Errors: `Invalid` for slices of different lengths or non-finite points; `Degenerate` for
/// coincident points.
///
/// Example: [the module's](crate::robust::fundamental#example).
pub fn refine_fundamental(
    f: &Matrix3<f64>,
    x1: &[Vector2<f64>],
    x2: &[Vector2<f64>],
    threshold: Option<f64>,
    max_iterations: usize,
) -> Result<(Matrix3<f64>, FundamentalRefineReport)> {
    if let Some(t) = threshold.filter(|t| !(t.is_finite() && *t > 0.0)) {
        return Err(Error::Invalid(format!(
            "refine fundamental: threshold must be finite and > 0, got {t}"
        )));
    }
    let frame = Frame::new(x1, x2)?;
    let (y1, y2) = (frame.apply(x1, 0), frame.apply(x2, 1));
    let f_n = frame.to_normalized(f);
    let all: Vec<usize> = (0..x1.len()).collect();
    let tau = threshold.map(|t| (t * frame.scale).powi(2));
    let (g, mut rep) = levenberg_marquardt(&f_n, &y1, &y2, &all, tau, max_iterations);
    let s2 = frame.scale * frame.scale;
    rep.initial_cost /= s2;
    rep.final_cost /= s2;
    Ok((normalized(&frame.to_pixels(&g)), rep))
}

/// The signed Sampson residual `r = e / sqrt(d)` (`e = x2^T F x1`,
/// `d = (F x1)_1² + (F x1)_2² + (F^T x2)_1² + (F^T x2)_2²`; `r²` is
/// [`sampson_squared`]) and its gradient with respect to the entries of `F`:
/// `dr/dF_ij = (x2_i x1_j - (e/d) ([i<2] (F x1)_i x1_j + [j<2] (F^T x2)_j x2_i)) / sqrt(d)`.
/// `None` where `d = 0` (on both epipoles).
///
/// Example: [the module's](crate::robust::fundamental#example).
pub fn sampson_residual_and_gradient(
    f: &Matrix3<f64>,
    x1: &Vector2<f64>,
    x2: &Vector2<f64>,
) -> Option<(f64, Matrix3<f64>)> {
    let (h1, h2) = (x1.push(1.0), x2.push(1.0));
    let a = f * h1;
    let b = f.transpose() * h2;
    let e = h2.dot(&a);
    let d = a.x * a.x + a.y * a.y + b.x * b.x + b.y * b.y;
    if d.is_nan() || d <= 0.0 {
        return None;
    }
    let inv_sqrt = 1.0 / d.sqrt();
    let k = e / d;
    let ak = Vector3::new(a.x * k, a.y * k, 0.0);
    let bk = Vector3::new(b.x * k, b.y * k, 0.0);
    // (h2 - ak) h1^T - h2 bk^T, scaled by 1 / sqrt(d).
    let g = ((h2 - ak) * h1.transpose() - h2 * bk.transpose()) * inv_sqrt;
    Some((e * inv_sqrt, g))
}

/// A rank-2 fundamental matrix as `F = U diag(cos θ, sin θ, 0) V^T` with `U, V ∈ SO(3)`: seven
/// parameters for seven degrees of freedom, no scale gauge (Bartoli & Sturm 2004; PoseLib's
/// `FactorizedFundamentalMatrix`). Updates: `U' = U exp([δu]x)`, `V' = V exp([δv]x)`,
/// `θ' = θ + δθ`.
///
/// Example: [the module's](crate::robust::fundamental#example).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rank2Fundamental {
    /// Left singular vectors (a rotation).
    pub u: Matrix3<f64>,
    /// Right singular vectors (a rotation).
    pub v: Matrix3<f64>,
    /// `atan2(σ2, σ1)`.
    pub theta: f64,
}

impl Rank2Fundamental {
    /// The factorization of the nearest rank-2 matrix to `f` (scale dropped).
    ///
    /// Example: [the module's](crate::robust::fundamental#example).
    pub fn from_matrix(f: &Matrix3<f64>) -> Self {
        let svd = f.svd(true, true);
        let (u0, v_t0) = (svd.u.expect("computed"), svd.v_t.expect("computed"));
        let mut order = [0usize, 1, 2];
        order.sort_by(|&i, &j| svd.singular_values[j].total_cmp(&svd.singular_values[i]));
        let mut u = Matrix3::from_columns(&[
            u0.column(order[0]),
            u0.column(order[1]),
            u0.column(order[2]),
        ]);
        let mut v = Matrix3::from_columns(&[
            v_t0.row(order[0]).transpose(),
            v_t0.row(order[1]).transpose(),
            v_t0.row(order[2]).transpose(),
        ]);
        // The third singular vectors multiply σ3 = 0: their sign is free.
        if u.determinant() < 0.0 {
            u.column_mut(2).neg_mut();
        }
        if v.determinant() < 0.0 {
            v.column_mut(2).neg_mut();
        }
        let theta = svd.singular_values[order[1]].atan2(svd.singular_values[order[0]]);
        Self { u, v, theta }
    }

    /// `U diag(cos θ, sin θ, 0) V^T`.
    ///
    /// Example: [the module's](crate::robust::fundamental#example).
    pub fn matrix(&self) -> Matrix3<f64> {
        let (s, c) = self.theta.sin_cos();
        self.u.column(0) * self.v.column(0).transpose() * c
            + self.u.column(1) * self.v.column(1).transpose() * s
    }

    /// The update by `δ = [δu (3), δv (3), δθ]`.
    ///
    /// Example: [the module's](crate::robust::fundamental#example).
    pub fn plus(&self, delta: &SVector<f64, 7>) -> Self {
        Self {
            u: self.u * so3::exp(&Vector3::new(delta[0], delta[1], delta[2])),
            v: self.v * so3::exp(&Vector3::new(delta[3], delta[4], delta[5])),
            theta: self.theta + delta[6],
        }
    }

    /// `dF/dδ_k` at `δ = 0`: `U [e_k]x S V^T`, `-U S [e_k]x V^T`, `U diag(-sin θ, cos θ, 0) V^T`
    /// with `S = diag(cos θ, sin θ, 0)`.
    ///
    /// Example: [the module's](crate::robust::fundamental#example).
    pub fn jacobian(&self) -> [Matrix3<f64>; 7] {
        let (s, c) = self.theta.sin_cos();
        let sm = Matrix3::from_diagonal(&Vector3::new(c, s, 0.0));
        let vt = self.v.transpose();
        let mut out = [Matrix3::zeros(); 7];
        for k in 0..3 {
            let e = so3::hat(&Vector3::ith(k, 1.0));
            out[k] = self.u * e * sm * vt;
            out[3 + k] = -(self.u * sm * e * vt);
        }
        out[6] = self.u * Matrix3::from_diagonal(&Vector3::new(-s, c, 0.0)) * vt;
        out
    }
}

/// The similarity frame of the estimator: per-image centroids, one common scale.
struct Frame {
    t: [Matrix3<f64>; 2],
    scale: f64,
}

impl Frame {
    fn new(x1: &[Vector2<f64>], x2: &[Vector2<f64>]) -> Result<Self> {
        if x1.len() != x2.len() {
            return Err(Error::Invalid(format!(
                "fundamental: {} points in view 1 but {} in view 2",
                x1.len(),
                x2.len()
            )));
        }
        let bad = |p: &Vector2<f64>| !(p.x.is_finite() && p.y.is_finite());
        if let Some(i) = x1.iter().zip(x2).position(|(a, b)| bad(a) || bad(b)) {
            return Err(Error::Invalid(format!(
                "fundamental: correspondence {i} is not finite"
            )));
        }
        if x1.is_empty() {
            return Err(Error::Degenerate("fundamental: no correspondences".into()));
        }
        let n = x1.len() as f64;
        let c1 = x1.iter().sum::<Vector2<f64>>() / n;
        let c2 = x2.iter().sum::<Vector2<f64>>() / n;
        let mean = (x1.iter().map(|p| (p - c1).norm()).sum::<f64>()
            + x2.iter().map(|p| (p - c2).norm()).sum::<f64>())
            / (2.0 * n);
        if !(mean.is_finite() && mean > 0.0) {
            return Err(Error::Degenerate("fundamental: all points coincide".into()));
        }
        let scale = std::f64::consts::SQRT_2 / mean;
        Ok(Self {
            t: [similarity(scale, &c1), similarity(scale, &c2)],
            scale,
        })
    }

    fn apply(&self, x: &[Vector2<f64>], view: usize) -> Vec<Vector2<f64>> {
        x.iter().map(|p| apply(&self.t[view], p)).collect()
    }

    /// `F = T2^T F_n T1`.
    fn to_pixels(&self, f_n: &Matrix3<f64>) -> Matrix3<f64> {
        self.t[1].transpose() * f_n * self.t[0]
    }

    /// `F_n = T2^-T F T1^-1`.
    fn to_normalized(&self, f: &Matrix3<f64>) -> Matrix3<f64> {
        let inv = |t: &Matrix3<f64>| t.try_inverse().expect("similarity with scale > 0");
        normalized(&(inv(&self.t[1]).transpose() * f * inv(&self.t[0])))
    }
}

/// The RANSAC problem in the normalized frame.
struct FundamentalEstimator {
    x1: Vec<Vector2<f64>>,
    x2: Vec<Vector2<f64>>,
    solver: SampleSolver,
    lo_iterations: usize,
    /// Indices the local optimization runs on: every k-th datum, at most `LO_POINTS`.
    lo_subset: Vec<usize>,
    /// `τ²` in the normalized frame.
    tau_sq: f64,
}

impl Estimator for FundamentalEstimator {
    type Model = Matrix3<f64>;

    fn sample_size(&self) -> usize {
        match self.solver {
            SampleSolver::SevenPoint => 7,
            SampleSolver::EightPoint => 8,
        }
    }

    fn num_data(&self) -> usize {
        self.x1.len()
    }

    fn generate(&self, sample: &[usize], models: &mut Vec<Matrix3<f64>>) {
        match self.solver {
            SampleSolver::SevenPoint => {
                let a: [Vector2<f64>; 7] = std::array::from_fn(|k| self.x1[sample[k]]);
                let b: [Vector2<f64>; 7] = std::array::from_fn(|k| self.x2[sample[k]]);
                models.extend(fundamental_7pt(&a, &b));
            }
            SampleSolver::EightPoint => {
                let a: [Vector2<f64>; 8] = std::array::from_fn(|k| self.x1[sample[k]]);
                let b: [Vector2<f64>; 8] = std::array::from_fn(|k| self.x2[sample[k]]);
                if let Ok(f) = fundamental_8pt(&a, &b) {
                    models.push(f);
                }
            }
        }
    }

    fn residual_squared(&self, f: &Matrix3<f64>, i: usize) -> f64 {
        sampson_squared(f, &self.x1[i], &self.x2[i])
    }

    /// Truncated-Sampson Levenberg-Marquardt on `lo_subset` (inliers re-selected at every
    /// iteration, so the inliers of the starting model only decide whether to try).
    fn refine(&self, f: &Matrix3<f64>, inliers: &[usize]) -> Option<Matrix3<f64>> {
        if inliers.len() < 8 || self.lo_iterations == 0 {
            return None;
        }
        let (g, _) = levenberg_marquardt(
            f,
            &self.x1,
            &self.x2,
            &self.lo_subset,
            Some(self.tau_sq),
            self.lo_iterations,
        );
        Some(g)
    }
}

/// One pass over `idx` at `f`: the (truncated) cost `sum min(r², cap)`, and the Gauss-Newton
/// normal equations in the entries of `F` (column-major), `H9 = sum g g^T`, `g9 = sum r g`
/// over the points with `r² < cap`. Written out in scalars: this loop is the cost of every
/// refinement.
fn accumulate(
    f: &Matrix3<f64>,
    x1: &[Vector2<f64>],
    x2: &[Vector2<f64>],
    idx: &[usize],
    cap: f64,
) -> (f64, SMatrix<f64, 9, 9>, SVector<f64, 9>) {
    let mut h = [[0.0f64; 9]; 9];
    let mut gs = [0.0f64; 9];
    let mut c = 0.0;
    for &i in idx {
        let (p, q) = (&x1[i], &x2[i]);
        let h1 = [p.x, p.y, 1.0];
        let h2 = [q.x, q.y, 1.0];
        let a0 = f[(0, 0)] * h1[0] + f[(0, 1)] * h1[1] + f[(0, 2)];
        let a1 = f[(1, 0)] * h1[0] + f[(1, 1)] * h1[1] + f[(1, 2)];
        let a2 = f[(2, 0)] * h1[0] + f[(2, 1)] * h1[1] + f[(2, 2)];
        let b0 = f[(0, 0)] * h2[0] + f[(1, 0)] * h2[1] + f[(2, 0)];
        let b1 = f[(0, 1)] * h2[0] + f[(1, 1)] * h2[1] + f[(2, 1)];
        let e = h2[0] * a0 + h2[1] * a1 + a2;
        let d = a0 * a0 + a1 * a1 + b0 * b0 + b1 * b1;
        if d.is_nan() || d <= 0.0 {
            c += cap;
            continue;
        }
        let r2 = e * e / d;
        if r2 >= cap {
            c += cap;
            continue;
        }
        c += r2;
        let inv = 1.0 / d.sqrt();
        let r = e * inv;
        let k = e / d;
        // g_ij = ((h2_i - k [i<2] a_i) h1_j - k [j<2] b_j h2_i) / sqrt(d), stored at i + 3 j.
        let u = [(h2[0] - k * a0) * inv, (h2[1] - k * a1) * inv, h2[2] * inv];
        let w = [k * b0 * inv, k * b1 * inv, 0.0];
        let mut g = [0.0f64; 9];
        for j in 0..3 {
            for ii in 0..3 {
                g[ii + 3 * j] = u[ii] * h1[j] - w[j] * h2[ii];
            }
        }
        for m in 0..9 {
            gs[m] += r * g[m];
            for n in m..9 {
                h[m][n] += g[m] * g[n];
            }
        }
    }
    let h9 = SMatrix::<f64, 9, 9>::from_fn(|m, n| if m <= n { h[m][n] } else { h[n][m] });
    (c, h9, SVector::<f64, 9>::from(gs))
}

/// Levenberg-Marquardt on the (truncated) Sampson cost over `idx`, in whatever frame the points
/// are given; `F` returned with unit norm. Costs in that frame's units. Stops after
/// `max_iterations`, or when a step lowers the cost by less than `1e-10` relative.
fn levenberg_marquardt(
    f0: &Matrix3<f64>,
    x1: &[Vector2<f64>],
    x2: &[Vector2<f64>],
    idx: &[usize],
    tau_sq: Option<f64>,
    max_iterations: usize,
) -> (Matrix3<f64>, FundamentalRefineReport) {
    let cap = tau_sq.unwrap_or(f64::INFINITY);
    let mut p = Rank2Fundamental::from_matrix(f0);
    let mut f = p.matrix();
    let (mut c, mut h9, mut g9) = accumulate(&f, x1, x2, idx, cap);
    let initial_cost = c;
    let mut lambda = 1e-4;
    let mut iterations = 0;
    while iterations < max_iterations {
        iterations += 1;
        let jac = p.jacobian();
        let j = SMatrix::<f64, 9, 7>::from_fn(|r, k| jac[k].as_slice()[r]);
        let h = j.transpose() * h9 * j;
        let b = j.transpose() * g9;
        let mut accepted = false;
        while lambda < 1e10 {
            let mut damped = h;
            for k in 0..7 {
                damped[(k, k)] += lambda * h[(k, k)].max(1e-12);
            }
            let Some(delta) = damped.cholesky().map(|ch| -ch.solve(&b)) else {
                lambda *= 10.0;
                continue;
            };
            let cand = p.plus(&delta);
            let fc = cand.matrix();
            let (cc, hc, gc) = accumulate(&fc, x1, x2, idx, cap);
            if cc < c {
                let decrease = (c - cc) / c.max(f64::MIN_POSITIVE);
                (p, f, c, h9, g9) = (cand, fc, cc, hc, gc);
                lambda = (lambda * 0.1).max(1e-12);
                accepted = decrease > 1e-10;
                break;
            }
            lambda *= 10.0;
        }
        if !accepted {
            break;
        }
    }
    (
        normalized(&f),
        FundamentalRefineReport {
            initial_cost,
            final_cost: c,
            iterations,
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::fundamental::{from_projections, sampson};
    use crate::numdiff::assert_jacobian;
    use crate::synth::scene::{
        ReferenceScene, gaussian, person_cloud, project_pair, random_camera,
    };
    use nalgebra::{DMatrix, DVector};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn rms(v: &[f64]) -> f64 {
        (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
    }

    fn median(v: &[f64]) -> f64 {
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        s[s.len() / 2]
    }

    #[test]
    fn sampson_gradient_matches_central_differences() {
        let f = Matrix3::new(0.1, -0.3, 0.2, 0.4, 0.05, -0.6, -0.2, 0.7, 0.15);
        let (x1, x2) = (Vector2::new(0.3, -0.8), Vector2::new(-0.5, 0.4));
        let (_, g) = sampson_residual_and_gradient(&f, &x1, &x2).expect("d > 0");
        let fun = |v: &DVector<f64>| {
            let m = Matrix3::from_column_slice(v.as_slice());
            DVector::from_element(
                1,
                sampson_residual_and_gradient(&m, &x1, &x2)
                    .expect("d > 0")
                    .0,
            )
        };
        let analytic = DMatrix::from_row_slice(1, 9, g.as_slice());
        assert_jacobian(
            fun,
            &DVector::from_column_slice(f.as_slice()),
            &analytic,
            1e-7,
        );
        let (r, _) = sampson_residual_and_gradient(&f, &x1, &x2).expect("d > 0");
        assert!((r * r - sampson_squared(&f, &x1, &x2)).abs() < 1e-15);
    }

    #[test]
    fn fused_pass_matches_the_residual_and_gradient() {
        // `accumulate` writes the Sampson gradient out in scalars; it must agree with
        // `sampson_residual_and_gradient` (checked against central differences above), and
        // truncate at the cap.
        let f = Matrix3::new(0.1, -0.3, 0.2, 0.4, 0.05, -0.6, -0.2, 0.7, 0.15);
        let x1 = [
            Vector2::new(0.3, -0.8),
            Vector2::new(1.1, 0.2),
            Vector2::new(-0.4, 0.9),
        ];
        let x2 = [
            Vector2::new(-0.5, 0.4),
            Vector2::new(0.7, -1.2),
            Vector2::new(0.2, 0.3),
        ];
        let (mut h, mut g, mut c) = (
            SMatrix::<f64, 9, 9>::zeros(),
            SVector::<f64, 9>::zeros(),
            0.0,
        );
        let r2: Vec<f64> = (0..3)
            .map(|i| sampson_squared(&f, &x1[i], &x2[i]))
            .collect();
        let cap = (r2[0].max(r2[1]).max(r2[2]) + r2[0].min(r2[1]).min(r2[2])) / 2.0;
        for i in 0..3 {
            let (r, gr) = sampson_residual_and_gradient(&f, &x1[i], &x2[i]).expect("d > 0");
            if r * r < cap {
                let v = SVector::<f64, 9>::from_column_slice(gr.as_slice());
                h += v * v.transpose();
                g += v * r;
                c += r * r;
            } else {
                c += cap;
            }
        }
        let (c2, h2, g2) = accumulate(&f, &x1, &x2, &[0, 1, 2], cap);
        assert!((c - c2).abs() < 1e-14 && (h - h2).amax() < 1e-12 && (g - g2).amax() < 1e-12);
        assert!(h.amax() > 0.0 && c > r2.iter().cloned().fold(f64::INFINITY, f64::min));
    }

    #[test]
    fn rank2_jacobian_matches_central_differences() {
        let f = Matrix3::new(0.1, -0.3, 0.2, 0.4, 0.05, -0.6, -0.2, 0.7, 0.15);
        let p = Rank2Fundamental::from_matrix(&f);
        assert!(
            (normalized(&p.matrix())
                - normalized(&crate::geometry::fundamental::enforce_rank2(&f)))
            .amax()
                < 1e-12
        );
        let fun = |d: &DVector<f64>| {
            let m = p
                .plus(&SVector::<f64, 7>::from_column_slice(d.as_slice()))
                .matrix();
            DVector::from_column_slice(m.as_slice())
        };
        let jac = p.jacobian();
        let analytic = DMatrix::from_fn(9, 7, |r, k| jac[k].as_slice()[r]);
        assert_jacobian(fun, &DVector::zeros(7), &analytic, 1e-7);
    }

    #[test]
    fn refinement_converges_from_a_perturbed_start_and_keeps_the_truth() {
        let mut rng = ChaCha8Rng::seed_from_u64(0xF5_0001);
        let c1 = random_camera(&mut rng, "a", 1150.0);
        let c2 = random_camera(&mut rng, "b", 1000.0);
        let f_true = normalized(&from_projections(
            &c1.projection_matrix(),
            &c2.projection_matrix(),
        ));
        let (x1, x2) = project_pair(&c1, &c2, &person_cloud(&mut rng, 200));
        // Zero residual at the truth: refinement stays put.
        let (f, rep) = refine_fundamental(&f_true, &x1, &x2, None, 20).expect("valid");
        assert!(rep.initial_cost < 1e-16 && (f - f_true).amax() < 1e-9);
        // Perturbed start: back to the truth.
        let p = Rank2Fundamental::from_matrix(&f_true);
        let start = p
            .plus(&SVector::<f64, 7>::from_fn(|_, _| {
                2e-3 * gaussian(&mut rng)
            }))
            .matrix();
        let start_px = normalized(&start);
        let (f, rep) = refine_fundamental(&start_px, &x1, &x2, None, 50).expect("valid");
        assert!(
            rep.initial_cost > 1.0,
            "perturbation too small: {}",
            rep.initial_cost
        );
        assert!(rep.final_cost < 1e-12, "{rep:?}");
        assert!((f - f_true).amax() < 1e-7);
    }

    #[test]
    fn ransac_f_is_accurate_on_the_reference_scene_and_deterministic() {
        let scene = ReferenceScene::standard(0xF5_0002);
        let c = scene.pair(0, 1);
        let opts = RansacOptions::default();
        let (f, rep) = estimate_fundamental(&c.x1, &c.x2, &opts).expect("enough data");
        let clean: Vec<f64> = (0..c.x1.len())
            .filter(|&i| !c.bad[i])
            .map(|i| sampson(&f, &c.clean1[i], &c.clean2[i]))
            .collect();
        let (r, m) = (rms(&clean), median(&clean));
        eprintln!(
            "clean Sampson RMS {r:.4} px, median {m:.4} px, {rep:?}",
            rep = (
                rep.num_inliers,
                rep.iterations,
                rep.lo_runs,
                rep.termination
            )
        );
        assert!(r < 0.15, "clean RMS Sampson {r}");
        let good = c.bad.iter().filter(|b| !**b).count();
        assert!(rep.num_inliers > good * 9 / 10 && rep.num_inliers < good * 11 / 10);
        let (f2, rep2) = estimate_fundamental(&c.x1, &c.x2, &opts).expect("enough data");
        assert_eq!((f2, rep2), (f, rep));
    }

    #[test]
    fn eight_point_sampling_also_works() {
        let scene = ReferenceScene::standard(0xF5_0003);
        let c = scene.pair(0, 1);
        let fopts = FundamentalOptions {
            solver: SampleSolver::EightPoint,
            ..Default::default()
        };
        let (f, _) =
            estimate_fundamental_with(&c.x1, &c.x2, &RansacOptions::default(), &fopts).expect("ok");
        let clean: Vec<f64> = (0..c.x1.len())
            .filter(|&i| !c.bad[i])
            .map(|i| sampson(&f, &c.clean1[i], &c.clean2[i]))
            .collect();
        assert!(rms(&clean) < 0.15, "{}", rms(&clean));
    }

    #[test]
    fn bad_input_is_an_error() {
        let p = vec![Vector2::new(1.0, 2.0); 6];
        let o = RansacOptions::default();
        assert!(matches!(
            estimate_fundamental(&p, &p, &o),
            Err(Error::Degenerate(_))
        ));
        let q = vec![Vector2::new(1.0, 2.0); 9];
        assert!(matches!(
            estimate_fundamental(&q, &p, &o),
            Err(Error::Invalid(_))
        ));
        assert!(matches!(
            estimate_fundamental(&q, &q, &o),
            Err(Error::Degenerate(_))
        ));
        let mut r = q.clone();
        r[0].x = f64::NAN;
        assert!(matches!(
            estimate_fundamental(&r, &q, &o),
            Err(Error::Invalid(_))
        ));
    }
}
