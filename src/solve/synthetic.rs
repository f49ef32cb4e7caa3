//! Synthetic bundle-adjustment scenes for tests, benchmarks and the comparison with Ceres:
//! a ring (or dome) of cameras around a moving, person-like cloud of joints, with Gaussian
//! pixel noise, and the perturbations of the standard start (rotation, centre, focal, points).
//!
//! # Example
//!
//! The scenes themselves are used in [the problem's example](crate::solve::problem#example);
//! here, the specs and the random draws:
//!
//! ```
//! use gcpose::solve::synthetic::{SceneSpec, gaussian, unit_vector};
//! use rand::SeedableRng;
//!
//! let (standard, dome) = (SceneSpec::standard(), SceneSpec::dome());
//! assert_eq!((standard.cameras, standard.frames, standard.dome), (4, 500, false));
//! assert_eq!((dome.cameras, dome.joints, dome.dome, dome.focal_px), (31, 19, true, standard.focal_px));
//! let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
//! let z: Vec<f64> = (0..2000).map(|_| gaussian(&mut rng)).collect();
//! let var = z.iter().map(|x| x * x).sum::<f64>() / 2000.0;
//! assert!((var - 1.0).abs() < 0.1, "{var}");
//! assert!((unit_vector(&mut rng).norm() - 1.0).abs() < 1e-12);
//! ```

