//! The seven-point minimal solver for `F` (Hartley & Zisserman, sec. 11.1.2): the two-dimensional
//! null space of seven epipolar constraints is a pencil `F1 + λ F2`, and `det F = 0` is a cubic
//! in `λ` with one or three real roots.
//!
//! # Example
//!
//! ```
//! use gcpose::camera::{Camera, Intrinsics, Pose};
//! use gcpose::geometry::fundamental::{from_projections, normalized, sampson};
//! use gcpose::geometry::seven_point::fundamental_7pt;
//! use gcpose::nalgebra::{Vector2, Vector3};
//!
//! let view = |eye: Vector3<f64>| {
//!     let pose = Pose::look_at(&eye, &Vector3::new(0.0, 0.0, 1.0), &Vector3::z()).expect("a valid view");
//!     Camera::new("cam", Intrinsics::new(1000.0, 960.0, 540.0), pose, [1920.0, 1080.0])
//! };
//! let (c1, c2) = (view(Vector3::new(0.0, -4.0, 1.5)), view(Vector3::new(3.0, -3.0, 2.5)));
//! let truth = normalized(&from_projections(&c1.projection_matrix(), &c2.projection_matrix()));
//! let pts: [Vector3<f64>; 7] = std::array::from_fn(|i| {
//!     let a = i as f64;
//!     Vector3::new((1.3 * a).sin() * 0.8, (0.7 * a).cos() * 0.6, 0.2 + 0.2 * a)
//! });
//! let x1: [Vector2<f64>; 7] = std::array::from_fn(|i| c1.project(&pts[i]));
//! let x2: [Vector2<f64>; 7] = std::array::from_fn(|i| c2.project(&pts[i]));
//! let all = fundamental_7pt(&x1, &x2);
//! // One to three solutions, each fitting the seven matches; the true F is among them.
//! assert!(!all.is_empty() && all.len() <= 3);
//! assert!(all.iter().all(|f| (0..7).all(|i| sampson(f, &x1[i], &x2[i]) < 1e-6)));
//! assert!(all.iter().any(|f| (normalized(f) - truth).norm() < 1e-6));
//! ```

use super::eight_point::design_row;
use super::fundamental::normalized;
use super::normalize::{apply, hartley_transform};
use arrayvec::ArrayVec;
use nalgebra::{Matrix3, SMatrix, Vector2};

/// Every real `F` with `x2_i^T F x1_i = 0` for the seven correspondences and `det F = 0`
/// (Hartley & Zisserman, sec. 11.1.2), each with unit Frobenius norm (see [`normalized`]).
/// Points are Hartley-normalized inside. The pencil is `F1 + λ F2`; the root `λ = ∞` (that is
/// `F2` itself, when `det F2 = 0`) is found by solving the reversed cubic in `μ = 1/λ` whenever
/// `|det F1| < |det F2|`, so no solution is lost to a vanishing leading coefficient.
///
/// Returns no solution when the points coincide in a view, are not finite, or when the seven
/// constraints are dependent (null space of dimension > 2).
///
/// Example: [the module's](crate::geometry::seven_point#example).
pub fn fundamental_7pt(
    x1: &[Vector2<f64>; 7],
    x2: &[Vector2<f64>; 7],
) -> ArrayVec<Matrix3<f64>, 3> {
    let mut out = ArrayVec::new();
    let (Some(t1), Some(t2)) = (hartley_transform(x1), hartley_transform(x2)) else {
        return out;
    };
    // Two zero rows pad A to 9x9 so that the SVD yields the full right null space.
    let mut a = SMatrix::<f64, 9, 9>::zeros();
    for i in 0..7 {
        a.set_row(
            i,
            &design_row(&apply(&t1, &x1[i]), &apply(&t2, &x2[i])).transpose(),
        );
    }
    let svd = a.svd(false, true);
    let Some(v_t) = svd.v_t else { return out };
    let mut order: [usize; 9] = std::array::from_fn(|i| i);
    order.sort_by(|&i, &j| svd.singular_values[j].total_cmp(&svd.singular_values[i]));
    let s = &svd.singular_values;
    if !(s[order[0]].is_finite() && s[order[0]] > 0.0) || s[order[6]] <= 1e-12 * s[order[0]] {
        return out;
    }
    let to_matrix = |k: usize| {
        let r = v_t.row(k);
        Matrix3::new(r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8])
    };
    let (f1, f2) = (to_matrix(order[7]), to_matrix(order[8]));
    let c = det_pencil_coefficients(&f1, &f2);
    // det(F1 + λ F2) = c[3] λ^3 + c[2] λ^2 + c[1] λ + c[0]; det F2 = c[3], det F1 = c[0].
    let mut candidates: ArrayVec<Matrix3<f64>, 3> = ArrayVec::new();
    if c[3].abs() >= c[0].abs() {
        for l in real_roots_cubic(c[3], c[2], c[1], c[0]) {
            candidates.push(f1 + f2 * l);
        }
    } else {
        // det(μ F1 + F2) = c[0] μ^3 + c[1] μ^2 + c[2] μ + c[3].
        for m in real_roots_cubic(c[0], c[1], c[2], c[3]) {
            candidates.push(f1 * m + f2);
        }
    }
    for fn_ in candidates {
        let f = t2.transpose() * fn_ * t1;
        if f.iter().all(|v| v.is_finite()) && f.norm() > 0.0 {
            out.push(normalized(&f));
        }
    }
    out
}

