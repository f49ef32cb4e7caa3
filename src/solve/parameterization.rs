//! The reduced (camera-side) parameters of the bundle adjustment: which camera quantities are
//! free, how each free parameter maps onto the full camera Jacobian, how an update is applied,
//! and the gauge.
//!
//! Full per-camera parameter order of every Jacobian entering the solver (the first 11 are
//! [`crate::camera::Camera::projection_matrix_jacobian`]'s order):
//! `[δr (3), t (3), fx, fy, cx, cy, skew, k1, k2, p1, p2, k3, τ]`, rotations by left
//! perturbation `R' = exp(δr) R` ([`crate::camera::so3::plus`]), `τ` the camera's time offset
//! ([`super::time_offset`]; its column is 0 without one).
//!
//! Gauge (the 7-dimensional similarity null space of the problem): camera 0's pose is held
//! (no pose parameters), and the scale either by the baseline camera, whose centre `C` moves
//! on the sphere `|C - C_0| = d` (two tangent parameters; its rotation is then perturbed about
//! its own centre), or by a held bone length (see [`crate::solve::Gauge`]); or every pose is
//! held ([`crate::solve::Gauge::Rig`]).
//!
//! # Example
//!
//! ```
//! use gcpose::nalgebra::Vector3;
//! use gcpose::rigs::{Lens, ring};
//! use gcpose::solve::parameterization::{FULL_CAMERA_PARAMS, PROJECTION_PARAMS};
//!
//! let rig = ring(2, 5.0, 1.5, &Vector3::new(0.0, 0.0, 1.0), &Lens::default())?;
//! // Camera-only families see the projection matrix's parameters, without distortion.
//! assert_eq!(rig.cameras[0].projection_matrix_jacobian().len(), PROJECTION_PARAMS);
//! assert_eq!(FULL_CAMERA_PARAMS, PROJECTION_PARAMS + 5 + 1); // k1 k2 p1 p2 k3, τ
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::options::{Freedom, Gauge, IntrinsicsOptions};
use crate::camera::{Camera, Rig, so3};
use arrayvec::ArrayVec;
use nalgebra::Vector3;

/// Length of the full per-camera parameter vector of reprojection Jacobians.
///
/// Example: [the module's](crate::solve::problem#example).
pub const FULL_CAMERA_PARAMS: usize = 17;
/// Length of the per-camera parameter vector of camera-only families
/// (`[δr (3), t (3), fx, fy, cx, cy, skew]`, no distortion).
///
/// Example: [the module's](crate::solve::problem#example).
pub const PROJECTION_PARAMS: usize = 11;

/// One free camera parameter.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum CameraParam {
    /// Left-perturbation rotation axis, `t` held.
    Rotation(usize),
    /// Left-perturbation rotation axis, camera centre held (the baseline camera).
    RotationAboutCentre(usize),
    /// Translation axis.
    Translation(usize),
    /// Tangent direction of the baseline camera's centre on its sphere.
    BaselineSphere(usize),
    /// `fx` and `fy` together.
    Focal,
    Fx,
    Fy,
    Cx,
    Cy,
    K1,
    K2,
    /// The camera's time offset, frames ([`super::time_offset`]; in the state, not the camera).
    TimeOffset,
}

/// The sphere on which the baseline camera's centre moves.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Baseline {
    pub camera: usize,
    pub anchor: Vector3<f64>,
    pub distance: f64,
}

/// Map from the free parameters of one camera to the full Jacobian columns, at the current
/// camera state: free column `q` is `Σ coeff · full column k` over `recipe[q]`.
#[derive(Clone, Debug)]
pub(crate) struct ColumnMap {
    /// Global index (in the reduced system) of each free parameter.
    pub cols: Vec<usize>,
    /// `(full column k, coefficient)` terms of each free parameter.
    pub recipe: Vec<ArrayVec<(u8, f64), 4>>,
}

impl ColumnMap {
    /// Free-parameter Jacobian (`rows × cols.len()`, column-major into `out`) from a full
    /// Jacobian given column-major with `full_cols` columns (17 or 11; columns beyond are 0).
    #[inline]
    pub fn apply(&self, full: &[f64], rows: usize, full_cols: usize, out: &mut [f64]) {
        debug_assert_eq!(out.len(), rows * self.cols.len());
        for (q, terms) in self.recipe.iter().enumerate() {
            let dst = &mut out[q * rows..(q + 1) * rows];
            dst.fill(0.0);
            for &(k, c) in terms {
                let k = k as usize;
                if k < full_cols {
                    for (d, s) in dst.iter_mut().zip(&full[k * rows..(k + 1) * rows]) {
                        *d += c * s;
                    }
                }
            }
        }
    }
}