use crate::camera::{Camera, Intrinsics, Pose, Rig, so3};
use nalgebra::{Vector2, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Rest pose of a rough 19-joint skeleton (metres, z up, facing +y); the first 17 follow the
/// Human3.6M order (pelvis, right leg, left leg, spine, thorax, neck, head, left arm, right
/// arm), the last two are the ears.
const SKELETON: [[f64; 3]; 19] = [
    [0.0, 0.0, 0.95],
    [-0.12, 0.0, 0.95],
    [-0.12, 0.02, 0.52],
    [-0.12, 0.0, 0.08],
    [0.12, 0.0, 0.95],
    [0.12, 0.02, 0.52],
    [0.12, 0.0, 0.08],
    [0.0, 0.0, 1.2],
    [0.0, 0.0, 1.45],
    [0.0, 0.02, 1.55],
    [0.0, 0.03, 1.7],
    [0.18, 0.0, 1.45],
    [0.2, 0.05, 1.18],
    [0.22, 0.12, 0.95],
    [-0.18, 0.0, 1.45],
    [-0.2, 0.05, 1.18],
    [-0.22, 0.12, 0.95],
    [0.07, 0.02, 1.66],
    [-0.07, 0.02, 1.66],
];

/// Bones of [`SKELETON`] (parent, child).
const BONES: [[usize; 2]; 18] = [
    [0, 1],
    [1, 2],
    [2, 3],
    [0, 4],
    [4, 5],
    [5, 6],
    [0, 7],
    [7, 8],
    [8, 9],
    [9, 10],
    [8, 11],
    [11, 12],
    [12, 13],
    [8, 14],
    [14, 15],
    [15, 16],
    [10, 17],
    [10, 18],
];

pub use super::refine::DetectionGrid;

/// What to generate.
///
/// Example: [the module's](crate::solve::problem#example).
#[derive(Clone, Copy, Debug)]
pub struct SceneSpec {
    /// Number of cameras.
    pub cameras: usize,
    /// Cameras on a dome (elevations from -5° to 55°) instead of one ring.
    pub dome: bool,
    /// Joints per frame, 1 to 19.
    pub joints: usize,
    /// Frames.
    pub frames: usize,
    /// Pixel noise standard deviation, px.
    pub sigma_px: f64,
    /// Distance of the cameras from the scene centre, m.
    pub distance_m: f64,
    /// Focal length, px.
    pub focal_px: f64,
    /// Square image side, px.
    pub image_px: f64,
}

impl SceneSpec {
    /// The standard scene: 4 cameras on a ring 5 m from the subject, f = 1150 px,
    /// 1000 x 1000 px, 17 joints x 500 frames, σ = 2 px.
    ///
    /// Example: [the module's](crate::solve::problem#example).
    pub fn standard() -> Self {
        Self {
            cameras: 4,
            dome: false,
            joints: 17,
            frames: 500,
            sigma_px: 2.0,
            distance_m: 5.0,
            focal_px: 1150.0,
            image_px: 1000.0,
        }
    }

    /// The large scene: 31 cameras on a dome, 19 joints x 2000 frames.
    ///
    /// Example: [the module's](crate::solve::synthetic#example).
    pub fn dome() -> Self {
        Self {
            cameras: 31,
            dome: true,
            joints: 19,
            frames: 2000,
            ..Self::standard()
        }
    }
}

/// A generated scene.
///
/// Example: [the module's](crate::solve::problem#example).
#[derive(Clone, Debug)]
pub struct Scene {
    /// The true rig.
    pub rig: Rig,
    /// True joints, `[frame][joint]`.
    pub points: Vec<Vec<Vector3<f64>>>,
    /// Noisy detections (confidence 1; joints outside the image or behind a camera missing).
    pub detections: DetectionGrid,
    /// Bones among the generated joints.
    pub bones: Vec<[usize; 2]>,
}

/// A standard normal sample (Box-Muller).
///
/// Example: [the module's](crate::solve::synthetic#example).
pub fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random_range(f64::MIN_POSITIVE..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// A uniformly distributed unit vector.
///
/// Example: [the module's](crate::solve::synthetic#example).
pub fn unit_vector(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(gaussian(rng), gaussian(rng), gaussian(rng));
        if let Some(u) = v.try_normalize(1e-9) {
            return u;
        }
    }
}

fn rotate_about(
    p: &Vector3<f64>,
    pivot: &Vector3<f64>,
    axis: &Vector3<f64>,
    angle: f64,
) -> Vector3<f64> {
    pivot + so3::exp(&(axis * angle)) * (p - pivot)
}

/// The skeleton at time `s` in `[0, 1)`: legs and arms swing about hips and shoulders (bone
/// lengths are kept), the body turns and walks on a circle of radius 0.8 m.
fn skeleton_at(s: f64, joints: usize) -> Vec<Vector3<f64>> {
    let mut p: Vec<Vector3<f64>> = SKELETON[..joints]
        .iter()
        .map(|q| Vector3::new(q[0], q[1], q[2]))
        .collect();
    let swing = 0.45 * (std::f64::consts::TAU * 6.0 * s).sin();
    let x = Vector3::x();
    let chains: [(usize, [usize; 2], f64); 4] = [
        (1, [2, 3], swing),
        (4, [5, 6], -swing),
        (11, [12, 13], swing),
        (14, [15, 16], -swing),
    ];
    for (pivot, chain, a) in chains {
        if pivot >= joints {
            continue;
        }
        let c = p[pivot];
        for j in chain {
            if j < joints {
                p[j] = rotate_about(&p[j], &c, &x, a);
            }
        }
    }
    let yaw = std::f64::consts::TAU * 1.5 * s;
    let r = so3::exp(&(Vector3::z() * yaw));
    let t = Vector3::new(
        0.8 * (std::f64::consts::TAU * s).cos(),
        0.8 * (std::f64::consts::TAU * s).sin(),
        0.0,
    );
    p.iter().map(|q| r * q + t).collect()
}

impl Scene {
    /// Generates the scene of `spec` with the RNG seed `seed`.
    ///
    /// Example: [the module's](crate::solve::problem#example).
    pub fn generate(spec: &SceneSpec, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let target = Vector3::new(0.0, 0.0, 1.0);
        let n = spec.cameras;
        let cameras = (0..n)
            .map(|k| {
                let (az, el) = if spec.dome {
                    // Golden-angle spiral over elevations -5°..55°.
                    let f = (k as f64 + 0.5) / n as f64;
                    let el = (-5.0f64 + 60.0 * f).to_radians();
                    (k as f64 * 2.399_963_229_728_653, el)
                } else {
                    (
                        std::f64::consts::TAU * k as f64 / n as f64,
                        (0.06 * (k as f64 * 1.7).sin()).atan(),
                    )
                };
                let eye = target
                    + Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin())
                        * spec.distance_m;
                let pose = Pose::look_at(&eye, &target, &Vector3::z())
                    .expect("camera not on the vertical axis");
                let c = spec.image_px / 2.0;
                Camera::new(
                    format!("cam_{:02}", k + 1),
                    Intrinsics::new(spec.focal_px, c, c),
                    pose,
                    [spec.image_px; 2],
                )
            })
            .collect();
        let rig = Rig::new(cameras);
        let points: Vec<Vec<Vector3<f64>>> = (0..spec.frames)
            .map(|f| skeleton_at(f as f64 / spec.frames.max(1) as f64, spec.joints))
            .collect();
        let detections = rig
            .cameras
            .iter()
            .map(|cam| {
                points
                    .iter()
                    .map(|frame| {
                        frame
                            .iter()
                            .map(|x| {
                                let px = cam.project(x);
                                let noisy = px
                                    + Vector2::new(gaussian(&mut rng), gaussian(&mut rng))
                                        * spec.sigma_px;
                                (cam.depth(x) > 0.0 && cam.in_image(&px)).then_some((noisy, 1.0))
                            })
                            .collect()
                    })
                    .collect()
            })
            .collect();
        let bones = BONES
            .iter()
            .copied()
            .filter(|b| b[0] < spec.joints && b[1] < spec.joints)
            .collect();
        Self {
            rig,
            points,
            detections,
            bones,
        }
    }
}

