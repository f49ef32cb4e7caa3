//! Focal lengths with nothing known: principal points at the image centres (or where the user
//! puts them), square pixels,
//! focal lengths from the fundamental matrices (Bougnoux's formula per pair, fused by the
//! median), then refined jointly by the essential-matrix constraint (equal non-zero singular
//! values of `E = K_j^T F K_i`, Mendonça & Cipolla, CVPR 1999), which also covers cameras for
//! which no pair gives a valid Bougnoux estimate (a search over plausible fields of view).
//!
//! # Example
//!
//! Focal lengths that the user gives are kept as given (estimated ones: [the pairwise
//! example](crate::calibrate::pairwise#example)):
//!
//! ```
//! use gcpose::calibrate::intrinsics::{FocalEstimate, estimate_focals};
//! use gcpose::nalgebra::Vector2;
//!
//! let sizes = [[1920.0, 1080.0]; 2];
//! let centres = [Vector2::new(960.0, 540.0); 2];
//! let given: Vec<FocalEstimate> = estimate_focals(&[], &sizes, &centres, &[Some(1400.0), Some(1500.0)]);
//! assert_eq!((given[0].focal_px, given[1].focal_px, given[1].method), (1400.0, 1500.0, "given"));
//! assert!(given[0].bougnoux_median_px.is_none() && given[0].pair_estimates_px.is_empty());
//! ```

use super::pairwise::PairGeometry;
use crate::camera::Intrinsics;
use crate::geometry::essential::essential_from_fundamental;
use crate::geometry::focal::bougnoux;
use nalgebra::Vector2;
use serde::Serialize;

/// Focal lengths searched: from `0.25` to `4` times the larger image side (fields of view from
/// about 14° to 127° across that side).
///
/// Example: [the module's](crate::calibrate#example).
pub const FOCAL_RANGE: (f64, f64) = (0.25, 4.0);
const GRID: usize = 240;

/// The focal estimate of one camera.
///
/// Example: [the module's](crate::calibrate#example).
#[derive(Clone, Debug, Serialize)]
pub struct FocalEstimate {
    /// Camera index.
    pub camera: usize,
    /// The focal length after the joint essential-constraint refinement, px.
    pub focal_px: f64,
    /// Bougnoux estimates from the pairs that gave a valid one, px.
    pub pair_estimates_px: Vec<f64>,
    /// Median of `pair_estimates_px` (`None` when no pair gave one).
    pub bougnoux_median_px: Option<f64>,
    /// The range of focal lengths (px) over which the essential-constraint cost, the other
    /// cameras held, stays within twice its minimum: how well the pairwise geometry determines
    /// this focal length (a wide range means weakly determined).
    pub determined_range_px: [f64; 2],
    /// `given` (from the user), `bougnoux+essential`, or `essential_search` (no valid Bougnoux
    /// estimate: field-of-view search).
    pub method: &'static str,
}

/// The essential-constraint cost of one pair: `((s1 - s2) / (s1 + s2))²` of `E = K_j^T F K_i`.
fn pair_cost(g: &PairGeometry, f: &[f64], centres: &[Vector2<f64>]) -> f64 {
    let Some(fm) = g.f else { return 0.0 };
    let (ci, cj) = (centres[g.i], centres[g.j]);
    let ki = Intrinsics::new(f[g.i], ci.x, ci.y);
    let kj = Intrinsics::new(f[g.j], cj.x, cj.y);
    let mut s = essential_from_fundamental(&fm, &ki, &kj).singular_values();
    s.as_mut_slice().sort_by(|a, b| b.total_cmp(a));
    let r = (s[0] - s[1]) / (s[0] + s[1]).max(f64::MIN_POSITIVE);
    r * r
}

fn total_cost(pairs: &[PairGeometry], f: &[f64], centres: &[Vector2<f64>]) -> f64 {
    pairs.iter().map(|g| weighted_cost(g, f, centres)).sum()
}

fn weighted_cost(g: &PairGeometry, f: &[f64], centres: &[Vector2<f64>]) -> f64 {
    (g.inliers as f64).sqrt() * pair_cost(g, f, centres)
}

/// [`total_cost`] as camera `c`'s focal length varies, the others held: only the pairs of `c`
/// change, so the other pairs' terms are computed once. The sum runs over every pair in
/// order, so each value is bit for bit [`total_cost`]'s (the search and its results are those
/// of the exhaustive sum), at `2 / n` of its cost on an `n`-camera rig.
struct CameraCost<'a> {
    pairs: &'a [PairGeometry],
    centres: &'a [Vector2<f64>],
    camera: usize,
    terms: Vec<f64>,
}

