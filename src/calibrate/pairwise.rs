//! Pairwise geometry: correspondences pooled over all frames, and a robust fundamental matrix
//! per camera pair.
//!
//! # Example
//!
//! Three generic cameras (random placements looking near the origin), exact projections of a
//! person-sized cloud: every pair's `F` explains its correspondences, and the focal lengths
//! come back from the `F`s.
//!
//! ```
//! use gcpose::calibrate::intrinsics::estimate_focals;
//! use gcpose::calibrate::pairwise::{Correspondences, estimate_pair};
//! use gcpose::nalgebra::Vector2;
//! use gcpose::synth::scene::{person_cloud, project_pair, random_camera};
//! use rand::SeedableRng;
//!
//! let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
//! let cams: Vec<_> = (0..3).map(|c| random_camera(&mut rng, &format!("cam{c}"), 1000.0)).collect();
//! let points = person_cloud(&mut rng, 200);
//! let mut pairs = Vec::new();
//! for (i, j) in [(0, 1), (0, 2), (1, 2)] {
//!     let (x1, x2) = project_pair(&cams[i], &cams[j], &points);
//!     let corr = Correspondences { source: (0..x1.len()).map(|k| (0, k)).collect(), x1, x2 };
//!     let g = estimate_pair(i, j, &corr, 1.0, 30, 1);
//!     assert!(g.inliers == 200 && g.failure.is_none());
//!     pairs.push(g);
//! }
//! let sizes: Vec<[f64; 2]> = cams.iter().map(|c| c.image_size).collect();
//! let centres: Vec<Vector2<f64>> = cams.iter().map(|c| Vector2::new(c.intrinsics.cx, c.intrinsics.cy)).collect();
//! for e in estimate_focals(&pairs, &sizes, &centres, &[None; 3]) {
//!     assert!((e.focal_px / 1000.0 - 1.0).abs() < 0.02, "camera {}: {} px", e.camera, e.focal_px);
//! }
//! ```

use super::observations::SubjectObservations;
use crate::io::openpose::Detections;
use crate::robust::fundamental::estimate_fundamental;
use crate::robust::ransac::RansacOptions;
use nalgebra::{Matrix3, Vector2};
use serde::Serialize;

/// The correspondences of one camera pair: the subject's keypoints confident in both views.
///
/// Example: [the module's](crate::calibrate#example).
#[derive(Clone, Debug, Default)]
pub struct Correspondences {
    /// Pixels in the first camera.
    pub x1: Vec<Vector2<f64>>,
    /// Pixels in the second camera.
    pub x2: Vec<Vector2<f64>>,
    /// `(frame index, keypoint)` of each correspondence.
    pub source: Vec<(usize, usize)>,
}

/// Pools the correspondences of cameras `a` and `b` over every frame where both have a
/// subject.
///
/// Example: [the module's](crate::calibrate#example).
pub fn correspondences(
    detections: &Detections,
    subjects: &[Vec<Option<usize>>],
    a: usize,
    b: usize,
    threshold: f64,
) -> Correspondences {
    let mut out = Correspondences::default();
    let (ca, cb) = (&detections.cameras[a], &detections.cameras[b]);
    for (f, (sa, sb)) in subjects[a].iter().zip(&subjects[b]).enumerate() {
        let (Some(sa), Some(sb)) = (*sa, *sb) else {
            continue;
        };
        let (pa, pb) = (&ca.frames[f][sa], &cb.frames[f][sb]);
        for (j, (ka, kb)) in pa.keypoints.iter().zip(&pb.keypoints).enumerate() {
            if ka.is_confident(threshold) && kb.is_confident(threshold) {
                out.x1.push(ka.pixel());
                out.x2.push(kb.pixel());
                out.source.push((f, j));
            }
        }
    }
    out
}

/// The robust two-view geometry of one pair.
///
/// Example: [the module's](crate::calibrate#example).
#[derive(Clone, Debug, Serialize)]
pub struct PairGeometry {
    /// First camera index.
    pub i: usize,
    /// Second camera index.
    pub j: usize,
    /// Correspondences pooled.
    pub correspondences: usize,
    /// RANSAC inliers.
    pub inliers: usize,
    /// RMS Sampson distance of the inliers, px.
    pub inlier_rms_sampson_px: f64,
    /// `F` with `x_j^T F x_i = 0` (pixels as detected), unit norm; `None` when the pair could
    /// not be estimated.
    #[serde(skip)]
    pub f: Option<Matrix3<f64>>,
    /// The inlier mask over the correspondences.
    #[serde(skip)]
    pub inlier_mask: Vec<bool>,
    /// Why the pair was left out, if it was.
    pub failure: Option<String>,
}

