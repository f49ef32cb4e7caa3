//! The GB residuals at the level a pipeline works at: [`Camera`]s (with their distortion and
//! image size) and raw pixels as the detector gives them.
//!
//! [`Gb2`], [`Gb3`] and [`Gb4`] take normalized camera matrices `P̃ = N P` and normalized
//! points `m̃ = N m` ([`super::view`]): a pixel matrix `P` has the same type, would be accepted
//! and gives another number. The types here cannot be fed the wrong space: they are built from
//! [`Camera`]s ([`NormalizedCamera::from_camera`] inside), take distorted pixels, undistort
//! them with each camera's model, normalize them, and return the residuals divided by the
//! mean normalization scale `s̄` of the views (`s = 2 / max(w, h)`), so that they are on the
//! scale of pixels rather than of the unit square: a displacement of `δ` px of one detection
//! changes a GB-2 residual by `δ` times `(F̃ m̃1)_{1,2} / ||F̃||`, a factor of at most about one
//! that depends on the pair's geometry (about 0.1 for cameras 5 m away with f = 1150 px), and
//! every residual vanishes where the detections are exact projections.
//!
//! # Example
//!
//! ```
//! use gcpose::gc::calibrated::{PixelGb2, PixelGb3, PixelGb4};
//! use gcpose::nalgebra::{Vector2, Vector3};
//! use gcpose::rigs::{Lens, ring};
//!
//! let lens = Lens { image_size: [1000.0, 1000.0], focal_px: 1150.0 };
//! let rig = ring(4, 5.0, 1.5, &Vector3::new(0.0, 0.0, 1.0), &lens).unwrap();
//! let [a, b, c, d] = [&rig.cameras[0], &rig.cameras[1], &rig.cameras[2], &rig.cameras[3]];
//! let x = Vector3::new(0.1, -0.2, 1.1);
//! let [pa, pb, pc, pd] = [a, b, c, d].map(|cam| cam.project(&x));
//! let gb2 = PixelGb2::new([a, b]).unwrap();
//! assert!(gb2.residual_px([&pa, &pb]).unwrap().abs() < 1e-9);
//! let gb3 = PixelGb3::new([a, b, c]).unwrap();
//! assert!(gb3.residuals_px([&pa, &pb, &pc]).unwrap().norm() < 1e-9);
//! let gb4 = PixelGb4::new([a, b, c, d]).unwrap();
//! assert!(gb4.residuals_px([&pa, &pb, &pc, &pd]).unwrap().norm() < 1e-9);
//! // A detection 3 px off its epipolar line moves GB-2 by a fraction of those 3 px (on the scale
//! // of pixels, not of the unit square), and GB-4 off zero.
//! let off = pb + Vector2::new(0.0, 3.0);
//! let r2 = gb2.residual_px([&pa, &off]).unwrap().abs();
//! assert!(r2 > 1e-2 && r2 <= 3.0, "{r2}");
//! assert!(gb4.residuals_px([&pa, &off, &pc, &pd]).unwrap().norm() > 1e-6);
//! // The same camera twice has no epipolar geometry: an error, not a residual.
//! assert!(PixelGb2::new([a, a]).is_err() && PixelGb3::new([a, b, a]).is_err());
//! // A pixel that is not finite is an error too.
//! assert!(gb2.residual_px([&pa, &Vector2::new(f64::NAN, 0.0)]).is_err());
//! ```

use super::bilinear::Gb2;
use super::quadrilinear::Gb4;
use super::trilinear::Gb3;
use super::view::NormalizedCamera;
use crate::camera::Camera;
use crate::{Error, Result};
use nalgebra::{SVector, Vector2, Vector3};

/// Two camera centres closer than this fraction of the farther one's distance from the
/// origin are one centre: the camera subset is refused as degenerate.
const CENTRE_TOL: f64 = 1e-9;

/// The views of one camera subset: each camera with its normalized matrix.
#[derive(Clone, Debug)]
struct Views<const K: usize> {
    cameras: [Camera; K],
    normalized: [NormalizedCamera; K],
    /// `1 / s̄`, px per normalized unit.
    px_per_unit: f64,
}

