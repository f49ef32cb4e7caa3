//! Rotation averaging by the chordal semidefinite relaxation (Eriksson et al., "Rotation
//! averaging and strong duality", CVPR 2018), solved in pure Rust by their row-block coordinate
//! descent and certified by the dual.
//!
//! Given relative rotations `R_ij` with `R_j ≈ R_ij R_i` (world-to-camera rotations), the
//! chordal problem `min Σ w_ij ||R_j - R_ij R_i||_F²` over SO(3)^n equals
//! `max Σ w_ij tr(R_ij Y_ij)` over `Y = [R_1; …; R_n][R_1; …; R_n]^T` (so `Y_ij = R_i R_j^T`).
//! Dropping `rank Y = 3` leaves the SDP `Y ⪰ 0, Y_ii = I_3`. The stages:
//!
//! 1. solve the SDP (`chordal_bcd`; Clarabel's interior point under the
//!    `sdp-clarabel` feature, `average_rotations_clarabel`);
//! 2. round `Y` to SO(3)^n from its three leading eigenvectors;
//! 3. polish the rotations by block coordinate ascent on SO(3)^n (each block the Procrustes
//!    maximizer given the others), which only raises the objective and makes the rounded point
//!    stationary to machine precision;
//! 4. certify them with the dual (`chordal_certificate`): with `Λ_i` from the KKT
//!    condition `(Λ - C) Y = 0`, `λ_min(Λ - C) >= -ε` proves the rotations are the global
//!    optimum of the chordal problem (the relaxation is tight), and in every case
//!    `3n max(0, -λ_min) / 2` bounds how far their cost can be above the optimum.
//!
//! # Example
//!
//! Exact relative rotations of a ring of five cameras are averaged back to the rig, up to the
//! gauge `R_0 = I`, with a certificate of global optimality:
//!
//! ```
//! use gcpose::global::rotation_averaging::{
//!     RelativeRotation, RotationAveragingOptions, RotationAveragingReport, average_rotations, average_rotations_with,
//! };
//! use gcpose::nalgebra::Vector3;
//! use gcpose::rigs::{Lens, ring};
//!
//! let rig = ring(5, 4.0, 1.5, &Vector3::new(0.0, 0.0, 1.0), &Lens::default())?;
//! let r: Vec<_> = rig.cameras.iter().map(|c| c.pose.r).collect();
//! let rels: Vec<RelativeRotation> = (0..5)
//!     .flat_map(|i| (i + 1..5).map(move |j| (i, j)))
//!     .map(|(i, j)| RelativeRotation { i, j, r: rig.cameras[i].pose.relative_to(&rig.cameras[j].pose).r, weight: 1.0 })
//!     .collect();
//! let (avg, report): (_, RotationAveragingReport) = average_rotations(5, &rels)?;
//! for i in 0..5 {
//!     assert!((avg[i] - r[i] * r[0].transpose()).norm() < 1e-8);
//! }
//! assert!(report.tight && report.residuals_deg.iter().all(|d| *d < 1e-6));
//! let opts = RotationAveragingOptions { max_sweeps: 0, ..RotationAveragingOptions::default() };
//! assert!(opts.validate().is_err() && average_rotations_with(5, &rels, &opts).is_err());
//! // Camera 4 linked to nobody: the view graph is not connected.
//! let few: Vec<RelativeRotation> = rels.iter().copied().filter(|x| x.j != 4).collect();
//! assert!(average_rotations(5, &few).is_err());
//! #[cfg(feature = "sdp-clarabel")]
//! {
//!     use gcpose::global::rotation_averaging::average_rotations_clarabel;
//!     let (reference, _) = average_rotations_clarabel(5, &rels, &RotationAveragingOptions::default())?;
//!     assert!((0..5).all(|i| (reference[i] - avg[i]).norm() < 1e-6));
//! }
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::chordal_bcd;
use super::chordal_certificate::{self, DualBound};
use crate::camera::so3;
use crate::{Error, Result};
use nalgebra::{DMatrix, Matrix3};
use serde::Serialize;
use std::time::Instant;

