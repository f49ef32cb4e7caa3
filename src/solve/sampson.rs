//! The Sampson-error family, the classical camera-only baseline next to GB-2: for each camera
//! pair `(μ, ν)` and each joint seen by both, the signed Sampson distance (Hartley &
//! Zisserman eq. 11.9) `r = x₂ᵀ F x₁ / √((F x₁)₁² + (F x₁)₂² + (Fᵀ x₂)₁² + (Fᵀ x₂)₂²)` (px), with
//! `F` from the two projection matrices by the 4x4 minors of paper eq. 7
//! ([`crate::geometry::fundamental::from_projections`]), on undistorted pixels.
//!
//! Jacobian by the chain rule `dr/dθ = Σ (dr/dF) : (dF/dθ)`: each minor is linear in each
//! of its four rows, so `dF` along `dP` replaces one row at a time
//! (`d det = Σ_rows det(row → d row)`), with `dP/dθ` from
//! [`crate::camera::Camera::projection_matrix_jacobian`].
//!
//! # Example
//!
//! On exact projections every Sampson residual vanishes; on a wrong rig it does not:
//!
//! ```
//! use gcpose::solve::sampson::{SampsonFamily, SampsonPair};
//! use gcpose::solve::synthetic::{Scene, SceneSpec};
//! use gcpose::solve::CameraResidualFamily;
//!
//! let scene = Scene::generate(&SceneSpec { frames: 1, joints: 12, sigma_px: 0.0, ..SceneSpec::standard() }, 12);
//! let (x1, x2): (Vec<_>, Vec<_>) = (0..12).map(|j| (scene.detections[0][0][j].unwrap().0, scene.detections[1][0][j].unwrap().0)).unzip();
//! let family = SampsonFamily::new(vec![SampsonPair { first: 0, second: 1, x1, x2, weights: vec![1.0; 12] }]);
//! let r = |rig: &gcpose::camera::Rig| family.evaluate(rig, false).iter().map(|b| b.residuals.norm()).fold(0.0, f64::max);
//! assert!(r(&scene.rig) < 1e-6);
//! let mut wrong = scene.rig.clone();
//! wrong.cameras[1].intrinsics.fx *= 1.1;
//! assert!(r(&wrong) > 1e-3);
//! ```

use super::camera_residual::{CameraBlock, CameraResidualFamily};
use super::parameterization::PROJECTION_PARAMS;
use super::problem::Problem;
use crate::camera::Rig;
use crate::geometry::fundamental::from_projections;
use nalgebra::{DMatrix, DVector, Matrix3, Matrix3x4, Matrix4, Vector2};
use rayon::prelude::*;

/// Correspondences of one camera pair on undistorted pixels.
///
/// Example: [the module's](crate::solve::problem#example).
#[derive(Clone, Debug, Default)]
pub struct SampsonPair {
    /// First camera (the `x₁` side of `x₂ᵀ F x₁ = 0`).
    pub first: usize,
    /// Second camera.
    pub second: usize,
    /// Undistorted pixels in the first camera.
    pub x1: Vec<Vector2<f64>>,
    /// Undistorted pixels in the second camera.
    pub x2: Vec<Vector2<f64>>,
    /// Weight of each correspondence.
    pub weights: Vec<f64>,
}

/// The Sampson family over a set of camera pairs.
///
/// Example: [the module's](crate::solve::problem#example).
#[derive(Clone, Debug)]
pub struct SampsonFamily {
    pairs: Vec<SampsonPair>,
}

/// Directional derivative of [`from_projections`] along `(d1, d2)`.
fn d_from_projections(
    p1: &Matrix3x4<f64>,
    p2: &Matrix3x4<f64>,
    d1: &Matrix3x4<f64>,
    d2: &Matrix3x4<f64>,
) -> Matrix3<f64> {
    let mut f = Matrix3::zeros();
    for a in 0..3 {
        for b in 0..3 {
            let mut rows = [(0usize, 0usize); 4];
            let mut k = 0;
            for (which, skip) in [(0usize, a), (1usize, b)] {
                for i in (0..3).filter(|&i| i != skip) {
                    rows[k] = (which, i);
                    k += 1;
                }
            }
            let mut total = 0.0;
            for replaced in 0..4 {
                let mut m = Matrix4::zeros();
                for (r, &(which, i)) in rows.iter().enumerate() {
                    let src = match (which, r == replaced) {
                        (0, false) => p1,
                        (0, true) => d1,
                        (_, false) => p2,
                        (_, true) => d2,
                    };
                    m.set_row(r, &src.row(i));
                }
                total += m.determinant();
            }
            let sign = if (a + b) % 2 == 0 { 1.0 } else { -1.0 };
            f[(b, a)] = sign * total;
        }
    }
    f
}

