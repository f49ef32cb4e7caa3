//! Linear (DLT) triangulation of one point from two or more calibrated views.
//!
//! For each view with projection matrix `P` (rows `p1, p2, p3`) and undistorted pixel `(u, v)`,
//! the constraint `x × (P X) = 0` gives the two rows `u p3 - p1` and `v p3 - p2` of `A X = 0`
//! (Hartley & Zisserman, sec. 12.2). Each row is scaled to unit norm before stacking, so the
//! solution does not depend on the scale (or sign) of any `P`, and multiplied by the view's
//! weight when weights are given. `X` is the right singular vector of `A` of the smallest
//! singular value.

use crate::{Error, Result};
use nalgebra::{DMatrix, Matrix3x4, Matrix4, RowVector4, Vector2, Vector3, Vector4};

/// Below this ratio of the third to the first singular value of `A` the null space of `A` is
/// more than one-dimensional (coincident rays, one effective view): no unique point.
const RANK_TOL: f64 = 1e-10;
/// A solution whose homogeneous coordinate `w` (of the unit vector `X`) is below this is a
/// point at infinity (parallel rays); 1e-12 is a point about 1e12 world units away.
const INFINITY_TOL: f64 = 1e-12;

/// Triangulates one point by DLT from `projections[i]` and undistorted `pixels[i]`.
///
/// `weights`, when given, multiply each view's two (unit-normalized) rows; a weight of 0 removes
/// the view. No cheirality test is made.
///
/// Errors: [`Error::Invalid`] when the lengths disagree or an input of a used view is not
/// finite (naming the view); [`Error::Degenerate`] when fewer than two views have a positive
/// weight, when a view's rows vanish (a pixel on the camera's principal plane), when the rays
/// do not determine a unique point (rank deficiency: coincident rays) or when the point is at
/// infinity (parallel rays).
///
/// ```
/// use gcpose::nalgebra::{Matrix3x4, Vector2, Vector3};
/// use gcpose::triangulation::dlt::triangulate_dlt;
/// let p0 = Matrix3x4::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0);
/// let p1 = Matrix3x4::new(1.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0);
/// let x = Vector3::new(0.2, -0.1, 4.0);
/// let pixel = |p: &Matrix3x4<f64>| (p * x.push(1.0)).xy() / (p * x.push(1.0)).z;
/// let got = triangulate_dlt(&[p0, p1], &[pixel(&p0), pixel(&p1)], None).unwrap();
/// assert!((got - x).norm() < 1e-12);
/// assert!(triangulate_dlt(&[p0, p0], &[pixel(&p0), pixel(&p0)], None).is_err());
/// ```
pub fn triangulate_dlt(
    projections: &[Matrix3x4<f64>],
    pixels: &[Vector2<f64>],
    weights: Option<&[f64]>,
) -> Result<Vector3<f64>> {
    let n = projections.len();
    if pixels.len() != n || weights.is_some_and(|w| w.len() != n) {
        return Err(Error::Invalid(format!(
            "triangulation: {n} projection matrices, {} pixels{}: one of each per view",
            pixels.len(),
            weights.map_or_else(String::new, |w| format!(", {} weights", w.len()))
        )));
    }
    let weight = |i: usize| weights.map_or(1.0, |w| w[i]);
    let used: Vec<usize> = (0..n)
        .filter(|&i| {
            let w = weight(i);
            w.is_finite() && w > 0.0
        })
        .collect();
    if used.len() < 2 {
        return Err(Error::Degenerate(format!(
            "triangulation: {} view(s) with a positive weight, need two",
            used.len()
        )));
    }
    let mut a = DMatrix::zeros(2 * used.len(), 4);
    for (k, &i) in used.iter().enumerate() {
        let p = &projections[i];
        let x = &pixels[i];
        if !p.iter().chain(x.iter()).all(|v| v.is_finite()) {
            return Err(Error::Invalid(format!(
                "triangulation: view {i}: its projection matrix or pixel is not finite"
            )));
        }
        for (r, coord) in [x.x, x.y].into_iter().enumerate() {
            let row: RowVector4<f64> = coord * p.row(2) - p.row(r);
            let norm = row.norm();
            if norm == 0.0 {
                return Err(Error::Degenerate(format!(
                    "triangulation: view {i}: its constraint rows vanish (a zero projection matrix?)"
                )));
            }
            a.set_row(2 * k + r, &(row * (weight(i) / norm)));
        }
    }
    let svd = a.svd(false, true);
    let v_t = svd
        .v_t
        .ok_or_else(|| Error::Degenerate("triangulation: the SVD did not converge".into()))?;
    let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
    order.sort_by(|&i, &j| svd.singular_values[j].total_cmp(&svd.singular_values[i]));
    let s = &svd.singular_values;
    if order.len() < 4 || s[order[2]] <= RANK_TOL * s[order[0]] {
        return Err(Error::Degenerate(
            "triangulation: the rays do not determine a unique point (they coincide: one effective view)".into(),
        ));
    }
    let row = v_t.row(order[3]);
    let h = Vector4::new(row[0], row[1], row[2], row[3]);
    if h[3].abs() < INFINITY_TOL {
        return Err(Error::Degenerate(
            "triangulation: the point is at infinity (parallel rays)".into(),
        ));
    }
    Ok(h.xyz() / h[3])
}