/// One relative rotation: `R_j ≈ r R_i`.
///
/// Example: [the module's](crate::global::rotation_averaging#example).
#[derive(Clone, Copy, Debug)]
pub struct RelativeRotation {
    /// First camera.
    pub i: usize,
    /// Second camera.
    pub j: usize,
    /// `R_ij` with `R_j = R_ij R_i` (the rotation of [`crate::camera::Pose::relative_to`]).
    pub r: Matrix3<f64>,
    /// Weight `w_ij > 0` (for example the pair's inlier count).
    pub weight: f64,
}

/// Options of [`average_rotations_with`].
///
/// Example: [the module's](crate::global::rotation_averaging#example).
#[derive(Clone, Copy, Debug)]
pub struct RotationAveragingOptions {
    /// Most sweeps of the SDP's block coordinate descent (one sweep updates every block column).
    /// Default 5000.
    pub max_sweeps: u32,
    /// The descent stops when a sweep raises the SDP objective by less than this, relative.
    /// Default `1e-13`.
    pub tolerance: f64,
    /// Most sweeps of the SO(3)^n polish after rounding. Default 10 000.
    pub max_polish_sweeps: u32,
    /// The polish stops when no rotation moves by more than this angle in a sweep, radians.
    /// Default `1e-12`.
    pub polish_tolerance: f64,
    /// The certificate holds when `λ_min(Λ - C) >= -certificate_tolerance · d_max`, with
    /// `d_max` the largest weighted degree of the view graph (the scale of `Λ - C`'s spectrum).
    /// Default `1e-8`.
    pub certificate_tolerance: f64,
}

impl Default for RotationAveragingOptions {
    fn default() -> Self {
        Self {
            max_sweeps: 5000,
            tolerance: 1e-13,
            max_polish_sweeps: 10_000,
            polish_tolerance: 1e-12,
            certificate_tolerance: 1e-8,
        }
    }
}

impl RotationAveragingOptions {
    /// Errors on zero sweep counts and on tolerances that are not finite and positive.
    ///
    /// Example: [the module's](crate::global::rotation_averaging#example).
    pub fn validate(&self) -> Result<()> {
        if self.max_sweeps == 0 || self.max_polish_sweeps == 0 {
            return Err(Error::Invalid(format!(
                "rotation averaging: max_sweeps ({}) and max_polish_sweeps ({}) must be positive",
                self.max_sweeps, self.max_polish_sweeps
            )));
        }
        for (name, v) in [
            ("tolerance", self.tolerance),
            ("polish_tolerance", self.polish_tolerance),
            ("certificate_tolerance", self.certificate_tolerance),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::Invalid(format!(
                    "rotation averaging: {name} must be finite and positive, got {v}"
                )));
            }
        }
        Ok(())
    }
}

/// What the rotation-averaging step reports.
///
/// Example: [the module's](crate::global::rotation_averaging#example).
#[derive(Clone, Debug, Serialize)]
pub struct RotationAveragingReport {
    /// The SDP solver: `block_coordinate` (the default) or `clarabel`.
    pub solver: String,
    /// The SDP solver's termination: `Converged` or `MaxSweeps` for the block coordinate
    /// descent, Clarabel's status otherwise.
    pub status: String,
    /// The SDP solver's iterations (sweeps of the block coordinate descent, or interior-point
    /// iterations).
    pub iterations: u32,
    /// Sweeps of the SO(3)^n polish after rounding.
    pub polish_sweeps: u32,
    /// The SDP objective at the solver's `Y` (`-Σ w tr(R_ij Y_ij)`, a lower bound on the
    /// chordal cost minus its constant, to the solver's accuracy).
    pub sdp_objective: f64,
    /// The dual gap of the solver's `Y`: `sdp_objective` minus the dual bound built from `Y`
    /// by the KKT condition. Near zero when the SDP is solved.
    pub sdp_duality_gap: f64,
    /// The same term evaluated at the returned rotations. Equal to `sdp_objective` (to solver
    /// accuracy) exactly when the relaxation is tight.
    pub rounded_objective: f64,
    /// The four largest eigenvalues of the solver's `Y`.
    pub top_eigenvalues: Vec<f64>,
    /// `λ4 / λ3` of `Y`: 0 for a rank-3 solution.
    pub rank_ratio: f64,
    /// `λ_min(Λ - C)` at the returned rotations, with `Λ_i` from the KKT condition
    /// `(Λ - C) Y = 0`: non-negative (to rounding) exactly when they are certified optimal.
    pub certificate_min_eigenvalue: f64,
    /// The threshold `ε` of the certificate: `tight` is `λ_min(Λ - C) >= -ε`.
    pub certificate_tolerance: f64,
    /// A proven bound on how far `rounded_objective` lies above the chordal problem's optimum
    /// (`3n max(0, -λ_min) / 2`, from the dual-feasible `Λ + max(0, -λ_min) I`).
    pub duality_gap: f64,
    /// Whether the returned rotations are certified to be the global optimum of the chordal
    /// problem (the relaxation is tight): `λ_min(Λ - C) >= -ε`.
    pub tight: bool,
    /// Per relation, the angle between `R_ij` and the averaged `R_j R_i^T`, degrees.
    pub residuals_deg: Vec<f64>,
    /// Time of the whole step (SDP, rounding, polish, certificate), seconds.
    pub solve_time_s: f64,
}