impl<'a> CameraCost<'a> {
    fn new(pairs: &'a [PairGeometry], f: &[f64], centres: &'a [Vector2<f64>], c: usize) -> Self {
        let terms = pairs
            .iter()
            .map(|g| {
                if g.i == c || g.j == c {
                    0.0
                } else {
                    weighted_cost(g, f, centres)
                }
            })
            .collect();
        Self {
            pairs,
            centres,
            camera: c,
            terms,
        }
    }

    /// `total_cost` at `f` (which differs from the `f` of [`Self::new`] only at the camera).
    fn at(&self, f: &[f64]) -> f64 {
        let c = self.camera;
        self.pairs
            .iter()
            .zip(&self.terms)
            .map(|(g, &t)| {
                if g.i == c || g.j == c {
                    weighted_cost(g, f, self.centres)
                } else {
                    t
                }
            })
            .sum()
    }
}

/// Estimates every camera's focal length. `centres[c]` is camera `c`'s principal point (px)
/// and `given[c]` a known focal (from `--focal-px` or an intrinsics file) that is kept as is.
///
/// Example: [the module's](crate::calibrate#example).
pub fn estimate_focals(
    pairs: &[PairGeometry],
    sizes: &[[f64; 2]],
    centres: &[Vector2<f64>],
    given: &[Option<f64>],
) -> Vec<FocalEstimate> {
    let n = sizes.len();
    let mut per_cam: Vec<Vec<f64>> = vec![Vec::new(); n];
    for g in pairs {
        let Some(fm) = g.f else { continue };
        if let Some((fi, fj)) = bougnoux(&fm, &centres[g.i], &centres[g.j]) {
            for (c, v) in [(g.i, fi), (g.j, fj)] {
                let side = sizes[c][0].max(sizes[c][1]);
                if v >= FOCAL_RANGE.0 * side && v <= FOCAL_RANGE.1 * side {
                    per_cam[c].push(v);
                }
            }
        }
    }
    let medians: Vec<Option<f64>> = per_cam
        .iter()
        .map(|v| {
            let mut v = v.clone();
            v.sort_by(f64::total_cmp);
            (!v.is_empty()).then(|| {
                if v.len() % 2 == 1 {
                    v[v.len() / 2]
                } else {
                    0.5 * (v[v.len() / 2 - 1] + v[v.len() / 2])
                }
            })
        })
        .collect();
    let grid = |c: usize| -> Vec<f64> {
        let side = sizes[c][0].max(sizes[c][1]);
        let (lo, hi) = (FOCAL_RANGE.0 * side, FOCAL_RANGE.1 * side);
        (0..GRID)
            .map(|k| lo * (hi / lo).powf(k as f64 / (GRID - 1) as f64))
            .collect()
    };
    // Start: given, else the Bougnoux median, else the best common field of view.
    let mut f: Vec<f64> = (0..n)
        .map(|c| given[c].or(medians[c]).unwrap_or(f64::NAN))
        .collect();
    if f.iter().any(|v| v.is_nan()) {
        let side0 = sizes[0][0].max(sizes[0][1]);
        let best_ratio = grid(0)
            .into_iter()
            .map(|v| v / side0)
            .min_by(|a, b| {
                let fa: Vec<f64> = (0..n)
                    .map(|c| {
                        if f[c].is_nan() {
                            a * sizes[c][0].max(sizes[c][1])
                        } else {
                            f[c]
                        }
                    })
                    .collect();
                let fb: Vec<f64> = (0..n)
                    .map(|c| {
                        if f[c].is_nan() {
                            b * sizes[c][0].max(sizes[c][1])
                        } else {
                            f[c]
                        }
                    })
                    .collect();
                total_cost(pairs, &fa, centres).total_cmp(&total_cost(pairs, &fb, centres))
            })
            .expect("grid is not empty");
        for c in 0..n {
            if f[c].is_nan() {
                f[c] = best_ratio * sizes[c][0].max(sizes[c][1]);
            }
        }
    }
    // Coordinate descent: a log grid per camera, then a golden-section polish.
    for _sweep in 0..4 {
        for c in (0..n).filter(|&c| given[c].is_none()) {
            let mut trial = f.clone();
            let cost = CameraCost::new(pairs, &f, centres, c);
            let best = grid(c)
                .into_iter()
                .map(|v| {
                    trial[c] = v;
                    (v, cost.at(&trial))
                })
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .expect("grid is not empty");
            let step = (FOCAL_RANGE.1 / FOCAL_RANGE.0).powf(1.0 / (GRID - 1) as f64);
            let (mut a, mut b) = ((best.0 / step).ln(), (best.0 * step).ln());
            let g = 0.5 * (5f64.sqrt() - 1.0);
            for _ in 0..40 {
                let (x1, x2) = (b - g * (b - a), a + g * (b - a));
                trial[c] = x1.exp();
                let c1 = cost.at(&trial);
                trial[c] = x2.exp();
                let c2 = cost.at(&trial);
                if c1 < c2 { b = x2 } else { a = x1 }
            }
            f[c] = (0.5 * (a + b)).exp();
        }
    }
    (0..n)
        .map(|c| {
            let method = if given[c].is_some() {
                "given"
            } else if medians[c].is_some() {
                "bougnoux+essential"
            } else {
                "essential_search"
            };
            let cmin = total_cost(pairs, &f, centres);
            let mut trial = f.clone();
            let cost = CameraCost::new(pairs, &f, centres, c);
            let within: Vec<f64> = grid(c)
                .into_iter()
                .filter(|&v| {
                    trial[c] = v;
                    cost.at(&trial) <= 2.0 * cmin + 1e-12
                })
                .collect();
            let range = if given[c].is_some() || within.is_empty() {
                [f[c], f[c]]
            } else {
                [within[0].min(f[c]), within[within.len() - 1].max(f[c])]
            };
            FocalEstimate {
                camera: c,
                focal_px: f[c],
                pair_estimates_px: per_cam[c].clone(),
                bougnoux_median_px: medians[c],
                determined_range_px: range,
                method,
            }
        })
        .collect()
}