/// Signed Sampson distance and `dr/dF`.
fn sampson_with_gradient(
    f: &Matrix3<f64>,
    x1: &Vector2<f64>,
    x2: &Vector2<f64>,
) -> Option<(f64, Matrix3<f64>)> {
    let h1 = x1.push(1.0);
    let h2 = x2.push(1.0);
    let fx1 = f * h1;
    let ftx2 = f.transpose() * h2;
    let e = h2.dot(&fx1);
    let d = fx1.x * fx1.x + fx1.y * fx1.y + ftx2.x * ftx2.x + ftx2.y * ftx2.y;
    if d.is_nan() || d <= 0.0 {
        return None;
    }
    let sd = d.sqrt();
    let r = e / sd;
    // de/dF = x2 x1ᵀ; dd/dF_ab = 2 (F x1)_a x1_b [a < 2] + 2 x2_a (Fᵀ x2)_b [b < 2].
    let mut g = h2 * h1.transpose() / sd;
    let c = -e / (2.0 * d * sd);
    for a in 0..3 {
        for b in 0..3 {
            let mut dd = 0.0;
            if a < 2 {
                dd += 2.0 * fx1[a] * h1[b];
            }
            if b < 2 {
                dd += 2.0 * h2[a] * ftx2[b];
            }
            g[(a, b)] += c * dd;
        }
    }
    Some((r, g))
}

impl SampsonFamily {
    /// The family on explicit correspondences.
    ///
    /// Example: [the module's](crate::solve::problem#example).
    pub fn new(pairs: Vec<SampsonPair>) -> Self {
        Self { pairs }
    }

    /// Every camera pair of every point of `problem`, with pixels undistorted by the cameras
    /// of `rig` (held fixed: the family does not depend on distortion) and the smaller of the
    /// two confidences as weight.
    ///
    /// Example: [the module's](crate::solve::problem#example).
    pub fn from_problem(problem: &Problem, rig: &Rig) -> Self {
        let n = rig.len();
        let mut pairs: Vec<SampsonPair> = Vec::new();
        let mut index = vec![usize::MAX; n * n];
        for i in 0..problem.num_points() {
            let obs = problem.observations(i);
            for (a, oa) in obs.iter().enumerate() {
                for ob in &obs[a + 1..] {
                    let (o1, o2) = if oa.camera < ob.camera {
                        (oa, ob)
                    } else {
                        (ob, oa)
                    };
                    let (Some(x1), Some(x2)) = (
                        rig.cameras[o1.camera].undistort_pixel(&o1.pixel),
                        rig.cameras[o2.camera].undistort_pixel(&o2.pixel),
                    ) else {
                        continue;
                    };
                    let k = o1.camera * n + o2.camera;
                    if index[k] == usize::MAX {
                        index[k] = pairs.len();
                        pairs.push(SampsonPair {
                            first: o1.camera,
                            second: o2.camera,
                            ..Default::default()
                        });
                    }
                    let p = &mut pairs[index[k]];
                    p.x1.push(x1);
                    p.x2.push(x2);
                    p.weights.push(o1.confidence.min(o2.confidence));
                }
            }
        }
        Self { pairs }
    }

    /// The camera pairs.
    ///
    /// Example: [the module's](crate::solve::problem#example).
    pub fn pairs(&self) -> &[SampsonPair] {
        &self.pairs
    }
}

impl CameraResidualFamily for SampsonFamily {
    fn name(&self) -> &str {
        "sampson"
    }