/// Inverse iteration for [`triangulate_pair`] stops when the unit vector moves less than this.
const PAIR_STEP_TOL: f64 = 1e-14;
/// Inverse iteration for [`triangulate_pair`] hands over to the SVD after this many steps: a
/// slow iteration means a small gap between the two smallest singular values, where the SVD is
/// the accurate one (and decides the rank).
const PAIR_MAX_STEPS: usize = 8;

/// [`triangulate_dlt`] of two views, unweighted, for the robust triangulation's hypotheses
/// (every pair of views of every joint: most of the calls).
///
/// The same point, the null vector of the same 4×4 matrix `A` (the two views' unit-normalized
/// rows), found by inverse iteration on `AᵀA` (one LU factorization, then a few 4×4 solves)
/// instead of an SVD of `A`: about five times faster. The iteration converges at the ratio of
/// the two smallest eigenvalues of `AᵀA`, which is about the squared reprojection error over
/// the squared triangulation angle, so a few steps reach the SVD's vector to rounding. Where it
/// does not converge within [`PAIR_MAX_STEPS`], or the factorization fails (an exact null
/// space), the answer is the SVD's, [`triangulate_dlt`] itself, with its errors. The result is
/// that of [`triangulate_dlt`] to about 1e-12 relative (tested), and errors where it errors;
/// the point-at-infinity test is the same.
pub(crate) fn triangulate_pair(
    p: [&Matrix3x4<f64>; 2],
    x: [&Vector2<f64>; 2],
) -> Result<Vector3<f64>> {
    let fallback = || triangulate_dlt(&[*p[0], *p[1]], &[*x[0], *x[1]], None);
    let mut m = Matrix4::<f64>::zeros();
    for (p, x) in p.into_iter().zip(x) {
        if !p.iter().chain(x.iter()).all(|v| v.is_finite()) {
            return fallback();
        }
        for (r, coord) in [x.x, x.y].into_iter().enumerate() {
            let row: RowVector4<f64> = coord * p.row(2) - p.row(r);
            let norm2 = row.norm_squared();
            if norm2 == 0.0 {
                return fallback();
            }
            m += row.transpose() * row / norm2;
        }
    }
    let lu = m.lu();
    // The start: the homogeneous coordinate. The null vector of a finite point has a
    // substantial one (w = 1 / |(X, 1)|), so the start is never orthogonal to it.
    let start = Vector4::new(0.0, 0.0, 0.0, 1.0);
    let Some(v) = inverse_iteration(start, |v| lu.solve(v), PAIR_STEP_TOL, PAIR_MAX_STEPS) else {
        return fallback();
    };
    if v[3].abs() < INFINITY_TOL {
        return Err(Error::Degenerate(
            "triangulation: the point is at infinity (parallel rays)".into(),
        ));
    }
    Ok(v.xyz() / v[3])
}