impl<const K: usize> Views<K> {
    fn new(cameras: [&Camera; K]) -> Result<Self> {
        let mut normalized = Vec::with_capacity(K);
        for c in cameras {
            let p = c.projection_matrix();
            if !(p.iter().all(|v| v.is_finite())
                && c.distortion.to_array().iter().all(|v| v.is_finite()))
            {
                return Err(Error::Invalid(format!(
                    "camera {}: its parameters are not finite",
                    c.name
                )));
            }
            normalized.push(NormalizedCamera::from_camera(c)?);
        }
        // Two of the cameras at one centre leave that pair without a baseline: F vanishes, and
        // the trifocal and quadrifocal tensors of a subset that repeats a camera among others do
        // not vanish but constrain nothing the remaining cameras do not (issue 13).
        for a in 0..K {
            for b in 0..a {
                let (ca, cb) = (cameras[a].center(), cameras[b].center());
                let scale = ca.norm().max(cb.norm());
                if (ca - cb).norm() <= CENTRE_TOL * scale {
                    return Err(Error::Degenerate(format!(
                        "cameras {} and {} share a centre (no baseline between them)",
                        cameras[b].name, cameras[a].name
                    )));
                }
            }
        }
        let normalized: [NormalizedCamera; K] = normalized
            .try_into()
            .map_err(|_| Error::Invalid("GB residuals: camera count".into()))?;
        let mean_scale = normalized
            .iter()
            .map(|n| n.normalization.scale)
            .sum::<f64>()
            / K as f64;
        Ok(Self {
            cameras: cameras.map(Camera::clone),
            normalized,
            px_per_unit: 1.0 / mean_scale,
        })
    }