    fn evaluate(&self, rig: &Rig, jacobians: bool) -> Vec<CameraBlock> {
        self.pairs
            .par_iter()
            .flat_map_iter(|pair| {
                let (c1, c2) = (&rig.cameras[pair.first], &rig.cameras[pair.second]);
                let (p1, p2) = (c1.projection_matrix(), c2.projection_matrix());
                let f = from_projections(&p1, &p2);
                let df: Vec<Matrix3<f64>> = if jacobians {
                    let z = Matrix3x4::zeros();
                    let (j1, j2) = (
                        c1.projection_matrix_jacobian(),
                        c2.projection_matrix_jacobian(),
                    );
                    j1.iter()
                        .map(|d| d_from_projections(&p1, &p2, d, &z))
                        .chain(j2.iter().map(|d| d_from_projections(&p1, &p2, &z, d)))
                        .collect()
                } else {
                    Vec::new()
                };
                let mut out = Vec::with_capacity(pair.x1.len());
                for ((x1, x2), w) in pair.x1.iter().zip(&pair.x2).zip(&pair.weights) {
                    let Some((r, g)) = sampson_with_gradient(&f, x1, x2) else {
                        continue;
                    };
                    let jac = if jacobians {
                        let row = |k: usize| g.component_mul(&df[k]).sum();
                        vec![
                            DMatrix::from_fn(1, PROJECTION_PARAMS, |_, k| row(k)),
                            DMatrix::from_fn(1, PROJECTION_PARAMS, |_, k| {
                                row(PROJECTION_PARAMS + k)
                            }),
                        ]
                    } else {
                        Vec::new()
                    };
                    out.push(CameraBlock {
                        cameras: vec![pair.first, pair.second],
                        residuals: DVector::from_element(1, r),
                        jacobians: jac,
                        weight: *w,
                    });
                }
                out
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Camera, Intrinsics, Pose};
    use crate::geometry::fundamental::sampson_squared;
    use crate::numdiff::assert_jacobian;
    use nalgebra::Vector3;

    fn rig() -> Rig {
        Rig::new(
            (0..2)
                .map(|i| {
                    let a = 0.3 + i as f64 * 1.4;
                    let eye = Vector3::new(5.0 * a.cos(), 5.0 * a.sin(), 1.4 + 0.2 * i as f64);
                    let pose = Pose::look_at(&eye, &Vector3::new(0.0, 0.0, 1.0), &Vector3::z())
                        .expect("generic");
                    let k = Intrinsics {
                        fx: 1150.0 + 10.0 * i as f64,
                        fy: 1140.0,
                        cx: 500.0,
                        cy: 495.0,
                        skew: 0.5,
                    };
                    Camera::new(format!("c{i}"), k, pose, [1000.0, 1000.0])
                })
                .collect(),
        )
    }

    fn family(rig: &Rig, noise: f64) -> SampsonFamily {
        let pts = [
            Vector3::new(0.1, 0.2, 1.0),
            Vector3::new(-0.3, 0.1, 1.6),
            Vector3::new(0.25, -0.2, 0.4),
        ];
        let mut p = SampsonPair {
            first: 0,
            second: 1,
            ..Default::default()
        };
        for (k, x) in pts.iter().enumerate() {
            p.x1.push(rig.cameras[0].project(x) + Vector2::new(noise, -noise) * k as f64);
            p.x2.push(rig.cameras[1].project(x) + Vector2::new(-noise, 0.5 * noise));
            p.weights.push(1.0);
        }
        SampsonFamily::new(vec![p])
    }

    #[test]
    fn zero_at_ground_truth_and_agrees_with_geometry_core() {
        let r = rig();
        let exact = family(&r, 0.0);
        for b in exact.evaluate(&r, false) {
            assert!(b.residuals[0].abs() < 1e-9, "{}", b.residuals[0]);
        }
        let noisy = family(&r, 1.5);
        let f = from_projections(
            &r.cameras[0].projection_matrix(),
            &r.cameras[1].projection_matrix(),
        );
        let p = &noisy.pairs()[0];
        for (k, b) in noisy.evaluate(&r, false).iter().enumerate() {
            let want = sampson_squared(&f, &p.x1[k], &p.x2[k]);
            assert!((b.residuals[0].powi(2) - want).abs() < 1e-9 * want.max(1e-6));
            assert!(want > 1e-4);
        }
    }

    #[test]
    fn jacobians_match_central_differences() {
        let r = rig();
        let fam = family(&r, 2.0);
        let blocks = fam.evaluate(&r, true);
        for (k, b) in blocks.iter().enumerate() {
            for cam in 0..2 {
                let f = |d: &DVector<f64>| {
                    let mut rr = r.clone();
                    let c = &mut rr.cameras[cam];
                    c.pose = c.pose.plus(
                        &Vector3::new(d[0], d[1], d[2]),
                        &Vector3::new(d[3], d[4], d[5]),
                    );
                    let mut kk = c.intrinsics.to_array();
                    for i in 0..5 {
                        kk[i] += d[6 + i];
                    }
                    c.intrinsics = Intrinsics::from_array(&kk);
                    fam.evaluate(&rr, false)[k].residuals.clone()
                };
                assert_jacobian(
                    f,
                    &DVector::zeros(PROJECTION_PARAMS),
                    &b.jacobians[cam],
                    1e-6,
                );
            }
        }
    }
}