/// The chordal problem's data: the symmetric `3n x 3n` matrix `C` with, per relation,
/// `C_ji += w R_ij` and `C_ij += w R_ij^T` (zero diagonal blocks), so that
/// `tr(C Y) = 2 Σ w tr(R_ij Y_ij)`. Stored by block rows.
pub(crate) struct ChordalProblem {
    /// Cameras.
    pub n: usize,
    /// Row `a`: `(b, C_ab)` for every neighbour `b != a` of `a`, each neighbour once.
    pub rows: Vec<Vec<(usize, Matrix3<f64>)>>,
    /// Largest weighted degree `max_a Σ_b w_ab`.
    pub max_degree: f64,
}

impl ChordalProblem {
    /// `C` of the relations (assumed checked by [`problem`]).
    pub(crate) fn new(n: usize, rels: &[RelativeRotation]) -> Self {
        let mut rows: Vec<Vec<(usize, Matrix3<f64>)>> = vec![Vec::new(); n];
        let mut degree = vec![0.0; n];
        let mut add =
            |a: usize, b: usize, m: Matrix3<f64>| match rows[a].iter_mut().find(|(c, _)| *c == b) {
                Some((_, acc)) => *acc += m,
                None => rows[a].push((b, m)),
            };
        for rel in rels {
            add(rel.j, rel.i, rel.weight * rel.r);
            add(rel.i, rel.j, rel.weight * rel.r.transpose());
            degree[rel.i] += rel.weight;
            degree[rel.j] += rel.weight;
        }
        Self {
            n,
            rows,
            max_degree: degree.iter().copied().fold(0.0, f64::max),
        }
    }

    /// `C` as a dense matrix.
    pub fn dense(&self) -> DMatrix<f64> {
        let mut c = DMatrix::zeros(3 * self.n, 3 * self.n);
        for (a, row) in self.rows.iter().enumerate() {
            for (b, m) in row {
                c.fixed_view_mut::<3, 3>(3 * a, 3 * b).copy_from(m);
            }
        }
        c
    }

    /// The SDP objective `-tr(C Y) / 2 = -Σ w tr(R_ij Y_ij)` given `Y`'s blocks `y(a, b)`.
    pub fn objective(&self, y: impl Fn(usize, usize) -> Matrix3<f64>) -> f64 {
        let mut s = 0.0;
        for (a, row) in self.rows.iter().enumerate() {
            for (b, m) in row {
                s += (m * y(*b, a)).trace();
            }
        }
        -0.5 * s
    }
}

/// What an SDP solver hands to the shared rounding and certificate.
pub(crate) struct SdpSolution {
    /// The solver's `Y` (`3n x 3n`, symmetric, `Y_ii = I`).
    pub y: DMatrix<f64>,
    /// `block_coordinate` or `clarabel`.
    pub solver: &'static str,
    /// Termination.
    pub status: String,
    /// Iterations.
    pub iterations: u32,
}

fn connected(n: usize, rels: &[RelativeRotation]) -> bool {
    let mut seen = vec![false; n];
    let mut stack = vec![0];
    seen[0] = true;
    while let Some(a) = stack.pop() {
        for r in rels {
            for (x, y) in [(r.i, r.j), (r.j, r.i)] {
                if x == a && !seen[y] {
                    seen[y] = true;
                    stack.push(y);
                }
            }
        }
    }
    seen.iter().all(|&s| s)
}

