//! Global rig estimation from pairwise relative poses: rotation averaging (a semidefinite
//! relaxation, solved by block coordinate descent and certified by its dual) and translation
//! averaging (least unsquared deviations, a second-order cone program solved with Clarabel).
//! Both are convex; neither needs BLAS/LAPACK unless the `sdp-clarabel` feature adds
//! Clarabel's SDP solver as a reference for the first.

mod chordal_bcd;
mod chordal_certificate;
#[cfg(feature = "sdp-clarabel")]
mod chordal_clarabel;
pub mod rotation_averaging;
pub mod translation_averaging;

use crate::{Error, Result};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolution, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

/// Solves `min ½ xᵀPx + qᵀx` s.t. `Ax + s = b`, `s ∈ cones` with Clarabel, quietly, with
/// `tolerance` on the gaps and feasibility when given (Clarabel's defaults otherwise). `what`
/// names the problem in errors; a status other than solved (to full or reduced accuracy) is
/// `Degenerate`.
pub(crate) fn solve_conic(
    p: &CscMatrix<f64>,
    q: &[f64],
    a: &CscMatrix<f64>,
    b: &[f64],
    cones: &[SupportedConeT<f64>],
    tolerance: Option<f64>,
    what: &str,
) -> Result<DefaultSolution<f64>> {
    let mut builder = DefaultSettingsBuilder::default();
    builder.verbose(false);
    if let Some(t) = tolerance {
        builder.tol_gap_abs(t).tol_gap_rel(t).tol_feas(t);
    }
    let settings = builder
        .build()
        .map_err(|e| Error::Invalid(format!("clarabel settings: {e:?}")))?;
    let mut solver = DefaultSolver::new(p, q, a, b, cones, settings)
        .map_err(|e| Error::Invalid(format!("{what}: {e:?}")))?;
    solver.solve();
    let sol = solver.solution;
    if !matches!(
        sol.status,
        SolverStatus::Solved | SolverStatus::AlmostSolved
    ) {
        return Err(Error::Degenerate(format!(
            "{what} did not solve: {:?}",
            sol.status
        )));
    }
    Ok(sol)
}
