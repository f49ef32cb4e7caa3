//! The normalized eight-point algorithm for `F` (Hartley & Zisserman, Alg. 11.1; Hartley 1997),
//! optionally weighted for IRLS and local optimization.
//!
//! # Example
//!
//! ```
//! use gcpose::camera::{Camera, Intrinsics, Pose};
//! use gcpose::geometry::eight_point::{design_row, fundamental_8pt, fundamental_8pt_weighted};
//! use gcpose::geometry::fundamental::{epipolar_residual, from_projections, normalized};
//! use gcpose::nalgebra::{SVector, Vector3};
//!
//! let view = |eye: Vector3<f64>| {
//!     let pose = Pose::look_at(&eye, &Vector3::new(0.0, 0.0, 1.0), &Vector3::z()).expect("a valid view");
//!     Camera::new("cam", Intrinsics::new(1000.0, 960.0, 540.0), pose, [1920.0, 1080.0])
//! };
//! let (c1, c2) = (view(Vector3::new(0.0, -4.0, 1.5)), view(Vector3::new(3.0, -3.0, 2.5)));
//! let truth = normalized(&from_projections(&c1.projection_matrix(), &c2.projection_matrix()));
//! let pts: Vec<Vector3<f64>> = (0..20)
//!     .map(|i| {
//!         let a = i as f64;
//!         Vector3::new((1.3 * a).sin() * 0.8, (0.7 * a).cos() * 0.6, 0.2 + 0.09 * a)
//!     })
//!     .collect();
//! let x1: Vec<_> = pts.iter().map(|p| c1.project(p)).collect();
//! let x2: Vec<_> = pts.iter().map(|p| c2.project(p)).collect();
//! assert!((normalized(&fundamental_8pt(&x1, &x2)?) - truth).norm() < 1e-6);
//! let w = vec![1.0; pts.len()];
//! assert!((normalized(&fundamental_8pt_weighted(&x1, &x2, &w)?) - truth).norm() < 1e-6);
//! // A design row dotted with F (row-major) is the epipolar residual.
//! let f_row_major = SVector::<f64, 9>::from_iterator(truth.transpose().iter().copied());
//! let r = design_row(&x1[0], &x2[0]).dot(&f_row_major);
//! assert!((r - epipolar_residual(&truth, &x1[0], &x2[0])).abs() < 1e-9);
//! // Too few matches is an error, not a guess.
//! assert!(fundamental_8pt(&x1[..7], &x2[..7]).is_err());
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::fundamental::{enforce_rank2, normalized};
use super::normalize::{apply, hartley_transform};
use crate::{Error, Result};
use nalgebra::{Matrix3, SMatrix, SVector, SymmetricEigen, Vector2};

/// The row of the design matrix `A f = 0` of one correspondence, for `f` the row-major entries
/// of `F` (`x2^T F x1 = sum_ij x2_i F_ij x1_j`).
///
/// Example: [the module's](crate::geometry::eight_point#example).
pub fn design_row(x1: &Vector2<f64>, x2: &Vector2<f64>) -> SVector<f64, 9> {
    SVector::<f64, 9>::from_column_slice(&[
        x2.x * x1.x,
        x2.x * x1.y,
        x2.x,
        x2.y * x1.x,
        x2.y * x1.y,
        x2.y,
        x1.x,
        x1.y,
        1.0,
    ])
}

/// `F` from `n >= 8` correspondences `x2^T F x1 = 0` (pixels) by the normalized eight-point
/// algorithm: Hartley-normalize both images, take the least-squares null vector of the design
/// matrix, project onto rank 2 (nearest in Frobenius norm), denormalize
/// (`F = T2^T F_n T1`). Returned with unit Frobenius norm (see [`normalized`]).
///
/// Errors: `Invalid` when the slices differ in length or hold non-finite values, `Degenerate`
/// with fewer than 8 correspondences or when the null space is not one-dimensional (for
/// example all points on a line, or coincident).
///
/// Example: [the module's](crate::geometry::eight_point#example).
pub fn fundamental_8pt(x1: &[Vector2<f64>], x2: &[Vector2<f64>]) -> Result<Matrix3<f64>> {
    solve(x1, x2, None)
}