/// What stage 3 gives the initial rig: the focal lengths given per camera (`--focal-px`,
/// `--intrinsics`), the principal points, and the first intrinsics of every camera.
///
/// Example: [the module's](crate::calibrate::pipeline#example).
#[derive(Clone, Debug)]
pub struct FirstIntrinsics {
    /// The focal length given for each camera, px, if any.
    pub given: Vec<Option<f64>>,
    /// Principal points: the intrinsics', the user's, or the image centres.
    pub centres: Vec<Vector2<f64>>,
    /// The intrinsics: given, or the estimates of [`estimate_focals`] at `centres`.
    pub intrinsics: Vec<Intrinsics>,
}

/// Stage 3: the focal lengths from the pairs' `F` (`report.pairs`; estimates into
/// `report.focal`), unless given.
///
/// Example: [the module's](crate::calibrate::pipeline#example).
pub fn stage(
    cx: &super::pipeline::Context,
    report: &mut super::pipeline::CalibrationReport,
) -> FirstIntrinsics {
    let (n, opts, sizes) = (cx.num_cameras(), cx.opts, cx.sizes());
    let given: Vec<Option<f64>> = (0..n)
        .map(|c| opts.intrinsics.as_ref().map(|k| k[c].fx).or(opts.focal_px))
        .collect();
    let centres: Vec<Vector2<f64>> = (0..n)
        .map(|c| match (&opts.intrinsics, &opts.principal_points) {
            (Some(k), _) => Vector2::new(k[c].cx, k[c].cy),
            (None, Some(p)) => Vector2::new(p[c][0], p[c][1]),
            (None, None) => Vector2::new(sizes[c][0] / 2.0, sizes[c][1] / 2.0),
        })
        .collect();
    report.focal = estimate_focals(&report.pairs, sizes, &centres, &given);
    let intrinsics = (0..n)
        .map(|c| match &opts.intrinsics {
            Some(k) => k[c],
            None => Intrinsics::new(report.focal[c].focal_px, centres[c].x, centres[c].y),
        })
        .collect();
    FirstIntrinsics {
        given,
        centres,
        intrinsics,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The per-camera cost of the coordinate descent is the exhaustive sum bit for bit, at
    /// every trial focal length of every camera, on a 6-camera rig of 15 pairs (one without
    /// an `F`).
    #[test]
    fn the_camera_cost_is_the_total_cost_bit_for_bit() {
        let mut rng = ChaCha8Rng::seed_from_u64(16);
        let n = 6;
        let mut pairs = Vec::new();
        for i in 0..n {
            for j in i + 1..n {
                let f = Matrix3::from_fn(|_, _| rng.random_range(-1.0..1.0));
                pairs.push(PairGeometry {
                    i,
                    j,
                    correspondences: 100,
                    inliers: rng.random_range(30..100),
                    inlier_rms_sampson_px: 1.0,
                    f: if (i, j) == (1, 4) { None } else { Some(f) },
                    inlier_mask: Vec::new(),
                    failure: None,
                });
            }
        }
        let centres = vec![Vector2::new(500.0, 400.0); n];
        let f0: Vec<f64> = (0..n).map(|_| rng.random_range(500.0..2000.0)).collect();
        for c in 0..n {
            let cost = CameraCost::new(&pairs, &f0, &centres, c);
            let mut trial = f0.clone();
            for _ in 0..20 {
                trial[c] = rng.random_range(300.0..3000.0);
                let exhaustive = total_cost(&pairs, &trial, &centres);
                assert!(exhaustive > 0.0);
                assert_eq!(
                    cost.at(&trial).to_bits(),
                    exhaustive.to_bits(),
                    "camera {c}"
                );
            }
        }
    }
}
