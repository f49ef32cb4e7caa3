//! Translation averaging by least unsquared deviations (LUD; Özyeşil & Singer, "Robust camera
//! location estimation by convex programming", CVPR 2015), a second-order cone program solved
//! with Clarabel.
//!
//! Given unit directions `u_ij` with `C_i - C_j ≈ d_ij u_ij` between camera centres, LUD solves
//! `min Σ w_ij ||C_i - C_j - d_ij u_ij||` subject to `d_ij >= 1` and `C_0 = 0`. The unsquared
//! norm makes it robust to a minority of wrong directions; `d_ij >= 1` fixes the scale and
//! excludes the collapsed solution.
//!
//! # Example
//!
//! ```
//! use gcpose::global::translation_averaging::{RelativeDirection, TranslationAveragingReport, average_translations};
//! use gcpose::nalgebra::Vector3;
//! use gcpose::rigs::{Lens, ring};
//!
//! let rig = ring(4, 4.0, 1.5, &Vector3::new(0.0, 0.0, 1.0), &Lens::default())?;
//! let c: Vec<Vector3<f64>> = rig.cameras.iter().map(|c| c.center()).collect();
//! let rels: Vec<RelativeDirection> = (0..4)
//!     .flat_map(|i| (i + 1..4).map(move |j| (i, j)))
//!     .map(|(i, j)| RelativeDirection { i, j, u: (c[i] - c[j]).normalize(), weight: 1.0 })
//!     .collect();
//! let (centres, report): (_, TranslationAveragingReport) = average_translations(4, &rels)?;
//! // The centres come back up to the gauge: `C_0 = 0` and a scale.
//! assert!(centres[0].norm() < 1e-12);
//! let s = centres[1].norm() / (c[1] - c[0]).norm();
//! for i in 1..4 {
//!     assert!((centres[i] - (c[i] - c[0]) * s).norm() < 1e-4 * s);
//! }
//! assert!(report.residuals_deg.iter().all(|d| *d < 1e-2));
//! assert!(average_translations(1, &[]).is_err());
//! # Ok::<(), gcpose::Error>(())
//! ```

use crate::{Error, Result};
use clarabel::algebra::CscMatrix;
use clarabel::solver::SupportedConeT;
use nalgebra::Vector3;
use serde::Serialize;

/// One relative direction between camera centres: `C_i - C_j ≈ d u` with `d > 0`.
///
/// Example: [the module's](crate::global::translation_averaging#example).
#[derive(Clone, Copy, Debug)]
pub struct RelativeDirection {
    /// First camera.
    pub i: usize,
    /// Second camera.
    pub j: usize,
    /// Unit direction from `C_j` to `C_i`, world frame. From a relative pose `x_j = R_ij x_i +
    /// t_ij` and the world rotation `R_j`: `u = R_j^T t_ij / |t_ij|`.
    pub u: Vector3<f64>,
    /// Weight `> 0`.
    pub weight: f64,
}

/// What the translation-averaging step reports.
///
/// Example: [the module's](crate::global::translation_averaging#example).
#[derive(Clone, Debug, Serialize)]
pub struct TranslationAveragingReport {
    /// Clarabel's termination status.
    pub status: String,
    /// Interior-point iterations.
    pub iterations: u32,
    /// The LUD objective at the solution.
    pub objective: f64,
    /// Per relation, the angle between `u_ij` and the solved `C_i - C_j`, degrees.
    pub residuals_deg: Vec<f64>,
}