/// The reduced parameter layout.
#[derive(Clone, Debug)]
pub(crate) struct Layout {
    /// Free parameters of each camera with their global indices.
    pub cameras: Vec<Vec<(CameraParam, usize)>>,
    /// Global index of each bone length (`None` when held by the gauge).
    pub bones: Vec<Option<usize>>,
    /// Size of the reduced system.
    pub num_reduced: usize,
    pub baseline: Option<Baseline>,
}

fn tangent_basis(u: &Vector3<f64>) -> [Vector3<f64>; 2] {
    let a = if u.x.abs() < 0.6 {
        Vector3::x()
    } else if u.y.abs() < 0.6 {
        Vector3::y()
    } else {
        Vector3::z()
    };
    let b1 = u.cross(&a).normalize();
    [b1, u.cross(&b1)]
}

impl Layout {
    /// The layout for `rig` under the intrinsics options and the gauge, with `num_bones`
    /// bone lengths. `cameras_observed[c]` false leaves camera `c` entirely fixed.
    pub fn new(rig: &Rig, intr: &IntrinsicsOptions, gauge: &Gauge, num_bones: usize) -> Self {
        let mut next = 0usize;
        let mut alloc = |n: usize| {
            let s = next;
            next += n;
            s
        };
        let baseline = match *gauge {
            Gauge::CameraBaseline { second } => {
                let anchor = rig.cameras[0].center();
                Some(Baseline {
                    camera: second,
                    anchor,
                    distance: (rig.cameras[second].center() - anchor).norm(),
                })
            }
            Gauge::BoneLength { .. } | Gauge::Rig => None,
        };
        let poses_free = *gauge != Gauge::Rig;
        let mut shared: Vec<(CameraParam, usize)> = Vec::new();
        let mut cameras = Vec::with_capacity(rig.len());
        for c in 0..rig.len() {
            let mut p = Vec::new();
            if c != 0 && poses_free {
                if baseline.is_some_and(|b| b.camera == c) {
                    for i in 0..3 {
                        p.push((CameraParam::RotationAboutCentre(i), alloc(1)));
                    }
                    for i in 0..2 {
                        p.push((CameraParam::BaselineSphere(i), alloc(1)));
                    }
                } else {
                    for i in 0..3 {
                        p.push((CameraParam::Rotation(i), alloc(1)));
                    }
                    for i in 0..3 {
                        p.push((CameraParam::Translation(i), alloc(1)));
                    }
                }
            }
            let focal: &[CameraParam] = if intr.single_focal {
                &[CameraParam::Focal]
            } else {
                &[CameraParam::Fx, CameraParam::Fy]
            };
            let groups: [(Freedom, &[CameraParam]); 4] = [
                (intr.focal, focal),
                (intr.principal_point, &[CameraParam::Cx, CameraParam::Cy]),
                (intr.k1, &[CameraParam::K1]),
                (intr.k2, &[CameraParam::K2]),
            ];
            for (freedom, kinds) in groups {
                for &k in kinds {
                    match freedom {
                        Freedom::Fixed => {}
                        Freedom::PerCamera => p.push((k, alloc(1))),
                        Freedom::Shared => {
                            let g = match shared.iter().find(|(s, _)| *s == k) {
                                Some(&(_, g)) => g,
                                None => {
                                    let g = alloc(1);
                                    shared.push((k, g));
                                    g
                                }
                            };
                            p.push((k, g));
                        }
                    }
                }
            }
            cameras.push(p);
        }
        let held_bone = match *gauge {
            Gauge::BoneLength { bone, .. } => Some(bone),
            Gauge::CameraBaseline { .. } | Gauge::Rig => None,
        };
        let bones = (0..num_bones)
            .map(|b| (Some(b) != held_bone).then(|| alloc(1)))
            .collect();
        Self {
            cameras,
            bones,
            num_reduced: next,
            baseline,
        }
    }

    /// Appends a time offset to every camera but camera 0 (the reference), after every other
    /// parameter; returns the global index of each camera's (`None` for camera 0).
    pub fn add_time_offsets(&mut self) -> Vec<Option<usize>> {
        let mut out = Vec::with_capacity(self.cameras.len());
        for (c, params) in self.cameras.iter_mut().enumerate() {
            if c == 0 {
                out.push(None);
                continue;
            }
            params.push((CameraParam::TimeOffset, self.num_reduced));
            out.push(Some(self.num_reduced));
            self.num_reduced += 1;
        }
        out
    }

    /// The column maps of every camera at the current state.
    pub fn column_maps(&self, rig: &Rig) -> Vec<ColumnMap> {
        rig.cameras
            .iter()
            .zip(&self.cameras)
            .enumerate()
            .map(|(c, (cam, params))| self.column_map(c, cam, params))
            .collect()
    }

