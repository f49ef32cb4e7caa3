//! Robust triangulation: the largest set of views that agree on one point, found by trying
//! every pair of views (at most 465 pairs for 31 cameras), then refined on that set.

use super::dlt;
use super::refine::{PointRefineOptions, refine_point};
use crate::camera::Camera;
use crate::{Error, Result};
use nalgebra::{Matrix3x4, Vector2, Vector3};

/// Options for [`triangulate_robust`].
///
/// Example: [here](triangulate_robust#examples).
#[derive(Clone, Copy, Debug)]
pub struct RobustOptions {
    /// A view is an inlier when the point reprojects within this many pixels. Default 15 px.
    pub threshold_px: f64,
    /// Refine the point on its inliers by the reprojection error (LM). Default true.
    pub refine: bool,
}

impl Default for RobustOptions {
    fn default() -> Self {
        Self {
            threshold_px: 15.0,
            refine: true,
        }
    }
}

/// A robustly triangulated point.
///
/// Example: [here](triangulate_robust#examples).
#[derive(Clone, Debug)]
pub struct RobustPoint {
    /// The point.
    pub point: Vector3<f64>,
    /// Per view: whether it is an inlier.
    pub inliers: Vec<bool>,
    /// Per view: the reprojection error of the final point, px (infinite behind the camera).
    pub errors_px: Vec<f64>,
}

fn reprojection_errors(cameras: &[&Camera], pixels: &[Vector2<f64>], x: &Vector3<f64>) -> Vec<f64> {
    cameras
        .iter()
        .zip(pixels)
        .map(|(c, p)| {
            if c.depth(x) > 0.0 {
                (c.project(x) - p).norm()
            } else {
                f64::INFINITY
            }
        })
        .collect()
}

