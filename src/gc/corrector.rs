//! The Gröbner-basis corrector loss `L_GC` (paper eq. 25): weighted sums of GB-2 over a set
//! `S2` of camera pairs, GB-3 over triples `S3` and GB-4 over quadruples `S4`, and the choice
//! of those sets.
//!
//! Subsets: every pair, triple and quadruple when the rig has at most
//! [`CorrectorOptions::exhaustive_up_to`] cameras (6 by default: 15 pairs, 20 triples, 15
//! quadruples); above, a seeded uniform sample without repetition of
//! [`SubsetFamilyOptions::sample_size`] subsets per family (defaults 64 pairs, 64 triples, 32
//! quadruples), or all of them when there are fewer.
//!
//! Observations: per camera a slice of `Option<Vector2<f64>>` pixels, one per joint (all
//! cameras the same number of joints `J`); `None` is a missing detection. A joint enters the
//! residual of a subset only when every camera of the subset sees it. Pixels should be
//! undistorted ([`crate::camera::Camera::undistort_pixel`]): the residuals use the pinhole `P`.

use crate::gc::bilinear::Gb2;
use crate::gc::quadrilinear::Gb4;
use crate::gc::trilinear::Gb3;
use crate::gc::view::NormalizedCamera;
use crate::{Error, Result};
use nalgebra::{Matrix3x4, Vector2, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::HashSet;

/// Options of one family (pairs, triples or quadruples) of `L_GC`.
///
/// Example: [here](gc_loss#examples).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SubsetFamilyOptions {
    /// Whether the family enters `L_GC`. Default `true`.
    pub enabled: bool,
    /// Weight of the family in eq. 25 (the paper uses 1). Finite and `>= 0`.
    pub weight: f64,
    /// Number of sampled subsets when the rig is larger than
    /// [`CorrectorOptions::exhaustive_up_to`]. At least 1 when enabled.
    pub sample_size: usize,
}

/// Options of `L_GC` (paper eq. 25).
///
/// Example: [here](gc_loss#examples).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CorrectorOptions {
    /// GB-2 over pairs. Default: enabled, weight 1, 64 sampled pairs.
    pub pairs: SubsetFamilyOptions,
    /// GB-3 over triples. Default: enabled, weight 1, 64 sampled triples.
    pub triples: SubsetFamilyOptions,
    /// GB-4 over quadruples. Default: enabled, weight 1, 32 sampled quadruples (each costs
    /// about eight times a triple).
    pub quadruples: SubsetFamilyOptions,
    /// Rigs with at most this many cameras use every subset. Default 6.
    pub exhaustive_up_to: usize,
    /// Seed of the subset sampler. Default 0.
    pub seed: u64,
    /// The paper's stabilizing `ε` of eq. 16, added once per pair. Default `0` (finite,
    /// `>= 0`).
    pub epsilon: f64,
}

impl Default for CorrectorOptions {
    fn default() -> Self {
        let family = |sample_size| SubsetFamilyOptions {
            enabled: true,
            weight: 1.0,
            sample_size,
        };
        Self {
            pairs: family(64),
            triples: family(64),
            quadruples: family(32),
            exhaustive_up_to: 6,
            seed: 0,
            epsilon: 0.0,
        }
    }
}

impl CorrectorOptions {
    /// Checks every field; the message names the field at fault.
    ///
    /// Example: [here](gc_loss#examples).
    pub fn validate(&self) -> Result<()> {
        for (name, f) in [
            ("pairs", &self.pairs),
            ("triples", &self.triples),
            ("quadruples", &self.quadruples),
        ] {
            if !(f.weight.is_finite() && f.weight >= 0.0) {
                return Err(Error::Invalid(format!(
                    "corrector options: {name}.weight must be finite and >= 0, got {}",
                    f.weight
                )));
            }
            if f.enabled && f.sample_size == 0 {
                return Err(Error::Invalid(format!(
                    "corrector options: {name}.sample_size must be at least 1"
                )));
            }
        }
        if !(self.epsilon.is_finite() && self.epsilon >= 0.0) {
            return Err(Error::Invalid(format!(
                "corrector options: epsilon must be finite and >= 0, got {}",
                self.epsilon
            )));
        }
        Ok(())
    }
}

/// `C(n, k)`, saturating.
///
/// Example: [here](gc_loss#examples).
pub fn binomial(n: usize, k: usize) -> usize {
    if k > n {
        return 0;
    }
    let mut c: u128 = 1;
    for i in 0..k {
        c = c * (n - i) as u128 / (i + 1) as u128;
        if c > usize::MAX as u128 {
            return usize::MAX;
        }
    }
    c as usize
}

/// Every `K`-subset of `0..n`, each sorted, in lexicographic order.
///
/// Example: [here](gc_loss#examples).
pub fn all_subsets<const K: usize>(n: usize) -> Vec<[usize; K]> {
    let mut out = Vec::with_capacity(binomial(n, K));
    if K == 0 || K > n {
        return out;
    }
    let mut idx: [usize; K] = std::array::from_fn(|i| i);
    loop {
        out.push(idx);
        // Advance the rightmost index that can move.
        let Some(i) = (0..K).rev().find(|&i| idx[i] < n - K + i) else {
            return out;
        };
        idx[i] += 1;
        for j in i + 1..K {
            idx[j] = idx[j - 1] + 1;
        }
    }
}

