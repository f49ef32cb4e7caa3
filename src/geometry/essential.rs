//! The essential matrix: from `F` and the intrinsics, projection onto the essential manifold,
//! the four-fold decomposition into `(R, t)` and the cheirality test (Hartley & Zisserman,
//! sec. 9.6).
//!
//! # Example
//!
//! ```
//! use gcpose::camera::{Intrinsics, Pose};
//! use gcpose::geometry::essential::{
//!     decompose_essential, essential_from_fundamental, pose_from_essential, pose_from_fundamental,
//!     project_to_essential, two_view_depths,
//! };
//! use gcpose::geometry::fundamental::{essential_from_pose, from_calibrated};
//! use gcpose::nalgebra::{Vector2, Vector3};
//!
//! // Camera 2 relative to camera 1: `x2 = R x1 + t`, a unit baseline.
//! let rel = Pose::from_rodrigues(&Vector3::new(0.05, -0.3, 0.02), Vector3::new(1.0, 0.1, 0.2).normalize());
//! let e = essential_from_pose(&rel);
//! let e = e / e.norm();
//! assert!((project_to_essential(&(e * 3.0)).normalize() - e).norm() < 1e-9);
//! // Points in front of both cameras, as normalized rays.
//! let pts: Vec<Vector3<f64>> = (0..12)
//!     .map(|i| Vector3::new(0.1 * i as f64 - 0.5, 0.07 * (i % 5) as f64 - 0.1, 4.0 + 0.1 * i as f64))
//!     .collect();
//! let ray = |x: Vector3<f64>| Vector2::new(x.x / x.z, x.y / x.z);
//! let x1: Vec<_> = pts.iter().map(|p| ray(*p)).collect();
//! let x2: Vec<_> = pts.iter().map(|p| ray(rel.transform(p))).collect();
//! let (d1, d2) = two_view_depths(&rel, &x1[0], &x2[0]).expect("rays not parallel");
//! assert!((d1 - pts[0].z).abs() < 1e-9 && (d2 - rel.transform(&pts[0]).z).abs() < 1e-9);
//! // One of the four decompositions is the pose; cheirality picks it.
//! assert!(decompose_essential(&e).iter().any(|p| (p.r - rel.r).norm() < 1e-9));
//! let (pose, in_front) = pose_from_essential(&e, &x1, &x2)?;
//! assert_eq!(in_front, 12);
//! assert!((pose.r - rel.r).norm() < 1e-9 && (pose.t - rel.t).norm() < 1e-9);
//! // In pixels: the same pose from F and the intrinsics.
//! let k = Intrinsics::new(800.0, 320.0, 240.0);
//! let f = from_calibrated(&k, &k, &Pose::identity(), &rel);
//! let e_back = essential_from_fundamental(&f, &k, &k);
//! assert!((e_back.normalize() - e).norm() < 1e-9 || (e_back.normalize() + e).norm() < 1e-9);
//! let p1: Vec<_> = x1.iter().map(|x| k.to_pixel(x)).collect();
//! let p2: Vec<_> = x2.iter().map(|x| k.to_pixel(x)).collect();
//! let (pose, _) = pose_from_fundamental(&f, &k, &k, &p1, &p2)?;
//! assert!((pose.r - rel.r).norm() < 1e-9);
//! # Ok::<(), gcpose::Error>(())
//! ```

use crate::camera::{Intrinsics, Pose};
use crate::{Error, Result};
use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};

/// `E = K2^T F K1` (Hartley & Zisserman eq. 9.12), for `x2^T F x1 = 0` in pixels.
///
/// Example: [the module's](crate::geometry::essential#example).
pub fn essential_from_fundamental(
    f: &Matrix3<f64>,
    k1: &Intrinsics,
    k2: &Intrinsics,
) -> Matrix3<f64> {
    k2.matrix().transpose() * f * k1.matrix()
}

/// The nearest essential matrix in Frobenius norm up to scale: `U diag(1, 1, 0) V^T` from the
/// SVD `E = U diag(a, b, c) V^T` (Hartley & Zisserman, Result 9.19 with unit scale).
///
/// Example: [the module's](crate::geometry::essential#example).
pub fn project_to_essential(e: &Matrix3<f64>) -> Matrix3<f64> {
    let svd = e.svd(true, true);
    let (u, v_t) = (svd.u.expect("computed"), svd.v_t.expect("computed"));
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| svd.singular_values[j].total_cmp(&svd.singular_values[i]));
    let mut d = Matrix3::zeros();
    d[(order[0], order[0])] = 1.0;
    d[(order[1], order[1])] = 1.0;
    u * d * v_t
}