/// Triangulates one point from raw (distorted) `pixels[i]` seen by `cameras[i]`, rejecting the
/// views that disagree with the largest consistent subset. Every pair of views proposes a point
/// (DLT on undistorted pixels); the proposal in front of its cameras with the most views within
/// `threshold_px` wins (ties: smaller summed error); the point is then re-triangulated on those
/// views and, with `refine`, refined by LM.
///
/// Errors: [`Error::Invalid`] when the slices differ in length, the threshold is not positive
/// or a pixel is not finite (naming the view); [`Error::Degenerate`] with fewer than two views,
/// or when no pair yields a point in front of both of its cameras.
///
/// ```
/// use gcpose::camera::Camera;
/// use gcpose::nalgebra::{Vector2, Vector3};
/// use gcpose::rigs::{Lens, ring};
/// use gcpose::triangulation::robust::{RobustOptions, RobustPoint, triangulate_robust};
/// let lens = Lens { image_size: [1000.0, 1000.0], focal_px: 1150.0 };
/// let rig = ring(4, 5.0, 1.5, &Vector3::new(0.0, 0.0, 1.0), &lens).unwrap();
/// let cams: Vec<&Camera> = rig.cameras.iter().collect();
/// let x = Vector3::new(0.1, 0.2, 1.0);
/// let mut px: Vec<Vector2<f64>> = cams.iter().map(|c| c.project(&x)).collect();
/// px[3] += Vector2::new(120.0, -80.0); // one gross outlier
/// let opts = RobustOptions::default();
/// assert!(opts.threshold_px == 15.0 && opts.refine); // the documented defaults
/// let r: RobustPoint = triangulate_robust(&cams, &px, &opts).unwrap();
/// assert_eq!(r.inliers, [true, true, true, false]);
/// assert!((r.point - x).norm() < 1e-9);
/// assert!(r.errors_px[3] > opts.threshold_px && r.errors_px[..3].iter().all(|e| *e < 1e-6));
/// ```
pub fn triangulate_robust(
    cameras: &[&Camera],
    pixels: &[Vector2<f64>],
    opts: &RobustOptions,
) -> Result<RobustPoint> {
    let n = cameras.len();
    if pixels.len() != n {
        return Err(Error::Invalid(format!(
            "robust triangulation: {n} cameras, {} pixels: one pixel per camera",
            pixels.len()
        )));
    }
    if !(opts.threshold_px.is_finite() && opts.threshold_px > 0.0) {
        return Err(Error::Invalid(format!(
            "robust triangulation: threshold_px must be positive, got {}",
            opts.threshold_px
        )));
    }
    if let Some(i) = pixels.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(Error::Invalid(format!(
            "robust triangulation: view {i} ({}): pixel {:?} is not finite",
            cameras[i].name, pixels[i]
        )));
    }
    if n < 2 {
        return Err(Error::Degenerate(format!(
            "robust triangulation: {n} view(s), need two"
        )));
    }
    let ps: Vec<Matrix3x4<f64>> = cameras.iter().map(|c| c.projection_matrix()).collect();
    let und: Vec<Option<Vector2<f64>>> = cameras
        .iter()
        .zip(pixels)
        .map(|(c, p)| c.undistort_pixel(p))
        .collect();
    let mut best: Option<(usize, f64, Vector3<f64>)> = None;
    for i in 0..n {
        for j in i + 1..n {
            let (Some(ui), Some(uj)) = (und[i], und[j]) else {
                continue;
            };
            let Ok(x) = dlt::triangulate_pair([&ps[i], &ps[j]], [&ui, &uj]) else {
                continue;
            };
            if cameras[i].depth(&x) <= 0.0 || cameras[j].depth(&x) <= 0.0 {
                continue;
            }
            let errs = reprojection_errors(cameras, pixels, &x);
            let count = errs.iter().filter(|&&e| e <= opts.threshold_px).count();
            let sum: f64 = errs.iter().filter(|&&e| e <= opts.threshold_px).sum();
            if best.is_none_or(|(c, s, _)| count > c || (count == c && sum < s)) {
                best = Some((count, sum, x));
            }
        }
    }
    let Some((_, _, mut x)) = best else {
        return Err(Error::Degenerate(format!(
            "robust triangulation: no pair of the {n} views gives a point in front of both cameras"
        )));
    };
    let mut inliers: Vec<bool> = reprojection_errors(cameras, pixels, &x)
        .iter()
        .map(|&e| e <= opts.threshold_px)
        .collect();
    // Re-triangulate on all inliers, then refine; update the inlier set once from the result.
    // The second round starts from the same inliers as the first when the first kept them, and
    // would repeat it exactly (the same linear start, so the same refinement): it runs only
    // when the inlier set changed, or when that start failed (the second round would refine
    // from the first's point instead).
    for round in 0..2 {
        let idx: Vec<usize> = (0..n).filter(|&k| inliers[k] && und[k].is_some()).collect();
        let mut repeatable = true;
        if idx.len() >= 2 {
            let sub_p: Vec<Matrix3x4<f64>> = idx.iter().map(|&k| ps[k]).collect();
            let sub_u: Vec<Vector2<f64>> = idx.iter().filter_map(|&k| und[k]).collect();
            match dlt::triangulate_dlt(&sub_p, &sub_u, None) {
                Ok(y) => x = y,
                Err(_) => repeatable = false,
            }
            if opts.refine {
                let cams: Vec<&Camera> = idx.iter().map(|&k| cameras[k]).collect();
                let pix: Vec<Vector2<f64>> = idx.iter().map(|&k| pixels[k]).collect();
                if let Ok(r) = refine_point(&cams, &pix, None, &x, &PointRefineOptions::default()) {
                    x = r.point;
                }
            }
        }
        let updated: Vec<bool> = reprojection_errors(cameras, pixels, &x)
            .iter()
            .map(|&e| e <= opts.threshold_px)
            .collect();
        let unchanged = updated == inliers;
        inliers = updated;
        if round == 0 && unchanged && repeatable {
            break;
        }
    }
    let errors_px = reprojection_errors(cameras, pixels, &x);
    Ok(RobustPoint {
        point: x,
        inliers,
        errors_px,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The ring of the tests: cameras 5 m from the subject, 1.5 m high, f = 1150 px.
    fn ring(n: usize) -> Vec<Camera> {
        let lens = crate::rigs::Lens {
            image_size: [1000.0, 1000.0],
            focal_px: 1150.0,
        };
        crate::rigs::ring(n, 5.0, 1.5, &Vector3::new(0.0, 0.0, 1.0), &lens)
            .expect("valid ring")
            .cameras
    }

    #[test]
    fn outlier_views_are_dropped_and_the_point_recovered() {
        let mut rng = ChaCha8Rng::seed_from_u64(81);
        let cams = ring(6);
        let refs: Vec<&Camera> = cams.iter().collect();
        for _ in 0..20 {
            let x = Vector3::new(
                rng.random_range(-0.5..0.5),
                rng.random_range(-0.5..0.5),
                rng.random_range(0.1..1.9),
            );
            let mut px: Vec<Vector2<f64>> = cams.iter().map(|c| c.project(&x)).collect();
            // Two of six views are gross outliers (a swapped limb, a bystander).
            px[1] += Vector2::new(
                rng.random_range(80.0..200.0),
                rng.random_range(-200.0..-80.0),
            );
            px[4] += Vector2::new(-150.0, 90.0);
            let r =
                triangulate_robust(&refs, &px, &RobustOptions::default()).expect("four good views");
            assert_eq!(r.inliers, vec![true, false, true, true, false, true]);
            assert!((r.point - x).norm() < 1e-9, "{}", (r.point - x).norm());
            // Plain DLT on all views is pulled away by the outliers.
            let ps: Vec<Matrix3x4<f64>> = cams.iter().map(|c| c.projection_matrix()).collect();
            let plain = dlt::triangulate_dlt(&ps, &px, None).expect("six views");
            assert!((plain - x).norm() > 1e-3);
        }
    }

    #[test]
    fn two_views_and_degenerate_input() {
        let cams = ring(4);
        let refs: Vec<&Camera> = cams.iter().collect();
        let x = Vector3::new(0.1, 0.2, 1.0);
        let px: Vec<Vector2<f64>> = cams.iter().map(|c| c.project(&x)).collect();
        let r =
            triangulate_robust(&refs[..2], &px[..2], &RobustOptions::default()).expect("two views");
        assert!((r.point - x).norm() < 1e-9 && r.inliers == vec![true, true]);
        assert!(triangulate_robust(&refs[..1], &px[..1], &RobustOptions::default()).is_err());
    }
}
