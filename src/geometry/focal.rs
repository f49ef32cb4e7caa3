//! Focal lengths from `F` when the principal points are known and pixels are square with zero
//! skew: Bougnoux's formula for two focal lengths, and the closed form for one focal length
//! shared by both cameras from the linear Kruppa equations (Sturm 2001).

use crate::camera::so3::hat;
use nalgebra::{Matrix3, Vector2, Vector3};

/// `(f1², f2²)` by Bougnoux's formula (Bougnoux, "From projective to Euclidean space under
/// any practical situation", ICCV 1998; after Hartley, ECCV 1992), with `p1, p2` the
/// homogeneous principal points, `e1, e2` the epipoles (`F e1 = 0`, `F^T e2 = 0`) and
/// `I~ = diag(1, 1, 0)`, for `x2^T F x1 = 0`:
///
/// `f1² = -(p2^T [e2]x I~ F p1)(p1^T F^T p2) / (p2^T [e2]x I~ F I~ F^T p2)`
/// `f2² = -(p1^T [e1]x I~ F^T p2)(p2^T F p1) / (p1^T [e1]x I~ F^T I~ F p1)`.
///
/// The raw values may be negative or non-finite on noisy or degenerate input (for example when
/// the optical axes meet: both denominators vanish). Use [`bougnoux`] for checked values.
pub fn bougnoux_squared(f: &Matrix3<f64>, pp1: &Vector2<f64>, pp2: &Vector2<f64>) -> (f64, f64) {
    let (g, c) = centred(f, pp1, pp2);
    let (e1, e2) = crate::geometry::fundamental::epipoles(&g);
    // In the centred frame p1 = p2 = (0, 0, 1).
    let p = Vector3::z();
    let i = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 0.0));
    let f1 = -(p.dot(&(hat(&e2) * i * g * p)) * p.dot(&(g.transpose() * p)))
        / p.dot(&(hat(&e2) * i * g * i * g.transpose() * p));
    let f2 = -(p.dot(&(hat(&e1) * i * g.transpose() * p)) * p.dot(&(g * p)))
        / p.dot(&(hat(&e1) * i * g.transpose() * i * g * p));
    (f1 * c * c, f2 * c * c)
}

/// The focal lengths `(f1, f2)` (px) of the two cameras of `F` by Bougnoux's formula (see
/// [`bougnoux_squared`]); `None` when either `f²` is not finite and positive (noise, or a
/// critical configuration such as optical axes in one plane).
pub fn bougnoux(f: &Matrix3<f64>, pp1: &Vector2<f64>, pp2: &Vector2<f64>) -> Option<(f64, f64)> {
    let (a, b) = bougnoux_squared(f, pp1, pp2);
    (a.is_finite() && a > 0.0 && b.is_finite() && b > 0.0).then(|| (a.sqrt(), b.sqrt()))
}

