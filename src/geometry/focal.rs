//! Focal lengths from `F` when the principal points are known and pixels are square with zero
//! skew: Bougnoux's formula for two focal lengths, and the closed form for one focal length
//! shared by both cameras from the linear Kruppa equations (Sturm 2001).
//!
//! # Example
//!
//! ```
//! use gcpose::camera::{Camera, Intrinsics, Pose};
//! use gcpose::geometry::focal::{bougnoux, bougnoux_squared, shared_focal, shared_focal_squared};
//! use gcpose::geometry::fundamental::from_projections;
//! use gcpose::nalgebra::{Vector2, Vector3};
//!
//! // Two cameras of focal length 1200 px whose optical axes do not meet.
//! let view = |eye: Vector3<f64>, target: Vector3<f64>| {
//!     let pose = Pose::look_at(&eye, &target, &Vector3::z()).expect("a valid view");
//!     Camera::new("cam", Intrinsics::new(1200.0, 960.0, 540.0), pose, [1920.0, 1080.0])
//! };
//! let c1 = view(Vector3::new(0.0, -4.0, 1.5), Vector3::new(0.0, 0.0, 1.0));
//! let c2 = view(Vector3::new(3.0, -3.0, 2.5), Vector3::new(0.3, 0.2, 0.8));
//! let f = from_projections(&c1.projection_matrix(), &c2.projection_matrix());
//! let pp = Vector2::new(960.0, 540.0);
//! let (f1, f2) = bougnoux(&f, &pp, &pp).expect("axes not coplanar");
//! assert!((f1 - 1200.0).abs() < 1e-6 && (f2 - 1200.0).abs() < 1e-6);
//! let (s1, s2) = bougnoux_squared(&f, &pp, &pp);
//! assert!((s1.sqrt() - f1).abs() < 1e-9 && (s2.sqrt() - f2).abs() < 1e-9);
//! let shared = shared_focal(&f, &pp, &pp).expect("determined");
//! assert!((shared - 1200.0).abs() < 1e-6);
//! assert!((shared_focal_squared(&f, &pp, &pp) - shared * shared).abs() < 1e-6);
//! // Both cameras looking at one point: the axes are coplanar, and Bougnoux's formula says so.
//! let c3 = view(Vector3::new(3.0, -3.0, 2.5), Vector3::new(0.0, 0.0, 1.0));
//! assert_eq!(bougnoux(&from_projections(&c1.projection_matrix(), &c3.projection_matrix()), &pp, &pp), None);
//! ```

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
/// The raw values may be negative or meaningless on noisy or degenerate input: when the
/// optical axes lie in one plane (for example both cameras look at the same point) numerator
/// and denominator vanish together. Use [`bougnoux`] for checked values.
///
/// Example: [the module's](crate::geometry::focal#example).
pub fn bougnoux_squared(f: &Matrix3<f64>, pp1: &Vector2<f64>, pp2: &Vector2<f64>) -> (f64, f64) {
    let ([n1, d1], [n2, d2], c) = bougnoux_terms(f, pp1, pp2);
    (n1 / d1 * c * c, n2 / d2 * c * c)
}

/// The focal lengths `(f1, f2)` (px) of the two cameras of `F` by Bougnoux's formula (see
/// [`bougnoux_squared`]); `None` when either `f²` is not finite and positive (noise), or when a
/// denominator is below `1e-10` in the centred, unit-norm frame (optical axes coplanar or
/// nearly so: the focal lengths are not determined by `F`).
///
/// Example: [the module's](crate::geometry::focal#example).
pub fn bougnoux(f: &Matrix3<f64>, pp1: &Vector2<f64>, pp2: &Vector2<f64>) -> Option<(f64, f64)> {
    let ([n1, d1], [n2, d2], c) = bougnoux_terms(f, pp1, pp2);
    if !(d1.abs() > BOUGNOUX_MIN_DENOMINATOR && d2.abs() > BOUGNOUX_MIN_DENOMINATOR) {
        return None;
    }
    let (a, b) = (n1 / d1 * c * c, n2 / d2 * c * c);
    (a.is_finite() && a > 0.0 && b.is_finite() && b > 0.0).then(|| (a.sqrt(), b.sqrt()))
}

/// Below this, a denominator of Bougnoux's formula (unit-norm `F`, unit epipoles, centred and
/// scaled frame, where the random generic configurations of the tests give magnitudes from 4e-5 to 4e-2) is treated as
/// zero.
const BOUGNOUX_MIN_DENOMINATOR: f64 = 1e-10;