/// The camera subsets of one family: [`all_subsets`] when `n <= exhaustive_up_to` or when
/// `sample_size >= C(n, K)`; otherwise `sample_size` distinct sorted subsets drawn uniformly
/// by a `ChaCha8Rng` seeded from `seed` and `K` (deterministic; in draw order).
///
/// Example: [here](gc_loss#examples).
pub fn camera_subsets<const K: usize>(
    n: usize,
    exhaustive_up_to: usize,
    sample_size: usize,
    seed: u64,
) -> Vec<[usize; K]> {
    if n <= exhaustive_up_to || sample_size >= binomial(n, K) {
        return all_subsets(n);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ (K as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15));
    let mut seen = HashSet::with_capacity(sample_size);
    let mut out = Vec::with_capacity(sample_size);
    let mut pool: Vec<usize> = (0..n).collect();
    while out.len() < sample_size {
        // Partial Fisher-Yates: the first K entries of the pool are a uniform K-subset.
        for i in 0..K {
            let j = rng.random_range(i..n);
            pool.swap(i, j);
        }
        let mut s: [usize; K] = std::array::from_fn(|i| pool[i]);
        s.sort_unstable();
        if seen.insert(s) {
            out.push(s);
        }
    }
    out
}

/// A rig's normalized cameras and normalized observations, ready for the GB residuals.
///
/// Example: [here](gc_loss#examples).
#[derive(Clone, Debug)]
pub struct NormalizedViews {
    /// Per camera `P̃ = N P` and `N`.
    pub cameras: Vec<NormalizedCamera>,
    /// Per camera, per joint, the normalized homogeneous point `m̃ = N (u, v, 1)` or `None`.
    pub points: Vec<Vec<Option<Vector3<f64>>>>,
}

impl NormalizedViews {
    /// From pixel camera matrices, image sizes `[w, h]` and per camera per joint optional
    /// (undistorted) pixels. `Err` when the counts do not match, a camera matrix is not finite,
    /// an image size is invalid or a pixel is not finite; the message names the camera and
    /// joint. Cameras that share a centre (the same camera twice) are not an error here: their
    /// subsets are counted as [`FamilyLoss::degenerate`] and left out of the losses.
    ///
    /// Example: [here](gc_loss#examples).
    pub fn new<P: AsRef<[Option<Vector2<f64>>]>>(
        cameras: &[Matrix3x4<f64>],
        image_sizes: &[[f64; 2]],
        pixels: &[P],
    ) -> Result<Self> {
        if image_sizes.len() != cameras.len() || pixels.len() != cameras.len() {
            return Err(Error::Invalid(format!(
                "GB residuals: {} cameras, {} image sizes and {} pixel lists",
                cameras.len(),
                image_sizes.len(),
                pixels.len()
            )));
        }
        let joints = pixels.first().map_or(0, |p| p.as_ref().len());
        let mut out = Self {
            cameras: Vec::with_capacity(cameras.len()),
            points: Vec::with_capacity(cameras.len()),
        };
        for (c, ((p, size), px)) in cameras.iter().zip(image_sizes).zip(pixels).enumerate() {
            // A NaN matrix would make every subset it is in "degenerate" and be skipped silently.
            if !p.iter().all(|v| v.is_finite()) {
                return Err(Error::Invalid(format!(
                    "camera {c}: its camera matrix is not finite"
                )));
            }
            let cam = NormalizedCamera::new(p, *size)
                .map_err(|e| Error::Invalid(format!("camera {c}: {e}")))?;
            let px = px.as_ref();
            if px.len() != joints {
                return Err(Error::Invalid(format!(
                    "camera {c}: {} joints, camera 0 has {joints}",
                    px.len()
                )));
            }
            let mut pts = Vec::with_capacity(joints);
            for (j, x) in px.iter().enumerate() {
                pts.push(match x {
                    Some(x) if x.x.is_finite() && x.y.is_finite() => {
                        Some(cam.normalization.point(x))
                    }
                    Some(x) => {
                        return Err(Error::Invalid(format!(
                            "camera {c}, joint {j}: pixel ({}, {}) is not finite",
                            x.x, x.y
                        )));
                    }
                    None => None,
                });
            }
            out.cameras.push(cam);
            out.points.push(pts);
        }
        Ok(out)
    }

    /// Number of joints `J`.
    ///
    /// Example: [here](gc_loss#examples).
    pub fn joints(&self) -> usize {
        self.points.first().map_or(0, Vec::len)
    }

    /// The normalized points of the joints seen by every camera of `subset`, with the joint
    /// index.
    ///
    /// Example: [here](gc_loss#examples).
    pub fn joints_seen_by<const K: usize>(
        &self,
        subset: &[usize; K],
    ) -> impl Iterator<Item = (usize, [&Vector3<f64>; K])> + '_ {
        let subset = *subset;
        (0..self.joints()).filter_map(move |j| {
            let mut m: [&Vector3<f64>; K] = [&ZERO; K];
            for (k, &c) in subset.iter().enumerate() {
                m[k] = self.points[c][j].as_ref()?;
            }
            Some((j, m))
        })
    }

    fn p<const K: usize>(&self, subset: &[usize; K]) -> [&Matrix3x4<f64>; K] {
        subset.map(|c| &self.cameras[c].p)
    }
}

static ZERO: Vector3<f64> = Vector3::new(0.0, 0.0, 0.0);

/// The losses of one family over its subsets.
///
/// Example: [here](gc_loss#examples).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FamilyLoss {
    /// `Σ_subsets Σ_j ||R_k(j)||²` (unweighted).
    pub joint_sum: f64,
    /// The per-subset terms that are not per joint: for pairs `Σ (det F / ||F||³)² + ε`.
    pub subset_terms: f64,
    /// Subsets evaluated (those with at least one joint seen by all their cameras).
    pub subsets: usize,
    /// Subsets skipped because their tensor vanishes (for example two cameras with one
    /// centre).
    pub degenerate: usize,
    /// `(subset, joint)` terms in `joint_sum`.
    pub joint_terms: usize,
}