/// Checks the input and builds `C`. Errors on fewer than two cameras, a relation naming a
/// camera outside `0..n` or itself, a non-finite rotation, a non-positive weight, or a view
/// graph that is not connected.
fn problem(n: usize, rels: &[RelativeRotation]) -> Result<ChordalProblem> {
    if n < 2 {
        return Err(Error::Degenerate(format!(
            "rotation averaging needs at least 2 cameras, got {n}"
        )));
    }
    for r in rels {
        if r.i >= n || r.j >= n || r.i == r.j {
            return Err(Error::Invalid(format!(
                "relative rotation between cameras {} and {} of {n}",
                r.i, r.j
            )));
        }
        if !(r.weight.is_finite() && r.weight > 0.0) {
            return Err(Error::Invalid(format!(
                "relative rotation ({}, {}) has weight {}",
                r.i, r.j, r.weight
            )));
        }
        if !r.r.iter().all(|v| v.is_finite()) {
            return Err(Error::Invalid(format!(
                "relative rotation ({}, {}) is not finite",
                r.i, r.j
            )));
        }
    }
    if !connected(n, rels) {
        return Err(Error::Degenerate(
            "the cameras do not form one connected view graph: some cameras share no relative pose with the rest".into(),
        ));
    }
    Ok(ChordalProblem::new(n, rels))
}

/// Averages relative rotations over `n` cameras with the default options. The gauge is
/// `R_0 = I`: compose the result with any rotation to place the rig. Errors on fewer than two
/// cameras, a relation naming a camera outside `0..n`, a non-finite rotation, a non-positive
/// weight, or a view graph that is not connected.
///
/// Example: [the module's](crate::global::rotation_averaging#example).
pub fn average_rotations(
    n: usize,
    rels: &[RelativeRotation],
) -> Result<(Vec<Matrix3<f64>>, RotationAveragingReport)> {
    average_rotations_with(n, rels, &RotationAveragingOptions::default())
}

/// [`average_rotations`] with explicit options: the SDP by the row-block coordinate descent of
/// Eriksson et al. 2018, then rounding, polish and the dual certificate (module docs).
///
/// Example: [the module's](crate::global::rotation_averaging#example).
pub fn average_rotations_with(
    n: usize,
    rels: &[RelativeRotation],
    opts: &RotationAveragingOptions,
) -> Result<(Vec<Matrix3<f64>>, RotationAveragingReport)> {
    opts.validate()?;
    let start = Instant::now();
    let p = problem(n, rels)?;
    let sdp = chordal_bcd::solve(&p, opts.max_sweeps, opts.tolerance);
    Ok(finish(&p, rels, sdp, opts, start))
}

/// [`average_rotations`] with the SDP solved by Clarabel's interior point (to `1e-10`) instead
/// of the block coordinate descent, followed by the same rounding, polish and certificate. A
/// reference for the default solver; needs the `sdp-clarabel` feature (and the system
/// BLAS/LAPACK).
///
/// Example: [the module's](crate::global::rotation_averaging#example).
#[cfg(feature = "sdp-clarabel")]
pub fn average_rotations_clarabel(
    n: usize,
    rels: &[RelativeRotation],
    opts: &RotationAveragingOptions,
) -> Result<(Vec<Matrix3<f64>>, RotationAveragingReport)> {
    opts.validate()?;
    let start = Instant::now();
    let p = problem(n, rels)?;
    let sdp = super::chordal_clarabel::solve(n, rels)?;
    Ok(finish(&p, rels, sdp, opts, start))
}

