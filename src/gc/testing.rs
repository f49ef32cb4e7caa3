//! Synthetic scenes shared by the GB tests.

use crate::camera::{Camera, Intrinsics, Pose};
use nalgebra::{DMatrix, DVector, Matrix3x4, Vector3, Vector4};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// `K` random camera matrices with entries in `[-1, 1]` (generic with probability one).
pub fn random_generic_cameras<const K: usize>(rng: &mut ChaCha8Rng) -> [Matrix3x4<f64>; K] {
    std::array::from_fn(|_| Matrix3x4::from_fn(|_, _| rng.random_range(-1.0..1.0)))
}

/// A random finite homogeneous point `(X, 1)` with `X` in `[-1, 1]^3`.
pub fn random_point(rng: &mut ChaCha8Rng) -> Vector4<f64> {
    Vector4::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        1.0,
    )
}

/// A realistic rig: `n` cameras about 5 m from the origin looking at it, f ≈ 1150 px,
/// 1000x1000 images, with small random skew and principal-point offsets so that every
/// intrinsic parameter has a nonzero effect.
pub fn realistic_rig(n: usize, seed: u64) -> Vec<Camera> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / n as f64 + rng.random_range(-0.2..0.2);
            let eye = Vector3::new(5.0 * a.cos(), rng.random_range(-0.5..0.5), 5.0 * a.sin());
            let pose = Pose::look_at(
                &eye,
                &Vector3::new(0.0, 0.1, 0.0),
                &Vector3::new(0.0, -1.0, 0.0),
            )
            .expect("eye differs from target");
            let intrinsics = Intrinsics {
                fx: 1150.0 + rng.random_range(-30.0..30.0),
                fy: 1150.0 + rng.random_range(-30.0..30.0),
                cx: 500.0 + rng.random_range(-10.0..10.0),
                cy: 500.0 + rng.random_range(-10.0..10.0),
                skew: rng.random_range(-1.0..1.0),
            };
            Camera::new(format!("cam{i}"), intrinsics, pose, [1000.0, 1000.0])
        })
        .collect()
}

/// A person-sized cloud of `j` points (about 0.6 x 1.8 x 0.4 m around the origin).
pub fn person_cloud(j: usize, seed: u64) -> Vec<Vector3<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..j)
        .map(|_| {
            Vector3::new(
                rng.random_range(-0.3..0.3),
                rng.random_range(-0.9..0.9),
                rng.random_range(-0.2..0.2),
            )
        })
        .collect()
}

/// `K` camera matrices from the stacked column-major vector `[vec(P1); ...]`.
pub fn unpack<const K: usize>(x: &DVector<f64>) -> [Matrix3x4<f64>; K] {
    std::array::from_fn(|k| Matrix3x4::from_column_slice(&x.as_slice()[12 * k..12 * k + 12]))
}

/// The stacked column-major vector `[vec(P1); ...]`.
pub fn pack(p: &[Matrix3x4<f64>]) -> DVector<f64> {
    DVector::from_iterator(12 * p.len(), p.iter().flat_map(|m| m.iter().copied()))
}

/// Numerical rank: singular values above `rel` times the largest.
pub fn rank(m: &DMatrix<f64>, rel: f64) -> usize {
    let sv = m.singular_values();
    let max = sv.max();
    sv.iter().filter(|&&s| s > rel * max).count()
}