    fn column_map(&self, c: usize, cam: &Camera, params: &[(CameraParam, usize)]) -> ColumnMap {
        let minus_hat_t = -so3::hat(&cam.pose.t);
        let sphere = self.sphere_basis(c, cam);
        let recipe = params
            .iter()
            .map(|&(p, _)| {
                let mut r = ArrayVec::new();
                match p {
                    CameraParam::Rotation(i) => r.push((i as u8, 1.0)),
                    CameraParam::RotationAboutCentre(i) => {
                        // t = -R C with C held: t' = exp(δ) t, dt/dδ = -[t]x.
                        r.push((i as u8, 1.0));
                        for k in 0..3 {
                            r.push((3 + k as u8, minus_hat_t[(k, i)]));
                        }
                    }
                    CameraParam::Translation(i) => r.push((3 + i as u8, 1.0)),
                    CameraParam::BaselineSphere(j) => {
                        // C' = C_0 + d normalize(u + B δu), t = -R C: dt/dδu_j = -d R b_j.
                        let (basis, d) = sphere.expect("baseline camera has a sphere");
                        let v = -(cam.pose.r * basis[j]) * d;
                        for k in 0..3 {
                            r.push((3 + k as u8, v[k]));
                        }
                    }
                    CameraParam::Focal => {
                        r.push((6, 1.0));
                        r.push((7, 1.0));
                    }
                    CameraParam::Fx => r.push((6, 1.0)),
                    CameraParam::Fy => r.push((7, 1.0)),
                    CameraParam::Cx => r.push((8, 1.0)),
                    CameraParam::Cy => r.push((9, 1.0)),
                    CameraParam::K1 => r.push((11, 1.0)),
                    CameraParam::K2 => r.push((12, 1.0)),
                    CameraParam::TimeOffset => {
                        r.push((super::time_offset::TIME_COLUMN as u8, 1.0));
                    }
                }
                r
            })
            .collect();
        ColumnMap {
            cols: params.iter().map(|&(_, g)| g).collect(),
            recipe,
        }
    }

    fn sphere_basis(&self, c: usize, cam: &Camera) -> Option<([Vector3<f64>; 2], f64)> {
        let b = self.baseline.filter(|b| b.camera == c)?;
        let u = (cam.center() - b.anchor) / b.distance;
        Some((tangent_basis(&u), b.distance))
    }

    /// Applies the update `delta` (indexed by global index) to camera `c`.
    pub fn update_camera(&self, c: usize, cam: &mut Camera, delta: &[f64]) {
        let params = &self.cameras[c];
        let (mut dr, mut dt, mut du) = (Vector3::zeros(), Vector3::zeros(), [0.0; 2]);
        let mut about_centre = false;
        let mut k = cam.intrinsics.to_array();
        let mut d = cam.distortion;
        for &(p, g) in params {
            let v = delta[g];
            match p {
                CameraParam::Rotation(i) => dr[i] = v,
                CameraParam::RotationAboutCentre(i) => {
                    dr[i] = v;
                    about_centre = true;
                }
                CameraParam::Translation(i) => dt[i] = v,
                CameraParam::BaselineSphere(j) => du[j] = v,
                CameraParam::Focal => {
                    k[0] += v;
                    k[1] += v;
                }
                CameraParam::Fx => k[0] += v,
                CameraParam::Fy => k[1] += v,
                CameraParam::Cx => k[2] += v,
                CameraParam::Cy => k[3] += v,
                CameraParam::K1 => d.k1 += v,
                CameraParam::K2 => d.k2 += v,
                // Held in the state ([`super::problem::Problem::plus`]).
                CameraParam::TimeOffset => {}
            }
        }
        if about_centre {
            let (basis, dist) = self.sphere_basis(c, cam).expect("baseline camera");
            let anchor = self.baseline.expect("baseline").anchor;
            let u = (cam.center() - anchor) / dist;
            let centre = anchor + (u + basis[0] * du[0] + basis[1] * du[1]).normalize() * dist;
            let r = so3::plus(&cam.pose.r, &dr);
            cam.pose.r = r;
            cam.pose.t = -(r * centre);
        } else if !params.is_empty() {
            cam.pose = cam.pose.plus(&dr, &dt);
        }
        cam.intrinsics = crate::camera::Intrinsics::from_array(&k);
        cam.distortion = d;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Distortion, Intrinsics, Pose};
    use crate::numdiff::assert_jacobian;
    use nalgebra::{DMatrix, DVector};