/// Stages 2-4 (module docs), shared by both SDP solvers.
fn finish(
    p: &ChordalProblem,
    rels: &[RelativeRotation],
    sdp: SdpSolution,
    opts: &RotationAveragingOptions,
    start: Instant,
) -> (Vec<Matrix3<f64>>, RotationAveragingReport) {
    let n = p.n;
    let y = &sdp.y;
    let block = |a: usize, b: usize| -> Matrix3<f64> { y.fixed_view::<3, 3>(3 * a, 3 * b).into() };
    let sdp_objective = p.objective(block);
    let sdp_bound: DualBound = chordal_certificate::dual_bound(p, block);
    let (mut rotations, top) = round(y, n);
    let polish_sweeps = polish(
        p,
        &mut rotations,
        opts.max_polish_sweeps,
        opts.polish_tolerance,
    );
    // Gauge R_0 = I (Y is invariant under R_k -> R_k Q).
    let r0t = rotations[0].transpose();
    for r in &mut rotations {
        *r *= r0t;
    }
    rotations[0] = Matrix3::identity();
    let at = |a: usize, b: usize| rotations[a] * rotations[b].transpose();
    let rounded_objective = p.objective(at);
    let cert = chordal_certificate::dual_bound(p, at);
    let eps = opts.certificate_tolerance * p.max_degree;
    let rank_ratio = if top[2] > 0.0 {
        (top[3] / top[2]).max(0.0)
    } else {
        0.0
    };
    let residuals_deg = rels
        .iter()
        .map(|rel| {
            so3::angle_between(&rel.r, &(rotations[rel.j] * rotations[rel.i].transpose()))
                .to_degrees()
        })
        .collect();
    let report = RotationAveragingReport {
        solver: sdp.solver.to_string(),
        status: sdp.status,
        iterations: sdp.iterations,
        polish_sweeps,
        sdp_objective,
        sdp_duality_gap: sdp_bound.gap,
        rounded_objective,
        top_eigenvalues: top,
        rank_ratio,
        certificate_min_eigenvalue: cert.min_eigenvalue,
        certificate_tolerance: eps,
        duality_gap: cert.gap,
        tight: cert.min_eigenvalue >= -eps,
        residuals_deg,
        solve_time_s: start.elapsed().as_secs_f64(),
    };
    (rotations, report)
}

/// Rotations from `Y ≈ V V^T`, `V = [R_1; …; R_n] Q` (its three leading eigenvectors scaled by
/// the square roots of their eigenvalues): `R_k = proj_SO(3)(V_k V_0^T)`. Also returns `Y`'s
/// four largest eigenvalues (fewer when `3n < 4`).
fn round(y: &DMatrix<f64>, n: usize) -> (Vec<Matrix3<f64>>, Vec<f64>) {
    let dim = 3 * n;
    let eig = y.clone().symmetric_eigen();
    let mut order: Vec<usize> = (0..dim).collect();
    order.sort_by(|&i, &j| eig.eigenvalues[j].total_cmp(&eig.eigenvalues[i]));
    let mut v = DMatrix::zeros(dim, 3);
    for (k, &o) in order.iter().take(3).enumerate() {
        let s = eig.eigenvalues[o].max(0.0).sqrt();
        v.set_column(k, &(eig.eigenvectors.column(o) * s));
    }
    let block = |k: usize| -> Matrix3<f64> { v.fixed_view::<3, 3>(3 * k, 0).into_owned() };
    let v0 = block(0);
    let rotations = (0..n)
        .map(|k| so3::project_to_so3(&(block(k) * v0.transpose())))
        .collect();
    let top = order.iter().take(4).map(|&o| eig.eigenvalues[o]).collect();
    (rotations, top)
}