/// Numerators and denominators of [`bougnoux_squared`] in the centred frame, and its scale.
fn bougnoux_terms(
    f: &Matrix3<f64>,
    pp1: &Vector2<f64>,
    pp2: &Vector2<f64>,
) -> ([f64; 2], [f64; 2], f64) {
    let (g, c) = centred(f, pp1, pp2);
    let (e1, e2) = crate::geometry::fundamental::epipoles(&g);
    // In the centred frame p1 = p2 = (0, 0, 1).
    let p = Vector3::z();
    let i = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 0.0));
    let n1 = -(p.dot(&(hat(&e2) * i * g * p)) * p.dot(&(g.transpose() * p)));
    let d1 = p.dot(&(hat(&e2) * i * g * i * g.transpose() * p));
    let n2 = -(p.dot(&(hat(&e1) * i * g.transpose() * p)) * p.dot(&(g * p)));
    let d2 = p.dot(&(hat(&e1) * i * g.transpose() * i * g * p));
    ([n1, d1], [n2, d2], c)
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
/// solved jointly in least squares. When both vanish (`sqrt(a1² + a2²) < 1e-10` in the
/// centred unit frame: the optical axes are coplanar), the remaining Kruppa equation (first
/// ratio = third ratio) is a quadratic in `w`,
/// `s² A(u2z) A(v2z) = r² A(u1z) A(v1z)` with `A(x) = w (1 - x²) + x²`, and its one positive
/// root is returned (Sturm's fallback). Returns the raw value, which may be `<= 0`; NaN when the
/// quadratic has no or two positive roots (for example cameras equidistant from the point where
/// the axes meet).
///
/// Example: [the module's](crate::geometry::focal#example).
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
    let norm2 = a1 * a1 + a2 * a2;
    if norm2 > SHARED_MIN_LINEAR * SHARED_MIN_LINEAR {
        return c * c * (a1 * b1 + a2 * b2) / norm2;
    }
    // A(p) A(q) = (1 - p²)(1 - q²) w² + ((1 - p²) q² + p² (1 - q²)) w + p² q².
    let terms = |p: f64, q: f64| {
        let (p2, q2) = (p * p, q * q);
        [
            (1.0 - p2) * (1.0 - q2),
            (1.0 - p2) * q2 + p2 * (1.0 - q2),
            p2 * q2,
        ]
    };
    let (t2, t1) = (terms(u2z, v2z), terms(u1z, v1z));
    let k: [f64; 3] = std::array::from_fn(|i| s * s * t2[i] - r * r * t1[i]);
    let disc = k[1] * k[1] - 4.0 * k[0] * k[2];
    // All coefficients vanish when the cameras are equidistant from where the axes meet:
    // then no equation is left and the focal length is not determined.
    if disc < 0.0 || k.iter().all(|v| v.abs() < SHARED_MIN_LINEAR) || k[0] == 0.0 {
        return f64::NAN;
    }
    let q = -0.5 * (k[1] + k[1].signum() * disc.sqrt());
    let roots = [q / k[0], if q != 0.0 { k[2] / q } else { 0.0 }];
    let mut positive = roots.into_iter().filter(|w| *w > 1e-9);
    match (positive.next(), positive.next()) {
        (Some(w), None) => c * c * w,
        _ => f64::NAN,
    }
}

/// Below this norm of the linear equations' coefficients (centred unit frame; the random
/// generic configurations of the tests give about 1e-3 and more) the shared-focal solver falls
/// back to the quadratic; below it for all the quadratic's coefficients, `f` is undetermined.
const SHARED_MIN_LINEAR: f64 = 1e-10;

/// The focal length (px) shared by both cameras of `F` (see [`shared_focal_squared`]); `None`
/// when `f²` is not finite and positive, or not determined.
///
/// Example: [the module's](crate::geometry::focal#example).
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
    fn meeting_optical_axes_defeat_bougnoux_but_not_the_shared_focal() {
        // Both cameras look at the same point, so the optical axes meet (lie in one plane):
        // Bougnoux's numerator and denominator vanish together and the raw quotient is
        // rounding noise, so `bougnoux` must say None.
        let k = crate::camera::Intrinsics::new(1000.0, 500.0, 500.0);
        let target = Vector3::new(0.0, 0.0, 0.0);
        let p1 = crate::camera::Pose::look_at(&Vector3::new(5.0, 0.0, 0.0), &target, &Vector3::z())
            .expect("valid");
        let p2 = crate::camera::Pose::look_at(&Vector3::new(0.0, 4.0, 1.0), &target, &Vector3::z())
            .expect("valid");
        let f = from_calibrated(&k, &k, &p1, &p2);
        let pp = Vector2::new(500.0, 500.0);
        let ([_, d1], [_, d2], _) = bougnoux_terms(&f, &pp, &pp);
        assert!(
            d1.abs() < 1e-12 && d2.abs() < 1e-12,
            "denominators {d1} {d2}"
        );
        assert!(bougnoux(&f, &pp, &pp).is_none());
        // One shared focal length is still determined (the cameras are 5 m and 4.12 m from the
        // point where the axes meet), by the quadratic Kruppa equation.
        let shared = shared_focal(&f, &pp, &pp).expect("determined");
        assert!((shared / 1000.0 - 1.0).abs() < 1e-6, "{shared}");
        // Equidistant cameras (5 m each from the meeting point): undetermined, so None.
        let p4 = crate::camera::Pose::look_at(&Vector3::new(0.0, 5.0, 0.0), &target, &Vector3::z())
            .expect("valid");
        let f = from_calibrated(&k, &k, &p1, &p4);
        assert!(shared_focal(&f, &pp, &pp).is_none());
        assert!(bougnoux(&f, &pp, &pp).is_none());
        // Moving the second camera's gaze off the first axis makes the problem regular again.
        let p3 = crate::camera::Pose::look_at(
            &Vector3::new(0.0, 4.0, 1.0),
            &Vector3::new(0.0, 0.0, 0.8),
            &Vector3::z(),
        )
        .expect("valid");
        let f = from_calibrated(&k, &k, &p1, &p3);
        let (a, b) = bougnoux(&f, &pp, &pp).expect("axes not coplanar");
        assert!(
            (a / 1000.0 - 1.0).abs() < 1e-6 && (b / 1000.0 - 1.0).abs() < 1e-6,
            "{a} {b}"
        );
    }
}
