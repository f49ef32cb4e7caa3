//! Synthetic scenes. Everything is drawn from a caller-provided RNG (seeded by the caller), so a
//! scene is reproducible from its seed.
//!
//! World frame: metres, `z` up, the floor at `z = 0`.
//!
//! # Example
//!
//! ```
//! use gcpose::synth::scene::{
//!     Correspondences, ReferenceScene, gaussian, person_cloud, project_pair, random_camera, unit_vector,
//! };
//! use rand::SeedableRng;
//!
//! let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
//! let z: Vec<f64> = (0..1000).map(|_| gaussian(&mut rng)).collect();
//! assert!((z.iter().sum::<f64>() / 1000.0).abs() < 0.15);
//! assert!((unit_vector(&mut rng).norm() - 1.0).abs() < 1e-12);
//! let (c1, c2) = (random_camera(&mut rng, "a", 1000.0), random_camera(&mut rng, "b", 1000.0));
//! let d = c1.center().norm();
//! assert!((4.0..=6.0).contains(&d));
//! let points = person_cloud(&mut rng, 50);
//! assert!(points.iter().all(|p| p.z.abs() <= 0.9));
//! let (x1, x2) = project_pair(&c1, &c2, &points);
//! assert_eq!((x1.len(), x2[0]), (50, c2.project(&points[0])));
//!
//! // The issue's scene: 4 cameras, 8500 points, noise and outliers.
//! let scene = ReferenceScene::generate(3, 1.0, 0.05);
//! assert_eq!((scene.cameras.len(), scene.points.len()), (4, 8500));
//! let m: Correspondences = scene.pair(0, 1);
//! let bad = m.bad.iter().filter(|b| **b).count();
//! assert!(bad > 0 && bad < 8500 / 5);
//! let good = (0..8500).find(|&i| !m.bad[i]).expect("inliers");
//! assert!((m.x1[good] - m.clean1[good]).norm() < 10.0 && (m.x2[good] - m.clean2[good]).norm() < 10.0);
//! assert_eq!(ReferenceScene::standard(1).observed, ReferenceScene::generate(1, 2.0, 0.1).observed);
//! ```

use crate::camera::{Camera, Intrinsics, Pose};
use nalgebra::{Vector2, Vector3};
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A standard normal sample (Box-Muller; `rand_distr` is not a dependency).
///
/// Example: [the module's](crate::synth::scene#example).
pub fn gaussian<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    // 1 - u lies in (0, 1], so the logarithm is finite.
    let u: f64 = 1.0 - rng.random::<f64>();
    let v: f64 = rng.random::<f64>();
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

/// A uniformly distributed unit vector.
///
/// Example: [the module's](crate::synth::scene#example).
pub fn unit_vector<R: Rng + ?Sized>(rng: &mut R) -> Vector3<f64> {
    loop {
        let v = Vector3::new(gaussian(rng), gaussian(rng), gaussian(rng));
        if let Some(u) = v.try_normalize(1e-6) {
            return u;
        }
    }
}

/// A generic camera: centre at a uniformly random direction 4 to 6 m from the origin, looking
/// at a point within 0.3 m of the origin with a random roll; square pixels, zero skew, focal
/// `focal` px, principal point within 25 px of the centre of a 1000x1000 image.
///
/// Example: [the module's](crate::synth::scene#example).
pub fn random_camera<R: Rng + ?Sized>(rng: &mut R, name: &str, focal: f64) -> Camera {
    let pose = loop {
        let eye = unit_vector(rng) * rng.random_range(4.0..6.0);
        let target = Vector3::new(
            rng.random_range(-0.3..0.3),
            rng.random_range(-0.3..0.3),
            rng.random_range(-0.3..0.3),
        );
        if let Some(p) = Pose::look_at(&eye, &target, &unit_vector(rng)) {
            break p;
        }
    };
    let k = Intrinsics::new(
        focal,
        500.0 + rng.random_range(-25.0..25.0),
        500.0 + rng.random_range(-25.0..25.0),
    );
    Camera::new(name, k, pose, [1000.0, 1000.0])
}

/// `n` points uniformly in a person-sized box (0.6 x 0.4 x 1.8 m) centred on the origin.
///
/// Example: [the module's](crate::synth::scene#example).
pub fn person_cloud<R: Rng + ?Sized>(rng: &mut R, n: usize) -> Vec<Vector3<f64>> {
    (0..n)
        .map(|_| {
            Vector3::new(
                rng.random_range(-0.3..0.3),
                rng.random_range(-0.2..0.2),
                rng.random_range(-0.9..0.9),
            )
        })
        .collect()
}

/// Exact pixel correspondences of `points` between two cameras.
///
/// Example: [the module's](crate::synth::scene#example).
pub fn project_pair(
    c1: &Camera,
    c2: &Camera,
    points: &[Vector3<f64>],
) -> (Vec<Vector2<f64>>, Vec<Vector2<f64>>) {
    points
        .iter()
        .map(|x| (c1.project(x), c2.project(x)))
        .unzip()
}

/// The reference scene of issue #2: four cameras on a circle of radius 5 m at 1.5 m height,
/// 90 degrees apart, looking at (0, 0, 0.9); f = 1150 px, 1000x1000 px images; 500 frames of
/// 17 keypoints (8500 points) of a person-sized body (0.5 x 0.3 x 1.8 m) standing anywhere in a
/// 2 x 2 m square. Every observation gets Gaussian noise of `sigma` px per coordinate, and with
/// probability `outlier_ratio` per view is replaced by a uniform pixel of the image.
///
/// Example: [the module's](crate::synth::scene#example).
#[derive(Clone, Debug)]
pub struct ReferenceScene {
    /// The four cameras.
    pub cameras: Vec<Camera>,
    /// The 3D points (frame-major, 17 per frame).
    pub points: Vec<Vector3<f64>>,
    /// Exact projections, per camera then point.
    pub clean: Vec<Vec<Vector2<f64>>>,
    /// Noisy observations with outliers, per camera then point.
    pub observed: Vec<Vec<Vector2<f64>>>,
    /// Whether an observation is an outlier, per camera then point.
    pub outlier: Vec<Vec<bool>>,
}

