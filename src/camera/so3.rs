//! The rotation group SO(3): exponential and logarithm maps, the `plus`/`minus` manifold
//! updates used by the solvers, and the continuous 6D rotation representation of Zhou et al.
//! (CVPR 2019) mapped to SO(3) by Gram-Schmidt (paper section 3.3, `GS(r̂)`).
//!
//! # Example
//!
//! ```
//! use gcpose::camera::so3;
//! use gcpose::nalgebra::{Matrix3, Vector3};
//!
//! let w = Vector3::new(0.3, -0.1, 0.2);
//! let r = so3::exp(&w);
//! assert!((r.transpose() * r - Matrix3::identity()).norm() < 1e-12 && (r.determinant() - 1.0).abs() < 1e-12);
//! assert!((so3::log(&r) - w).norm() < 1e-12);
//! assert_eq!(so3::from_rodrigues(&w), r);
//! // `hat(v) u = v × u`.
//! let u = Vector3::new(1.0, 2.0, 3.0);
//! assert!((so3::hat(&w) * u - w.cross(&u)).norm() < 1e-12);
//! // `plus` and `minus` are inverse; the geodesic angle is |δ|.
//! let d = Vector3::new(0.01, 0.02, -0.03);
//! let r1 = so3::plus(&r, &d);
//! assert!((so3::minus(&r1, &r) - d).norm() < 1e-12);
//! assert!((so3::angle_between(&r1, &r) - d.norm()).abs() < 1e-12);
//! // A perturbed rotation projects back onto SO(3); the 6D form round-trips.
//! let p = so3::project_to_so3(&(r + Matrix3::repeat(1e-3)));
//! assert!((p.transpose() * p - Matrix3::identity()).norm() < 1e-12);
//! assert!((so3::from_6d(&so3::to_6d(&r)).expect("independent columns") - r).norm() < 1e-12);
//! ```

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3, Vector6};

/// The skew-symmetric matrix `[v]x`, with `[v]x w = v × w`.
///
/// Example: [the module's](crate::camera::so3#example).
#[inline]
pub fn hat(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The exponential map `exp([w]x)` (Rodrigues' formula), exact to rounding also for tiny `|w|`.
///
/// Example: [the module's](crate::camera::so3#example).
pub fn exp(w: &Vector3<f64>) -> Matrix3<f64> {
    let theta2 = w.norm_squared();
    let k = hat(w);
    let (a, b) = if theta2 < 1e-8 {
        // Taylor series of sin(θ)/θ and (1 - cos θ)/θ² to the order that rounding allows.
        (1.0 - theta2 / 6.0, 0.5 - theta2 / 24.0)
    } else {
        let theta = theta2.sqrt();
        (theta.sin() / theta, (1.0 - theta.cos()) / theta2)
    };
    Matrix3::identity() + k * a + k * k * b
}

/// The logarithm map: the rotation vector `w` (axis times angle, `|w| <= π`) with
/// `exp(w) = r`. Goes through the unit quaternion, which stays well conditioned near `θ = π`
/// where the trace formula loses all precision.
///
/// Example: [the module's](crate::camera::so3#example).
pub fn log(r: &Matrix3<f64>) -> Vector3<f64> {
    // Closed-form (Shepperd) conversion; `UnitQuaternion::from_matrix` is iterative and loses
    // the relative precision of tiny rotations.
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r));
    let (mut w, mut v) = (q.w, q.imag());
    if w < 0.0 {
        w = -w;
        v = -v;
    }
    let s = v.norm();
    if s < 1e-10 {
        // θ = 2 atan2(s, w) ≈ 2 s / w for small s.
        return v * (2.0 / w);
    }
    v * (2.0 * s.atan2(w) / s)
}

/// Rotation from a Rodrigues (axis-angle) vector, as stored in Pose2Sim/Anipose calibrations.
///
/// Example: [the module's](crate::camera::so3#example).
pub fn from_rodrigues(v: &Vector3<f64>) -> Matrix3<f64> {
    exp(v)
}

/// Manifold update on SO(3), left perturbation: `plus(R, δ) = exp(δ) R`. All solvers in the
/// crate use this convention, so `d(R X)/dδ = -[R X]x` at `δ = 0`.
///
/// Example: [the module's](crate::camera::so3#example).
pub fn plus(r: &Matrix3<f64>, delta: &Vector3<f64>) -> Matrix3<f64> {
    exp(delta) * r
}

/// Inverse of [`plus`]: `minus(R1, R0) = log(R1 R0^T)`, so that `plus(R0, minus(R1, R0)) = R1`.
///
/// Example: [the module's](crate::camera::so3#example).
pub fn minus(r1: &Matrix3<f64>, r0: &Matrix3<f64>) -> Vector3<f64> {
    log(&(r1 * r0.transpose()))
}

/// Geodesic angle between two rotations, in radians.
///
/// Example: [the module's](crate::camera::so3#example).
pub fn angle_between(r1: &Matrix3<f64>, r0: &Matrix3<f64>) -> f64 {
    minus(r1, r0).norm()
}

/// Projects an arbitrary 3x3 matrix onto the nearest rotation (in Frobenius norm) by SVD.
///
/// Example: [the module's](crate::camera::so3#example).
pub fn project_to_so3(m: &Matrix3<f64>) -> Matrix3<f64> {
    let svd = m.svd(true, true);
    let (u, vt) = (svd.u.expect("u requested"), svd.v_t.expect("v_t requested"));
    let mut d = Matrix3::identity();
    if (u * vt).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    u * d * vt
}