/// `f²` of a focal length shared by both cameras, from the linear Kruppa equations (Sturm,
/// "On focal length calibration from two views", CVPR 2001). With the principal points moved to
/// the origin, `F = U diag(r, s, 0) V^T` and `ω* = diag(w, w, 1)` (`w = f²`), the Kruppa ratios
/// (Hartley & Zisserman, ch. 19, the Kruppa equations) `u2^T ω* u2 / (r² v1^T ω* v1) = -u2^T ω* u1 /
/// (r s v1^T ω* v2) = u1^T ω* u1 / (s² v2^T ω* v2)` become, with `a^T ω* a = w (1 - a_z²) +
/// a_z²` for a unit vector and `a^T ω* b = (1 - w) a_z b_z` for orthogonal unit vectors,
/// polynomial in `w`; the two equations that involve the middle ratio lose their common factor
/// `1 - w` (`w = 1` is spurious) and leave two equations linear in `w`:
///
/// `w [s v1z v2z (1 - u2z²) + r u1z u2z (1 - v1z²)] = -(s v1z v2z u2z² + r u1z u2z v1z²)`
/// `w [u1z u2z s (1 - v2z²) + r v1z v2z (1 - u1z²)] = -(u1z u2z s v2z² + r v1z v2z u1z²)`
///
/// solved jointly in least squares. Returns the raw value (may be `<= 0` or non-finite).
pub fn shared_focal_squared(f: &Matrix3<f64>, pp1: &Vector2<f64>, pp2: &Vector2<f64>) -> f64 {
    let (g, c) = centred(f, pp1, pp2);
    let svd = g.svd(true, true);
    let (u, v_t) = (svd.u.expect("computed"), svd.v_t.expect("computed"));
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| svd.singular_values[j].total_cmp(&svd.singular_values[i]));
    let (r, s) = (svd.singular_values[order[0]], svd.singular_values[order[1]]);
    let (u1z, u2z) = (u[(2, order[0])], u[(2, order[1])]);
    let (v1z, v2z) = (v_t[(order[0], 2)], v_t[(order[1], 2)]);
    let a1 = s * v1z * v2z * (1.0 - u2z * u2z) + r * u1z * u2z * (1.0 - v1z * v1z);
    let b1 = -(s * v1z * v2z * u2z * u2z + r * u1z * u2z * v1z * v1z);
    let a2 = u1z * u2z * s * (1.0 - v2z * v2z) + r * v1z * v2z * (1.0 - u1z * u1z);
    let b2 = -(u1z * u2z * s * v2z * v2z + r * v1z * v2z * u1z * u1z);
    c * c * (a1 * b1 + a2 * b2) / (a1 * a1 + a2 * a2)
}

/// The focal length (px) shared by both cameras of `F` (see [`shared_focal_squared`]); `None`
/// when `f²` is not finite and positive.
pub fn shared_focal(f: &Matrix3<f64>, pp1: &Vector2<f64>, pp2: &Vector2<f64>) -> Option<f64> {
    let w = shared_focal_squared(f, pp1, pp2);
    (w.is_finite() && w > 0.0).then(|| w.sqrt())
}