/// Block coordinate ascent of `Σ_ab tr(R_a^T C_ab R_b)` over SO(3)^n: each `R_a` in turn
/// becomes `proj_SO(3)(Σ_b C_ab R_b)`, its exact maximizer given the others (orthogonal
/// Procrustes), so the objective never falls. Stops when no rotation moves by more than `tol`
/// radians in a sweep; returns the sweeps run.
fn polish(p: &ChordalProblem, rotations: &mut [Matrix3<f64>], max_sweeps: u32, tol: f64) -> u32 {
    for sweep in 1..=max_sweeps {
        let mut moved: f64 = 0.0;
        for a in 0..p.n {
            let g: Matrix3<f64> = p.rows[a].iter().map(|(b, m)| m * rotations[*b]).sum();
            if g.norm() == 0.0 {
                continue;
            }
            let r = so3::project_to_so3(&g);
            moved = moved.max(so3::angle_between(&r, &rotations[a]));
            rotations[a] = r;
        }
        if moved <= tol {
            return sweep;
        }
    }
    max_sweeps
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use nalgebra::Vector3;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    pub(crate) fn random_rotation(rng: &mut ChaCha8Rng, scale: f64) -> Matrix3<f64> {
        so3::exp(&Vector3::from_fn(|_, _| {
            rng.random_range(-1.0..1.0) * scale
        }))
    }

    /// Relations of every pair (or of `pairs` when given), each rotated by noise of up to
    /// `noise_deg` per axis.
    pub(crate) fn relations(
        truth: &[Matrix3<f64>],
        noise_deg: f64,
        rng: &mut ChaCha8Rng,
    ) -> Vec<RelativeRotation> {
        let mut rels = Vec::new();
        for i in 0..truth.len() {
            for j in i + 1..truth.len() {
                let noise = random_rotation(rng, noise_deg.to_radians());
                rels.push(RelativeRotation {
                    i,
                    j,
                    r: noise * truth[j] * truth[i].transpose(),
                    weight: 1.0,
                });
            }
        }
        rels
    }

    /// A ring of `n` cameras with a chord to the camera `n/2` ahead of every third one, weights
    /// 1 to 3: a sparse, weakly connected view graph.
    pub(crate) fn ring(
        truth: &[Matrix3<f64>],
        noise_deg: f64,
        rng: &mut ChaCha8Rng,
    ) -> Vec<RelativeRotation> {
        let n = truth.len();
        let mut pairs: Vec<(usize, usize)> = (0..n).map(|i| (i, (i + 1) % n)).collect();
        pairs.extend((0..n).step_by(3).map(|i| (i, (i + n / 2) % n)));
        pairs
            .into_iter()
            .map(|(i, j)| RelativeRotation {
                i,
                j,
                r: random_rotation(rng, noise_deg.to_radians()) * truth[j] * truth[i].transpose(),
                weight: rng.random_range(1.0..3.0),
            })
            .collect()
    }

    /// A problem whose relaxation is not tight: a triangle whose relative rotations compose to a
    /// half turn about z (`R_01 = R_12 = I`, `R_20` the half turn), weight 1.
    /// The chordal optimum spreads the half turn either way round the loop; the SDP takes a mix
    /// of the two, of rank above 3.
    pub(crate) fn half_turn_loop() -> Vec<RelativeRotation> {
        let half = so3::exp(&Vector3::new(0.0, 0.0, std::f64::consts::PI));
        let rel = |i, j, r| RelativeRotation {
            i,
            j,
            r,
            weight: 1.0,
        };
        vec![
            rel(0, 1, Matrix3::identity()),
            rel(1, 2, Matrix3::identity()),
            rel(2, 0, half),
        ]
    }

    /// Every pair of `n` cameras, each relation replaced by a random rotation (an outlier)
    /// with probability `outliers`.
    pub(crate) fn with_outliers(
        n: usize,
        outliers: f64,
        rng: &mut ChaCha8Rng,
    ) -> Vec<RelativeRotation> {
        let truth: Vec<Matrix3<f64>> = (0..n).map(|_| random_rotation(rng, 3.0)).collect();
        let mut rels = relations(&truth, 0.0, rng);
        for r in &mut rels {
            if rng.random_range(0.0..1.0) < outliers {
                r.r = random_rotation(rng, 3.0);
            }
        }
        rels
    }

    /// The chordal cost `Σ w ||R_j - R_ij R_i||_F²` of `rotations`.
    pub(crate) fn chordal_cost(rels: &[RelativeRotation], rotations: &[Matrix3<f64>]) -> f64 {
        rels.iter()
            .map(|r| r.weight * (rotations[r.j] - r.r * rotations[r.i]).norm_squared())
            .sum()
    }

    fn gauge(truth: &[Matrix3<f64>]) -> Vec<Matrix3<f64>> {
        truth.iter().map(|t| t * truth[0].transpose()).collect()
    }

    #[test]
    fn exact_relative_rotations_are_averaged_exactly_and_certified() {
        let mut rng = ChaCha8Rng::seed_from_u64(61);
        for n in [2, 4, 8, 31] {
            let truth: Vec<Matrix3<f64>> = (0..n).map(|_| random_rotation(&mut rng, 3.0)).collect();
            for rels in [
                relations(&truth, 0.0, &mut rng),
                ring(&truth, 0.0, &mut rng),
            ] {
                let (est, rep) = average_rotations(n, &rels).expect("solvable");
                assert!(rep.tight, "n {n}: {rep:?}");
                assert_eq!(rep.status, "Converged", "n {n}");
                assert!(
                    rep.duality_gap <= 1e-9 * rep.rounded_objective.abs(),
                    "{rep:?}"
                );
                for (k, want) in gauge(&truth).iter().enumerate() {
                    let e = so3::angle_between(&est[k], want);
                    assert!(e < 1e-9, "n {n} camera {k}: {e}");
                }
                // The SDP value equals the rank-3 value: the relaxation is tight.
                let d = (rep.sdp_objective - rep.rounded_objective).abs();
                assert!(d <= 1e-9 * rep.rounded_objective.abs(), "{rep:?}");
                assert!(rep.rank_ratio < 1e-4, "{rep:?}");
            }
        }
    }

    #[test]
    fn noisy_relations_reach_the_certified_global_optimum() {
        let mut rng = ChaCha8Rng::seed_from_u64(62);
        for (n, noise, ring_graph) in [(10, 2.0, false), (31, 5.0, true), (16, 10.0, false)] {
            let truth: Vec<Matrix3<f64>> = (0..n).map(|_| random_rotation(&mut rng, 3.0)).collect();
            let rels = if ring_graph {
                ring(&truth, noise, &mut rng)
            } else {
                relations(&truth, noise, &mut rng)
            };
            let (est, rep) = average_rotations(n, &rels).expect("solvable");
            assert!(rep.tight, "n {n} noise {noise}: {rep:?}");
            assert!(rep.certificate_min_eigenvalue >= -rep.certificate_tolerance);
            // Certified global: no cost below ours, neither the truth's nor the local optimum
            // that the polish reaches from the truth.
            let ours = chordal_cost(&rels, &est);
            let mut local = gauge(&truth);
            let p = ChordalProblem::new(n, &rels);
            polish(&p, &mut local, 100_000, 1e-13);
            for other in [chordal_cost(&rels, &truth), chordal_cost(&rels, &local)] {
                assert!(ours <= other + 1e-9 * other, "n {n}: {ours} vs {other}");
            }
            // The SDP was solved: its own dual gap is at rounding level, and its value is the
            // rank-3 value.
            let scale = rep.rounded_objective.abs();
            assert!(rep.sdp_duality_gap.abs() <= 1e-7 * scale, "{rep:?}");
            assert!(
                (rep.sdp_objective - rep.rounded_objective).abs() <= 1e-7 * scale,
                "{rep:?}"
            );
        }
    }

    #[test]
    fn noisy_relations_average_below_their_noise() {
        let mut rng = ChaCha8Rng::seed_from_u64(62);
        let n = 10;
        let truth: Vec<Matrix3<f64>> = (0..n).map(|_| random_rotation(&mut rng, 3.0)).collect();
        let rels = relations(&truth, 2.0, &mut rng);
        let (est, rep) = average_rotations(n, &rels).expect("solvable");
        assert!(
            rep.tight,
            "moderate noise keeps the relaxation tight: {rep:?}"
        );
        // Errors of the averaged relative rotations: below the per-relation noise on average.
        let mean_rel: f64 = rels
            .iter()
            .map(|r| {
                so3::angle_between(
                    &(est[r.j] * est[r.i].transpose()),
                    &(truth[r.j] * truth[r.i].transpose()),
                )
                .to_degrees()
            })
            .sum::<f64>()
            / rels.len() as f64;
        let mean_noise: f64 = rels
            .iter()
            .map(|r| so3::angle_between(&r.r, &(truth[r.j] * truth[r.i].transpose())).to_degrees())
            .sum::<f64>()
            / rels.len() as f64;
        assert!(mean_rel < 0.6 * mean_noise, "{mean_rel} vs {mean_noise}");
    }

    #[test]
    fn heavy_outliers_make_the_relaxation_loose_and_the_report_says_so() {
        // Half of the 15 relations of 6 cameras replaced by random rotations.
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let rels = with_outliers(6, 0.5, &mut rng);
        let (est, rep) = average_rotations(6, &rels).expect("solvable");
        assert!(!rep.tight, "{rep:?}");
        assert!(
            rep.certificate_min_eigenvalue < -1e3 * rep.certificate_tolerance,
            "{rep:?}"
        );
        // The SDP was solved (its own dual gap is near zero) and its bound lies strictly below
        // the rounded cost; the rank of Y exceeds 3, and the proven gap of the rotations covers
        // the difference (weak duality).
        let scale = rep.rounded_objective.abs();
        assert!(rep.sdp_duality_gap.abs() <= 1e-7 * scale, "{rep:?}");
        assert!(rep.rank_ratio > 1e-2, "{rep:?}");
        let diff = rep.rounded_objective - rep.sdp_objective;
        assert!(diff > 1e-3 * scale, "{rep:?}");
        assert!(rep.duality_gap >= diff, "{rep:?}");
        assert_eq!(est.len(), 6);
    }

    #[test]
    fn a_rank_six_sdp_solution_still_rounds_to_a_certified_optimum() {
        // The half-turn loop's SDP optimum is not unique: the solver's Y mixes the two ways of
        // spreading the half turn (rank 6, λ4/λ3 = 1), so a rank test would call it loose. The
        // rounded and polished rotations reach the SDP bound, and the dual certifies them.
        let (est, rep) = average_rotations(3, &half_turn_loop()).expect("solvable");
        assert!(rep.rank_ratio > 0.5, "{rep:?}");
        assert!(rep.tight, "{rep:?}");
        assert!(
            (rep.rounded_objective - rep.sdp_objective).abs() < 1e-8,
            "{rep:?}"
        );
        // Each relation carries a third of the half turn.
        for d in &rep.residuals_deg {
            assert!((d - 60.0).abs() < 1e-6, "{rep:?}");
        }
        assert_eq!(est[0], Matrix3::identity());
    }

    #[test]
    fn rotations_off_the_optimum_are_not_certified() {
        let mut rng = ChaCha8Rng::seed_from_u64(63);
        let n = 6;
        let truth: Vec<Matrix3<f64>> = (0..n).map(|_| random_rotation(&mut rng, 3.0)).collect();
        let rels = relations(&truth, 0.0, &mut rng);
        let p = ChordalProblem::new(n, &rels);
        let mut off = truth.clone();
        off[3] = random_rotation(&mut rng, 0.01) * off[3];
        let at = |a: usize, b: usize| off[a] * off[b].transpose();
        let cert = chordal_certificate::dual_bound(&p, at);
        assert!(cert.min_eigenvalue < -1e-6 * p.max_degree, "{cert:?}");
        assert!(cert.gap > 0.0);
        let at = |a: usize, b: usize| truth[a] * truth[b].transpose();
        let cert = chordal_certificate::dual_bound(&p, at);
        assert!(cert.min_eigenvalue > -1e-12 * p.max_degree, "{cert:?}");
    }

    #[test]
    fn disconnected_or_bad_inputs_are_diagnosed() {
        let r = RelativeRotation {
            i: 0,
            j: 1,
            r: Matrix3::identity(),
            weight: 1.0,
        };
        assert!(matches!(
            average_rotations(1, &[]),
            Err(Error::Degenerate(_))
        ));
        let e = average_rotations(3, &[r]).unwrap_err().to_string();
        assert!(e.contains("connected"), "{e}");
        assert!(average_rotations(2, &[RelativeRotation { j: 5, ..r }]).is_err());
        let mut nan = r;
        nan.r[(1, 2)] = f64::NAN;
        let e = average_rotations(2, &[nan]).unwrap_err().to_string();
        assert!(e.contains("(0, 1)") && e.contains("finite"), "{e}");
        let e = average_rotations(2, &[RelativeRotation { weight: 0.0, ..r }])
            .unwrap_err()
            .to_string();
        assert!(e.contains("weight"), "{e}");
        let bad = RotationAveragingOptions {
            tolerance: f64::NAN,
            ..Default::default()
        };
        let e = average_rotations_with(2, &[r], &bad)
            .unwrap_err()
            .to_string();
        assert!(e.contains("tolerance"), "{e}");
    }
}