/// The 6D representation of Zhou et al. mapped to SO(3) by Gram-Schmidt (paper eq. after 14):
/// `b1 = a1/|a1|`, `b2 = normalize(a2 - (b1·a2) b1)`, `b3 = b1 × b2`, `R = [b1 b2 b3]`
/// (columns). `None` when `a1` and `a2` are (nearly) parallel or zero.
///
/// Example: [the module's](crate::camera::so3#example).
pub fn from_6d(a: &Vector6<f64>) -> Option<Matrix3<f64>> {
    let a1 = Vector3::new(a[0], a[1], a[2]);
    let a2 = Vector3::new(a[3], a[4], a[5]);
    let n1 = a1.norm();
    if n1 < 1e-12 {
        return None;
    }
    let b1 = a1 / n1;
    let u2 = a2 - b1 * b1.dot(&a2);
    let n2 = u2.norm();
    if n2 < 1e-12 * a2.norm().max(1e-300) || n2 == 0.0 {
        return None;
    }
    let b2 = u2 / n2;
    let b3 = b1.cross(&b2);
    Some(Matrix3::from_columns(&[b1, b2, b3]))
}

/// The 6D representation of a rotation: its first two columns, stacked.
///
/// Example: [the module's](crate::camera::so3#example).
pub fn to_6d(r: &Matrix3<f64>) -> Vector6<f64> {
    Vector6::new(
        r[(0, 0)],
        r[(1, 0)],
        r[(2, 0)],
        r[(0, 1)],
        r[(1, 1)],
        r[(2, 1)],
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_vec(rng: &mut ChaCha8Rng, scale: f64) -> Vector3<f64> {
        Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        ) * scale
    }

    #[test]
    fn exp_is_a_rotation_and_log_inverts_it() {
        let mut rng = ChaCha8Rng::seed_from_u64(31);
        for i in 0..500 {
            let scale = [1e-9, 1e-4, 0.5, 1.7][i % 4];
            let w = random_vec(&mut rng, scale);
            let r = exp(&w);
            assert!((r * r.transpose() - Matrix3::identity()).amax() < 1e-14);
            assert!((r.determinant() - 1.0).abs() < 1e-14);
            let back = log(&r);
            assert!(
                (back - w).norm() <= 1e-12 * w.norm().max(1e-9),
                "{w} vs {back}"
            );
        }
    }

    #[test]
    fn log_is_accurate_near_pi() {
        let axis = Vector3::new(0.3, -0.5, 0.8).normalize();
        for eps in [0.0, 1e-12, 1e-8, 1e-4] {
            let w = axis * (std::f64::consts::PI - eps);
            let back = log(&exp(&w));
            // At exactly π the sign of the axis is arbitrary: compare the rotations.
            assert!((exp(&back) - exp(&w)).amax() < 1e-12);
            assert!((back.norm() - w.norm()).abs() < 1e-9);
        }
    }

    #[test]
    fn exp_matches_its_derivative_at_identity() {
        // d/dt exp(t w) at t = 0 is [w]x.
        let w = Vector3::new(0.2, -0.7, 0.4);
        let h = 1e-6;
        let d = (exp(&(w * h)) - exp(&(w * -h))) / (2.0 * h);
        assert!((d - hat(&w)).amax() < 1e-9);
    }

    #[test]
    fn plus_minus_laws() {
        let mut rng = ChaCha8Rng::seed_from_u64(32);
        for _ in 0..200 {
            let r0 = exp(&random_vec(&mut rng, 3.0));
            let d = random_vec(&mut rng, 1.0);
            assert!((minus(&plus(&r0, &d), &r0) - d).norm() < 1e-12);
            let r1 = exp(&random_vec(&mut rng, 3.0));
            assert!((plus(&r0, &minus(&r1, &r0)) - r1).amax() < 1e-12);
            assert!(minus(&r0, &r0).norm() < 1e-15);
        }
    }

    #[test]
    fn six_d_round_trip_and_gram_schmidt() {
        let mut rng = ChaCha8Rng::seed_from_u64(33);
        for _ in 0..200 {
            let r = exp(&random_vec(&mut rng, 3.0));
            let back = from_6d(&to_6d(&r)).expect("orthonormal columns");
            assert!((back - r).amax() < 1e-14);
            // Any non-degenerate 6-vector maps to a rotation whose first column is a1's direction.
            let a = Vector6::from_fn(|_, _| rng.random_range(-2.0..2.0));
            let g = from_6d(&a).expect("generic");
            assert!((g * g.transpose() - Matrix3::identity()).amax() < 1e-13);
            assert!((g.determinant() - 1.0).abs() < 1e-13);
            let a1 = Vector3::new(a[0], a[1], a[2]).normalize();
            assert!((g.column(0) - a1).norm() < 1e-13);
        }
        assert!(from_6d(&Vector6::new(1.0, 0.0, 0.0, 2.0, 0.0, 0.0)).is_none());
    }

    #[test]
    fn projection_to_so3_is_nearest_rotation() {
        let r = exp(&Vector3::new(0.4, 0.1, -0.9));
        let noisy = r + Matrix3::from_fn(|i, j| 1e-3 * ((i * 3 + j) as f64).sin());
        let p = project_to_so3(&noisy);
        assert!((p.determinant() - 1.0).abs() < 1e-12);
        assert!((p - r).amax() < 3e-3);
        assert!((project_to_so3(&r) - r).amax() < 1e-14);
    }
}
