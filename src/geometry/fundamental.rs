//! The fundamental matrix: from cameras (paper eq. 7 and `K^-T [t]x R K^-1`), the epipolar
//! constraint, the Sampson distance and the rank-2 projection.
//!
//! Convention: `F` maps points of the first view to epipolar lines in the second,
//! `x2^T F x1 = 0` (Hartley & Zisserman). The paper writes `m_μ^T F_{μν} m_ν = 0`; its
//! `F_{μν}` is our `F` for the pair (ν, μ), i.e. the transpose.
//!
//! # Example
//!
//! ```
//! use gcpose::camera::{Camera, Intrinsics, Pose};
//! use gcpose::geometry::fundamental::{
//!     enforce_rank2, epipolar_residual, epipoles, essential_from_pose, from_calibrated,
//!     from_projections, normalized, sampson, sampson_squared, sampson_squared_weighted,
//! };
//! use gcpose::nalgebra::{Matrix3, Vector2, Vector3};
//!
//! let view = |eye: Vector3<f64>, target: Vector3<f64>| {
//!     let pose = Pose::look_at(&eye, &target, &Vector3::z()).expect("a valid view");
//!     Camera::new("cam", Intrinsics::new(1000.0, 960.0, 540.0), pose, [1920.0, 1080.0])
//! };
//! let c1 = view(Vector3::new(0.0, -4.0, 1.5), Vector3::new(0.0, 0.0, 1.0));
//! let c2 = view(Vector3::new(3.0, -3.0, 2.5), Vector3::new(0.3, 0.2, 0.8));
//! let f = normalized(&from_projections(&c1.projection_matrix(), &c2.projection_matrix()));
//! assert!((f.norm() - 1.0).abs() < 1e-12);
//! // The same F from the intrinsics and the poses.
//! let fc = normalized(&from_calibrated(&c1.intrinsics, &c2.intrinsics, &c1.pose, &c2.pose));
//! assert!((fc - f).norm() < 1e-9);
//! // An exact match satisfies the epipolar constraint; a pixel moved off its epipolar line does not.
//! let x = Vector3::new(0.3, -0.2, 1.1);
//! let (m1, m2) = (c1.project(&x), c2.project(&x));
//! assert!(epipolar_residual(&f, &m1, &m2).abs() < 1e-9 && sampson(&f, &m1, &m2) < 1e-9);
//! let off = m2 + Vector2::new(0.0, 3.0);
//! assert!(sampson(&f, &m1, &off) > 0.1 && sampson(&f, &m1, &off) <= 3.0 + 1e-9);
//! assert_eq!(sampson_squared_weighted(&f, &m1, &off, 1.0), sampson_squared(&f, &m1, &off));
//! // E = [t]x R of the relative pose on normalized rays.
//! let e = essential_from_pose(&c1.pose.relative_to(&c2.pose));
//! let (n1, n2) = (c1.intrinsics.to_normalized(&m1), c2.intrinsics.to_normalized(&m2));
//! assert!(n2.push(1.0).dot(&(e * n1.push(1.0))).abs() < 1e-12);
//! // The epipoles are the images of the other camera's centre.
//! let (e1, e2) = epipoles(&f);
//! assert!((f * e1).norm() < 1e-9 && (f.transpose() * e2).norm() < 1e-9);
//! let seen = c1.projection_matrix() * c2.center().push(1.0);
//! assert!(seen.normalize().cross(&e1).norm() < 1e-9);
//! assert!(enforce_rank2(&(f + Matrix3::repeat(1e-3))).determinant().abs() < 1e-12);
//! ```

use crate::camera::{Intrinsics, Pose, so3};
use nalgebra::{Matrix3, Matrix3x4, Matrix4, Vector2, Vector3};

/// `F` of the pair (`p1`, `p2`) from the 4x4 minors of the stacked cameras (paper eq. 7):
/// `F[b][a] = (-1)^(a+b) det [P1 without row a; P2 without row b]`, so `x2^T F x1 = 0`.
///
/// Example: [the module's](crate::geometry::fundamental#example).
pub fn from_projections(p1: &Matrix3x4<f64>, p2: &Matrix3x4<f64>) -> Matrix3<f64> {
    let mut f = Matrix3::zeros();
    for a in 0..3 {
        for b in 0..3 {
            let mut m = Matrix4::zeros();
            let mut row = 0;
            for (p, skip) in [(p1, a), (p2, b)] {
                for i in (0..3).filter(|&i| i != skip) {
                    m.set_row(row, &p.row(i));
                    row += 1;
                }
            }
            let sign = if (a + b) % 2 == 0 { 1.0 } else { -1.0 };
            f[(b, a)] = sign * m.determinant();
        }
    }
    f
}