/// The weighted normalized eight-point algorithm: minimizes `sum_i w_i (x2_i^T F x1_i)^2` over
/// unit-norm `F` in Hartley-normalized coordinates (the normalization uses all points,
/// unweighted), then enforces rank 2 and denormalizes. With `w_i = 1 / ||grad||^2` from a
/// previous estimate this is one IRLS step towards the Sampson error (Hartley & Zisserman,
/// sec. 11.4.3). Weights must be finite and `>= 0`; at least 8 must be positive.
///
/// Example: [the module's](crate::geometry::eight_point#example).
pub fn fundamental_8pt_weighted(
    x1: &[Vector2<f64>],
    x2: &[Vector2<f64>],
    weights: &[f64],
) -> Result<Matrix3<f64>> {
    if weights.len() != x1.len() {
        return Err(Error::Invalid(format!(
            "eight-point: {} weights for {} correspondences",
            weights.len(),
            x1.len()
        )));
    }
    if let Some(i) = weights.iter().position(|w| !(w.is_finite() && *w >= 0.0)) {
        return Err(Error::Invalid(format!(
            "eight-point: weight {i} is {} (must be finite and >= 0)",
            weights[i]
        )));
    }
    let positive = weights.iter().filter(|w| **w > 0.0).count();
    if positive < 8 {
        return Err(Error::Degenerate(format!(
            "eight-point: {positive} positive weights, need 8"
        )));
    }
    solve(x1, x2, Some(weights))
}

fn solve(x1: &[Vector2<f64>], x2: &[Vector2<f64>], w: Option<&[f64]>) -> Result<Matrix3<f64>> {
    if x1.len() != x2.len() {
        return Err(Error::Invalid(format!(
            "eight-point: {} points in view 1 but {} in view 2",
            x1.len(),
            x2.len()
        )));
    }
    if x1.len() < 8 {
        return Err(Error::Degenerate(format!(
            "eight-point: {} correspondences, need 8",
            x1.len()
        )));
    }
    let not_finite = |p: &Vector2<f64>| !(p.x.is_finite() && p.y.is_finite());
    if let Some(i) = x1
        .iter()
        .zip(x2)
        .position(|(a, b)| not_finite(a) || not_finite(b))
    {
        return Err(Error::Invalid(format!(
            "eight-point: correspondence {i} is not finite"
        )));
    }
    let degenerate = || Error::Degenerate("eight-point: points coincide in one view".into());
    let t1 = hartley_transform(x1).ok_or_else(degenerate)?;
    let t2 = hartley_transform(x2).ok_or_else(degenerate)?;
    let mut m = SMatrix::<f64, 9, 9>::zeros();
    for (i, (a, b)) in x1.iter().zip(x2).enumerate() {
        let wi = w.map_or(1.0, |w| w[i]);
        if wi > 0.0 {
            let r = design_row(&apply(&t1, a), &apply(&t2, b));
            m.ger(wi, &r, &r, 1.0);
        }
    }
    let fn_ = null_vector_9(&m).ok_or_else(|| {
        Error::Degenerate("eight-point: the epipolar constraints leave F ambiguous".into())
    })?;
    let f = t2.transpose() * enforce_rank2(&fn_) * t1;
    Ok(normalized(&f))
}

