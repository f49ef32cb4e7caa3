//! Rotation averaging by the chordal semidefinite relaxation (Eriksson et al., "Rotation
//! averaging and strong duality", CVPR 2018), solved with Clarabel.
//!
//! Given relative rotations `R_ij` with `R_j ≈ R_ij R_i` (world-to-camera rotations), the
//! chordal problem `min Σ w_ij ||R_j - R_ij R_i||_F²` over SO(3)^n equals
//! `max Σ w_ij tr(R_ij Y_ij)` over `Y = [R_1; …; R_n][R_1; …; R_n]^T` (so `Y_ij = R_i R_j^T`).
//! Dropping `rank Y = 3` leaves the SDP `Y ⪰ 0, Y_ii = I_3`. When the SDP's solution has rank
//! 3 the relaxation is tight and the rotations it yields are the global optimum of the chordal
//! problem; the report says whether that happened.

use crate::camera::so3;
use crate::{Error, Result};
use clarabel::algebra::CscMatrix;
use clarabel::solver::SupportedConeT;
use nalgebra::{DMatrix, Matrix3};
use serde::Serialize;

/// One relative rotation: `R_j ≈ r R_i`.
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

/// What the rotation-averaging step reports.
#[derive(Clone, Debug, Serialize)]
pub struct RotationAveragingReport {
    /// Clarabel's termination status.
    pub status: String,
    /// Interior-point iterations.
    pub iterations: u32,
    /// The SDP's optimal value (`-Σ w tr(R_ij Y_ij)`, a lower bound on the chordal cost minus
    /// its constant).
    pub sdp_objective: f64,
    /// The same term evaluated at the extracted rotations. Equal to `sdp_objective` (to solver
    /// accuracy) exactly when the relaxation is tight.
    pub rounded_objective: f64,
    /// The four largest eigenvalues of `Y`.
    pub top_eigenvalues: Vec<f64>,
    /// `λ4 / λ3` of `Y`: 0 for a rank-3 (tight) solution.
    pub rank_ratio: f64,
    /// Whether the relaxation is tight: `λ4 / λ3 < 1e-4` and the rounded objective matches the
    /// SDP bound to `1e-6` relative.
    pub tight: bool,
    /// Per relation, the angle between `R_ij` and the averaged `R_j R_i^T`, degrees.
    pub residuals_deg: Vec<f64>,
    /// Solve time, seconds.
    pub solve_time_s: f64,
}

/// Index of the upper-triangular entry `(r, c)`, `r <= c`, in column-major svec order (the
/// order of Clarabel's `PSDTriangleConeT`).
fn triu(r: usize, c: usize) -> usize {
    debug_assert!(r <= c);
    c * (c + 1) / 2 + r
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

/// Averages relative rotations over `n` cameras. The gauge is `R_0 = I`: compose the result
/// with any rotation to place the rig. Errors on fewer than two cameras, a relation naming a
/// camera outside `0..n`, a non-positive weight, or a view graph that is not connected.
pub fn average_rotations(
    n: usize,
    rels: &[RelativeRotation],
) -> Result<(Vec<Matrix3<f64>>, RotationAveragingReport)> {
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
    }
    if !connected(n, rels) {
        return Err(Error::Degenerate(
            "the cameras do not form one connected view graph: some cameras share no relative pose with the rest".into(),
        ));
    }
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
    let sol = &super::solve_conic(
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
    let eig = y.clone().symmetric_eigen();
    let mut order: Vec<usize> = (0..dim).collect();
    order.sort_by(|&i, &j| eig.eigenvalues[j].total_cmp(&eig.eigenvalues[i]));
    // Y ≈ V V^T with V = [R_1; …; R_n] Q for an unknown orthogonal Q.
    let mut v = DMatrix::zeros(dim, 3);
    for (k, &o) in order.iter().take(3).enumerate() {
        let s = eig.eigenvalues[o].max(0.0).sqrt();
        v.set_column(k, &(eig.eigenvectors.column(o) * s));
    }
    let block = |k: usize| -> Matrix3<f64> { v.fixed_view::<3, 3>(3 * k, 0).into_owned() };
    let v0 = block(0);
    let rotations: Vec<Matrix3<f64>> = (0..n)
        .map(|k| so3::project_to_so3(&(block(k) * v0.transpose())))
        .collect();
    let rounded: f64 = rels
        .iter()
        .map(|rel| -rel.weight * (rel.r * rotations[rel.i] * rotations[rel.j].transpose()).trace())
        .sum();
    let top: Vec<f64> = order.iter().take(4).map(|&o| eig.eigenvalues[o]).collect();
    let rank_ratio = if n >= 2 && top[2] > 0.0 {
        (top[3] / top[2]).max(0.0)
    } else {
        0.0
    };
    let gap_ok = (rounded - sol.obj_val).abs() <= 1e-6 * sol.obj_val.abs().max(1.0);
    let residuals_deg = rels
        .iter()
        .map(|rel| {
            so3::angle_between(&rel.r, &(rotations[rel.j] * rotations[rel.i].transpose()))
                .to_degrees()
        })
        .collect();
    let report = RotationAveragingReport {
        status: format!("{:?}", sol.status),
        iterations: sol.iterations,
        sdp_objective: sol.obj_val,
        rounded_objective: rounded,
        top_eigenvalues: top,
        rank_ratio,
        tight: rank_ratio < 1e-4 && gap_ok,
        residuals_deg,
        solve_time_s: sol.solve_time,
    };
    Ok((rotations, report))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_rotation(rng: &mut ChaCha8Rng, scale: f64) -> Matrix3<f64> {
        so3::exp(&Vector3::from_fn(|_, _| {
            rng.random_range(-1.0..1.0) * scale
        }))
    }

    fn relations(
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

    #[test]
    fn exact_relative_rotations_are_averaged_exactly_and_the_relaxation_is_tight() {
        let mut rng = ChaCha8Rng::seed_from_u64(61);
        for n in [2, 4, 8] {
            let truth: Vec<Matrix3<f64>> = (0..n).map(|_| random_rotation(&mut rng, 3.0)).collect();
            let (est, rep) =
                average_rotations(n, &relations(&truth, 0.0, &mut rng)).expect("solvable");
            assert!(rep.tight, "{rep:?}");
            for k in 0..n {
                // Gauge R_0 = I: compare R_k R_0^T.
                let want = truth[k] * truth[0].transpose();
                assert!(
                    so3::angle_between(&est[k], &want) < 1e-5,
                    "n {n} camera {k}"
                );
            }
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
    fn disconnected_or_tiny_inputs_are_diagnosed() {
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
    }
}