/// Point correspondences between two views of a synthetic scene.
///
/// Example: [the module's](crate::synth::scene#example).
#[derive(Clone, Debug)]
pub struct Correspondences {
    /// Observed points in view 1, px.
    pub x1: Vec<Vector2<f64>>,
    /// Observed points in view 2, px.
    pub x2: Vec<Vector2<f64>>,
    /// Exact (noise-free) projections in view 1, px.
    pub clean1: Vec<Vector2<f64>>,
    /// Exact (noise-free) projections in view 2, px.
    pub clean2: Vec<Vector2<f64>>,
    /// Whether the correspondence is bad (an outlier in either view).
    pub bad: Vec<bool>,
}

impl ReferenceScene {
    /// The scene with the issue's parameters: sigma = 2 px, 10 % outliers per view.
    ///
    /// Example: [the module's](crate::synth::scene#example).
    pub fn standard(seed: u64) -> Self {
        Self::generate(seed, 2.0, 0.1)
    }

    /// The scene with a chosen noise level (px) and outlier ratio per view.
    ///
    /// Example: [the module's](crate::synth::scene#example).
    pub fn generate(seed: u64, sigma: f64, outlier_ratio: f64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let target = Vector3::new(0.0, 0.0, 0.9);
        let up = Vector3::z();
        let cameras: Vec<Camera> = (0..4)
            .map(|i| {
                let a = std::f64::consts::FRAC_PI_2 * i as f64;
                let eye = Vector3::new(5.0 * a.cos(), 5.0 * a.sin(), 1.5);
                let pose = Pose::look_at(&eye, &target, &up).expect("eye is off the vertical");
                Camera::new(
                    format!("cam_{i:02}"),
                    Intrinsics::new(1150.0, 500.0, 500.0),
                    pose,
                    [1000.0, 1000.0],
                )
            })
            .collect();
        let mut points = Vec::with_capacity(8500);
        for _ in 0..500 {
            let root = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                0.0,
            );
            for _ in 0..17 {
                points.push(
                    root + Vector3::new(
                        rng.random_range(-0.25..0.25),
                        rng.random_range(-0.15..0.15),
                        rng.random_range(0.0..1.8),
                    ),
                );
            }
        }
        let mut clean = Vec::new();
        let mut observed = Vec::new();
        let mut outlier = Vec::new();
        for cam in &cameras {
            let c: Vec<Vector2<f64>> = points.iter().map(|x| cam.project(x)).collect();
            let mut o = Vec::with_capacity(c.len());
            let mut bad = Vec::with_capacity(c.len());
            for p in &c {
                if rng.random::<f64>() < outlier_ratio {
                    bad.push(true);
                    o.push(Vector2::new(
                        rng.random_range(0.0..cam.image_size[0]),
                        rng.random_range(0.0..cam.image_size[1]),
                    ));
                } else {
                    bad.push(false);
                    o.push(
                        p + Vector2::new(sigma * gaussian(&mut rng), sigma * gaussian(&mut rng)),
                    );
                }
            }
            clean.push(c);
            observed.push(o);
            outlier.push(bad);
        }
        Self {
            cameras,
            points,
            clean,
            observed,
            outlier,
        }
    }

    /// The correspondences between cameras `a` and `b` (`0..4`); the issue's pair is `(0, 1)`,
    /// 90 degrees apart.
    ///
    /// Example: [the module's](crate::synth::scene#example).
    pub fn pair(&self, a: usize, b: usize) -> Correspondences {
        Correspondences {
            x1: self.observed[a].clone(),
            x2: self.observed[b].clone(),
            clean1: self.clean[a].clone(),
            clean2: self.clean[b].clone(),
            bad: self.outlier[a]
                .iter()
                .zip(&self.outlier[b])
                .map(|(p, q)| *p || *q)
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_scene_is_in_view_and_has_the_expected_outlier_rate() {
        let s = ReferenceScene::standard(1);
        assert_eq!(s.points.len(), 8500);
        for (cam, pts) in s.cameras.iter().zip(&s.clean) {
            for (x, p) in s.points.iter().zip(pts) {
                assert!(
                    cam.depth(x) > 3.0 && cam.in_image(p),
                    "{} sees {x:?} at {p:?}",
                    cam.name
                );
            }
        }
        let c = s.pair(0, 1);
        let bad = c.bad.iter().filter(|b| **b).count() as f64 / 8500.0;
        assert!((bad - 0.19).abs() < 0.02, "bad ratio {bad}");
        let (c0, c1) = (s.cameras[0].center(), s.cameras[1].center());
        let angle = c0.xy().angle(&c1.xy()).to_degrees();
        assert!((angle - 90.0).abs() < 1e-9, "pair angle {angle}");
        assert!((c0.xy().norm() - 5.0).abs() < 1e-12);
        // Same seed, same scene.
        assert_eq!(ReferenceScene::standard(1).observed, s.observed);
    }

    #[test]
    fn gaussian_has_unit_variance() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let v: Vec<f64> = (0..20000).map(|_| gaussian(&mut rng)).collect();
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64;
        assert!(
            mean.abs() < 0.03 && (var - 1.0).abs() < 0.03,
            "{mean} {var}"
        );
    }
}
