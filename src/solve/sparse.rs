//! The reduced camera system by faer's sparse supernodal Cholesky
//! (`faer::sparse::linalg::solvers::{SymbolicLlt, Llt}`), for large rigs. The lower triangle
//! of `S` is handed over as a compressed-column matrix of its nonzero entries.

use faer::Side;
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMat, Triplet};
use nalgebra::{DMatrix, DVector};

/// Solves `S x = -rhs` for a symmetric positive definite `S`; `None` when the factorization
/// fails (not positive definite) or the solution is not finite.
pub(crate) fn solve(s: &DMatrix<f64>, rhs: &DVector<f64>) -> Option<DVector<f64>> {
    let n = s.nrows();
    let mut triplets = Vec::new();
    for j in 0..n {
        for i in j..n {
            let v = s[(i, j)];
            if v != 0.0 {
                triplets.push(Triplet::new(i, j, v));
            }
        }
    }
    let mat = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &triplets).ok()?;
    let symbolic = SymbolicLlt::try_new(mat.symbolic(), Side::Lower).ok()?;
    let llt = Llt::try_new_with_symbolic(symbolic, mat.as_ref(), Side::Lower).ok()?;
    let mut x = faer::Mat::<f64>::from_fn(n, 1, |i, _| -rhs[i]);
    llt.solve_in_place(x.as_mut());
    let out = DVector::from_iterator(n, (0..n).map(|i| x[(i, 0)]));
    out.iter().all(|v| v.is_finite()).then_some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agrees_with_dense_cholesky_and_rejects_indefinite() {
        let n = 40;
        let a = DMatrix::from_fn(n, n, |i, j| ((i * 7 + j * 3) % 11) as f64 / 11.0 - 0.4);
        let mut s = a.transpose() * &a;
        // Some structural zeros, as between cameras that share no point.
        for i in 0..n {
            for j in 0..n {
                if (i / 10) != (j / 10) && (i + j) % 3 == 0 {
                    s[(i, j)] = 0.0;
                }
            }
            s[(i, i)] += n as f64;
        }
        let rhs = DVector::from_fn(n, |i, _| (i as f64).sin());
        let x = solve(&s, &rhs).expect("positive definite");
        let dense = -s.clone().cholesky().expect("positive definite").solve(&rhs);
        assert!((x - dense).amax() < 1e-12);
        let mut bad = s.clone();
        bad[(3, 3)] = -1.0;
        assert!(solve(&bad, &rhs).is_none());
    }
}
