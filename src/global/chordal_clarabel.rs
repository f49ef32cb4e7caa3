//! The chordal rotation-averaging SDP (`min -Σ w tr(R_ij Y_ij)` s.t. `Y ⪰ 0, Y_ii = I_3`)
//! solved by Clarabel's interior point on its PSD triangle cone. Clarabel's SDP support calls
//! BLAS/LAPACK, so this path needs the `sdp-clarabel` feature and the system library; it is the
//! reference that the default block coordinate descent ([`super::chordal_bcd`]) is tested
//! against.

use super::rotation_averaging::{RelativeRotation, SdpSolution};
use crate::Result;
use clarabel::algebra::CscMatrix;
use clarabel::solver::SupportedConeT;
use nalgebra::DMatrix;

/// Index of the upper-triangular entry `(r, c)`, `r <= c`, in column-major svec order (the
/// order of Clarabel's `PSDTriangleConeT`).
fn triu(r: usize, c: usize) -> usize {
    debug_assert!(r <= c);
    c * (c + 1) / 2 + r
}

/// Solves the SDP of checked relations to `1e-10` on the gaps and feasibility. A status other
/// than solved (to full or reduced accuracy) is `Degenerate`.
pub(crate) fn solve(n: usize, rels: &[RelativeRotation]) -> Result<SdpSolution> {
    let dim = 3 * n;
    let nvar = dim * (dim + 1) / 2;
    // Objective: minimize -Σ w tr(R_ij Y_ij), with tr(R_ij Y_ij) = Σ_ab R_ij[a,b] Y[3i+b, 3j+a].
    let mut q = vec![0.0; nvar];
    for rel in rels {
        let (i, j, r) = if rel.i < rel.j {
            (rel.i, rel.j, rel.r)
        } else {
            (rel.j, rel.i, rel.r.transpose())
        };
        for a in 0..3 {
            for b in 0..3 {
                q[triu(3 * i + b, 3 * j + a)] -= rel.weight * r[(a, b)];
            }
        }
    }
    // Rows 0..6n: diagonal blocks equal I (zero cone). Rows after: svec(Y) in the PSD cone,
    // s = b - A x with A = -diag(1 or √2), b = 0.
    let (mut ri, mut ci, mut vals, mut b) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for k in 0..n {
        for c in 0..3 {
            for r in 0..=c {
                ri.push(b.len());
                ci.push(triu(3 * k + r, 3 * k + c));
                vals.push(1.0);
                b.push(if r == c { 1.0 } else { 0.0 });
            }
        }
    }
    let nzero = b.len();
    for c in 0..dim {
        for r in 0..=c {
            ri.push(nzero + triu(r, c));
            ci.push(triu(r, c));
            vals.push(if r == c {
                -1.0
            } else {
                -std::f64::consts::SQRT_2
            });
        }
    }
    b.resize(nzero + nvar, 0.0);
    let a = CscMatrix::new_from_triplets(nzero + nvar, nvar, ri, ci, vals);
    let p = CscMatrix::zeros((nvar, nvar));
    let cones = [
        SupportedConeT::ZeroConeT(nzero),
        SupportedConeT::PSDTriangleConeT(dim),
    ];
    let sol = super::solve_conic(
        &p,
        &q,
        &a,
        &b,
        &cones,
        Some(1e-10),
        "rotation averaging SDP",
    )?;
    let mut y = DMatrix::zeros(dim, dim);
    for c in 0..dim {
        for r in 0..=c {
            y[(r, c)] = sol.x[triu(r, c)];
            y[(c, r)] = sol.x[triu(r, c)];
        }
    }
    Ok(SdpSolution {
        y,
        solver: "clarabel",
        status: format!("{:?}", sol.status),
        iterations: sol.iterations,
    })
}

#[cfg(test)]
mod tests {
    use super::super::rotation_averaging::tests::{
        half_turn_loop, random_rotation, relations, ring, with_outliers,
    };
    use super::super::rotation_averaging::{
        RotationAveragingOptions, RotationAveragingReport, average_rotations,
        average_rotations_clarabel,
    };
    use super::*;
    use crate::camera::so3;
    use nalgebra::Matrix3;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// Runs both solvers and checks that they agree: the same `tight`, SDP values within
    /// `1e-7` relative, and (when `same_rotations`) rotations within `1e-6` rad.
    fn agree(n: usize, rels: &[RelativeRotation], same_rotations: bool) -> RotationAveragingReport {
        let (bcd, rb) = average_rotations(n, rels).expect("block coordinate");
        let (ipm, rc) = average_rotations_clarabel(n, rels, &RotationAveragingOptions::default())
            .expect("clarabel");
        assert_eq!(rb.solver, "block_coordinate");
        assert_eq!(rc.solver, "clarabel");
        assert_eq!(rb.tight, rc.tight, "{rb:?}\n{rc:?}");
        let scale = rc.sdp_objective.abs().max(1.0);
        assert!(
            (rb.sdp_objective - rc.sdp_objective).abs() <= 1e-7 * scale,
            "SDP values {} vs {}",
            rb.sdp_objective,
            rc.sdp_objective
        );
        assert!(
            (rb.rounded_objective - rc.rounded_objective).abs() <= 1e-7 * scale,
            "rounded values {} vs {}",
            rb.rounded_objective,
            rc.rounded_objective
        );
        if same_rotations {
            for k in 0..n {
                let e = so3::angle_between(&bcd[k], &ipm[k]);
                assert!(e < 1e-6, "camera {k}: {e} rad");
            }
        }
        rb
    }

    #[test]
    fn both_solvers_give_the_same_rotations_on_exact_and_noisy_problems() {
        let mut rng = ChaCha8Rng::seed_from_u64(66);
        for (n, noise, ring_graph) in [
            (4, 0.0, false),
            (8, 0.0, true),
            (10, 2.0, false),
            (16, 10.0, true),
        ] {
            let truth: Vec<Matrix3<f64>> = (0..n).map(|_| random_rotation(&mut rng, 3.0)).collect();
            let rels = if ring_graph {
                ring(&truth, noise, &mut rng)
            } else {
                relations(&truth, noise, &mut rng)
            };
            let rep = agree(n, &rels, true);
            assert!(rep.tight, "n {n} noise {noise}: {rep:?}");
        }
    }

    #[test]
    fn both_solvers_report_a_loose_relaxation_as_not_tight() {
        // Half of the relations replaced by random rotations; the seeds give loose relaxations
        // (the default path's own test checks one of them in detail).
        for (seed, n) in [(0, 5), (4, 6), (5, 8)] {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let rels = with_outliers(n, 0.5, &mut rng);
            let rep = agree(n, &rels, true);
            assert!(!rep.tight, "seed {seed}: {rep:?}");
        }
    }

    #[test]
    fn both_solvers_certify_the_half_turn_loop_from_different_sdp_solutions() {
        // The SDP optimum is a face, not a point: the interior point lands near its centre,
        // the block coordinate descent elsewhere, and the rotations may differ by the loop's
        // symmetry. Value and certificate must agree.
        let rep = agree(3, &half_turn_loop(), false);
        assert!(rep.tight, "{rep:?}");
    }
}
