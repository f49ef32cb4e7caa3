//! The Gröbner-basis corrector as residual families of the bundle adjustment: GB-2, GB-3 and
//! GB-4 (paper eqs. 16, 20, 24) over camera pairs, triples and quadruples, each a camera-only
//! family ([`CameraResidualFamily`]) that adds to the reduced camera system next to the
//! reprojection error.
//!
//! Each block is one (camera subset, joint): the residual vector `R_k(j)` of [`crate::gc`] on
//! normalized image points `m̃ = N m` and cameras `P̃ = N P` ([`crate::gc::view`]), and its
//! Jacobian with respect to every camera parameter of the subset. The points are the
//! detections undistorted once with the distortion of the rig the family is built from (the
//! GC residuals see the pinhole part of the cameras). The residuals are multiplied by half the
//! larger image side of the first camera, so that they are in about pixels and the family
//! weight and robust-loss scale mean what they mean for the reprojection error. GB-2's
//! determinant term vanishes identically for cameras (`det F = 0` for every `F` of two
//! camera matrices, paper section 3.4) and is left out.
//!
//! # Example
//!
//! GB-4 on exact projections vanishes at the true rig (residuals in about pixels):
//!
//! ```
//! use gcpose::solve::gc_family::GcFamily;
//! use gcpose::solve::synthetic::{Scene, SceneSpec, problem};
//! use gcpose::solve::{CameraResidualFamily, ProblemOptions};
//!
//! let scene = Scene::generate(&SceneSpec { frames: 1, joints: 12, sigma_px: 0.0, ..SceneSpec::standard() }, 13);
//! let (p, _) = problem(&scene, &scene.rig, &scene.points, &ProblemOptions::default())?;
//! let gb4 = GcFamily::from_problem(&p, &scene.rig, 4, 1).expect("4 cameras");
//! assert_eq!(gb4.num_blocks(), 12); // one quadruple, 12 joints
//! let worst = |rig: &gcpose::camera::Rig| gb4.evaluate(rig, false).iter().map(|b| b.residuals.norm()).fold(0.0, f64::max);
//! assert!(worst(&scene.rig) < 1e-6);
//! let mut wrong = scene.rig.clone();
//! wrong.cameras[3].intrinsics.fx *= 1.1;
//! assert!(worst(&wrong) > 1e-2);
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::camera_residual::{CameraBlock, CameraResidualFamily};
use super::problem::{Observation, Problem};
use crate::camera::Rig;
use crate::gc::bilinear::Gb2;
use crate::gc::corrector::camera_subsets;
use crate::gc::quadrilinear::Gb4;
use crate::gc::trilinear::Gb3;
use crate::gc::view::NormalizedCamera;
use nalgebra::{DMatrix, DVector, Matrix3x4, SMatrix, SVector, Vector3};
use rayon::prelude::*;

/// Subsets are all of them up to this many cameras, a seeded sample above.
///
/// Example: [the module's](crate::solve::problem#example).
pub const EXHAUSTIVE_UP_TO: usize = 6;
/// Subsets drawn above [`EXHAUSTIVE_UP_TO`] cameras, per family.
///
/// Example: [the module's](crate::solve::problem#example).
pub const SAMPLED_SUBSETS: usize = 48;

/// One subset of `k` cameras and the joints they all see.
#[derive(Clone, Debug)]
struct Subset {
    cameras: Vec<usize>,
    /// Per joint, the pixel-normalized-by-N homogeneous point in each camera of the subset.
    joints: Vec<Vec<Vector3<f64>>>,
}

/// GB-`k` over every (camera subset, joint) of a problem.
///
/// Example: [the module's](crate::solve::problem#example).
#[derive(Clone, Debug)]
pub struct GcFamily {
    order: usize,
    name: String,
    subsets: Vec<Subset>,
    scale: f64,
}

impl GcFamily {
    /// The GB-`order` family (`order` in 2, 3, 4) over the joints of `problem`, points
    /// undistorted with `rig`'s distortion. `None` for another order or too few cameras.
    ///
    /// Example: [the module's](crate::solve::problem#example).
    pub fn from_problem(problem: &Problem, rig: &Rig, order: usize, seed: u64) -> Option<Self> {
        let joints: Vec<&[Observation]> = (0..problem.num_points())
            .map(|i| problem.observations(i))
            .collect();
        Self::from_observations(&joints, rig, order, seed)
    }