impl FamilyLoss {
    /// The family's contribution to eq. 25 before weighting: `joint_sum + subset_terms`.
    ///
    /// Example: [here](gc_loss#examples).
    pub fn loss(&self) -> f64 {
        self.joint_sum + self.subset_terms
    }

    /// The mean per joint loss `joint_sum / joint_terms`; `None` without terms.
    ///
    /// Example: [here](gc_loss#examples).
    pub fn mean_per_joint(&self) -> Option<f64> {
        (self.joint_terms > 0).then(|| self.joint_sum / self.joint_terms as f64)
    }
}

/// `L_GC` and its parts.
///
/// Example: [here](gc_loss#examples).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GcReport {
    /// `L_GC = w2 L_pairs + w3 L_triples + w4 L_quadruples` (eq. 25), enabled families only.
    pub total: f64,
    /// GB-2 over `S2`.
    pub pairs: FamilyLoss,
    /// GB-3 over `S3`.
    pub triples: FamilyLoss,
    /// GB-4 over `S4`.
    pub quadruples: FamilyLoss,
}

/// One family's loss: for each subset build the per subset evaluator (`Err` = degenerate,
/// skipped), add `joint` over the joints seen by all its cameras and, when there was at least
/// one, `subset_term`.
fn family_loss<const K: usize, G>(
    views: &NormalizedViews,
    subsets: &[[usize; K]],
    build: impl Fn([&Matrix3x4<f64>; K]) -> Result<G>,
    joint: impl Fn(&G, [&Vector3<f64>; K]) -> f64,
    subset_term: impl Fn(&G) -> f64,
) -> FamilyLoss {
    let mut out = FamilyLoss::default();
    for s in subsets {
        let Ok(gb) = build(views.p(s)) else {
            out.degenerate += 1;
            continue;
        };
        let before = out.joint_terms;
        for (_, m) in views.joints_seen_by(s) {
            out.joint_sum += joint(&gb, m);
            out.joint_terms += 1;
        }
        if out.joint_terms > before {
            out.subsets += 1;
            out.subset_terms += subset_term(&gb);
        }
    }
    out
}

/// GB-2 (eq. 16) summed over `subsets`: `Σ_j r(j)²` plus `r_det² + ε` per pair.
///
/// Example: [here](gc_loss#examples).
pub fn pairs_loss(views: &NormalizedViews, subsets: &[[usize; 2]], epsilon: f64) -> FamilyLoss {
    family_loss(
        views,
        subsets,
        |[p1, p2]| Gb2::new(p1, p2),
        |gb, [m1, m2]| gb.residual(m1, m2).powi(2),
        |gb| gb.det_residual().powi(2) + epsilon,
    )
}

/// GB-3 (eq. 20) summed over `subsets`.
///
/// Example: [here](gc_loss#examples).
pub fn triples_loss(views: &NormalizedViews, subsets: &[[usize; 3]]) -> FamilyLoss {
    family_loss(
        views,
        subsets,
        Gb3::new,
        |gb, m| gb.residuals(m).norm_squared(),
        |_| 0.0,
    )
}

/// GB-4 (eq. 24) summed over `subsets`.
///
/// Example: [here](gc_loss#examples).
pub fn quadruples_loss(views: &NormalizedViews, subsets: &[[usize; 4]]) -> FamilyLoss {
    family_loss(
        views,
        subsets,
        Gb4::new,
        |gb, m| gb.residuals(m).norm_squared(),
        |_| 0.0,
    )
}

