//! Rig-against-rig errors: after a similarity alignment of the estimate onto the reference
//! (Umeyama on camera centres), and alignment-free through relative poses.
//!
//! # Example
//!
//! A rig against itself in another world frame (rotated, scaled by 2 and moved), with one
//! camera's focal length 10 % too long:
//!
//! ```
//! use gcpose::camera::Pose;
//! use gcpose::eval::align::Similarity;
//! use gcpose::eval::rig::{Alignment, CameraErrors, PairErrors, RigErrors, Stats, compare_rigs};
//! use gcpose::nalgebra::{Rotation3, Vector3};
//! use gcpose::rigs::{Lens, ring};
//!
//! let reference = ring(4, 5.0, 1.5, &Vector3::new(0.0, 0.0, 1.0), &Lens::default())?;
//! let s = Similarity { scale: 2.0, r: Rotation3::from_euler_angles(0.0, 0.0, 0.7).into_inner(), t: Vector3::new(3.0, 1.0, 0.0) };
//! let mut est = reference.clone();
//! for c in &mut est.cameras {
//!     c.pose = Pose::from_center(c.pose.r * s.r.transpose(), &s.apply(&c.center()));
//! }
//! est.cameras[2].intrinsics.fx *= 1.1;
//! est.cameras[2].intrinsics.fy *= 1.1;
//! let e: RigErrors = compare_rigs(&est, &reference)?;
//! let a: &Alignment = &e.alignment;
//! assert_eq!(a.method, "umeyama_centres");
//! assert!((a.scale - 0.5).abs() < 1e-9);
//! let c: &CameraErrors = &e.cameras[2];
//! assert!(c.rotation_deg < 1e-4 && c.centre_pct_of_diameter < 1e-6 && (c.focal_pct - 10.0).abs() < 1e-9);
//! let p: &PairErrors = &e.pairs[0];
//! assert!((p.i, p.j) == (0, 1) && p.relative_rotation_deg < 1e-4 && p.translation_direction_deg < 1e-4);
//! let focal: Stats = e.focal_pct.expect("four cameras");
//! assert!((focal.max - 10.0).abs() < 1e-9 && focal.median == 0.0);
//! assert!(compare_rigs(&est, &ring(3, 5.0, 1.5, &Vector3::new(0.0, 0.0, 1.0), &Lens::default())?).is_err());
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::align::{Similarity, umeyama};
use crate::camera::{Pose, Rig, so3};
use crate::{Error, Result};
use nalgebra::Vector3;
use serde::Serialize;

/// Errors of one camera, after alignment.
///
/// Example: [the module's](crate::eval::rig#example).
#[derive(Clone, Debug, Serialize)]
pub struct CameraErrors {
    /// Reference camera name.
    pub name: String,
    /// Rotation error after alignment, degrees.
    pub rotation_deg: f64,
    /// Camera-centre error after alignment, in reference units (metres).
    pub centre_m: f64,
    /// Camera-centre error as a percentage of the reference rig's diameter.
    pub centre_pct_of_diameter: f64,
    /// Focal error, % of the reference (mean of fx and fy errors).
    pub focal_pct: f64,
    /// Principal-point error, px.
    pub principal_point_px: f64,
}

/// Alignment-free errors of one camera pair.
///
/// Example: [the module's](crate::eval::rig#example).
#[derive(Clone, Debug, Serialize)]
pub struct PairErrors {
    /// First camera index.
    pub i: usize,
    /// Second camera index.
    pub j: usize,
    /// Angle between estimated and reference relative rotations `R_j R_i^T`, degrees.
    pub relative_rotation_deg: f64,
    /// Angle between estimated and reference relative translation directions, degrees.
    pub translation_direction_deg: f64,
}

/// The similarity that maps the estimate's world onto the reference's.
///
/// Example: [the module's](crate::eval::rig#example).
#[derive(Clone, Debug, Serialize)]
pub struct Alignment {
    /// `umeyama_centres` (3 or more non-collinear centres) or `first_camera` (fewer, or
    /// collinear: the first camera's pose, and the scale of the first baseline).
    pub method: &'static str,
    /// Scale.
    pub scale: f64,
    /// Rotation, as a Rodrigues vector.
    pub rotation: [f64; 3],
    /// Translation.
    pub translation: [f64; 3],
}

/// Summary statistics of a set of errors.
///
/// Example: [the module's](crate::eval::rig#example).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Stats {
    /// Median.
    pub median: f64,
    /// Mean.
    pub mean: f64,
    /// Maximum.
    pub max: f64,
}