/// `F` in coordinates with the principal points at the origin and pixels divided by `c`, the
/// larger principal-point norm (at least 1), which keeps the entries of `F` of one magnitude:
/// `G = S T2^T F T1 S` with `T_i = [[1, 0, p_i], [0, 1, p_i], [0, 0, 1]]`, `S = diag(c, c, 1)`.
/// Focal lengths in this frame are `f / c`. `G` is returned with unit norm.
fn centred(f: &Matrix3<f64>, pp1: &Vector2<f64>, pp2: &Vector2<f64>) -> (Matrix3<f64>, f64) {
    let c = pp1.norm().max(pp2.norm()).max(1.0);
    let t = |p: &Vector2<f64>| Matrix3::new(c, 0.0, p.x, 0.0, c, p.y, 0.0, 0.0, 1.0);
    let g = t(pp2).transpose() * f * t(pp1);
    (g / g.norm(), c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::fundamental::{enforce_rank2, from_calibrated};
    use crate::synth::scene::random_camera;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn pp(c: &crate::camera::Camera) -> Vector2<f64> {
        Vector2::new(c.intrinsics.cx, c.intrinsics.cy)
    }

    #[test]
    fn bougnoux_recovers_two_different_focal_lengths() {
        let mut rng = ChaCha8Rng::seed_from_u64(0xF_0001);
        for trial in 0..30 {
            let (fa, fb) = (
                rng.random_range(600.0..2000.0),
                rng.random_range(600.0..2000.0),
            );
            let c1 = random_camera(&mut rng, "a", fa);
            let c2 = random_camera(&mut rng, "b", fb);
            let f = from_calibrated(&c1.intrinsics, &c2.intrinsics, &c1.pose, &c2.pose) * 5e4;
            let (f1, f2) = bougnoux(&f, &pp(&c1), &pp(&c2)).expect("exact data");
            assert!(
                (f1 / fa - 1.0).abs() < 1e-6,
                "trial {trial}: f1 {f1} vs {fa}"
            );
            assert!(
                (f2 / fb - 1.0).abs() < 1e-6,
                "trial {trial}: f2 {f2} vs {fb}"
            );
        }
    }

    #[test]
    fn shared_focal_recovers_equal_focal_lengths_only() {
        let mut rng = ChaCha8Rng::seed_from_u64(0xF_0002);
        for trial in 0..30 {
            let fa = rng.random_range(600.0..2000.0);
            let c1 = random_camera(&mut rng, "a", fa);
            let c2 = random_camera(&mut rng, "b", fa);
            let f = from_calibrated(&c1.intrinsics, &c2.intrinsics, &c1.pose, &c2.pose);
            let s = shared_focal(&f, &pp(&c1), &pp(&c2)).expect("exact data");
            assert!((s / fa - 1.0).abs() < 1e-6, "trial {trial}: {s} vs {fa}");
            let (b1, b2) = bougnoux(&f, &pp(&c1), &pp(&c2)).expect("exact data");
            assert!((b1 / fa - 1.0).abs() < 1e-6 && (b2 / fa - 1.0).abs() < 1e-6);
        }
        // With different focal lengths the shared estimate must not match either (the
        // constraint is violated, so the test of the equal case above is meaningful).
        let c1 = random_camera(&mut rng, "a", 800.0);
        let c2 = random_camera(&mut rng, "b", 1600.0);
        let f = from_calibrated(&c1.intrinsics, &c2.intrinsics, &c1.pose, &c2.pose);
        let w = shared_focal_squared(&f, &pp(&c1), &pp(&c2));
        assert!(
            (w.abs().sqrt() / 800.0 - 1.0).abs() > 1e-3
                && (w.abs().sqrt() / 1600.0 - 1.0).abs() > 1e-3
        );
    }

    #[test]
    fn negative_squared_focal_lengths_give_none() {
        // Perturbed F (seeded): the first perturbation for which a formula yields f² <= 0 must
        // give None rather than NaN or a panic.
        let mut rng = ChaCha8Rng::seed_from_u64(0xF_0003);
        let c1 = random_camera(&mut rng, "a", 1150.0);
        let c2 = random_camera(&mut rng, "b", 1150.0);
        let f0 = from_calibrated(&c1.intrinsics, &c2.intrinsics, &c1.pose, &c2.pose);
        let (p1, p2) = (pp(&c1), pp(&c2));
        let (mut seen_bougnoux, mut seen_shared) = (false, false);
        for _ in 0..200 {
            let d = Matrix3::from_fn(|_, _| rng.random_range(-1.0..1.0)) * f0.norm();
            let f = enforce_rank2(&(f0 + d));
            let (a, b) = bougnoux_squared(&f, &p1, &p2);
            if a <= 0.0 || b <= 0.0 {
                seen_bougnoux = true;
                assert!(bougnoux(&f, &p1, &p2).is_none());
            } else {
                let (x, y) = bougnoux(&f, &p1, &p2).expect("positive");
                assert!((x * x / a - 1.0).abs() < 1e-12 && (y * y / b - 1.0).abs() < 1e-12);
            }
            if shared_focal_squared(&f, &p1, &p2) <= 0.0 {
                seen_shared = true;
                assert!(shared_focal(&f, &p1, &p2).is_none());
            }
        }
        assert!(seen_bougnoux && seen_shared);
    }

    #[test]
    fn meeting_optical_axes_are_degenerate_for_bougnoux() {
        // Both cameras look at the same point, so the optical axes meet (lie in one plane): the
        // denominators of Bougnoux's formula vanish and no finite positive pair may come out
        // as a confident answer; the raw values are far from the truth or non-finite.
        let k = crate::camera::Intrinsics::new(1000.0, 500.0, 500.0);
        let target = Vector3::new(0.0, 0.0, 0.0);
        let p1 = crate::camera::Pose::look_at(&Vector3::new(5.0, 0.0, 0.0), &target, &Vector3::z())
            .expect("valid");
        let p2 = crate::camera::Pose::look_at(&Vector3::new(0.0, 4.0, 1.0), &target, &Vector3::z())
            .expect("valid");
        let f = from_calibrated(&k, &k, &p1, &p2);
        let pp = Vector2::new(500.0, 500.0);
        let (a, b) = bougnoux_squared(&f, &pp, &pp);
        let near = |v: f64| v.is_finite() && (v / 1e6 - 1.0).abs() < 1e-3;
        assert!(!near(a) || !near(b), "({a}, {b})");
    }
}