    /// The same from the observations of each joint directly (a camera-only problem needs no
    /// 3D points).
    ///
    /// Example: [the module's](crate::solve::problem#example).
    pub fn from_observations(
        joints: &[&[Observation]],
        rig: &Rig,
        order: usize,
        seed: u64,
    ) -> Option<Self> {
        let n = rig.len();
        if !(2..=4).contains(&order) || n < order {
            return None;
        }
        let subsets: Vec<Vec<usize>> = match order {
            2 => camera_subsets::<2>(n, EXHAUSTIVE_UP_TO, SAMPLED_SUBSETS, seed)
                .into_iter()
                .map(|s| s.to_vec())
                .collect(),
            3 => camera_subsets::<3>(n, EXHAUSTIVE_UP_TO, SAMPLED_SUBSETS, seed)
                .into_iter()
                .map(|s| s.to_vec())
                .collect(),
            _ => camera_subsets::<4>(n, EXHAUSTIVE_UP_TO, SAMPLED_SUBSETS, seed)
                .into_iter()
                .map(|s| s.to_vec())
                .collect(),
        };
        let norms: Vec<_> = rig
            .cameras
            .iter()
            .map(|c| {
                NormalizedCamera::from_camera(c)
                    .ok()
                    .map(|nc| nc.normalization)
            })
            .collect();
        let mut out: Vec<Subset> = subsets
            .into_iter()
            .map(|cameras| Subset {
                cameras,
                joints: Vec::new(),
            })
            .collect();
        for obs in joints {
            let mut seen: Vec<Option<Vector3<f64>>> = vec![None; n];
            for o in obs.iter() {
                let cam = &rig.cameras[o.camera];
                if let (Some(u), Some(nm)) = (cam.undistort_pixel(&o.pixel), norms[o.camera]) {
                    seen[o.camera] = Some(nm.point(&u));
                }
            }
            for s in &mut out {
                if let Some(ms) = s
                    .cameras
                    .iter()
                    .map(|&c| seen[c])
                    .collect::<Option<Vec<_>>>()
                {
                    s.joints.push(ms);
                }
            }
        }
        out.retain(|s| !s.joints.is_empty());
        let scale = 0.5 * rig.cameras[0].image_size[0].max(rig.cameras[0].image_size[1]);
        Some(Self {
            order,
            name: format!("gb{order}"),
            subsets: out,
            scale,
        })
    }

    /// The number of (subset, joint) blocks.
    ///
    /// Example: [the module's](crate::solve::problem#example).
    pub fn num_blocks(&self) -> usize {
        self.subsets.iter().map(|s| s.joints.len()).sum()
    }
}

fn to_dmatrix<const R: usize>(m: &SMatrix<f64, R, 11>, scale: f64) -> DMatrix<f64> {
    DMatrix::from_column_slice(R, 11, m.as_slice()) * scale
}

impl CameraResidualFamily for GcFamily {
    fn name(&self) -> &str {
        &self.name
    }

    fn evaluate(&self, rig: &Rig, jacobians: bool) -> Vec<CameraBlock> {
        let s = self.scale;
        self.subsets
            .par_iter()
            .flat_map_iter(|sub| {
                let cams: Vec<_> = sub.cameras.iter().map(|&c| &rig.cameras[c]).collect();
                let Some(nc) = cams
                    .iter()
                    .map(|c| NormalizedCamera::from_camera(c).ok())
                    .collect::<Option<Vec<_>>>()
                else {
                    return Vec::new();
                };
                let dp: Vec<[Matrix3x4<f64>; 11]> = cams
                    .iter()
                    .zip(&nc)
                    .map(|(c, n)| n.normalization.camera_derivatives(c))
                    .collect();
                let ps: Vec<Matrix3x4<f64>> = nc.iter().map(|n| n.p).collect();
                let mut blocks = Vec::with_capacity(sub.joints.len());
                match self.order {
                    2 => {
                        let Ok(gb) = Gb2::new(&ps[0], &ps[1]) else {
                            return Vec::new();
                        };
                        let mut jac = [SMatrix::<f64, 1, 11>::zeros(); 2];
                        for m in &sub.joints {
                            let r =
                                gb.residual_and_jacobian(&m[0], &m[1], [&dp[0], &dp[1]], &mut jac);
                            blocks.push(CameraBlock {
                                cameras: sub.cameras.clone(),
                                residuals: DVector::from_element(1, r * s),
                                jacobians: if jacobians {
                                    jac.iter().map(|j| to_dmatrix(j, s)).collect()
                                } else {
                                    Vec::new()
                                },
                                weight: 1.0,
                            });
                        }
                    }
                    3 => {
                        let Ok(gb) = Gb3::new([&ps[0], &ps[1], &ps[2]]) else {
                            return Vec::new();
                        };
                        let mut r = SVector::<f64, 9>::zeros();
                        let mut jac = [SMatrix::<f64, 9, 11>::zeros(); 3];
                        for m in &sub.joints {
                            gb.residuals_and_jacobian(
                                [&m[0], &m[1], &m[2]],
                                [&dp[0], &dp[1], &dp[2]],
                                &mut r,
                                &mut jac,
                            );
                            blocks.push(CameraBlock {
                                cameras: sub.cameras.clone(),
                                residuals: DVector::from_column_slice(r.as_slice()) * s,
                                jacobians: if jacobians {
                                    jac.iter().map(|j| to_dmatrix(j, s)).collect()
                                } else {
                                    Vec::new()
                                },
                                weight: 1.0,
                            });
                        }
                    }
                    _ => {
                        let Ok(gb) = Gb4::new([&ps[0], &ps[1], &ps[2], &ps[3]]) else {
                            return Vec::new();
                        };
                        let mut r = SVector::<f64, 81>::zeros();
                        let mut jac = [SMatrix::<f64, 81, 11>::zeros(); 4];
                        for m in &sub.joints {
                            gb.residuals_and_jacobian(
                                [&m[0], &m[1], &m[2], &m[3]],
                                [&dp[0], &dp[1], &dp[2], &dp[3]],
                                &mut r,
                                &mut jac,
                            );
                            blocks.push(CameraBlock {
                                cameras: sub.cameras.clone(),
                                residuals: DVector::from_column_slice(r.as_slice()) * s,
                                jacobians: if jacobians {
                                    jac.iter().map(|j| to_dmatrix(j, s)).collect()
                                } else {
                                    Vec::new()
                                },
                                weight: 1.0,
                            });
                        }
                    }
                }
                blocks
            })
            .collect()
    }
}
