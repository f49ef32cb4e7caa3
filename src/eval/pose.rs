//! 3D pose errors in the units of the inputs (report millimetres by passing millimetres, or
//! multiply metres by 1000).
//!
//! Inputs are `[frame][joint]` arrays; a joint missing in either (`None`) is left out.
//!
//! # Example
//!
//! ```
//! use gcpose::eval::pose::{Frame, PoseErrors, mpjpe, n_mpjpe, pa_mpjpe, pose_errors};
//! use gcpose::nalgebra::{Rotation3, Vector3};
//!
//! let gt: Vec<Vec<Option<Vector3<f64>>>> = (0..3)
//!     .map(|f| (0..5).map(|j| Some(Vector3::new(j as f64 * 0.1, (j * j) as f64 * 0.05, f as f64 * 0.2 + j as f64 * 0.3))).collect())
//!     .collect();
//! // Every joint 1 cm off along x: an MPJPE of 1 cm that no alignment is needed to see.
//! let shifted: Vec<Vec<_>> = gt.iter().map(|f| f.iter().map(|x| x.map(|x| x + Vector3::new(0.01, 0.0, 0.0))).collect()).collect();
//! assert!((mpjpe(&shifted, &gt).unwrap() - 0.01).abs() < 1e-12);
//! // Rotated, scaled and moved: PA-MPJPE removes all of it, N-MPJPE only the scale and centroid.
//! let r = Rotation3::from_euler_angles(0.0, 0.0, 0.5);
//! let moved: Vec<Vec<_>> = gt.iter().map(|f| f.iter().map(|x| x.map(|x| r * x * 1.3)).collect()).collect();
//! assert!(pa_mpjpe(&moved, &gt).unwrap() < 1e-9);
//! assert!(n_mpjpe(&moved, &gt).unwrap() > 0.01);
//! let scaled: Vec<Vec<_>> = gt.iter().map(|f| f.iter().map(|x| x.map(|x| x * 1.3)).collect()).collect();
//! assert!(n_mpjpe(&scaled, &gt).unwrap() < 1e-9);
//! // Missing joints are left out of every error.
//! let mut partial = shifted.clone();
//! partial[0][2] = None;
//! let first: &Frame = &partial[0];
//! assert_eq!(first.iter().flatten().count(), 4);
//! let e: PoseErrors = pose_errors(&partial, &gt).unwrap();
//! assert_eq!(e.joints, 14);
//! assert!((e.mpjpe - 0.01).abs() < 1e-12 && e.pa_mpjpe < 1e-9 && e.n_mpjpe < 0.01 + 1e-9);
//! ```

use super::align::umeyama;
use nalgebra::Vector3;
use serde::Serialize;

/// One frame's joints; `None` where a joint is missing.
///
/// Example: [the module's](crate::eval::pose#example).
pub type Frame = [Option<Vector3<f64>>];

/// The three standard errors over a sequence.
///
/// Example: [the module's](crate::eval::pose#example).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct PoseErrors {
    /// Mean per-joint position error.
    pub mpjpe: f64,
    /// MPJPE after a per-frame similarity (Procrustes) alignment of the estimate to the truth.
    pub pa_mpjpe: f64,
    /// MPJPE after a per-frame scale alignment about the centroid.
    pub n_mpjpe: f64,
    /// Joints compared.
    pub joints: usize,
}

fn pairs(est: &Frame, gt: &Frame) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
    est.iter()
        .zip(gt)
        .filter_map(|(e, g)| Some(((*e)?, (*g)?)))
        .unzip()
}

fn mean_error<F>(
    est: &[Vec<Option<Vector3<f64>>>],
    gt: &[Vec<Option<Vector3<f64>>>],
    align: F,
) -> Option<(f64, usize)>
where
    F: Fn(&[Vector3<f64>], &[Vector3<f64>]) -> Option<Vec<Vector3<f64>>>,
{
    let (mut sum, mut n) = (0.0, 0usize);
    for (e, g) in est.iter().zip(gt) {
        let (pe, pg) = pairs(e, g);
        if pe.is_empty() {
            continue;
        }
        let aligned = align(&pe, &pg)?;
        sum += aligned
            .iter()
            .zip(&pg)
            .map(|(a, b)| (a - b).norm())
            .sum::<f64>();
        n += pe.len();
    }
    (n > 0).then(|| (sum / n as f64, n))
}

/// Mean per-joint position error, `None` when no joint is present in both.
///
/// Example: [the module's](crate::eval::pose#example).
pub fn mpjpe(est: &[Vec<Option<Vector3<f64>>>], gt: &[Vec<Option<Vector3<f64>>>]) -> Option<f64> {
    mean_error(est, gt, |e, _| Some(e.to_vec())).map(|r| r.0)
}

