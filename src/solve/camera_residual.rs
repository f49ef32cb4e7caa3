//! The plug-in point for camera-only residual families: residual blocks that depend on the
//! parameters of a set of `k` cameras and on nothing else (no 3D point). They add straight to
//! the reduced camera system of the Schur complement, next to the reduced reprojection terms.
//!
//! Implemented here: the Sampson error ([`crate::solve::sampson::SampsonFamily`]). The
//! Gröbner-basis families GB-2, GB-3, GB-4 (paper eqs. 16-24) plug in the same way: implement
//! [`CameraResidualFamily`] with one [`CameraBlock`] per (camera subset, joint, frame),
//! residuals `R_k(j)` and Jacobians `d R / d [δr (3), t (3), fx, fy, cx, cy, skew]` of each
//! camera of the subset, then pass it to [`crate::solve::Problem::add_camera_family`].
//!
//! # Example
//!
//! A family of one block that holds camera 1's focal length near 1000 px (a prior), plugged
//! into a problem; the solve pulls the focal length to it. A fuller use, the built-in
//! families, is in [the problem's example](crate::solve::problem#example).
//!
//! ```
//! use gcpose::camera::Rig;
//! use gcpose::nalgebra::{DMatrix, DVector};
//! use gcpose::solve::camera_residual::{CameraBlock, CameraResidualFamily};
//! use gcpose::solve::synthetic::{Scene, SceneSpec, problem};
//! use gcpose::solve::{FamilyOptions, ProblemOptions, SolverOptions, solve};
//!
//! struct FocalPrior;
//! impl CameraResidualFamily for FocalPrior {
//!     fn name(&self) -> &str {
//!         "focal_prior"
//!     }
//!     fn evaluate(&self, rig: &Rig, jacobians: bool) -> Vec<CameraBlock> {
//!         let f = rig.cameras[1].intrinsics.fx;
//!         let mut d = DMatrix::zeros(1, 11); // [δr, t, fx, fy, cx, cy, skew]
//!         d[(0, 6)] = 1.0;
//!         vec![CameraBlock {
//!             cameras: vec![1],
//!             residuals: DVector::from_element(1, f - 1000.0),
//!             jacobians: if jacobians { vec![d] } else { vec![] },
//!             weight: 1e6,
//!         }]
//!     }
//! }
//! let scene = Scene::generate(&SceneSpec { frames: 2, joints: 12, ..SceneSpec::standard() }, 9);
//! let (mut p, mut state) = problem(&scene, &scene.rig, &scene.points, &ProblemOptions::default())?;
//! p.add_camera_family(Box::new(FocalPrior), FamilyOptions::default())?;
//! solve(&p, &mut state, &SolverOptions::default());
//! assert!((state.rig.cameras[1].intrinsics.fx - 1000.0).abs() < 5.0);
//! # Ok::<(), gcpose::Error>(())
//! ```

use crate::camera::Rig;
use nalgebra::{DMatrix, DVector};

/// One evaluated residual block of a camera-only family.
///
/// Example: [the module's](crate::solve::problem#example).
#[derive(Clone, Debug)]
pub struct CameraBlock {
    /// The cameras the block depends on (indices into the rig), in the order of `jacobians`.
    pub cameras: Vec<usize>,
    /// The residual vector `r` (its units set the scale of the family's robust loss).
    pub residuals: DVector<f64>,
    /// `d r / d θ_c` for each camera of `cameras`: `residuals.len()` rows, 11 columns in the
    /// order of [`crate::camera::Camera::projection_matrix_jacobian`],
    /// `[δr (3), t (3), fx, fy, cx, cy, skew]`, rotation by left perturbation. Empty when the
    /// family was asked for residuals only.
    pub jacobians: Vec<DMatrix<f64>>,
    /// Weight of this block (multiplies the family weight), e.g. from detection confidences.
    pub weight: f64,
}

/// A family of residual blocks that depend only on camera parameters. The solver calls
/// [`CameraResidualFamily::evaluate`] once per linearization or cost evaluation (not once per
/// block), applies the family's weight and robust loss per block on `s = ||r||²`
/// (see [`crate::solve::robust_scaling`]) and adds `J̃ᵀ J̃`, `J̃ᵀ r̃` to the reduced system.
///
/// Contract: the residuals are a smooth function of the cameras' parameters; the Jacobians
/// are exact (test them against [`crate::numdiff`] with the same parameter updates:
/// `pose.plus(δr, δt)` and additive intrinsics); blocks are returned in the same order and
/// number for every call on the same family (the cost must be comparable between calls). A
/// block that cannot be evaluated (degenerate cameras) is left out of the output.
///
/// Example: [the module's](crate::solve::problem#example).
pub trait CameraResidualFamily: Send + Sync {
    /// Name used in reports.
    fn name(&self) -> &str;

