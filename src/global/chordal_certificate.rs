//! The dual certificate of the chordal rotation-averaging SDP (Eriksson et al., CVPR 2018,
//! Sec. 4; Rosen et al., SE-Sync, IJRR 2019, Thm. 7).
//!
//! The SDP `max tr(C Y)` s.t. `Y ⪰ 0, Y_ii = I_3` has the dual `min Σ tr(Λ_i)` s.t.
//! `Λ - C ⪰ 0` over block-diagonal `Λ`. Weak duality: for every feasible `Y` and dual-feasible
//! `Λ`, `tr(C Y) <= tr(Λ)`. Given a candidate `Y`, complementary slackness `(Λ - C) Y = 0` read
//! on the diagonal blocks gives `Λ_i = Σ_j C_ij Y_ji` (symmetrized), so `tr(Λ) = tr(C Y)`. If
//! `Λ - C ⪰ 0` the candidate is optimal; otherwise `Λ + δ I` with `δ = -λ_min(Λ - C)` is
//! dual-feasible and `3n δ` bounds the candidate's shortfall. For `Y = R R^T` with rotations
//! `R`, optimality in the SDP means the rotations are the global optimum of the chordal problem.

use super::rotation_averaging::ChordalProblem;
use nalgebra::Matrix3;

/// The dual bound of one candidate `Y`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct DualBound {
    /// `λ_min(Λ - C)`: `>= 0` (to rounding) exactly when the candidate is SDP-optimal.
    pub min_eigenvalue: f64,
    /// `3n max(0, -λ_min) / 2`, in the units of `-Σ w tr(R_ij Y_ij)`: the candidate's objective
    /// is at most this far above the SDP optimum (and above the chordal optimum when `Y` has
    /// rank 3).
    pub gap: f64,
}

/// The KKT multipliers `Λ_i = sym(Σ_j C_ij Y_ji)` of the candidate whose blocks are `y(a, b)`,
/// and the smallest eigenvalue of `Λ - C` (nalgebra's symmetric eigensolver).
pub(crate) fn dual_bound(
    p: &ChordalProblem,
    y: impl Fn(usize, usize) -> Matrix3<f64>,
) -> DualBound {
    let mut m = -p.dense();
    for (a, row) in p.rows.iter().enumerate() {
        let l: Matrix3<f64> = row.iter().map(|(b, c)| c * y(*b, a)).sum();
        m.fixed_view_mut::<3, 3>(3 * a, 3 * a)
            .copy_from(&(0.5 * (l + l.transpose())));
    }
    let min_eigenvalue = m.symmetric_eigenvalues().min();
    DualBound {
        min_eigenvalue,
        gap: 1.5 * p.n as f64 * (-min_eigenvalue).max(0.0),
    }
}