/// Procrustes-aligned MPJPE: each frame's estimate is aligned to the truth by the similarity of
/// [`umeyama`]. Frames with no joint in common are skipped; `None` when a frame has one or
/// two joints in common, or three or more that are collinear (no similarity aligns them),
/// or no frame has any.
///
/// Example: [the module's](crate::eval::pose#example).
pub fn pa_mpjpe(
    est: &[Vec<Option<Vector3<f64>>>],
    gt: &[Vec<Option<Vector3<f64>>>],
) -> Option<f64> {
    mean_error(est, gt, |e, g| {
        let s = umeyama(e, g, true)?;
        Some(e.iter().map(|x| s.apply(x)).collect())
    })
    .map(|r| r.0)
}

/// Scale-normalized MPJPE (after Rhodin et al., CVPR 2018): per frame, the estimate is centred
/// on its centroid, scaled by the least-squares factor `<e, g> / <e, e>` against the centred
/// truth, and moved to the truth's centroid.
///
/// Example: [the module's](crate::eval::pose#example).
pub fn n_mpjpe(est: &[Vec<Option<Vector3<f64>>>], gt: &[Vec<Option<Vector3<f64>>>]) -> Option<f64> {
    mean_error(est, gt, |e, g| {
        let n = e.len() as f64;
        let ce = e.iter().sum::<Vector3<f64>>() / n;
        let cg = g.iter().sum::<Vector3<f64>>() / n;
        let (num, den) = e.iter().zip(g).fold((0.0, 0.0), |(a, b), (x, y)| {
            (a + (x - ce).dot(&(y - cg)), b + (x - ce).norm_squared())
        });
        let s = if den > 0.0 { num / den } else { 1.0 };
        Some(e.iter().map(|x| (x - ce) * s + cg).collect())
    })
    .map(|r| r.0)
}

/// All three errors; `None` when nothing can be compared.
///
/// Example: [the module's](crate::eval::pose#example).
pub fn pose_errors(
    est: &[Vec<Option<Vector3<f64>>>],
    gt: &[Vec<Option<Vector3<f64>>>],
) -> Option<PoseErrors> {
    let (m, joints) = mean_error(est, gt, |e, _| Some(e.to_vec()))?;
    Some(PoseErrors {
        mpjpe: m,
        pa_mpjpe: pa_mpjpe(est, gt)?,
        n_mpjpe: n_mpjpe(est, gt)?,
        joints,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::so3;

    fn skeleton() -> Vec<Option<Vector3<f64>>> {
        [
            [0.0, 0.0, 1.0],
            [0.2, 0.0, 0.5],
            [-0.2, 0.0, 0.5],
            [0.0, 0.1, 1.5],
            [0.3, 0.0, 1.3],
            [-0.3, 0.05, 1.3],
        ]
        .iter()
        .map(|p| Some(Vector3::from(*p)))
        .collect()
    }

    #[test]
    fn errors_respond_to_the_transforms_each_one_forgives() {
        let gt = vec![skeleton()];
        let r = so3::exp(&Vector3::new(0.2, 0.1, 0.7));
        let moved: Vec<Vec<Option<Vector3<f64>>>> = vec![
            gt[0]
                .iter()
                .map(|p| p.map(|p| r * p * 1.3 + Vector3::new(1.0, 2.0, 0.0)))
                .collect(),
        ];
        assert!(mpjpe(&moved, &gt).expect("joints") > 0.5);
        assert!(pa_mpjpe(&moved, &gt).expect("joints") < 1e-12);
        let scaled: Vec<Vec<Option<Vector3<f64>>>> =
            vec![gt[0].iter().map(|p| p.map(|p| p * 0.8)).collect()];
        assert!(n_mpjpe(&scaled, &gt).expect("joints") < 1e-12);
        assert!(
            n_mpjpe(&moved, &gt).expect("joints") > 0.05,
            "rotation is not forgiven"
        );
        // A 10 mm offset of one joint out of six: MPJPE 10/6 mm.
        let mut off = gt.clone();
        off[0][1] = off[0][1].map(|p| p + Vector3::new(0.0, 0.01, 0.0));
        assert!((mpjpe(&off, &gt).expect("joints") - 0.01 / 6.0).abs() < 1e-15);
        // Missing joints are left out.
        off[0][1] = None;
        assert!(mpjpe(&off, &gt).expect("joints") < 1e-15);
        let e = pose_errors(&off, &gt).expect("joints");
        assert_eq!(e.joints, 5);
    }
}