/// The rig with every camera rotated by `rotation_deg` about a random axis, its centre moved
/// by `centre_m` in a random direction and its focal scaled by `1 ± focal_fraction`.
///
/// Example: [the module's](crate::solve::problem#example).
pub fn perturb_rig(
    rig: &Rig,
    rng: &mut ChaCha8Rng,
    rotation_deg: f64,
    centre_m: f64,
    focal_fraction: f64,
) -> Rig {
    let mut out = rig.clone();
    for cam in out.cameras.iter_mut() {
        let r = so3::plus(&cam.pose.r, &(unit_vector(rng) * rotation_deg.to_radians()));
        let c = cam.center() + unit_vector(rng) * centre_m;
        cam.pose = Pose::from_center(r, &c);
        let s = if rng.random_range(0.0..1.0) < 0.5 {
            1.0 - focal_fraction
        } else {
            1.0 + focal_fraction
        };
        cam.intrinsics.fx *= s;
        cam.intrinsics.fy *= s;
    }
    out
}

/// Every point moved by `distance_m` in a random direction.
///
/// Example: [the module's](crate::solve::problem#example).
pub fn perturb_points(
    points: &[Vec<Vector3<f64>>],
    rng: &mut ChaCha8Rng,
    distance_m: f64,
) -> Vec<Vec<Vector3<f64>>> {
    points
        .iter()
        .map(|f| {
            f.iter()
                .map(|p| p + unit_vector(rng) * distance_m)
                .collect()
        })
        .collect()
}

/// The bundle-adjustment problem of `scene` started at `rig` and the joints `points`
/// (`[frame][joint]`): every detection becomes a confidence-weighted observation, every joint
/// seen by at least two cameras a point block.
///
/// Example: [the module's](crate::solve::problem#example).
pub fn problem(
    scene: &Scene,
    rig: &Rig,
    points: &[Vec<Vector3<f64>>],
    options: &crate::solve::ProblemOptions,
) -> crate::Result<(crate::solve::Problem, crate::solve::State)> {
    use crate::solve::{Observation, PointBlock};
    let mut blocks = Vec::new();
    for (f, frame) in points.iter().enumerate() {
        for (j, x) in frame.iter().enumerate() {
            let observations: Vec<Observation> = (0..rig.len())
                .filter_map(|c| {
                    scene.detections[c][f][j].map(|(pixel, confidence)| Observation {
                        camera: c,
                        pixel,
                        confidence,
                    })
                })
                .collect();
            if observations.len() >= 2 {
                blocks.push(PointBlock {
                    frame: f,
                    joint: j,
                    position: *x,
                    observations,
                });
            }
        }
    }
    crate::solve::Problem::new(rig, blocks, options)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn standard_scene_is_seen_by_every_camera_and_bones_are_rigid() {
        let s = Scene::generate(
            &SceneSpec {
                frames: 50,
                ..SceneSpec::standard()
            },
            1,
        );
        for (c, cam) in s.detections.iter().enumerate() {
            let seen = cam.iter().flatten().filter(|d| d.is_some()).count();
            assert_eq!(seen, 50 * 17, "camera {c}");
        }
        for [a, b] in &s.bones {
            let l0 = (s.points[0][*a] - s.points[0][*b]).norm();
            for f in &s.points {
                assert!(((f[*a] - f[*b]).norm() - l0).abs() < 1e-12);
            }
        }
        let d = Scene::generate(
            &SceneSpec {
                frames: 5,
                ..SceneSpec::dome()
            },
            2,
        );
        assert_eq!(d.rig.len(), 31);
        assert_eq!(d.bones.len(), 18);
        let seen: usize = d
            .detections
            .iter()
            .flatten()
            .flatten()
            .filter(|x| x.is_some())
            .count();
        assert_eq!(seen, 31 * 5 * 19);
    }
}