/// RANSAC F for the pair, or a recorded failure when there are fewer than `min_corr`
/// correspondences or RANSAC finds no model.
///
/// Example: [the module's](crate::calibrate#example).
pub fn estimate_pair(
    i: usize,
    j: usize,
    corr: &Correspondences,
    threshold_px: f64,
    min_corr: usize,
    seed: u64,
) -> PairGeometry {
    let mut g = PairGeometry {
        i,
        j,
        correspondences: corr.x1.len(),
        inliers: 0,
        inlier_rms_sampson_px: f64::NAN,
        f: None,
        inlier_mask: vec![false; corr.x1.len()],
        failure: None,
    };
    if corr.x1.len() < min_corr {
        g.failure = Some(format!(
            "{} correspondences, fewer than the {min_corr} required",
            corr.x1.len()
        ));
        return g;
    }
    let opts = RansacOptions {
        threshold: threshold_px,
        seed,
        ..RansacOptions::default()
    };
    match estimate_fundamental(&corr.x1, &corr.x2, &opts) {
        Ok((f, rep)) => {
            let (mut s, mut n) = (0.0, 0usize);
            for (k, &m) in rep.inlier_mask.iter().enumerate() {
                if m {
                    s +=
                        crate::geometry::fundamental::sampson_squared(&f, &corr.x1[k], &corr.x2[k]);
                    n += 1;
                }
            }
            g.inliers = rep.num_inliers;
            g.inlier_rms_sampson_px = if n > 0 {
                (s / n as f64).sqrt()
            } else {
                f64::NAN
            };
            if rep.num_inliers < min_corr {
                g.failure = Some(format!("only {} RANSAC inliers", rep.num_inliers));
            } else {
                g.f = Some(f);
            }
            g.inlier_mask = rep.inlier_mask;
        }
        Err(e) => g.failure = Some(e.to_string()),
    }
    g
}

/// The correspondences of pair `(a, b)` from the compact layout: as [`correspondences`].
///
/// Example: [the module's](crate::calibrate#example).
pub fn correspondences_in(view: &SubjectObservations, a: usize, b: usize) -> Correspondences {
    let mut out = Correspondences::default();
    for f in 0..view.num_frames() {
        for j in 0..view.num_keypoints() {
            if let (Some(pa), Some(pb)) = (view.pixel(a, f, j), view.pixel(b, f, j)) {
                out.x1.push(pa);
                out.x2.push(pb);
                out.source.push((f, j));
            }
        }
    }
    out
}

/// Stage 2: the correspondences and a RANSAC `F` of every camera pair `i < j`
/// (`report.pairs`, in that order; a pair that fails is a warning). The pairs are independent
/// (each RANSAC is seeded alone) and run in parallel. Returns the correspondences, in the
/// order of the pairs.
///
/// Example: [the module's](crate::calibrate::pipeline#example).
pub fn stage(
    cx: &super::pipeline::Context,
    view: &SubjectObservations,
    report: &mut super::pipeline::CalibrationReport,
) -> Vec<Correspondences> {
    use rayon::prelude::*;
    let n = cx.num_cameras();
    let pairs: Vec<(usize, usize)> = (0..n)
        .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
        .collect();
    let out: Vec<(PairGeometry, Correspondences)> = pairs
        .par_iter()
        .map(|&(i, j)| {
            let c = correspondences_in(view, i, j);
            let g = estimate_pair(
                i,
                j,
                &c,
                cx.sampson_threshold_px(i, j),
                cx.opts.min_correspondences,
                cx.opts.seed,
            );
            (g, c)
        })
        .collect();
    let mut corr = Vec::with_capacity(out.len());
    for (g, c) in out {
        if let Some(why) = &g.failure {
            report.warnings.push(format!(
                "pair {} - {}: {why}",
                report.cameras[g.i], report.cameras[g.j]
            ));
        }
        report.pairs.push(g);
        corr.push(c);
    }
    corr
}