impl Stats {
    fn of(v: impl Iterator<Item = f64>) -> Option<Self> {
        let mut v: Vec<f64> = v.collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let median = if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        };
        Some(Self {
            median,
            mean: v.iter().sum::<f64>() / n as f64,
            max: v[n - 1],
        })
    }
}

/// Every error of an estimated rig against a reference.
///
/// Example: [the module's](crate::eval::rig#example).
#[derive(Clone, Debug, Serialize)]
pub struct RigErrors {
    /// The alignment used for the per-camera errors.
    pub alignment: Alignment,
    /// Reference rig diameter (largest distance between two camera centres).
    pub diameter_m: f64,
    /// Per camera, after alignment.
    pub cameras: Vec<CameraErrors>,
    /// Per pair, alignment-free.
    pub pairs: Vec<PairErrors>,
    /// Rotation errors after alignment, degrees.
    pub rotation_deg: Option<Stats>,
    /// Centre errors after alignment, % of diameter.
    pub centre_pct: Option<Stats>,
    /// Relative rotation errors, degrees.
    pub relative_rotation_deg: Option<Stats>,
    /// Translation-direction errors, degrees.
    pub translation_direction_deg: Option<Stats>,
    /// Focal errors, %.
    pub focal_pct: Option<Stats>,
}

fn angle_deg(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.normalize()
        .dot(&b.normalize())
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees()
}

/// Maps a camera pose of the estimate's world into the reference's world through `s`:
/// `R' = R R_s^T`, `t' = scale t - R' t_s`.
fn align_pose(p: &Pose, s: &Similarity) -> Pose {
    let r = p.r * s.r.transpose();
    Pose {
        r,
        t: p.t * s.scale - r * s.t,
    }
}

fn alignment(est: &Rig, reference: &Rig) -> (Similarity, &'static str) {
    let ce: Vec<Vector3<f64>> = est.cameras.iter().map(|c| c.center()).collect();
    let cr: Vec<Vector3<f64>> = reference.cameras.iter().map(|c| c.center()).collect();
    if let Some(s) = umeyama(&ce, &cr, true) {
        return (s, "umeyama_centres");
    }
    // Two cameras (or collinear centres): the first camera's orientation fixes the rotation.
    let r = reference.cameras[0].pose.r.transpose() * est.cameras[0].pose.r;
    let scale = if ce.len() >= 2 && (ce[1] - ce[0]).norm() > 0.0 {
        (cr[1] - cr[0]).norm() / (ce[1] - ce[0]).norm()
    } else {
        1.0
    };
    let t = cr[0] - r * ce[0] * scale;
    (Similarity { scale, r, t }, "first_camera")
}