/// Inverse iteration from the unit vector `start`: `v ← y / |y|` with `y = solve(v)` (a
/// solve with `M`, or a product with its inverse or adjugate), `y`'s sign kept on `v`'s side,
/// until `v` moves less than `tol`; the unit eigenvector of `M`'s smallest eigenvalue where the
/// gap to the next one is wide. `None` where it does not converge within `steps`, or a `y`
/// is missing (a failed solve), zero or not finite.
pub(crate) fn inverse_iteration(
    start: Vector4<f64>,
    solve: impl Fn(&Vector4<f64>) -> Option<Vector4<f64>>,
    tol: f64,
    steps: usize,
) -> Option<Vector4<f64>> {
    let mut v = start;
    for _ in 0..steps {
        let y = solve(&v)?;
        let norm = y.norm();
        if !(norm.is_finite() && norm > 0.0) {
            return None;
        }
        let mut y = y / norm;
        if y.dot(&v) < 0.0 {
            y = -y;
        }
        let step = (y - v).norm();
        v = y;
        if step < tol {
            return Some(v);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Camera, Intrinsics, Pose};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// `n` cameras 60 degrees apart on a ring of radius 4 m around the origin, looking at it
    /// (not spread over the full circle: two opposite cameras cannot triangulate depth).
    fn ring(n: usize) -> Vec<Camera> {
        (0..n)
            .map(|i| {
                let a = i as f64 * std::f64::consts::FRAC_PI_3 + 0.3;
                let eye = Vector3::new(4.0 * a.cos(), 4.0 * a.sin(), 1.2 + 0.1 * i as f64);
                let pose = Pose::look_at(&eye, &Vector3::new(0.0, 0.0, 1.0), &Vector3::z())
                    .expect("not parallel");
                Camera::new(
                    format!("c{i}"),
                    Intrinsics::new(1500.0 + 20.0 * i as f64, 540.0, 960.0),
                    pose,
                    [1080.0, 1920.0],
                )
            })
            .collect()
    }

    fn pixel(p: &Matrix3x4<f64>, x: &Vector3<f64>) -> Vector2<f64> {
        let h = p * x.push(1.0);
        h.xy() / h.z
    }

    #[test]
    fn exact_recovery_from_two_to_six_views() {
        let mut rng = ChaCha8Rng::seed_from_u64(0xd17_0001);
        for n in 2..=6 {
            let ps: Vec<_> = ring(n).iter().map(Camera::projection_matrix).collect();
            for _ in 0..20 {
                let x = Vector3::new(
                    rng.random_range(-0.8..0.8),
                    rng.random_range(-0.8..0.8),
                    rng.random_range(0.0..2.0),
                );
                let px: Vec<_> = ps.iter().map(|p| pixel(p, &x)).collect();
                let got = triangulate_dlt(&ps, &px, None).expect("well posed");
                assert!((got - x).norm() < 1e-9, "n = {n}: {got} vs {x}");
                let w: Vec<f64> = (0..n).map(|i| 0.2 + i as f64).collect();
                let got = triangulate_dlt(&ps, &px, Some(&w)).expect("well posed");
                assert!((got - x).norm() < 1e-9, "weighted n = {n}");
            }
        }
    }

    #[test]
    fn invariant_to_scaling_a_camera_matrix() {
        let mut rng = ChaCha8Rng::seed_from_u64(0xd17_0002);
        let ps: Vec<_> = ring(3).iter().map(Camera::projection_matrix).collect();
        let x = Vector3::new(0.2, -0.1, 1.3);
        // Noisy pixels, so that the solution is a least-squares one and scaling could matter.
        let px: Vec<_> = ps
            .iter()
            .map(|p| {
                pixel(p, &x)
                    + Vector2::new(rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0))
            })
            .collect();
        let base = triangulate_dlt(&ps, &px, None).expect("well posed");
        assert!((base - x).norm() > 1e-6, "noise must move the solution");
        for s in [1e-4, -2.5, 3.7e3] {
            let mut scaled = ps.clone();
            scaled[1] *= s;
            let got = triangulate_dlt(&scaled, &px, None).expect("well posed");
            assert!((got - base).norm() < 1e-10, "scale {s}: {got} vs {base}");
        }
    }

    #[test]
    fn noise_gives_proportional_error_and_more_views_help() {
        let mut rng = ChaCha8Rng::seed_from_u64(0xd17_0003);
        let mut rms = |n: usize, sigma: f64| {
            let ps: Vec<_> = ring(n).iter().map(Camera::projection_matrix).collect();
            let mut sum = 0.0;
            let trials = 400;
            for _ in 0..trials {
                let x = Vector3::new(
                    rng.random_range(-0.5..0.5),
                    rng.random_range(-0.5..0.5),
                    rng.random_range(0.5..1.5),
                );
                let px: Vec<_> = ps
                    .iter()
                    .map(|p| {
                        // Uniform on [-a, a] has standard deviation a / sqrt(3).
                        let a = sigma * 3f64.sqrt();
                        pixel(p, &x)
                            + Vector2::new(rng.random_range(-a..a), rng.random_range(-a..a))
                    })
                    .collect();
                sum += (triangulate_dlt(&ps, &px, None).expect("well posed") - x).norm_squared();
            }
            (sum / trials as f64).sqrt()
        };
        let e1 = rms(2, 1.0);
        let e4 = rms(2, 4.0);
        let e1_six = rms(6, 1.0);
        // At 4 m and f = 1500 px, 1 px is about 2.7 mm of lateral error per view.
        assert!(e1 > 5e-4 && e1 < 1e-2, "2 views, 1 px: {e1}");
        let ratio = e4 / e1;
        assert!(
            ratio > 3.0 && ratio < 5.0,
            "error should scale with noise: {ratio}"
        );
        assert!(e1_six < 0.8 * e1, "6 views {e1_six} vs 2 views {e1}");
    }

    #[test]
    fn zero_weight_removes_an_outlier_view() {
        let ps: Vec<_> = ring(4).iter().map(Camera::projection_matrix).collect();
        let x = Vector3::new(0.1, 0.3, 0.9);
        let mut px: Vec<_> = ps.iter().map(|p| pixel(p, &x)).collect();
        px[2] += Vector2::new(80.0, -40.0);
        let plain = triangulate_dlt(&ps, &px, None).expect("well posed");
        assert!((plain - x).norm() > 1e-3);
        let got = triangulate_dlt(&ps, &px, Some(&[1.0, 1.0, 0.0, 1.0])).expect("well posed");
        assert!((got - x).norm() < 1e-9);
    }

    #[test]
    fn degenerate_inputs_give_none() {
        let cams = ring(2);
        let ps: Vec<_> = cams.iter().map(Camera::projection_matrix).collect();
        let x = Vector3::new(0.0, 0.0, 1.0);
        let px: Vec<_> = ps.iter().map(|p| pixel(p, &x)).collect();
        // One view.
        assert!(triangulate_dlt(&ps[..1], &px[..1], None).is_err());
        // One view left after weighting.
        assert!(triangulate_dlt(&ps, &px, Some(&[1.0, 0.0])).is_err());
        // Length mismatch, non-finite input.
        assert!(triangulate_dlt(&ps, &px[..1], None).is_err());
        assert!(triangulate_dlt(&ps, &[px[0], Vector2::new(f64::NAN, 0.0)], None).is_err());
        // The same camera twice: the two rays coincide, a line of solutions.
        assert!(triangulate_dlt(&[ps[0], ps[0]], &[px[0], px[0]], None).is_err());
        // Parallel rays: two cameras with the same rotation, the same pixel: a point at infinity.
        let k = Intrinsics::new(1000.0, 500.0, 500.0);
        let a = Camera::new("a", k, Pose::identity(), [1000.0, 1000.0]);
        let b = Camera::new(
            "b",
            k,
            Pose::new(nalgebra::Matrix3::identity(), Vector3::new(-1.0, 0.0, 0.0)),
            [1000.0, 1000.0],
        );
        let p = [a.projection_matrix(), b.projection_matrix()];
        let same = Vector2::new(600.0, 450.0);
        assert!(triangulate_dlt(&p, &[same, same], None).is_err());
        // ... while a disparity gives a finite point, 10 m away for 100 px at f = 1000 px, b = 1 m.
        let got = triangulate_dlt(&p, &[same, same - Vector2::new(100.0, 0.0)], None)
            .expect("finite point");
        assert!((got.z - 10.0).abs() < 1e-9, "{got}");
    }
    #[test]
    fn the_pair_iteration_is_the_svd_point() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let cams = ring(4);
        let ps: Vec<Matrix3x4<f64>> = cams.iter().map(|c| c.projection_matrix()).collect();
        let (mut worst, mut fallbacks) = (0.0f64, 0);
        for k in 0..400 {
            let x = Vector3::new(
                rng.random_range(-0.5..0.5),
                rng.random_range(-0.5..0.5),
                rng.random_range(0.0..1.8),
            );
            // Detector noise on most points, a gross error (a wrong limb) on every tenth.
            let sd = if k % 10 == 0 { 60.0 } else { 1.5 };
            let mut noisy = |p: &Matrix3x4<f64>| {
                pixel(p, &x) + Vector2::new(rng.random_range(-sd..sd), rng.random_range(-sd..sd))
            };
            let (i, j) = (k % 4, (k % 4 + 1 + (k / 4) % 3) % 4);
            let (ui, uj) = (noisy(&ps[i]), noisy(&ps[j]));
            let svd = triangulate_dlt(&[ps[i], ps[j]], &[ui, uj], None).unwrap();
            let fast = triangulate_pair([&ps[i], &ps[j]], [&ui, &uj]).unwrap();
            worst = worst.max((fast - svd).norm() / svd.norm());
            fallbacks += usize::from(svd == fast);
        }
        assert!(worst < 1e-12, "worst relative difference {worst:e}");
        // The iteration, not the SVD, answers nearly every pair (bit-equal answers would
        // mean the fallback ran).
        assert!(
            fallbacks < 40,
            "{fallbacks} of 400 pairs equal the SVD's bit for bit"
        );
        // Degenerate pairs err as the SVD does: the same camera twice, a zero matrix.
        let u = pixel(&ps[0], &Vector3::new(0.1, 0.2, 1.0));
        assert!(triangulate_pair([&ps[0], &ps[0]], [&u, &u]).is_err());
        assert!(triangulate_pair([&ps[0], &Matrix3x4::zeros()], [&u, &u]).is_err());
    }
}