/// `F = K2^-T [t]x R K1^-1` with `(R, t)` the pose of camera 2 relative to camera 1
/// (`x2 = R x1 + t`, see [`Pose::relative_to`]).
///
/// Example: [the module's](crate::geometry::fundamental#example).
pub fn from_calibrated(
    k1: &Intrinsics,
    k2: &Intrinsics,
    pose1: &Pose,
    pose2: &Pose,
) -> Matrix3<f64> {
    let rel = pose1.relative_to(pose2);
    k2.inverse_matrix().transpose() * so3::hat(&rel.t) * rel.r * k1.inverse_matrix()
}

/// The essential matrix `E = [t]x R` of the relative pose `x2 = R x1 + t`.
///
/// Example: [the module's](crate::geometry::fundamental#example).
pub fn essential_from_pose(rel: &Pose) -> Matrix3<f64> {
    so3::hat(&rel.t) * rel.r
}

/// Scales `F` to unit Frobenius norm, with a deterministic sign (largest entry positive), so
/// that two fundamental matrices can be compared entry-wise.
///
/// Example: [the module's](crate::geometry::fundamental#example).
pub fn normalized(f: &Matrix3<f64>) -> Matrix3<f64> {
    let n = f.norm();
    let (i, _) =
        f.iter().enumerate().fold(
            (0, 0.0),
            |(bi, bv), (i, v)| if v.abs() > bv { (i, v.abs()) } else { (bi, bv) },
        );
    let s = if f.as_slice()[i] < 0.0 { -1.0 } else { 1.0 };
    f * (s / n)
}

/// The algebraic epipolar residual `x2^T F x1` on pixel points.
///
/// Example: [the module's](crate::geometry::fundamental#example).
pub fn epipolar_residual(f: &Matrix3<f64>, x1: &Vector2<f64>, x2: &Vector2<f64>) -> f64 {
    x2.push(1.0).dot(&(f * x1.push(1.0)))
}

/// The squared Sampson distance (first-order geometric error, Hartley & Zisserman eq. 11.9),
/// in squared pixels when the points are pixels:
/// `(x2^T F x1)^2 / ((F x1)_1^2 + (F x1)_2^2 + (F^T x2)_1^2 + (F^T x2)_2^2)`.
///
/// Example: [the module's](crate::geometry::fundamental#example).
pub fn sampson_squared(f: &Matrix3<f64>, x1: &Vector2<f64>, x2: &Vector2<f64>) -> f64 {
    sampson_squared_weighted(f, x1, x2, 1.0)
}

/// The squared Sampson distance when the noise variance of `x2` is `g` times that of `x1`:
/// `e² / (g |∂e/∂x2|² + |∂e/∂x1|²)` with `e = x2ᵀ F x1`, `∂e/∂x2 = (F x1)_{1,2}` and
/// `∂e/∂x1 = (Fᵀ x2)_{1,2}`. Its expectation under noise does not depend on `g`; `g = 1` is
/// [`sampson_squared`], bit for bit. The time-offset search weighs interpolated keypoints,
/// whose noise is smaller, with it (`calibrate::sync`).
///
/// Example: [the module's](crate::geometry::fundamental#example).
pub fn sampson_squared_weighted(
    f: &Matrix3<f64>,
    x1: &Vector2<f64>,
    x2: &Vector2<f64>,
    g: f64,
) -> f64 {
    let h1 = x1.push(1.0);
    let h2 = x2.push(1.0);
    let fx1 = f * h1;
    let ftx2 = f.transpose() * h2;
    let e = h2.dot(&fx1);
    let d = g * (fx1.x * fx1.x) + g * (fx1.y * fx1.y) + ftx2.x * ftx2.x + ftx2.y * ftx2.y;
    if d <= 0.0 { f64::INFINITY } else { e * e / d }
}

/// The Sampson distance, px (the square root of [`sampson_squared`]).
///
/// Example: [the module's](crate::geometry::fundamental#example).
pub fn sampson(f: &Matrix3<f64>, x1: &Vector2<f64>, x2: &Vector2<f64>) -> f64 {
    sampson_squared(f, x1, x2).sqrt()
}

/// The nearest rank-2 matrix in Frobenius norm (smallest singular value set to zero).
///
/// Example: [the module's](crate::geometry::fundamental#example).
pub fn enforce_rank2(f: &Matrix3<f64>) -> Matrix3<f64> {
    let mut svd = f.svd(true, true);
    svd.singular_values[2] = 0.0;
    svd.recompose().expect("u and v_t were computed")
}