/// Coefficients `[c0, c1, c2, c3]` of `det(F1 + λ F2) = c3 λ^3 + c2 λ^2 + c1 λ + c0`, from the
/// values at `λ = 0, ±1, 2` (exact for a cubic).
fn det_pencil_coefficients(f1: &Matrix3<f64>, f2: &Matrix3<f64>) -> [f64; 4] {
    let p = |l: f64| (f1 + f2 * l).determinant();
    let (p0, p1, pm1, p2) = (p(0.0), p(1.0), p(-1.0), p(2.0));
    let c0 = p0;
    let c2 = 0.5 * (p1 + pm1) - c0;
    let odd = 0.5 * (p1 - pm1); // c1 + c3
    let b = p2 - c0 - 4.0 * c2; // 2 c1 + 8 c3
    let c3 = (b - 2.0 * odd) / 6.0;
    [c0, odd - c3, c2, c3]
}

/// The real roots of `a x^3 + b x^2 + c x + d` with `|a| >= |d|` or `a = 0` (then of the
/// quadratic or linear remainder), each polished by two Newton steps.
fn real_roots_cubic(a: f64, b: f64, c: f64, d: f64) -> ArrayVec<f64, 3> {
    let mut roots = ArrayVec::new();
    let scale = a.abs().max(b.abs()).max(c.abs()).max(d.abs());
    if !(scale.is_finite() && scale > 0.0) {
        return roots;
    }
    if a.abs() <= 1e-14 * scale {
        // The cubic degenerates (both F1 and F2 singular): the remaining roots.
        if b.abs() > 1e-14 * scale {
            let disc = c * c - 4.0 * b * d;
            if disc >= 0.0 {
                // Numerically stable quadratic formula.
                let q = -0.5 * (c + c.signum() * disc.sqrt());
                if q != 0.0 {
                    roots.push(q / b);
                    roots.push(d / q);
                } else {
                    roots.push(0.0);
                }
            }
        } else if c.abs() > 1e-14 * scale {
            roots.push(-d / c);
        }
        return roots;
    }
    // Depressed cubic x = y - b/(3a): y^3 + p y + q = 0.
    let (b, c, d) = (b / a, c / a, d / a);
    let p = c - b * b / 3.0;
    let q = 2.0 * b * b * b / 27.0 - b * c / 3.0 + d;
    let shift = -b / 3.0;
    let disc = q * q / 4.0 + p * p * p / 27.0;
    if disc > 0.0 {
        let s = disc.sqrt();
        let y = (-q / 2.0 + s).cbrt() + (-q / 2.0 - s).cbrt();
        roots.push(y + shift);
    } else if p == 0.0 {
        roots.push(shift);
    } else {
        // Three real roots (trigonometric form).
        let m = 2.0 * (-p / 3.0).sqrt();
        let arg = (3.0 * q / (p * m)).clamp(-1.0, 1.0);
        let theta = arg.acos() / 3.0;
        for k in 0..3 {
            roots.push(m * (theta - std::f64::consts::TAU * k as f64 / 3.0).cos() + shift);
        }
    }
    for r in roots.iter_mut() {
        for _ in 0..2 {
            let f = ((*r + b) * *r + c) * *r + d;
            let df = (3.0 * *r + 2.0 * b) * *r + c;
            if df != 0.0 {
                *r -= f / df;
            }
        }
    }
    roots
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::fundamental::from_projections;
    use crate::synth::scene::{person_cloud, project_pair, random_camera};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn constraint(f: &Matrix3<f64>, a: &Vector2<f64>, b: &Vector2<f64>) -> f64 {
        let (h1, h2) = (a.push(1.0), b.push(1.0));
        h2.dot(&(f * h1)).abs() / (f.norm() * h1.norm() * h2.norm())
    }

    #[test]
    fn seven_point_returns_the_true_f_among_valid_solutions() {
        let mut rng = ChaCha8Rng::seed_from_u64(0x7_0001);
        let mut three = 0;
        for trial in 0..50 {
            let c1 = random_camera(&mut rng, "a", 1150.0);
            let c2 = random_camera(&mut rng, "b", 900.0);
            let f_true = normalized(&from_projections(
                &c1.projection_matrix(),
                &c2.projection_matrix(),
            ));
            let (x1, x2) = project_pair(&c1, &c2, &person_cloud(&mut rng, 7));
            let (x1, x2): ([Vector2<f64>; 7], [Vector2<f64>; 7]) =
                (x1.try_into().expect("7"), x2.try_into().expect("7"));
            let sols = fundamental_7pt(&x1, &x2);
            assert!(!sols.is_empty(), "trial {trial}: no solution");
            three += usize::from(sols.len() == 3);
            for f in &sols {
                assert!(
                    f.determinant().abs() < 1e-10,
                    "trial {trial}: det {}",
                    f.determinant()
                );
                for (a, b) in x1.iter().zip(&x2) {
                    assert!(constraint(f, a, b) < 1e-10, "trial {trial}");
                }
            }
            let best = sols
                .iter()
                .map(|f| (f - f_true).amax())
                .fold(f64::INFINITY, f64::min);
            assert!(best < 1e-8, "trial {trial}: closest solution off by {best}");
        }
        // Both root cases of the cubic are exercised.
        assert!(
            three > 0 && three < 50,
            "{three} of 50 trials had three solutions"
        );
    }

    #[test]
    fn seven_point_finds_the_root_at_infinity() {
        // Make F2 (the last basis vector of the pencil) the true F by construction: with
        // exact data the solution at λ = ∞ must still be found. We cannot pick the SVD basis,
        // so test the polynomial path instead: det(F1 + λ F2) with det F2 = 0.
        let f2 = Matrix3::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0); // det = 0
        let f1 = Matrix3::new(2.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 3.0);
        let c = det_pencil_coefficients(&f1, &f2);
        assert!(c[3].abs() < 1e-12 && (c[0] - f1.determinant()).abs() < 1e-12);
        let mu = real_roots_cubic(c[0], c[1], c[2], c[3]);
        assert!(
            mu.iter().any(|m| m.abs() < 1e-12),
            "μ = 0 (λ = ∞) missing: {mu:?}"
        );
        for m in &mu {
            assert!((f1 * *m + f2).determinant().abs() < 1e-9);
        }
    }

    #[test]
    fn cubic_roots_are_all_found() {
        // (x - 1)(x + 2)(x - 3) = x^3 - 2x^2 - 5x + 6, times 2.
        let mut r = real_roots_cubic(2.0, -4.0, -10.0, 12.0).to_vec();
        r.sort_by(f64::total_cmp);
        assert_eq!(r.len(), 3);
        for (a, b) in r.iter().zip([-2.0, 1.0, 3.0]) {
            assert!((a - b).abs() < 1e-12, "{r:?}");
        }
        // x^3 + x + 1: one real root near -0.6823.
        let r = real_roots_cubic(1.0, 0.0, 1.0, 1.0);
        assert_eq!(r.len(), 1);
        assert!((r[0] + 0.682_327_803_828_019_3).abs() < 1e-12);
        // Degenerate leading coefficient: 0 x^3 + x^2 - 1.
        let mut r = real_roots_cubic(0.0, 1.0, 0.0, -1.0).to_vec();
        r.sort_by(f64::total_cmp);
        assert_eq!(r, vec![-1.0, 1.0]);
    }
}