/// `L_GC` (paper eq. 25) over the subsets chosen by `options`.
///
/// # Examples
///
/// ```
/// use gcpose::gc::corrector::{
///     CorrectorOptions, FamilyLoss, GbMeans, GcReport, NormalizedViews, SubsetFamilyOptions,
///     all_subsets, binomial, camera_subsets, gc_loss, mean_gb_losses, pairs_loss, quadruples_loss,
///     triples_loss,
/// };
/// use gcpose::nalgebra::{Matrix3x4, Vector2, Vector3};
/// use gcpose::rigs::{Lens, ring};
/// let lens = Lens { image_size: [1000.0, 1000.0], focal_px: 1150.0 };
/// let rig = ring(4, 5.0, 1.5, &Vector3::new(0.0, 0.0, 1.0), &lens)?;
/// let joints: Vec<Vector3<f64>> =
///     (0..17).map(|j| Vector3::new(0.02 * j as f64, 0.1, 0.1 * j as f64)).collect();
/// let p: Vec<Matrix3x4<f64>> = rig.cameras.iter().map(|c| c.projection_matrix()).collect();
/// let sizes = vec![[1000.0, 1000.0]; 4];
/// // `shift` px down in camera 0 only.
/// let pixels = |shift: f64| -> Vec<Vec<Option<Vector2<f64>>>> {
///     let d = |k: usize| Vector2::new(0.0, if k == 0 { shift } else { 0.0 });
///     rig.cameras
///         .iter()
///         .enumerate()
///         .map(|(k, c)| joints.iter().map(|x| Some(c.project(x) + d(k))).collect())
///         .collect()
/// };
/// let opts = CorrectorOptions::default();
/// let exact = gc_loss(&NormalizedViews::new(&p, &sizes, &pixels(0.0))?, &opts)?;
/// // Camera 0's detections 5 px lower: off the epipolar lines (the ring's are near
/// // horizontal).
/// let moved = gc_loss(&NormalizedViews::new(&p, &sizes, &pixels(5.0))?, &opts)?;
/// assert_eq!(exact.pairs.joint_terms, 6 * 17);
/// assert!(exact.pairs.joint_sum < 1e-18 && moved.pairs.joint_sum > 1e-8);
/// assert!(exact.total < moved.total);
/// assert!(opts.validate().is_ok());
/// let bad = CorrectorOptions { pairs: SubsetFamilyOptions { weight: -1.0, ..opts.pairs }, ..opts };
/// assert!(bad.validate().is_err());
/// // The subsets: every one of a small rig, a seeded sample of a large one.
/// assert_eq!((binomial(4, 2), binomial(4, 3), binomial(4, 4)), (6, 4, 1));
/// assert_eq!(all_subsets::<3>(4), vec![[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]]);
/// let sampled = camera_subsets::<2>(20, 6, 10, 7);
/// assert_eq!(sampled.len(), 10);
/// assert!(sampled.iter().all(|s| s[0] < s[1] && s[1] < 20));
/// assert_eq!(sampled, camera_subsets::<2>(20, 6, 10, 7)); // seeded
/// // The families one by one add up to `L_GC` (each of weight 1).
/// let views = NormalizedViews::new(&p, &sizes, &pixels(5.0))?;
/// assert_eq!(views.joints(), 17);
/// assert_eq!(views.joints_seen_by(&[0, 1, 2]).count(), 17);
/// let pairs: FamilyLoss = pairs_loss(&views, &all_subsets::<2>(4), opts.epsilon);
/// let triples = triples_loss(&views, &all_subsets::<3>(4));
/// let quads = quadruples_loss(&views, &all_subsets::<4>(4));
/// let report: GcReport = moved;
/// assert!((pairs.loss() + triples.loss() + quads.loss() - report.total).abs() < 1e-12 * report.total);
/// assert!((pairs.mean_per_joint().unwrap() - pairs.joint_sum / 102.0).abs() < 1e-18);
/// // `gcpose check`'s figures: the per family means over every subset.
/// let means: GbMeans = mean_gb_losses(&p, &sizes, &pixels(5.0))?;
/// assert!((means.gb2.unwrap() - pairs.mean_per_joint().unwrap()).abs() < 1e-12);
/// assert!(means.gb3.unwrap() > 0.0 && means.families[2].joint_terms == 17);
/// # Ok::<(), gcpose::Error>(())
/// ```
///
/// `gcpose check` reports the per family means ([`mean_gb_losses`]); the bundle adjustment
/// minimizes the same residuals as families ([`crate::solve::GcOptions`],
/// `tests/solve_gc.rs`).
pub fn gc_loss(views: &NormalizedViews, options: &CorrectorOptions) -> Result<GcReport> {
    options.validate()?;
    let n = views.cameras.len();
    let (e, seed) = (options.exhaustive_up_to, options.seed);
    let mut report = GcReport::default();
    if options.pairs.enabled {
        let s = camera_subsets::<2>(n, e, options.pairs.sample_size, seed);
        report.pairs = pairs_loss(views, &s, options.epsilon);
        report.total += options.pairs.weight * report.pairs.loss();
    }
    if options.triples.enabled {
        let s = camera_subsets::<3>(n, e, options.triples.sample_size, seed);
        report.triples = triples_loss(views, &s);
        report.total += options.triples.weight * report.triples.loss();
    }
    if options.quadruples.enabled {
        let s = camera_subsets::<4>(n, e, options.quadruples.sample_size, seed);
        report.quadruples = quadruples_loss(views, &s);
        report.total += options.quadruples.weight * report.quadruples.loss();
    }
    Ok(report)
}

/// Mean per joint GB losses of a rig on detections, for `gcpose check`.
///
/// Example: [here](gc_loss#examples).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GbMeans {
    /// Mean of `r(j)²` (GB-2, eq. 16 without the determinant term) over every pair and every
    /// joint seen by both cameras; `None` without such terms.
    pub gb2: Option<f64>,
    /// Mean of `||R3(j)||²` (eq. 20) over every triple and joint seen by all three.
    pub gb3: Option<f64>,
    /// Mean of `||R4(j)||²` (eq. 24) over every quadruple and joint seen by all four.
    pub gb4: Option<f64>,
    /// The full per family sums and counts.
    pub families: [FamilyLoss; 3],
}