    fn names(&self) -> String {
        self.cameras
            .iter()
            .map(|c| c.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// The normalized homogeneous points `m̃ = N undistort(px)` of one joint.
    fn points(&self, pixels: [&Vector2<f64>; K]) -> Result<[Vector3<f64>; K]> {
        let mut out = [Vector3::zeros(); K];
        for (k, px) in pixels.iter().enumerate() {
            let cam = &self.cameras[k];
            if !(px.x.is_finite() && px.y.is_finite()) {
                return Err(Error::Invalid(format!(
                    "camera {}: pixel {px:?} is not finite",
                    cam.name
                )));
            }
            let u = cam.undistort_pixel(px).ok_or_else(|| {
                Error::Invalid(format!(
                    "camera {}: pixel ({}, {}) cannot be undistorted (outside the distortion model's domain)",
                    cam.name, px.x, px.y
                ))
            })?;
            out[k] = self.normalized[k].normalization.point(&u);
        }
        Ok(out)
    }

    fn degenerate(&self, family: &str, e: Error) -> Error {
        Error::Degenerate(format!("cameras {}: {family}: {e}", self.names()))
    }
}

/// GB-2 (paper eq. 16) of one camera pair, on raw pixels, on the scale of pixels.
///
/// Example: [the module's](crate::gc::calibrated#example).
#[derive(Clone, Debug)]
pub struct PixelGb2 {
    views: Views<2>,
    gb: Gb2,
}

impl PixelGb2 {
    /// Errors when a camera is not finite or has no valid image size ([`Error::Invalid`]), or
    /// the pair has no epipolar geometry (a shared centre, the same camera twice:
    /// [`Error::Degenerate`], see [`Gb2::new`]).
    ///
    /// Example: [the module's](crate::gc::calibrated#example).
    pub fn new(cameras: [&Camera; 2]) -> Result<Self> {
        let views = Views::new(cameras)?;
        let gb = Gb2::new(&views.normalized[0].p, &views.normalized[1].p)
            .map_err(|e| views.degenerate("GB-2", e))?;
        Ok(Self { views, gb })
    }

    /// The residual `m̃2ᵀ F̃ m̃1 / (||F̃|| s̄)` of one joint seen at `pixels` (distorted, as
    /// detected). Errors when a pixel is not finite or cannot be undistorted.
    ///
    /// Example: [the module's](crate::gc::calibrated#example).
    pub fn residual_px(&self, pixels: [&Vector2<f64>; 2]) -> Result<f64> {
        let m = self.views.points(pixels)?;
        Ok(self.gb.residual(&m[0], &m[1]) * self.views.px_per_unit)
    }
}

/// GB-3 (paper eq. 20) of one camera triple, on raw pixels, on the scale of pixels.
///
/// Example: [the module's](crate::gc::calibrated#example).
#[derive(Clone, Debug)]
pub struct PixelGb3 {
    views: Views<3>,
    gb: Gb3,
}

impl PixelGb3 {
    /// Errors as [`PixelGb2::new`] (see [`Gb3::new`] for the degeneracy).
    ///
    /// Example: [the module's](crate::gc::calibrated#example).
    pub fn new(cameras: [&Camera; 3]) -> Result<Self> {
        let views = Views::new(cameras)?;
        let n = &views.normalized;
        let gb = Gb3::new([&n[0].p, &n[1].p, &n[2].p]).map_err(|e| views.degenerate("GB-3", e))?;
        Ok(Self { views, gb })
    }

    /// The nine residuals `R3 / s̄` of one joint seen at `pixels` (distorted). Errors as
    /// [`PixelGb2::residual_px`].
    ///
    /// Example: [the module's](crate::gc::calibrated#example).
    pub fn residuals_px(&self, pixels: [&Vector2<f64>; 3]) -> Result<SVector<f64, 9>> {
        let m = self.views.points(pixels)?;
        Ok(self.gb.residuals([&m[0], &m[1], &m[2]]) * self.views.px_per_unit)
    }
}

/// GB-4 (paper eq. 24) of one camera quadruple, on raw pixels, on the scale of pixels.
///
/// Example: [the module's](crate::gc::calibrated#example).
#[derive(Clone, Debug)]
pub struct PixelGb4 {
    views: Views<4>,
    gb: Gb4,
}

impl PixelGb4 {
    /// Errors as [`PixelGb2::new`] (see [`Gb4::new`] for the degeneracy).
    ///
    /// Example: [the module's](crate::gc::calibrated#example).
    pub fn new(cameras: [&Camera; 4]) -> Result<Self> {
        let views = Views::new(cameras)?;
        let n = &views.normalized;
        let gb = Gb4::new([&n[0].p, &n[1].p, &n[2].p, &n[3].p])
            .map_err(|e| views.degenerate("GB-4", e))?;
        Ok(Self { views, gb })
    }

    /// The 81 residuals `R4 / s̄` of one joint seen at `pixels` (distorted). Errors as
    /// [`PixelGb2::residual_px`].
    ///
    /// Example: [the module's](crate::gc::calibrated#example).
    pub fn residuals_px(&self, pixels: [&Vector2<f64>; 4]) -> Result<SVector<f64, 81>> {
        let m = self.views.points(pixels)?;
        Ok(self.gb.residuals([&m[0], &m[1], &m[2], &m[3]]) * self.views.px_per_unit)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Distortion;

    /// The test ring with strong radial distortion.
    fn rig(n: usize) -> Vec<Camera> {
        crate::rigs::testing::distorted_ring(n, -0.25, 0.1)
    }

    fn joints() -> Vec<Vector3<f64>> {
        (0..12)
            .map(|j| {
                let a = j as f64;
                Vector3::new(0.3 * (0.7 * a).sin(), 0.3 * (1.3 * a).cos(), 0.2 + 0.13 * a)
            })
            .collect()
    }

    #[test]
    fn residuals_vanish_on_distorted_projections_and_not_on_raw_matrices() {
        let cams = rig(4);
        let r2 = PixelGb2::new([&cams[0], &cams[1]]).expect("generic pair");
        let r3 = PixelGb3::new([&cams[0], &cams[1], &cams[2]]).expect("generic triple");
        let r4 = PixelGb4::new([&cams[0], &cams[1], &cams[2], &cams[3]]).expect("generic");
        let mut distorted_gap: f64 = 0.0;
        for x in joints() {
            let px: Vec<Vector2<f64>> = cams.iter().map(|c| c.project(&x)).collect();
            assert!(r2.residual_px([&px[0], &px[1]]).expect("valid").abs() < 1e-8);
            assert!(
                r3.residuals_px([&px[0], &px[1], &px[2]])
                    .expect("valid")
                    .amax()
                    < 1e-8
            );
            assert!(
                r4.residuals_px([&px[0], &px[1], &px[2], &px[3]])
                    .expect("valid")
                    .amax()
                    < 1e-8
            );
            // The same distorted pixels through the pinhole-only GB-2 do not vanish: the
            // undistortion is what makes the residual zero.
            let n0 = NormalizedCamera::from_camera(&cams[0]).expect("valid");
            let n1 = NormalizedCamera::from_camera(&cams[1]).expect("valid");
            let raw = Gb2::new(&n0.p, &n1.p).expect("generic").residual(
                &n0.normalization.point(&px[0]),
                &n1.normalization.point(&px[1]),
            );
            distorted_gap = distorted_gap.max(raw.abs() / n0.normalization.scale);
        }
        // Five orders above the 1e-8 px bound the undistorted residuals meet (the joints lie
        // near the image centres, where k1 = -0.25 moves a pixel by a fraction of one).
        assert!(distorted_gap > 1e-3, "{distorted_gap}");
    }

    #[test]
    fn a_pixel_displacement_moves_gb2_by_its_normalized_gradient_over_the_scale() {
        // Without distortion the residual is bilinear in the pixels: a step of δ px in image 2
        // changes it by δ s (dr/dm̃2) / s̄ exactly, with the gradient of the normalized GB-2.
        let mut cams = rig(2);
        for c in &mut cams {
            c.distortion = Distortion::none();
        }
        let r2 = PixelGb2::new([&cams[0], &cams[1]]).expect("generic pair");
        let n0 = NormalizedCamera::from_camera(&cams[0]).expect("valid");
        let n1 = NormalizedCamera::from_camera(&cams[1]).expect("valid");
        let gb = Gb2::new(&n0.p, &n1.p).expect("generic");
        let s = n1.normalization.scale;
        let s_bar = 0.5 * (n0.normalization.scale + n1.normalization.scale);
        for x in joints() {
            let (p0, p1) = (cams[0].project(&x), cams[1].project(&x));
            let g =
                gb.point_jacobian(&n0.normalization.point(&p0), &n1.normalization.point(&p1))[1];
            for (d, k) in [(Vector2::new(3.0, 0.0), 0), (Vector2::new(0.0, 3.0), 1)] {
                let got = r2.residual_px([&p0, &(p1 + d)]).expect("valid")
                    - r2.residual_px([&p0, &p1]).expect("valid");
                let want = 3.0 * g[k] * s / s_bar;
                assert!(
                    (got - want).abs() < 1e-9 * want.abs().max(1.0),
                    "{got} {want}"
                );
            }
        }
    }

    #[test]
    fn the_same_camera_twice_and_bad_pixels_are_errors() {
        let cams = rig(4);
        let e = PixelGb2::new([&cams[0], &cams[0]]).expect_err("no epipolar geometry");
        assert!(matches!(e, Error::Degenerate(_)), "{e}");
        assert!(e.to_string().contains(&cams[0].name), "{e}");
        assert!(PixelGb3::new([&cams[0], &cams[0], &cams[0]]).is_err());
        assert!(PixelGb4::new([&cams[0], &cams[0], &cams[0], &cams[0]]).is_err());
        // One camera repeated among others: the tensors do not vanish, the subset is refused.
        let e = PixelGb3::new([&cams[0], &cams[1], &cams[0]]).expect_err("cameras 0 and 2 agree");
        assert!(matches!(e, Error::Degenerate(_)), "{e}");
        assert!(e.to_string().contains("share a centre"), "{e}");
        assert!(PixelGb4::new([&cams[0], &cams[1], &cams[2], &cams[1]]).is_err());
        // A camera turned about its own centre has no baseline to the original either.
        let mut turned = cams[1].clone();
        let c = turned.center();
        let tilt = *nalgebra::Rotation3::from_euler_angles(0.0, 0.2, 0.0).matrix();
        turned.pose = crate::camera::Pose::from_center(tilt * turned.pose.r, &c);
        assert!((turned.center() - c).norm() < 1e-12);
        assert!(PixelGb3::new([&cams[0], &cams[1], &turned]).is_err());
        assert!(PixelGb3::new([&cams[0], &cams[1], &cams[2]]).is_ok());
        let r2 = PixelGb2::new([&cams[0], &cams[1]]).expect("generic pair");
        let nan = Vector2::new(f64::NAN, 1.0);
        assert!(r2.residual_px([&nan, &Vector2::new(1.0, 1.0)]).is_err());
        let mut bad = cams[1].clone();
        bad.intrinsics.fx = f64::NAN;
        assert!(PixelGb2::new([&cams[0], &bad]).is_err());
    }
}