/// Camera centres from relative directions over `n` cameras (gauge: `C_0 = 0`, scale set by
/// `min d_ij = 1`). Errors on fewer than two cameras, bad indices or weights.
///
/// Example: [the module's](crate::global::translation_averaging#example).
pub fn average_translations(
    n: usize,
    rels: &[RelativeDirection],
) -> Result<(Vec<Vector3<f64>>, TranslationAveragingReport)> {
    if n < 2 {
        return Err(Error::Degenerate(format!(
            "translation averaging needs at least 2 cameras, got {n}"
        )));
    }
    for r in rels {
        if r.i >= n
            || r.j >= n
            || r.i == r.j
            || !(r.weight.is_finite()
                && r.weight > 0.0
                && r.u.norm().is_finite()
                && r.u.norm() > 0.5)
        {
            return Err(Error::Invalid(format!(
                "bad relative direction between cameras {} and {} of {n}",
                r.i, r.j
            )));
        }
    }
    let m = rels.len();
    // Variables: C (3n), then d (m), then the cone epigraph variables e (m).
    let (nc, nd) = (3 * n, m);
    let nvar = nc + 2 * m;
    let mut q = vec![0.0; nvar];
    for (k, r) in rels.iter().enumerate() {
        q[nc + nd + k] = r.weight;
    }
    let (mut ri, mut ci, mut vals, mut b) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut row = |ri: &mut Vec<usize>, b: &mut Vec<f64>, entries: &[(usize, f64)], rhs: f64| {
        let r = b.len();
        for &(c, v) in entries {
            ri.push(r);
            ci.push(c);
            vals.push(v);
        }
        b.push(rhs);
    };
    // C_0 = 0.
    for k in 0..3 {
        row(&mut ri, &mut b, &[(k, 1.0)], 0.0);
    }
    // d_k >= 1: s = -1 + d >= 0.
    for k in 0..m {
        row(&mut ri, &mut b, &[(nc + k, -1.0)], -1.0);
    }
    // (e_k, C_i - C_j - d_k u_k) in the second-order cone.
    for (k, r) in rels.iter().enumerate() {
        row(&mut ri, &mut b, &[(nc + nd + k, -1.0)], 0.0);
        for a in 0..3 {
            row(
                &mut ri,
                &mut b,
                &[(3 * r.i + a, -1.0), (3 * r.j + a, 1.0), (nc + k, r.u[a])],
                0.0,
            );
        }
    }
    let a = CscMatrix::new_from_triplets(b.len(), nvar, ri, ci, vals);
    let p = CscMatrix::zeros((nvar, nvar));
    let mut cones = vec![
        SupportedConeT::ZeroConeT(3),
        SupportedConeT::NonnegativeConeT(m),
    ];
    cones.extend((0..m).map(|_| SupportedConeT::SecondOrderConeT(4)));
    let sol = &super::solve_conic(&p, &q, &a, &b, &cones, None, "translation averaging SOCP")?;
    let centres: Vec<Vector3<f64>> = (0..n)
        .map(|k| Vector3::new(sol.x[3 * k], sol.x[3 * k + 1], sol.x[3 * k + 2]))
        .collect();
    let residuals_deg = rels
        .iter()
        .map(|r| {
            let d = centres[r.i] - centres[r.j];
            (d.normalize().dot(&r.u.normalize()))
                .clamp(-1.0, 1.0)
                .acos()
                .to_degrees()
        })
        .collect();
    Ok((
        centres,
        TranslationAveragingReport {
            status: format!("{:?}", sol.status),
            iterations: sol.iterations,
            objective: sol.obj_val,
            residuals_deg,
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::umeyama;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn exact_directions_give_the_centres_up_to_similarity() {
        let mut rng = ChaCha8Rng::seed_from_u64(71);
        let truth: Vec<Vector3<f64>> = (0..6)
            .map(|_| Vector3::from_fn(|_, _| rng.random_range(-5.0..5.0)))
            .collect();
        let mut rels = Vec::new();
        for i in 0..6 {
            for j in i + 1..6 {
                rels.push(RelativeDirection {
                    i,
                    j,
                    u: (truth[i] - truth[j]).normalize(),
                    weight: 1.0,
                });
            }
        }
        // One grossly wrong direction: LUD's unsquared norm shrugs it off.
        rels[3].u = -rels[3].u;
        let (est, rep) = average_translations(6, &rels).expect("solvable");
        let sim = umeyama(&est, &truth, true).expect("generic");
        for (e, t) in est.iter().zip(&truth) {
            assert!((sim.apply(e) - t).norm() < 1e-4, "{rep:?}");
        }
        assert!(est[0].norm() < 1e-8);
    }

    #[test]
    fn bad_inputs_are_errors() {
        assert!(average_translations(1, &[]).is_err());
        let r = RelativeDirection {
            i: 0,
            j: 3,
            u: Vector3::x(),
            weight: 1.0,
        };
        assert!(average_translations(2, &[r]).is_err());
    }
}