/// The eigenvector of the smallest eigenvalue of the symmetric `m = A^T W A`, as a row-major
/// 3x3 matrix; `None` when the second-smallest eigenvalue is negligible (ambiguous null space).
fn null_vector_9(m: &SMatrix<f64, 9, 9>) -> Option<Matrix3<f64>> {
    let eig = SymmetricEigen::new(*m);
    let mut order: [usize; 9] = std::array::from_fn(|i| i);
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let max = eig.eigenvalues[order[8]];
    if !(max.is_finite() && max > 0.0) || eig.eigenvalues[order[1]] <= 1e-13 * max {
        return None;
    }
    let v = eig.eigenvectors.column(order[0]);
    Some(Matrix3::new(
        v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8],
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::fundamental::{from_projections, sampson};
    use crate::synth::scene::{gaussian, person_cloud, project_pair, random_camera};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn eight_point_recovers_f_from_exact_data() {
        let mut rng = ChaCha8Rng::seed_from_u64(0x8_0001);
        for trial in 0..20 {
            let (fa, fb) = (
                1000.0 + 100.0 * gaussian(&mut rng),
                900.0 + 100.0 * gaussian(&mut rng),
            );
            let c1 = random_camera(&mut rng, "a", fa);
            let c2 = random_camera(&mut rng, "b", fb);
            let f_true = normalized(&from_projections(
                &c1.projection_matrix(),
                &c2.projection_matrix(),
            ));
            let n = if trial % 2 == 0 { 8 } else { 100 };
            let (x1, x2) = project_pair(&c1, &c2, &person_cloud(&mut rng, n));
            let f = fundamental_8pt(&x1, &x2).expect("generic data");
            assert!((f - f_true).amax() < 1e-9, "trial {trial}: {f} vs {f_true}");
        }
    }

    #[test]
    fn weighted_eight_point_ignores_zero_weight_outliers() {
        let mut rng = ChaCha8Rng::seed_from_u64(0x8_0002);
        let c1 = random_camera(&mut rng, "a", 1100.0);
        let c2 = random_camera(&mut rng, "b", 900.0);
        let f_true = normalized(&from_projections(
            &c1.projection_matrix(),
            &c2.projection_matrix(),
        ));
        let (x1, mut x2) = project_pair(&c1, &c2, &person_cloud(&mut rng, 50));
        let mut w = vec![1.0; 50];
        for i in (0..50).step_by(5) {
            x2[i] += Vector2::new(40.0, -30.0);
            w[i] = 0.0;
        }
        let f = fundamental_8pt_weighted(&x1, &x2, &w).expect("40 clean points");
        assert!((f - f_true).amax() < 1e-9);
        // Without the weights the outliers spoil the estimate: the test can fail.
        let g = fundamental_8pt(&x1, &x2).expect("50 points");
        let worst = x1.iter().zip(&x2).zip(&w).filter(|(_, w)| **w > 0.0);
        assert!(
            worst
                .map(|((a, b), _)| sampson(&g, a, b))
                .fold(0.0, f64::max)
                > 0.1
        );
    }

    #[test]
    fn eight_point_reports_bad_input() {
        let p = vec![Vector2::new(1.0, 2.0); 7];
        assert!(matches!(fundamental_8pt(&p, &p), Err(Error::Degenerate(_))));
        let q = vec![Vector2::new(1.0, 2.0); 9];
        assert!(matches!(fundamental_8pt(&q, &p), Err(Error::Invalid(_))));
        assert!(matches!(fundamental_8pt(&q, &q), Err(Error::Degenerate(_))));
        let mut rng = ChaCha8Rng::seed_from_u64(0x8_0003);
        let line: Vec<Vector2<f64>> = (0..12)
            .map(|i| Vector2::new(i as f64, 2.0 * i as f64))
            .collect();
        let other: Vec<Vector2<f64>> = (0..12)
            .map(|_| Vector2::new(gaussian(&mut rng), gaussian(&mut rng)))
            .collect();
        // Collinear points in view 1: every F = m l^T fits, the null space is 3-dimensional.
        assert!(matches!(
            fundamental_8pt(&line, &other),
            Err(Error::Degenerate(_))
        ));
        let w = vec![1.0; 12];
        let mut bad = w.clone();
        bad[3] = f64::NAN;
        assert!(matches!(
            fundamental_8pt_weighted(&line, &other, &bad),
            Err(Error::Invalid(_))
        ));
        assert!(matches!(
            fundamental_8pt_weighted(&line, &other, &w[..11]),
            Err(Error::Invalid(_))
        ));
    }
}

/// Maps pixels by a homography (test helper).
#[cfg(test)]
fn warp(h: &Matrix3<f64>, x: &[Vector2<f64>]) -> Vec<Vector2<f64>> {
    x.iter()
        .map(|p| {
            let q = h * p.push(1.0);
            q.xy() / q.z
        })
        .collect()
}

#[cfg(test)]
mod transform_tests {
    use super::*;
    use crate::camera::{Camera, Pose, so3};
    use crate::geometry::fundamental::from_projections;
    use crate::synth::scene::{person_cloud, project_pair, random_camera};
    use nalgebra::Vector3;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn f_is_unchanged_by_a_similarity_of_the_world() {
        let mut rng = ChaCha8Rng::seed_from_u64(0x8_0004);
        let c1 = random_camera(&mut rng, "a", 1150.0);
        let c2 = random_camera(&mut rng, "b", 1000.0);
        let pts = person_cloud(&mut rng, 40);
        let (x1, x2) = project_pair(&c1, &c2, &pts);
        let f = fundamental_8pt(&x1, &x2).expect("generic");
        // World X' = s Q X + d; cameras follow: R' = R Q^T, t' = s t - R' d (same pixels).
        let (s, q, d) = (
            2.5,
            so3::exp(&Vector3::new(0.3, -1.1, 0.7)),
            Vector3::new(3.0, -1.0, 0.5),
        );
        let move_cam = |c: &Camera| {
            let r = c.pose.r * q.transpose();
            Camera::new(
                "m",
                c.intrinsics,
                Pose::new(r, c.pose.t * s - r * d),
                [1000.0, 1000.0],
            )
        };
        let (m1, m2) = (move_cam(&c1), move_cam(&c2));
        let moved: Vec<Vector3<f64>> = pts.iter().map(|x| q * x * s + d).collect();
        let (y1, y2) = project_pair(&m1, &m2, &moved);
        for (a, b) in x1.iter().zip(&y1).chain(x2.iter().zip(&y2)) {
            assert!((a - b).norm() < 1e-8, "pixels moved");
        }
        let g = fundamental_8pt(&y1, &y2).expect("generic");
        let from_moved = normalized(&from_projections(
            &m1.projection_matrix(),
            &m2.projection_matrix(),
        ));
        assert!((g - f).amax() < 1e-9 && (from_moved - f).amax() < 1e-9);
    }

    #[test]
    fn f_transforms_contragrediently_under_image_homographies() {
        let mut rng = ChaCha8Rng::seed_from_u64(0x8_0005);
        let c1 = random_camera(&mut rng, "a", 1150.0);
        let c2 = random_camera(&mut rng, "b", 1000.0);
        let (x1, x2) = project_pair(&c1, &c2, &person_cloud(&mut rng, 40));
        let f = fundamental_8pt(&x1, &x2).expect("generic");
        let h1 = Matrix3::new(1.1, 0.05, 20.0, -0.02, 0.95, -15.0, 1e-5, 2e-5, 1.0);
        let h2 = Matrix3::new(0.9, -0.1, 5.0, 0.08, 1.05, 12.0, -2e-5, 1e-5, 1.0);
        let g = fundamental_8pt(&warp(&h1, &x1), &warp(&h2, &x2)).expect("generic");
        let (h1i, h2i) = (
            h1.try_inverse().expect("invertible"),
            h2.try_inverse().expect("invertible"),
        );
        let expected = normalized(&(h2i.transpose() * f * h1i));
        assert!((g - expected).amax() < 1e-9, "{g} vs {expected}");
        // And not the naive H2 F H1 (the test can tell the two apart).
        assert!((g - normalized(&(h2 * f * h1))).amax() > 1e-3);
    }
}

#[cfg(test)]
mod property_tests {
    use super::*;
    use crate::geometry::fundamental::from_projections;
    use crate::synth::scene::{person_cloud, project_pair, random_camera};
    use proptest::prelude::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        /// On exact data from any generic pair, the eight-point estimate is the true `F`, and
        /// mapping the images by homographies maps it to `H2^-T F H1^-1`.
        #[test]
        fn eight_point_is_exact_and_homography_covariant(
            seed in any::<u64>(),
            h in proptest::array::uniform8(-0.2f64..0.2),
        ) {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let c1 = random_camera(&mut rng, "a", 1150.0);
            let c2 = random_camera(&mut rng, "b", 900.0);
            let (x1, x2) = project_pair(&c1, &c2, &person_cloud(&mut rng, 30));
            let f_true = normalized(&from_projections(&c1.projection_matrix(), &c2.projection_matrix()));
            let f = fundamental_8pt(&x1, &x2).expect("generic");
            prop_assert!((f - f_true).amax() < 1e-8);
            // Homographies near the identity (in a 1000 px frame) keep the points in front.
            let s = Matrix3::new(1e-3, 0.0, 0.0, 0.0, 1e-3, 0.0, 0.0, 0.0, 1.0);
            let h1 = s.try_inverse().expect("diagonal")
                * Matrix3::new(1.0 + h[0], h[1], h[2], h[3], 1.0 + h[4], h[5], 0.0, 0.0, 1.0)
                * s;
            let h2 = s.try_inverse().expect("diagonal")
                * Matrix3::new(1.0, h[6], 0.1, h[7], 1.0, -0.1, 0.1 * h[0], 0.1 * h[1], 1.0)
                * s;
            let g = fundamental_8pt(&warp(&h1, &x1), &warp(&h2, &x2)).expect("generic");
            let inv = |m: &Matrix3<f64>| m.try_inverse().expect("near identity");
            let expected = normalized(&(inv(&h2).transpose() * f * inv(&h1)));
            prop_assert!((g - expected).amax() < 1e-7, "{} vs {}", g, expected);
        }
    }
}