    /// Every residual block at the cameras of `rig`, with Jacobians when `jacobians`.
    fn evaluate(&self, rig: &Rig, jacobians: bool) -> Vec<CameraBlock>;
}

/// A toy family over camera triples, for tests of the plug-in path with `k = 3` cameras given
/// out of order: `r = [|C_a - C_b|² - |C_a - C_c|², f_b / f_c - 1]` (centres `C = -Rᵀ t`,
/// focal `fx`), with `dC/dδr = -Rᵀ [t]x` and `dC/dt = -Rᵀ` under the left perturbation.
#[cfg(test)]
pub(crate) struct ToyTriples {
    pub triples: Vec<[usize; 3]>,
}

#[cfg(test)]
impl CameraResidualFamily for ToyTriples {
    fn name(&self) -> &str {
        "toy_triples"
    }

    fn evaluate(&self, rig: &Rig, jacobians: bool) -> Vec<CameraBlock> {
        use crate::camera::so3::hat;
        use nalgebra::Vector3;
        let centre = |c: usize| rig.cameras[c].center();
        // d C / d [δr, t] (3 x 6).
        let dc = |c: usize| {
            let p = &rig.cameras[c].pose;
            let rt = p.r.transpose();
            let mut m = DMatrix::zeros(3, 6);
            m.view_mut((0, 0), (3, 3)).copy_from(&(-(rt * hat(&p.t))));
            m.view_mut((0, 3), (3, 3)).copy_from(&(-rt));
            m
        };
        self.triples
            .iter()
            .map(|&[a, b, c]| {
                let (ca, cb, cc) = (centre(a), centre(b), centre(c));
                let (fb, fc) = (rig.cameras[b].intrinsics.fx, rig.cameras[c].intrinsics.fx);
                let residuals = DVector::from_vec(vec![
                    (ca - cb).norm_squared() - (ca - cc).norm_squared(),
                    fb / fc - 1.0,
                ]);
                let mut jac = Vec::new();
                if jacobians {
                    let row = |v: Vector3<f64>, k: usize| {
                        let mut m = DMatrix::zeros(2, 11);
                        let d = v.transpose() * dc(k);
                        m.view_mut((0, 0), (1, 6)).copy_from(&d);
                        m
                    };
                    let ja = row((cc - cb) * 2.0, a);
                    let mut jb = row((ca - cb) * -2.0, b);
                    let mut jcm = row((ca - cc) * 2.0, c);
                    // fx is column 6; fx does not enter r0.
                    jb[(1, 6)] = 1.0 / fc;
                    jcm[(1, 6)] = -fb / (fc * fc);
                    jac = vec![ja, jb, jcm];
                }
                CameraBlock {
                    cameras: vec![a, b, c],
                    residuals,
                    jacobians: jac,
                    weight: 0.8,
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Camera, Intrinsics, Pose};
    use crate::numdiff::assert_jacobian;
    use nalgebra::Vector3;

    #[test]
    fn toy_triple_jacobians_follow_the_contract() {
        let rig = Rig::new(
            (0..3)
                .map(|i| {
                    let a = i as f64 * 2.1;
                    let pose = Pose::look_at(
                        &Vector3::new(4.0 * a.cos(), 4.0 * a.sin(), 1.0 + 0.3 * i as f64),
                        &Vector3::zeros(),
                        &Vector3::z(),
                    )
                    .expect("generic");
                    Camera::new(
                        "c",
                        Intrinsics::new(1000.0 + 50.0 * i as f64, 500.0, 500.0),
                        pose,
                        [1000.0; 2],
                    )
                })
                .collect(),
        );
        let fam = ToyTriples {
            triples: vec![[2, 0, 1]],
        };
        let b = &fam.evaluate(&rig, true)[0];
        for (k, &cam) in b.cameras.iter().enumerate() {
            let f = |d: &DVector<f64>| {
                let mut r = rig.clone();
                let c = &mut r.cameras[cam];
                c.pose = c.pose.plus(
                    &Vector3::new(d[0], d[1], d[2]),
                    &Vector3::new(d[3], d[4], d[5]),
                );
                let mut kk = c.intrinsics.to_array();
                for i in 0..5 {
                    kk[i] += d[6 + i];
                }
                c.intrinsics = Intrinsics::from_array(&kk);
                fam.evaluate(&r, false)[0].residuals.clone()
            };
            assert_jacobian(f, &DVector::zeros(11), &b.jacobians[k], 1e-6);
        }
    }
}