/// The mean per joint GB-2, GB-3 and GB-4 losses over ALL pairs, triples and quadruples of a
/// rig (cost grows as `C(n, 4)`), from pixel camera matrices, image sizes `[w, h]` and per
/// camera per joint optional undistorted pixels. Residuals are evaluated in the normalized
/// coordinates of [`crate::gc::view`], so the numbers are comparable between rigs with the
/// same image sizes.
///
/// Example: [here](gc_loss#examples).
pub fn mean_gb_losses<P: AsRef<[Option<Vector2<f64>>]>>(
    cameras: &[Matrix3x4<f64>],
    image_sizes: &[[f64; 2]],
    pixels: &[P],
) -> Result<GbMeans> {
    let views = NormalizedViews::new(cameras, image_sizes, pixels)?;
    let n = cameras.len();
    let families = [
        pairs_loss(&views, &all_subsets::<2>(n), 0.0),
        triples_loss(&views, &all_subsets::<3>(n)),
        quadruples_loss(&views, &all_subsets::<4>(n)),
    ];
    Ok(GbMeans {
        gb2: families[0].mean_per_joint(),
        gb3: families[1].mean_per_joint(),
        gb4: families[2].mean_per_joint(),
        families,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Camera, Intrinsics};
    use crate::gc::testing::{person_cloud, random_generic_cameras, random_point, realistic_rig};
    use crate::gc::view::ImageNormalization;
    use crate::numdiff::assert_jacobian;
    use nalgebra::{DMatrix, DVector, SMatrix, SVector};
    use proptest::prelude::*;

    #[test]
    fn all_subsets_up_to_six_cameras() {
        for n in 0..=6 {
            let s2 = camera_subsets::<2>(n, 6, 1, 0);
            let s3 = camera_subsets::<3>(n, 6, 1, 0);
            let s4 = camera_subsets::<4>(n, 6, 1, 0);
            assert_eq!(s2.len(), binomial(n, 2));
            assert_eq!(s3.len(), binomial(n, 3));
            assert_eq!(s4.len(), binomial(n, 4));
            for w in s3.windows(2) {
                assert!(w[0] < w[1], "lexicographic and distinct");
            }
            assert!(
                s4.iter()
                    .all(|s| s.windows(2).all(|p| p[0] < p[1]) && s[3] < n)
            );
        }
        assert_eq!(
            all_subsets::<2>(4),
            vec![[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]]
        );
        assert_eq!(binomial(30, 4), 27405);
    }

    #[test]
    fn sampled_subsets_are_deterministic_distinct_and_of_the_requested_size() {
        let a = camera_subsets::<3>(12, 6, 50, 7);
        let b = camera_subsets::<3>(12, 6, 50, 7);
        let c = camera_subsets::<3>(12, 6, 50, 8);
        assert_eq!(a.len(), 50);
        assert_eq!(a, b);
        assert_ne!(a, c);
        let set: HashSet<_> = a.iter().collect();
        assert_eq!(set.len(), 50);
        assert!(a.iter().all(|s| s[0] < s[1] && s[1] < s[2] && s[2] < 12));
        // Asking for more than exist gives all of them.
        assert_eq!(camera_subsets::<4>(8, 6, 1000, 1).len(), binomial(8, 4));
        // Pairs and quadruples of one seed are drawn from different streams.
        assert_eq!(camera_subsets::<4>(20, 6, 32, 3).len(), 32);
    }

    #[test]
    fn options_validate() {
        assert!(CorrectorOptions::default().validate().is_ok());
        let mut o = CorrectorOptions::default();
        o.triples.weight = -1.0;
        let e = o.validate().expect_err("negative weight");
        assert!(e.to_string().contains("triples.weight"));
        let mut o = CorrectorOptions::default();
        o.quadruples.sample_size = 0;
        assert!(o.validate().is_err());
        o.quadruples.enabled = false;
        assert!(o.validate().is_ok());
        let o = CorrectorOptions {
            epsilon: f64::NAN,
            ..CorrectorOptions::default()
        };
        assert!(o.validate().is_err());
    }

    /// Pixels of `points` in every camera, with the listed (camera, joint) detections
    /// missing.
    fn detections(
        rig: &[Camera],
        points: &[Vector3<f64>],
        missing: &[(usize, usize)],
    ) -> Vec<Vec<Option<Vector2<f64>>>> {
        rig.iter()
            .enumerate()
            .map(|(c, cam)| {
                points
                    .iter()
                    .enumerate()
                    .map(|(j, x)| (!missing.contains(&(c, j))).then(|| cam.project(x)))
                    .collect()
            })
            .collect()
    }

    #[test]
    fn mean_losses_vanish_on_exact_detections_skip_missing_joints_and_see_errors() {
        let rig = realistic_rig(5, 0x6c1);
        let points = person_cloud(17, 0x6c2);
        let p: Vec<_> = rig.iter().map(Camera::projection_matrix).collect();
        let sizes: Vec<_> = rig.iter().map(|c| c.image_size).collect();
        let missing = [(0, 3), (2, 3), (4, 10)];
        let det = detections(&rig, &points, &missing);
        let means = mean_gb_losses(&p, &sizes, &det).expect("valid input");
        for (k, m) in [means.gb2, means.gb3, means.gb4].into_iter().enumerate() {
            let m = m.expect("terms");
            assert!(m < 1e-20, "GB-{} mean {m}", k + 2);
        }
        // Joint 3 is missing in cameras 0 and 2, joint 10 in camera 4: count the terms.
        let seen = |s: &[usize]| {
            (0..17)
                .filter(|&j| s.iter().all(|&c| !missing.contains(&(c, j))))
                .count()
        };
        let expect2: usize = all_subsets::<2>(5).iter().map(|s| seen(s)).sum();
        let expect4: usize = all_subsets::<4>(5).iter().map(|s| seen(s)).sum();
        assert_eq!(means.families[0].joint_terms, expect2);
        assert_eq!(means.families[2].joint_terms, expect4);
        assert_eq!(means.families[1].subsets, 10);
        // A camera whose focal length is 10% off makes every family clearly nonzero.
        let mut wrong = rig.clone();
        wrong[1].intrinsics.fx *= 1.1;
        let pw: Vec<_> = wrong.iter().map(Camera::projection_matrix).collect();
        let bad = mean_gb_losses(&pw, &sizes, &det).expect("valid input");
        for m in [bad.gb2, bad.gb3, bad.gb4] {
            assert!(m.expect("terms") > 1e-9, "{bad:?}");
        }
        // Bad input is an error naming the camera.
        let mut det_bad = det.clone();
        det_bad[2][0] = Some(Vector2::new(f64::NAN, 1.0));
        let e = mean_gb_losses(&p, &sizes, &det_bad).expect_err("NaN pixel");
        assert!(e.to_string().contains("camera 2, joint 0"), "{e}");
        let e = mean_gb_losses(&p, &sizes[..4], &det).expect_err("counts");
        assert!(e.to_string().contains("4 image sizes"), "{e}");
    }

    #[test]
    fn gc_loss_weights_and_disables_families() {
        let rig = realistic_rig(8, 0x6c3);
        let points = person_cloud(10, 0x6c4);
        let p: Vec<_> = rig.iter().map(Camera::projection_matrix).collect();
        let sizes: Vec<_> = rig.iter().map(|c| c.image_size).collect();
        let mut det = detections(&rig, &points, &[]);
        for (j, d) in det[3].iter_mut().enumerate() {
            *d = d.map(|x| x + Vector2::new(2.0 * (j as f64).sin(), 3.0));
        }
        let views = NormalizedViews::new(&p, &sizes, &det).expect("valid");
        let opts = CorrectorOptions {
            pairs: SubsetFamilyOptions {
                enabled: true,
                weight: 2.0,
                sample_size: 10,
            },
            triples: SubsetFamilyOptions {
                enabled: true,
                weight: 0.5,
                sample_size: 12,
            },
            quadruples: SubsetFamilyOptions {
                enabled: false,
                weight: 1.0,
                sample_size: 5,
            },
            epsilon: 1e-9,
            ..CorrectorOptions::default()
        };
        let r = gc_loss(&views, &opts).expect("valid");
        assert_eq!(r.pairs.subsets, 10);
        assert_eq!(r.triples.subsets, 12);
        assert_eq!(r.quadruples, FamilyLoss::default());
        assert!(r.pairs.subset_terms >= 10.0 * 1e-9);
        let total = 2.0 * r.pairs.loss() + 0.5 * r.triples.loss();
        assert!((r.total - total).abs() <= 1e-15 * total);
        assert!(r.triples.joint_sum > 0.0);
    }

    #[test]
    fn normalization_keeps_the_zero_set() {
        // The same residuals in pixels (N = I) and normalized: both vanish on exact
        // projections, both are clearly nonzero off them.
        let rig = realistic_rig(4, 0x6c5);
        let x = Vector3::new(0.1, -0.4, 0.05);
        let px: Vec<Vector2<f64>> = rig.iter().map(|c| c.project(&x)).collect();
        let mut off = px.clone();
        off[2] += Vector2::new(0.0, 4.0);
        for norm in [false, true] {
            let n: Vec<ImageNormalization> = rig
                .iter()
                .map(|c| {
                    if norm {
                        ImageNormalization::from_image_size(c.image_size).expect("size")
                    } else {
                        ImageNormalization::identity()
                    }
                })
                .collect();
            let p: Vec<Matrix3x4<f64>> = rig
                .iter()
                .zip(&n)
                .map(|(c, n)| n.projection(&c.projection_matrix()))
                .collect();
            let m = |v: &[Vector2<f64>]| -> Vec<Vector3<f64>> {
                v.iter().zip(&n).map(|(x, n)| n.point(x)).collect()
            };
            let (me, mo) = (m(&px), m(&off));
            let g2 = Gb2::new(&p[1], &p[2]).expect("generic");
            let g3 = Gb3::new([&p[0], &p[1], &p[2]]).expect("generic");
            let g4 = Gb4::new([&p[0], &p[1], &p[2], &p[3]]).expect("generic");
            // Each residual relative to the product of the point norms (its natural scale).
            let s2 = me[1].norm() * me[2].norm();
            let s3 = s2 * me[0].norm();
            let s4 = s3 * me[3].norm();
            let tol = 1e-9;
            assert!(g2.residual(&me[1], &me[2]).abs() < tol * s2, "norm {norm}");
            assert!(
                g3.residuals([&me[0], &me[1], &me[2]]).norm() < tol * s3,
                "norm {norm}"
            );
            assert!(
                g4.residuals([&me[0], &me[1], &me[2], &me[3]]).norm() < tol * s4,
                "norm {norm}"
            );
            // 4 px off: many orders of magnitude above the value at the exact projections, in
            // both coordinate systems.
            let exact = [
                g2.residual(&me[1], &me[2]).abs(),
                g3.residuals([&me[0], &me[1], &me[2]]).norm(),
                g4.residuals([&me[0], &me[1], &me[2], &me[3]]).norm(),
            ];
            let offr = [
                g2.residual(&mo[1], &mo[2]).abs(),
                g3.residuals([&mo[0], &mo[1], &mo[2]]).norm(),
                g4.residuals([&mo[0], &mo[1], &mo[2], &mo[3]]).norm(),
            ];
            for k in 0..3 {
                assert!(
                    offr[k] > 1e6 * exact[k].max(1e-300),
                    "GB-{} norm {norm}",
                    k + 2
                );
            }
            if norm {
                // Only after normalization is a 4 px error a sizeable fraction of the scale.
                for (k, sk) in [s2, s3, s4].into_iter().enumerate() {
                    assert!(offr[k] > 1e-4 * sk, "GB-{}: {} vs {sk}", k + 2, offr[k]);
                }
            }
        }
    }

    /// Smallest singular value of the partially symbolic matrix `P_(σ, j)` of eq. 4 (each
    /// camera scaled to unit Frobenius norm, each point to unit length).
    fn sigma_min(p: &[Matrix3x4<f64>], m: &[Vector3<f64>]) -> f64 {
        let k = p.len();
        let mut a = DMatrix::zeros(3 * k, 4 + k);
        for (i, (pi, mi)) in p.iter().zip(m).enumerate() {
            a.view_mut((3 * i, 0), (3, 4)).copy_from(&(pi / pi.norm()));
            a.view_mut((3 * i, 4 + i), (3, 1))
                .copy_from(&mi.normalize());
        }
        a.singular_values().min()
    }

    #[test]
    fn residuals_vanish_together_with_the_smallest_singular_value_of_eq_4() {
        // Exact projections plus perturbations of size 10^-1 ... 10^-9, and unrelated points:
        // the residual norm and σ_min(P_(σ, j)) are proportional within a factor 10^3 either
        // way over nine decades (criterion fixed before looking at the data), so one is small
        // exactly when the other is.
        let mut rng = ChaCha8Rng::seed_from_u64(0x6c6);
        for _ in 0..5 {
            let p: [Matrix3x4<f64>; 4] = random_generic_cameras(&mut rng);
            let g2 = Gb2::new(&p[0], &p[1]).expect("generic");
            let g3 = Gb3::new([&p[0], &p[1], &p[2]]).expect("generic");
            let g4 = Gb4::new([&p[0], &p[1], &p[2], &p[3]]).expect("generic");
            let x = random_point(&mut rng);
            let exact = p.map(|pk| (pk * x).normalize());
            let dir: [Vector3<f64>; 4] =
                std::array::from_fn(|_| Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0)));
            let mut cases: Vec<[Vector3<f64>; 4]> = (1..=9)
                .map(|e| {
                    let d = 10f64.powi(-e);
                    std::array::from_fn(|k| (exact[k] + dir[k] * d).normalize())
                })
                .collect();
            cases.push(std::array::from_fn(|_| {
                Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0)).normalize()
            }));
            for m in &cases {
                let r = [
                    g2.residual(&m[0], &m[1]).abs(),
                    g3.residuals([&m[0], &m[1], &m[2]]).norm(),
                    g4.residuals([&m[0], &m[1], &m[2], &m[3]]).norm(),
                ];
                for (k, rk) in r.iter().enumerate() {
                    let s = sigma_min(&p[..k + 2], &m[..k + 2]);
                    let ratio = rk / s;
                    assert!(
                        (1e-3..1e3).contains(&ratio),
                        "GB-{}: residual {rk:.3e}, σ_min {s:.3e}",
                        k + 2
                    );
                }
            }
            // And at the exact projections both are at rounding level.
            assert!(sigma_min(&p, &exact) < 1e-14);
            assert!(
                g4.residuals([&exact[0], &exact[1], &exact[2], &exact[3]])
                    .norm()
                    < 1e-14
            );
        }
    }

    /// Perturbs camera parameters `[δr, t, fx, fy, cx, cy, skew]` as in
    /// `Camera::projection_matrix_jacobian`.
    fn perturbed(cam: &Camera, d: &[f64]) -> Camera {
        let mut c = cam.clone();
        c.pose = c.pose.plus(
            &Vector3::new(d[0], d[1], d[2]),
            &Vector3::new(d[3], d[4], d[5]),
        );
        let mut k = c.intrinsics.to_array();
        for j in 0..5 {
            k[j] += d[6 + j];
        }
        c.intrinsics = Intrinsics::from_array(&k);
        c
    }

    /// A realistic rig of `K` cameras, one joint seen with a few px of error (normalized
    /// points), `dP̃/dθ` of every camera, and `θ -> P̃(θ)` for all `11 K` parameters.
    struct ParameterSetup<const K: usize> {
        rig: Vec<Camera>,
        m: [Vector3<f64>; K],
        dp: Vec<[Matrix3x4<f64>; 11]>,
    }

    impl<const K: usize> ParameterSetup<K> {
        fn new(seed: u64) -> Self {
            let rig = realistic_rig(K, seed);
            let x = Vector3::new(0.2, -0.5, 0.1);
            let n: Vec<ImageNormalization> = rig
                .iter()
                .map(|c| ImageNormalization::from_image_size(c.image_size).expect("size"))
                .collect();
            let m = std::array::from_fn(|k| {
                n[k].point(&(rig[k].project(&x) + Vector2::new(1.5 * k as f64 - 1.0, 0.7)))
            });
            let dp = rig
                .iter()
                .zip(&n)
                .map(|(c, n)| n.camera_derivatives(c))
                .collect();
            Self { rig, m, dp }
        }

        /// `P̃` of every camera after perturbing the parameters by `d`.
        fn p(&self, d: &DVector<f64>) -> [Matrix3x4<f64>; K] {
            std::array::from_fn(|k| {
                let c = perturbed(&self.rig[k], &d.as_slice()[11 * k..11 * k + 11]);
                NormalizedCamera::from_camera(&c).expect("valid").p
            })
        }

        fn dp(&self) -> [&[Matrix3x4<f64>; 11]; K] {
            std::array::from_fn(|k| &self.dp[k])
        }

        fn m(&self) -> [&Vector3<f64>; K] {
            std::array::from_fn(|k| &self.m[k])
        }
    }

    fn stack<const R: usize, const K: usize>(jac: &[SMatrix<f64, R, 11>; K]) -> DMatrix<f64> {
        let mut a = DMatrix::zeros(R, 11 * K);
        for (k, jk) in jac.iter().enumerate() {
            a.view_mut((0, 11 * k), (R, 11)).copy_from(jk);
        }
        a
    }

    #[test]
    fn camera_parameter_jacobians_match_central_differences() {
        // GB-2 (joint and determinant terms).
        let s = ParameterSetup::<2>::new(0x6c7);
        let [p1, p2] = s.p(&DVector::zeros(22));
        let gb = Gb2::new(&p1, &p2).expect("generic");
        let mut jac = [SMatrix::<f64, 1, 11>::zeros(); 2];
        let [m1, m2] = s.m();
        let r = gb.residual_and_jacobian(m1, m2, s.dp(), &mut jac);
        assert!(r.abs() > 1e-6);
        let f = |d: &DVector<f64>| {
            let [p1, p2] = s.p(d);
            DVector::from_element(1, Gb2::new(&p1, &p2).expect("generic").residual(m1, m2))
        };
        assert_jacobian(f, &DVector::zeros(22), &stack(&jac), 1e-6);
        let mut jd = [SMatrix::<f64, 1, 11>::zeros(); 2];
        gb.det_residual_and_jacobian(s.dp(), &mut jd);
        assert!(
            jd.iter().all(|j| j.amax() < 1e-12),
            "d det F / dθ is identically zero"
        );

        // GB-3.
        let s = ParameterSetup::<3>::new(0x6c8);
        let p = s.p(&DVector::zeros(33));
        let gb = Gb3::new([&p[0], &p[1], &p[2]]).expect("generic");
        let mut r = SVector::<f64, 9>::zeros();
        let mut jac = [SMatrix::<f64, 9, 11>::zeros(); 3];
        gb.residuals_and_jacobian(s.m(), s.dp(), &mut r, &mut jac);
        assert!(r.norm() > 1e-6);
        let f = |d: &DVector<f64>| {
            let p = s.p(d);
            let g = Gb3::new([&p[0], &p[1], &p[2]]).expect("generic");
            DVector::from_column_slice(g.residuals(s.m()).as_slice())
        };
        assert_jacobian(f, &DVector::zeros(33), &stack(&jac), 1e-6);

        // GB-4.
        let s = ParameterSetup::<4>::new(0x6c9);
        let p = s.p(&DVector::zeros(44));
        let gb = Gb4::new([&p[0], &p[1], &p[2], &p[3]]).expect("generic");
        let mut r = SVector::<f64, 81>::zeros();
        let mut jac = [SMatrix::<f64, 81, 11>::zeros(); 4];
        gb.residuals_and_jacobian(s.m(), s.dp(), &mut r, &mut jac);
        assert!(r.norm() > 1e-6);
        let f = |d: &DVector<f64>| {
            let p = s.p(d);
            let g = Gb4::new([&p[0], &p[1], &p[2], &p[3]]).expect("generic");
            DVector::from_column_slice(g.residuals(s.m()).as_slice())
        };
        assert_jacobian(f, &DVector::zeros(44), &stack(&jac), 1e-6);
    }

    #[test]
    fn pixel_camera_entry_jacobian_matches_central_differences() {
        // d R4 / d P (the 12 entries of each pixel camera matrix, through P̃ = N P).
        let s = ParameterSetup::<4>::new(0x6ca);
        let n: Vec<ImageNormalization> = s
            .rig
            .iter()
            .map(|c| ImageNormalization::from_image_size(c.image_size).expect("size"))
            .collect();
        let pix: Vec<Matrix3x4<f64>> = s.rig.iter().map(Camera::projection_matrix).collect();
        let de: Vec<[Matrix3x4<f64>; 12]> = n.iter().map(|n| n.entry_derivatives()).collect();
        let pt: Vec<Matrix3x4<f64>> = pix.iter().zip(&n).map(|(p, n)| n.projection(p)).collect();
        let gb = Gb4::new([&pt[0], &pt[1], &pt[2], &pt[3]]).expect("generic");
        let mut r = SVector::<f64, 81>::zeros();
        let mut jac = [SMatrix::<f64, 81, 12>::zeros(); 4];
        gb.residuals_and_jacobian(s.m(), [&de[0], &de[1], &de[2], &de[3]], &mut r, &mut jac);
        let mut a = DMatrix::zeros(81, 48);
        for (k, jk) in jac.iter().enumerate() {
            a.view_mut((0, 12 * k), (81, 12)).copy_from(jk);
        }
        let f = |x: &DVector<f64>| {
            let p: [Matrix3x4<f64>; 4] = crate::gc::testing::unpack(x);
            let pt: [Matrix3x4<f64>; 4] = std::array::from_fn(|k| n[k].projection(&p[k]));
            let g = Gb4::new([&pt[0], &pt[1], &pt[2], &pt[3]]).expect("generic");
            DVector::from_column_slice(g.residuals(s.m()).as_slice())
        };
        // Pixel camera entries range over 1e-3 ... 1e3, so the checker's relative step
        // h max(1, |x|) is what keeps the differences accurate.
        assert_jacobian(f, &crate::gc::testing::pack(&pix), &a, 1e-6);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(32))]
        #[test]
        fn losses_are_invariant_to_the_scale_of_each_camera(
            seed in any::<u64>(),
            lam in proptest::array::uniform4(prop_oneof![-10.0..-0.1f64, 0.1..10.0f64]),
        ) {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let p: [Matrix3x4<f64>; 4] = random_generic_cameras(&mut rng);
            let ps: [Matrix3x4<f64>; 4] = std::array::from_fn(|k| p[k] * lam[k]);
            let m: [Vector3<f64>; 4] = std::array::from_fn(|_| Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0)));
            let a = [
                Gb2::new(&p[0], &p[1]).expect("generic").residual(&m[0], &m[1]).powi(2),
                Gb3::new([&p[0], &p[1], &p[2]]).expect("generic").residuals([&m[0], &m[1], &m[2]]).norm_squared(),
                Gb4::new([&p[0], &p[1], &p[2], &p[3]]).expect("generic").residuals([&m[0], &m[1], &m[2], &m[3]]).norm_squared(),
            ];
            let b = [
                Gb2::new(&ps[0], &ps[1]).expect("generic").residual(&m[0], &m[1]).powi(2),
                Gb3::new([&ps[0], &ps[1], &ps[2]]).expect("generic").residuals([&m[0], &m[1], &m[2]]).norm_squared(),
                Gb4::new([&ps[0], &ps[1], &ps[2], &ps[3]]).expect("generic").residuals([&m[0], &m[1], &m[2], &m[3]]).norm_squared(),
            ];
            for k in 0..3 {
                prop_assert!((a[k] - b[k]).abs() <= 1e-10 * a[k].max(1e-300), "GB-{}: {} vs {}", k + 2, a[k], b[k]);
            }
        }
    }
}