/// The four relative poses `(R, t)` with `E ~ [t]x R` (`x2 = R x1 + t`, `|t| = 1`):
/// `R ∈ {U W V^T, U W^T V^T}`, `t = ±u3` (Hartley & Zisserman, Result 9.19), in the order
/// `(R_a, t), (R_a, -t), (R_b, t), (R_b, -t)`. `E` need not be exactly essential; it is
/// projected first.
///
/// Example: [the module's](crate::geometry::essential#example).
pub fn decompose_essential(e: &Matrix3<f64>) -> [Pose; 4] {
    let svd = project_to_essential(e).svd(true, true);
    let (mut u, mut v_t) = (svd.u.expect("computed"), svd.v_t.expect("computed"));
    // Order the singular vectors so that the zero singular value comes last.
    let k = (0..3)
        .min_by(|&i, &j| svd.singular_values[i].total_cmp(&svd.singular_values[j]))
        .expect("three values");
    if k != 2 {
        u.swap_columns(k, 2);
        v_t.swap_rows(k, 2);
    }
    // Only the sign of the null vectors is free; fix det U = det V = +1.
    if u.determinant() < 0.0 {
        u.column_mut(2).neg_mut();
    }
    if v_t.determinant() < 0.0 {
        v_t.row_mut(2).neg_mut();
    }
    let w = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
    let ra = u * w * v_t;
    let rb = u * w.transpose() * v_t;
    let t: Vector3<f64> = u.column(2).into_owned();
    [
        Pose::new(ra, t),
        Pose::new(ra, -t),
        Pose::new(rb, t),
        Pose::new(rb, -t),
    ]
}

/// Depths `(λ1, λ2)` of the least-squares two-view triangulation of the normalized rays
/// `a = (x1, 1)`, `b = (x2, 1)` under `x2 = R x1 + t`: minimizes `|λ2 b - λ1 R a - t|`.
/// `None` for parallel rays.
///
/// Example: [the module's](crate::geometry::essential#example).
pub fn two_view_depths(pose: &Pose, x1: &Vector2<f64>, x2: &Vector2<f64>) -> Option<(f64, f64)> {
    let ra = pose.r * x1.push(1.0);
    let b = x2.push(1.0);
    // Normal equations of [R a, -b] [λ1, λ2]^T = -t.
    let m = Matrix2::new(ra.dot(&ra), -ra.dot(&b), -ra.dot(&b), b.dot(&b));
    let rhs = Vector2::new(-ra.dot(&pose.t), b.dot(&pose.t));
    let det = m.determinant();
    if det.abs() <= 1e-12 * m[(0, 0)] * m[(1, 1)] {
        return None;
    }
    let l = m.try_inverse()? * rhs;
    Some((l.x, l.y))
}

/// The relative pose among [`decompose_essential`]'s four with the most correspondences in
/// front of both cameras (cheirality, Hartley & Zisserman sec. 9.6.3), and that count. Points
/// are normalized image coordinates (`K^-1 x`). `Err(Degenerate)` when no point lies in front
/// of both cameras for any candidate, `Err(Invalid)` on slices of different length.
///
/// Example: [the module's](crate::geometry::essential#example).
pub fn pose_from_essential(
    e: &Matrix3<f64>,
    x1: &[Vector2<f64>],
    x2: &[Vector2<f64>],
) -> Result<(Pose, usize)> {
    if x1.len() != x2.len() {
        return Err(Error::Invalid(format!(
            "pose from E: {} points in view 1 but {} in view 2",
            x1.len(),
            x2.len()
        )));
    }
    let (best, count) = decompose_essential(e)
        .into_iter()
        .map(|p| {
            let n = x1
                .iter()
                .zip(x2)
                .filter(|(a, b)| {
                    two_view_depths(&p, a, b).is_some_and(|(l1, l2)| l1 > 0.0 && l2 > 0.0)
                })
                .count();
            (p, n)
        })
        .fold(
            (Pose::identity(), 0),
            |acc, c| if c.1 > acc.1 { c } else { acc },
        );
    if count == 0 {
        return Err(Error::Degenerate(
            "pose from E: no correspondence lies in front of both cameras".into(),
        ));
    }
    Ok((best, count))
}