/// Compares an estimated rig with a reference, camera by camera in order.
///
/// Example: [the module's](crate::eval::rig#example).
pub fn compare_rigs(est: &Rig, reference: &Rig) -> Result<RigErrors> {
    if est.len() != reference.len() || est.is_empty() {
        return Err(Error::Invalid(format!(
            "cannot compare rigs of {} and {} cameras: they must have the same, non-zero number of cameras",
            est.len(),
            reference.len()
        )));
    }
    // Centre errors are percentages of the reference's diameter: a reference whose centres
    // coincide has none, and every percentage would read 0.
    reference.check_baselines().map_err(|e| match e {
        Error::Degenerate(m) => Error::Degenerate(format!("the reference rig: {m}")),
        e => e,
    })?;
    let (sim, method) = alignment(est, reference);
    let centres: Vec<Vector3<f64>> = reference.cameras.iter().map(|c| c.center()).collect();
    let mut diameter: f64 = 0.0;
    for a in &centres {
        for b in &centres {
            diameter = diameter.max((a - b).norm());
        }
    }
    let cameras: Vec<CameraErrors> = est
        .cameras
        .iter()
        .zip(&reference.cameras)
        .map(|(e, r)| {
            let aligned = align_pose(&e.pose, &sim);
            let centre_m = (aligned.center() - r.center()).norm();
            let (ke, kr) = (&e.intrinsics, &r.intrinsics);
            CameraErrors {
                name: r.name.clone(),
                rotation_deg: so3::angle_between(&aligned.r, &r.pose.r).to_degrees(),
                centre_m,
                centre_pct_of_diameter: if diameter > 0.0 {
                    100.0 * centre_m / diameter
                } else {
                    0.0
                },
                focal_pct: 50.0 * ((ke.fx - kr.fx).abs() / kr.fx + (ke.fy - kr.fy).abs() / kr.fy),
                principal_point_px: ((ke.cx - kr.cx).powi(2) + (ke.cy - kr.cy).powi(2)).sqrt(),
            }
        })
        .collect();
    let mut pairs = Vec::new();
    for i in 0..est.len() {
        for j in i + 1..est.len() {
            let re = est.cameras[i].pose.relative_to(&est.cameras[j].pose);
            let rr = reference.cameras[i]
                .pose
                .relative_to(&reference.cameras[j].pose);
            pairs.push(PairErrors {
                i,
                j,
                relative_rotation_deg: so3::angle_between(&re.r, &rr.r).to_degrees(),
                translation_direction_deg: angle_deg(&re.t, &rr.t),
            });
        }
    }
    Ok(RigErrors {
        alignment: Alignment {
            method,
            scale: sim.scale,
            rotation: so3::log(&sim.r).into(),
            translation: sim.t.into(),
        },
        diameter_m: diameter,
        rotation_deg: Stats::of(cameras.iter().map(|c| c.rotation_deg)),
        centre_pct: Stats::of(cameras.iter().map(|c| c.centre_pct_of_diameter)),
        focal_pct: Stats::of(cameras.iter().map(|c| c.focal_pct)),
        relative_rotation_deg: Stats::of(pairs.iter().map(|p| p.relative_rotation_deg)),
        translation_direction_deg: Stats::of(pairs.iter().map(|p| p.translation_direction_deg)),
        cameras,
        pairs,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Camera, Intrinsics};

    fn ring(n: usize) -> Rig {
        Rig::new(
            (0..n)
                .map(|i| {
                    let a = i as f64 * std::f64::consts::TAU / n as f64 + 0.3;
                    let eye = Vector3::new(4.0 * a.cos(), 4.0 * a.sin(), 1.2 + 0.3 * i as f64);
                    let pose = Pose::look_at(&eye, &Vector3::new(0.0, 0.0, 1.0), &Vector3::z())
                        .expect("generic");
                    Camera::new(
                        format!("cam_{i}"),
                        Intrinsics::new(1100.0 + 10.0 * i as f64, 500.0, 500.0),
                        pose,
                        [1000.0, 1000.0],
                    )
                })
                .collect(),
        )
    }

    fn transformed(rig: &Rig, s: &Similarity) -> Rig {
        // A rig expressed in another world: X' = s.inverse()(X).
        let inv = s.inverse();
        Rig::new(
            rig.cameras
                .iter()
                .map(|c| Camera {
                    pose: align_pose(&c.pose, &inv),
                    ..c.clone()
                })
                .collect(),
        )
    }

    #[test]
    fn a_rig_against_itself_after_a_similarity_has_zero_error() {
        for n in [2, 4] {
            let rig = ring(n);
            let s = Similarity {
                scale: 0.37,
                r: so3::exp(&Vector3::new(1.0, -0.5, 2.0)),
                t: Vector3::new(3.0, 1.0, -2.0),
            };
            let other = transformed(&rig, &s);
            let e = compare_rigs(&other, &rig).expect("same size");
            for c in &e.cameras {
                assert!(
                    c.rotation_deg < 1e-6 && c.centre_m < 1e-9 && c.focal_pct == 0.0,
                    "{n}: {c:?}"
                );
            }
            for p in &e.pairs {
                assert!(
                    p.relative_rotation_deg < 1e-6 && p.translation_direction_deg < 1e-5,
                    "{p:?}"
                );
            }
            // `other` lives in the world `s^-1(X)`, so the estimate-to-reference map is `s`.
            assert!((e.alignment.scale - 0.37).abs() < 1e-9);
        }
    }

    #[test]
    fn errors_measure_what_they_name() {
        let rig = ring(4);
        let mut other = rig.clone();
        // Turn camera 2 by 1° about its optical axis and move its centre 10 cm; raise focal 3%.
        let c = &mut other.cameras[2];
        let centre = c.center() + Vector3::new(0.1, 0.0, 0.0);
        let r = so3::exp(&Vector3::new(0.0, 0.0, 1f64.to_radians())) * c.pose.r;
        c.pose = Pose::from_center(r, &centre);
        c.intrinsics.fx *= 1.03;
        c.intrinsics.fy *= 1.03;
        let e = compare_rigs(&other, &rig).expect("same size");
        assert!((e.focal_pct.expect("cams").max - 3.0).abs() < 1e-9);
        let worst = e
            .pairs
            .iter()
            .map(|p| p.relative_rotation_deg)
            .fold(0.0, f64::max);
        assert!((worst - 1.0).abs() < 1e-9, "{worst}");
        assert!(
            e.pairs
                .iter()
                .filter(|p| p.i != 2 && p.j != 2)
                .all(|p| p.relative_rotation_deg < 1e-9)
        );
        assert!(compare_rigs(&ring(3), &rig).is_err());
    }
}
