//! The row-block coordinate descent of Eriksson et al. ("Rotation averaging and strong
//! duality", CVPR 2018, Alg. 1) for the chordal SDP `max tr(C Y)` s.t. `Y ⪰ 0, Y_ii = I_3`.
//!
//! With every block row and column but the `k`-th held, let `S` be `Y` without them and `b` the
//! `k`-th block column of `C` without its (zero) diagonal block. The feasible choices of the
//! `k`-th block column `x` are those with `x^T S^+ x ⪯ I` (Schur complement), and the best one is
//! `x = S b (b^T S b)^{-1/2}`, which makes `tr(b^T x) = tr((b^T S b)^{1/2})`. Each update keeps
//! `Y` feasible and raises `tr(C Y)`; sweeping over `k` from `Y = I` converges to the SDP's
//! optimum. A sweep costs `O(n · 3n · 9 · deg)`: no factorization, no BLAS.

use super::rotation_averaging::{ChordalProblem, SdpSolution};
use nalgebra::{DMatrix, Matrix3};

/// `M^{-1/2}` of a symmetric positive semidefinite `M`, with the eigenvalues below `1e-12` of
/// the largest treated as zero (a pseudo-inverse): `x = u M^{+1/2}` then still satisfies
/// `x^T S^+ x ⪯ I`.
fn inv_sqrt(m: &Matrix3<f64>) -> Matrix3<f64> {
    let eig = (0.5 * (m + m.transpose())).symmetric_eigen();
    let top = eig.eigenvalues.max();
    if !(top > 0.0 && top.is_finite()) {
        return Matrix3::zeros();
    }
    let d = eig
        .eigenvalues
        .map(|l| if l > 1e-12 * top { 1.0 / l.sqrt() } else { 0.0 });
    eig.eigenvectors * Matrix3::from_diagonal(&d) * eig.eigenvectors.transpose()
}

/// Runs sweeps from `Y = I` until one lowers the objective `-tr(C Y)/2` by at most `tolerance`
/// relative (`Converged`) or `max_sweeps` have run (`MaxSweeps`).
pub(crate) fn solve(p: &ChordalProblem, max_sweeps: u32, tolerance: f64) -> SdpSolution {
    let n = p.n;
    let dim = 3 * n;
    let mut y = DMatrix::<f64>::identity(dim, dim);
    let mut u = DMatrix::<f64>::zeros(dim, 3);
    let objective =
        |y: &DMatrix<f64>| p.objective(|a, b| y.fixed_view::<3, 3>(3 * a, 3 * b).into_owned());
    let mut prev = objective(&y);
    let mut status = "MaxSweeps";
    let mut sweeps = max_sweeps;
    for sweep in 1..=max_sweeps {
        for k in 0..n {
            // u = S b: Σ_j Y[:, j] C_jk over the neighbours j, without the k-th block row.
            u.fill(0.0);
            for (j, c_kj) in &p.rows[k] {
                u.gemm(1.0, &y.columns(3 * j, 3), &c_kj.transpose(), 1.0);
            }
            u.rows_mut(3 * k, 3).fill(0.0);
            // b^T S b = Σ_j C_jk^T u_j = Σ_j C_kj u_j.
            let m: Matrix3<f64> = p.rows[k]
                .iter()
                .map(|(j, c_kj)| c_kj * u.fixed_view::<3, 3>(3 * j, 0))
                .sum();
            let x = &u * inv_sqrt(&m);
            for j in (0..n).filter(|&j| j != k) {
                let xj = x.fixed_view::<3, 3>(3 * j, 0);
                y.fixed_view_mut::<3, 3>(3 * j, 3 * k).copy_from(&xj);
                y.fixed_view_mut::<3, 3>(3 * k, 3 * j)
                    .copy_from(&xj.transpose());
            }
        }
        let obj = objective(&y);
        let done = prev - obj <= tolerance * obj.abs();
        prev = obj;
        if done {
            status = "Converged";
            sweeps = sweep;
            break;
        }
    }
    SdpSolution {
        y,
        solver: "block_coordinate",
        status: status.to_string(),
        iterations: sweeps,
    }
}

#[cfg(test)]
mod tests {
    use super::super::rotation_averaging::tests::{random_rotation, relations};
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn inv_sqrt_inverts_the_square_root_and_drops_null_directions() {
        let mut rng = ChaCha8Rng::seed_from_u64(64);
        let q = random_rotation(&mut rng, 3.0);
        let m = q * Matrix3::from_diagonal(&nalgebra::Vector3::new(4.0, 0.25, 9.0)) * q.transpose();
        let s = inv_sqrt(&m);
        assert!((s * m * s - Matrix3::identity()).norm() < 1e-12);
        let singular =
            q * Matrix3::from_diagonal(&nalgebra::Vector3::new(4.0, 0.0, 1.0)) * q.transpose();
        let s = inv_sqrt(&singular);
        // s M s is the projector onto M's range: idempotent, rank 2.
        let proj = s * singular * s;
        assert!((proj * proj - proj).norm() < 1e-12);
        assert!((proj.trace() - 2.0).abs() < 1e-12);
        assert_eq!(inv_sqrt(&Matrix3::zeros()), Matrix3::zeros());
    }

    #[test]
    fn every_sweep_keeps_y_feasible_and_never_lowers_the_sdp_value() {
        let mut rng = ChaCha8Rng::seed_from_u64(65);
        let n = 7;
        let truth: Vec<Matrix3<f64>> = (0..n).map(|_| random_rotation(&mut rng, 3.0)).collect();
        let rels = relations(&truth, 30.0, &mut rng);
        let p = ChordalProblem::new(n, &rels);
        let mut prev = f64::INFINITY;
        for sweeps in 1..6 {
            let sol = solve(&p, sweeps, 0.0);
            let y = &sol.y;
            let obj = p.objective(|a, b| y.fixed_view::<3, 3>(3 * a, 3 * b).into_owned());
            assert!(obj <= prev + 1e-12, "sweep {sweeps}: {obj} after {prev}");
            prev = obj;
            assert!((y - y.transpose()).norm() < 1e-12);
            for k in 0..n {
                let d = y.fixed_view::<3, 3>(3 * k, 3 * k).into_owned();
                assert_eq!(d, Matrix3::identity());
            }
            let min = y.clone().symmetric_eigenvalues().min();
            assert!(min > -1e-10, "sweep {sweeps}: λ_min(Y) = {min}");
        }
    }
}