/// The epipoles `(e1, e2)`: `F e1 = 0` and `F^T e2 = 0` (unit homogeneous vectors), for a
/// rank-2 `F` (apply [`enforce_rank2`] first to an estimate). Computed as the largest cross
/// product of two rows (columns) of `F`, which stays exact on the badly scaled `F` of pixel
/// cameras where an SVD null vector loses about six digits.
///
/// Example: [the module's](crate::geometry::fundamental#example).
pub fn epipoles(f: &Matrix3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let best = |v: [Vector3<f64>; 3]| {
        [v[0].cross(&v[1]), v[0].cross(&v[2]), v[1].cross(&v[2])]
            .into_iter()
            .max_by(|a, b| a.norm_squared().total_cmp(&b.norm_squared()))
            .expect("three candidates")
            .normalize()
    };
    let rows = [0, 1, 2].map(|i| f.row(i).transpose());
    let cols = [0, 1, 2].map(|i| f.column(i).into_owned());
    (best(rows), best(cols))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Camera;

    fn pair() -> (Camera, Camera) {
        let k1 = Intrinsics {
            fx: 1150.0,
            fy: 1140.0,
            cx: 500.0,
            cy: 490.0,
            skew: 0.0,
        };
        let k2 = Intrinsics {
            fx: 900.0,
            fy: 905.0,
            cx: 520.0,
            cy: 480.0,
            skew: 1.5,
        };
        let c1 = Camera::new(
            "a",
            k1,
            Pose::from_rodrigues(&Vector3::new(0.1, 0.4, -0.2), Vector3::new(0.3, 0.1, 5.0)),
            [1000.0, 1000.0],
        );
        let c2 = Camera::new(
            "b",
            k2,
            Pose::from_rodrigues(&Vector3::new(-0.3, -1.2, 0.1), Vector3::new(-0.5, 0.2, 4.5)),
            [1000.0, 1000.0],
        );
        (c1, c2)
    }

    #[test]
    fn minors_and_calibrated_forms_agree_up_to_scale() {
        let (c1, c2) = pair();
        let fa = from_projections(&c1.projection_matrix(), &c2.projection_matrix());
        let fb = from_calibrated(&c1.intrinsics, &c2.intrinsics, &c1.pose, &c2.pose);
        assert!((normalized(&fa) - normalized(&fb)).amax() < 1e-12);
        assert!(fa.determinant().abs() < 1e-12 * fa.norm().powi(3));
    }

    #[test]
    fn exact_projections_satisfy_the_epipolar_constraint_and_others_do_not() {
        let (c1, c2) = pair();
        let f = from_projections(&c1.projection_matrix(), &c2.projection_matrix());
        for i in 0..20 {
            let x = Vector3::new(
                (i as f64 * 0.7).sin(),
                (i as f64 * 1.3).cos(),
                0.5 * (i as f64).sin(),
            );
            let (u1, u2) = (c1.project(&x), c2.project(&x));
            assert!(sampson(&f, &u1, &u2) < 1e-9);
            assert!(sampson(&f, &u1, &(u2 + Vector2::new(0.0, 25.0))) > 1.0);
        }
        let (e1, e2) = epipoles(&f);
        let (h1, h2) = (c1.center().push(1.0), c2.center().push(1.0));
        let img_e1 = c1.projection_matrix() * h2;
        let img_e2 = c2.projection_matrix() * h1;
        assert!(e1.cross(&img_e1.normalize()).norm() < 1e-9);
        assert!(e2.cross(&img_e2.normalize()).norm() < 1e-9);
    }

    #[test]
    fn the_weighted_sampson_distance_is_the_plain_one_at_unit_weight_and_scales_its_x2_term() {
        let f = Matrix3::new(0.0, -1e-3, 0.2, 1.1e-3, 0.0, -0.5, -0.3, 0.6, 1.0);
        let (x1, x2) = (Vector2::new(310.0, 220.0), Vector2::new(305.5, 231.0));
        let plain = sampson_squared(&f, &x1, &x2);
        assert_eq!(
            sampson_squared_weighted(&f, &x1, &x2, 1.0).to_bits(),
            plain.to_bits()
        );
        let (fx1, ftx2) = (f * x1.push(1.0), f.transpose() * x2.push(1.0));
        let e = x2.push(1.0).dot(&fx1);
        for g in [0.0, 0.25, 0.7, 3.0] {
            let want = e * e / (g * fx1.xy().norm_squared() + ftx2.xy().norm_squared());
            let got = sampson_squared_weighted(&f, &x1, &x2, g);
            assert!(
                (got - want).abs() <= 1e-12 * want.abs(),
                "g {g}: {got} {want}"
            );
        }
    }

    #[test]
    fn sampson_is_the_first_order_distance() {
        // For a horizontal epipolar geometry (rectified pair) the Sampson distance of a point
        // pair offset vertically by d is exactly d / sqrt(2).
        let f = Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0);
        let s = sampson(&f, &Vector2::new(10.0, 20.0), &Vector2::new(40.0, 23.0));
        assert!((s - 3.0 / 2f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn rank2_projection() {
        let m = Matrix3::new(1.0, 2.0, 3.0, 0.5, -1.0, 2.0, 4.0, 0.0, 1.0);
        let r = enforce_rank2(&m);
        let sv = r.singular_values();
        assert!(sv.min() < 1e-12 * sv.max());
        assert!((m.singular_values().max() - sv.max()).abs() < 1e-12);
    }
}