/// The relative pose from `F`, the intrinsics and pixel correspondences: `E = K2^T F K1`, then
/// [`pose_from_essential`] on `K^-1 x`. Distortion must already be removed.
///
/// Example: [the module's](crate::geometry::essential#example).
pub fn pose_from_fundamental(
    f: &Matrix3<f64>,
    k1: &Intrinsics,
    k2: &Intrinsics,
    x1: &[Vector2<f64>],
    x2: &[Vector2<f64>],
) -> Result<(Pose, usize)> {
    let n1: Vec<Vector2<f64>> = x1.iter().map(|p| k1.to_normalized(p)).collect();
    let n2: Vec<Vector2<f64>> = x2.iter().map(|p| k2.to_normalized(p)).collect();
    pose_from_essential(&essential_from_fundamental(f, k1, k2), &n1, &n2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::so3;
    use crate::geometry::fundamental::{essential_from_pose, from_calibrated};
    use crate::synth::scene::{person_cloud, project_pair, random_camera};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn projection_gives_two_equal_singular_values_and_keeps_essential_matrices() {
        let m = Matrix3::new(3.0, 1.0, 0.2, -1.0, 2.0, 0.5, 0.3, 0.1, 1.0);
        let e = project_to_essential(&m);
        let mut s = e.singular_values().as_slice().to_vec();
        s.sort_by(f64::total_cmp);
        assert!(s[0].abs() < 1e-12 && (s[1] - 1.0).abs() < 1e-12 && (s[2] - 1.0).abs() < 1e-12);
        let rel = Pose::from_rodrigues(
            &Vector3::new(0.2, -0.4, 0.1),
            Vector3::new(1.0, 0.5, -0.2).normalize(),
        );
        let e_true = essential_from_pose(&rel);
        assert!((project_to_essential(&(e_true * 3.0)) - e_true).amax() < 1e-12);
    }

    #[test]
    fn decomposition_returns_the_true_pose_and_the_expected_candidates() {
        let mut rng = ChaCha8Rng::seed_from_u64(0xE_0001);
        for trial in 0..20 {
            let c1 = random_camera(&mut rng, "a", 1150.0);
            let c2 = random_camera(&mut rng, "b", 950.0);
            let rel = c1.pose.relative_to(&c2.pose);
            let t_unit = rel.t.normalize();
            let f = from_calibrated(&c1.intrinsics, &c2.intrinsics, &c1.pose, &c2.pose) * 1e3;
            let e = essential_from_fundamental(&f, &c1.intrinsics, &c2.intrinsics);
            // The four candidates: (R, ±t) and the twisted pair (R_π R, ±t), R_π the half turn
            // about the baseline.
            let r_twist = (t_unit * t_unit.transpose() * 2.0 - Matrix3::identity()) * rel.r;
            let expected = [
                (rel.r, t_unit),
                (rel.r, -t_unit),
                (r_twist, t_unit),
                (r_twist, -t_unit),
            ];
            let cands = decompose_essential(&e);
            for (r, t) in expected {
                let hits = cands
                    .iter()
                    .filter(|p| so3::angle_between(&p.r, &r) < 1e-9 && (p.t - t).norm() < 1e-9)
                    .count();
                assert_eq!(
                    hits, 1,
                    "trial {trial}: candidate ({r}, {t}) found {hits} times"
                );
            }
            let (x1, x2) = project_pair(&c1, &c2, &person_cloud(&mut rng, 30));
            let (pose, n) = pose_from_fundamental(&f, &c1.intrinsics, &c2.intrinsics, &x1, &x2)
                .expect("points in front");
            assert_eq!(n, 30, "trial {trial}");
            assert!(so3::angle_between(&pose.r, &rel.r) < 1e-9, "trial {trial}");
            assert!((pose.t - t_unit).norm() < 1e-9, "trial {trial}");
        }
    }

    #[test]
    fn triangulated_depths_are_the_true_depths() {
        let rel = Pose::from_rodrigues(&Vector3::new(0.1, 0.5, 0.0), Vector3::new(-1.0, 0.2, 0.3));
        let x = Vector3::new(0.3, -0.2, 4.0);
        let y = rel.transform(&x);
        let (l1, l2) =
            two_view_depths(&rel, &(x.xy() / x.z), &(y.xy() / y.z)).expect("not parallel");
        assert!((l1 - x.z).abs() < 1e-12 && (l2 - y.z).abs() < 1e-12);
        let none = pose_from_essential(&essential_from_pose(&rel), &[], &[]);
        assert!(matches!(none, Err(Error::Degenerate(_))));
    }
}