    fn rig() -> Rig {
        let cams = (0..3)
            .map(|i| {
                let a = i as f64 * 2.0;
                let eye = Vector3::new(5.0 * a.cos(), 5.0 * a.sin(), 1.5);
                let pose = Pose::look_at(&eye, &Vector3::new(0.0, 0.0, 1.0), &Vector3::z())
                    .expect("generic");
                let mut c = Camera::new(
                    format!("c{i}"),
                    Intrinsics::new(1150.0 + i as f64, 500.0, 490.0),
                    pose,
                    [1000.0, 1000.0],
                );
                c.distortion = Distortion {
                    k1: -0.1,
                    k2: 0.05,
                    ..Distortion::none()
                };
                c
            })
            .collect();
        Rig::new(cams)
    }

    #[test]
    fn layout_counts_and_shares_parameters() {
        let r = rig();
        let mut intr = IntrinsicsOptions::default();
        let l = Layout::new(&r, &intr, &Gauge::default(), 0);
        // cam0: focal; cam1: 3 + 2 + focal; cam2: 6 + focal.
        assert_eq!(l.num_reduced, 1 + 6 + 7);
        intr.focal = Freedom::Shared;
        intr.k1 = Freedom::PerCamera;
        let l = Layout::new(
            &r,
            &intr,
            &Gauge::BoneLength {
                bone: 1,
                length_m: 0.3,
            },
            3,
        );
        // 2 x 6 poses + 1 shared focal + 3 k1 + 2 free bones.
        assert_eq!(l.num_reduced, 12 + 1 + 3 + 2);
        let focal: Vec<usize> = l
            .cameras
            .iter()
            .map(|p| {
                p.iter()
                    .find(|(k, _)| *k == CameraParam::Focal)
                    .expect("focal")
                    .1
            })
            .collect();
        assert!(focal.iter().all(|&g| g == focal[0]));
        assert_eq!(l.bones[1], None);
        // A held rig: no pose parameters, the shared focal and the k1s stay, every bone free.
        let l = Layout::new(&r, &intr, &Gauge::Rig, 3);
        assert_eq!(l.num_reduced, 1 + 3 + 3);
        assert!(l.baseline.is_none());
        assert!(
            l.cameras
                .iter()
                .flatten()
                .all(|(k, _)| matches!(k, CameraParam::Focal | CameraParam::K1))
        );
    }

    /// Every free column (recipe over the full Jacobian) against central differences of the
    /// projection under `update_camera`.
    #[test]
    fn column_maps_match_update_by_central_differences() {
        let r = rig();
        let intr = IntrinsicsOptions {
            single_focal: false,
            principal_point: Freedom::PerCamera,
            k1: Freedom::PerCamera,
            k2: Freedom::Shared,
            ..Default::default()
        };
        let l = Layout::new(&r, &intr, &Gauge::default(), 0);
        let maps = l.column_maps(&r);
        let x = Vector3::new(0.2, -0.3, 1.1);
        for (c, cam) in r.cameras.iter().enumerate() {
            let j = cam.project_with_jacobians(&x);
            let mut full = Vec::with_capacity(32);
            for m in [
                j.d_rotation.as_slice(),
                j.d_translation.as_slice(),
                j.d_intrinsics.as_slice(),
                j.d_distortion.as_slice(),
            ] {
                full.extend_from_slice(m);
            }
            let n = maps[c].cols.len();
            let mut out = vec![0.0; 2 * n];
            maps[c].apply(&full, 2, FULL_CAMERA_PARAMS, &mut out);
            let f = |d: &DVector<f64>| {
                let mut delta = vec![0.0; l.num_reduced];
                for (q, &g) in maps[c].cols.iter().enumerate() {
                    delta[g] = d[q];
                }
                let mut cc = cam.clone();
                l.update_camera(c, &mut cc, &delta);
                DVector::from_column_slice(cc.project(&x).as_slice())
            };
            assert_jacobian(
                f,
                &DVector::zeros(n),
                &DMatrix::from_column_slice(2, n, &out),
                1e-6,
            );
        }
    }

    #[test]
    fn baseline_update_keeps_the_distance_and_camera_zero_is_held() {
        let r = rig();
        let l = Layout::new(&r, &IntrinsicsOptions::default(), &Gauge::default(), 0);
        let delta: Vec<f64> = (0..l.num_reduced)
            .map(|i| 0.05 * (i as f64 + 1.0).sin())
            .collect();
        let mut r2 = r.clone();
        for c in 0..r.len() {
            l.update_camera(c, &mut r2.cameras[c], &delta);
        }
        assert_eq!(r2.cameras[0].pose, r.cameras[0].pose);
        let d0 = (r.cameras[1].center() - r.cameras[0].center()).norm();
        let d1 = (r2.cameras[1].center() - r2.cameras[0].center()).norm();
        assert!((d0 - d1).abs() < 1e-12 * d0);
        assert!((r2.cameras[1].center() - r.cameras[1].center()).norm() > 1e-3);
    }
}
