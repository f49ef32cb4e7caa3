//! The Triangulation with Transformer Regressor (TTR, paper section 3.3, eqs. 9-13): from the
//! 2D keypoints of an uncalibrated rig to its cameras `(K, R, t)`, then the 3D joints by the
//! differentiable algebraic triangulation of [`super::triangulation`].
//!
//! # What goes in
//! Per camera `c` and joint `n` (frames flattened into joints, `N = F J`) the normalized
//! homogeneous point `m̃ = N (u, v, 1)` of [`crate::gc::view`] and the detector's confidence
//! (0 for a missing keypoint). The paper's patch descriptors `φ` are dropped: there are no
//! heatmaps. In their place each pair token gets a learned embedding of its joint's index in
//! the layout, so that the regressor knows which joint it sees.
//!
//! *Covariance from confidence.* The detector model of [`crate::synth::noise`] gives an inlier
//! at error `e` the confidence `exp(-|e|² / (2 s_c²))`, so `|e|² ≈ -2 s_c² ln c`; per axis we
//! take `Σ = σ² I` with `σ² = σ₀² + s_c² (-ln c)` px², `σ₀ =` [`SIGMA_FLOOR_PX`], `s_c =`
//! [`CONFIDENCE_SCALE_PX`] (the model's defaults), times `s²` of the normalization.
//!
//! # Tokens and attention
//! For each pair `(0, c)`, `c = 1 .. C-1`, the pair token of joint `n` is eq. 9 without `φ`:
//! `[m̃0x, m̃0y, m̃cx, m̃cy, m̃0x m̃cx, m̃0x m̃cy, m̃0y m̃cx, m̃0y m̃cy, log diag(Σ0 + Σc) -`
//! [`LOG_VARIANCE_REF`]`]`, embedded by
//! an MLP. The learnable `[POSE]` and `[K]` queries attend over the pair tokens in `L` blocks
//! (eq. 10-12): `softmax(Q Kᵀ / √d_k + B_g)` with the uncertainty bias `(B_g)_n = log(1 /
//! tr(Σ0 + Σc))` of eq. 11 added to the logit of every key (so both queries and every head see
//! it), keys of tokens not seen by both cameras masked out; a residual and layer norm after the
//! attention and after the feed-forward network (eq. 12). Only the global tokens are updated.
//!
//! # Heads
//! `MLP_ext([POSE])` gives a 6D rotation (two columns, Gram-Schmidt, Zhou et al. 2019; the
//! output is an offset from the identity's columns, so an untrained head predicts `R = I`) and a
//! translation: camera `c`'s pose relative to camera 0. `MLP_int([K])` gives `ΔK = [Δfx, Δfy,
//! Δcx, Δcy]` for both cameras of the pair; the S+Δ intrinsics (eq. 13) of a camera are
//! `f̃ = f̃_shared exp(Δf)` (the update added in log focal, which keeps `f̃ > 0`) and `c̃ =
//! c̃_shared + Δc`, in the normalized image of [`crate::gc::view`] (`f̃ = 2 f / max(w, h)`);
//! camera 0's `ΔK` is the mean over its pairs.
//!
//! # Frame and scale
//! Poses are absolute in camera 0's frame (camera 0 at `R = I`, `t = 0`). Scale: the unit of
//! length is the baseline from camera 0 to camera 1; the predicted translations are divided by
//! `||t_1||`, the ground truth of the training loss is expressed in the same unit
//! ([`Targets`]). A metric scale needs a length (the classical pipeline's bone lengths).
//!
//! # Example
//!
//! An untrained TTR and the shipped one on a synthetic scene (the Human3.6M rig, 8 frames of
//! a held-out walk): the shipped one's rotations are the closer to the truth.
//!
//! ```
//! use gcpose::learned::scenes::{Provenance, Scene};
//! use gcpose::learned::ttr::{
//!     CONFIDENCE_SCALE_PX, CameraErrors, Config, LOG_FOCAL_LIMIT, LOG_VARIANCE_REF, Loss, LossWeights, Output,
//!     SIGMA_FLOOR_PX, TOKEN_FEATURES, Targets, Ttr, Variant, Views, camera_errors, loss, predicted_rig,
//!     rotation_from_6d,
//! };
//! use tch::{Device, Tensor, nn};
//! // `cap`: 8 frames of a synthetic capture of the Human3.6M rig, Human3.6M-17 keypoints,
//! // 2 px of noise (hidden lines; see `calibrate`'s example), as a scene.
//! # use gcpose::layout::Layout;
//! # use gcpose::rigs::spec::RigSpec;
//! # use gcpose::synth::capture::{CaptureOptions, capture};
//! # use gcpose::synth::noise::NoiseOptions;
//! # let cap = capture(&CaptureOptions {
//! #     rig: RigSpec::H36m("S1".into()),
//! #     motion: "data/mocap/cmu/01_01_first360.bvh".into(),
//! #     unit: gcpose::motion::CMU_UNIT_METRES,
//! #     layout: Layout::H36m17,
//! #     frames: 8,
//! #     fps: Some(30.0),
//! #     noise: NoiseOptions { sigma_px: 2.0, ..NoiseOptions::ideal() },
//! #     seed: 1,
//! #     k1: None,
//! #     k2: None,
//! #     time_offsets: None,
//! # })?;
//! # let det = cap.subject_detections(Layout::H36m17);
//! let scene = Scene {
//!     rig: cap.rig.clone(),
//!     joints: cap.truth.clone(),
//!     detections: cap.views.iter().map(|v| v.iter().map(|d| d.subject.clone()).collect()).collect(),
//!     fps: cap.fps,
//!     layout: Layout::H36m17,
//!     provenance: Provenance { index: 0, rig: "h36m:S9".into(), motion: "01_01".into(), start_s: 0.0, speed: 1.0, yaw_deg: 0.0 },
//! };
//! let views = Views::from_scene(&scene)?;
//! assert_eq!((views.cameras(), views.mask().size()), (4, vec![4, 8 * 17]));
//! let det = scene.openpose_detections();
//! let sizes: Vec<[f64; 2]> = cap.rig.cameras.iter().map(|c| c.image_size).collect();
//! assert_eq!(Views::from_detections(&det, &sizes, 17, 8)?.m.size(), views.m.size());
//! // The variance model: σ² = SIGMA_FLOOR_PX² + CONFIDENCE_SCALE_PX² (-ln c) px² per axis; a pair
//! // token holds TOKEN_FEATURES numbers, its log-variances taken from LOG_VARIANCE_REF.
//! let one = Views::new(&[vec![[500.0, 500.0, 1.0]], vec![[500.0, 500.0, 0.5]]], &[[1000.0, 1000.0]; 2], 1)?;
//! let s2 = (2.0f64 / 1000.0).powi(2); // the normalization's scale, squared
//! let want = s2 * (SIGMA_FLOOR_PX.powi(2) + CONFIDENCE_SCALE_PX.powi(2) * -(0.5f64).ln());
//! assert!((one.variance.double_value(&[1, 0]) / want - 1.0).abs() < 1e-4);
//!
//! let _lock = gcpose::learned::torch_rng_lock();
//! tch::manual_seed(1);
//! let vs = nn::VarStore::new(Device::Cpu);
//! let config = Config { dim: 16, heads: 2, blocks: 1, hidden: 32, ..Config::default() };
//! config.validate()?;
//! assert!(Config { blocks: 0, ..config }.validate().is_err()); // at least one block
//! let fresh = Ttr::new(&vs.root(), config)?;
//! assert_eq!(fresh.config().variant, Variant::Full);
//! let out: Output = fresh.forward(&views);
//! // Rotations [C, 3, 3], camera 0's the identity (the frame is camera 0's).
//! let r = out.r.as_ref().expect("a camera variant");
//! let eye = Tensor::eye(3, (r.kind(), Device::Cpu));
//! assert!((r.get(0) - &eye).abs().max().double_value(&[]) < 1e-6);
//! assert!((r.transpose(-1, -2).matmul(r) - &eye).abs().max().double_value(&[]) < 1e-5);
//! assert_eq!(out.projections().expect("cameras").size(), [4, 3, 4]);
//! // |log f̃| stays within LOG_FOCAL_LIMIT.
//! let f = out.k.as_ref().unwrap().double_value(&[1, 0, 0]);
//! assert!(f.ln().abs() <= LOG_FOCAL_LIMIT + 1e-9);
//! let targets = Targets::from_scene(&scene)?;
//! let l: Loss = loss(&out, &views, &targets, &LossWeights::default(), 0);
//! assert!(l.total.double_value(&[]).is_finite() && l.camera > 0.0);
//! let untrained = camera_errors(&out, &views, &targets).expect("finite tensors");
//! drop(_lock);
//!
//! let trained = gcpose::learned::train::load("weights/ttr.safetensors".as_ref())?;
//! let out = trained.model.forward(&views);
//! let e: CameraErrors = camera_errors(&out, &views, &targets).expect("finite tensors");
//! assert!(e.worst_rotation_deg < untrained.worst_rotation_deg, "{e:?} against {untrained:?}");
//! let rig = predicted_rig(&out, &sizes, targets.baseline).expect("cameras");
//! assert!(((rig.cameras[1].center() - rig.cameras[0].center()).norm() - targets.baseline).abs() < 1e-4);
//! // Gram-Schmidt on two columns: a rotation.
//! let rot = rotation_from_6d(&Tensor::from_slice(&[1.0, 0.2, 0.0, 0.1, 1.0, 0.3]));
//! let rtr = rot.transpose(-1, -2).matmul(&rot);
//! assert!((rtr - Tensor::eye(3, (rot.kind(), Device::Cpu))).abs().max().double_value(&[]) < 1e-12);
//! for v in Variant::ALL {
//!     assert_eq!(Variant::from_name(v.name())?, v);
//! }
//! assert!(!Variant::DirectF.predicts_cameras() && Variant::SharedK.predicts_cameras());
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::gc_loss::{self, GcTerms};
use super::scenes::Scene;
use super::triangulation;
use crate::camera::{Camera, Intrinsics, Pose, Rig};
use crate::gc::view::ImageNormalization;
use crate::{Error, Result};
use nalgebra::{Matrix3, Vector3};
use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

/// Per-axis detector noise at confidence 1, px (see the module documentation).
///
/// Example: [the module's](crate::learned::ttr#example).
pub const SIGMA_FLOOR_PX: f64 = 2.0;
/// The confidence scale of the detector model, px ([`crate::synth::noise::NoiseOptions`]).
///
/// Example: [the module's](crate::learned::ttr#example).
pub const CONFIDENCE_SCALE_PX: f64 = 10.0;
/// Bound of the predicted `log f̃` (`f̃` from 0.007 to 148 times half the longer side).
///
/// Example: [the module's](crate::learned::ttr#example).
pub const LOG_FOCAL_LIMIT: f64 = 5.0;
/// `ln` of the pair variance `Σ0 + Σc` per axis of two confident keypoints in 1000 px images
/// (`2 σ₀² (2 / 1000)²`), subtracted from the token's log-variance features.
///
/// Example: [the module's](crate::learned::ttr#example).
pub const LOG_VARIANCE_REF: f64 = -10.35;
/// Features of a pair token (eq. 9 without the patch descriptors).
///
/// Example: [the module's](crate::learned::ttr#example).
pub const TOKEN_FEATURES: i64 = 10;

/// The variants of the paper's TTR ablation (rows a to h).
///
/// Example: [the module's](crate::learned::ttr#example).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Variant {
    /// (a) Direct-F: the `[POSE]` token regresses each pair's fundamental matrix.
    DirectF,
    /// (b) Direct-3D: a feed-forward network maps each pair token to the joint's 3D position.
    Direct3d,
    /// (c) No global tokens: an uncertainty-weighted mean of the pair tokens feeds both
    /// heads; per-pair (Free) intrinsics.
    NoGlobalTokens,
    /// (d) `[POSE]` only, `K` fixed at the training distribution's mean.
    PoseOnly,
    /// (e) No uncertainty bias, S+Δ intrinsics.
    NoUncertaintyBias,
    /// (f) Shared `K` only (S).
    SharedK,
    /// (g) Per-pair `K` (Free): the head predicts `K` with no shared base.
    FreeK,
    /// (h) The full model: both tokens, the bias, S+Δ.
    Full,
}

impl Variant {
    /// Every variant, in the table's order.
    ///
    /// Example: [the module's](crate::learned::ttr#example).
    pub const ALL: [Variant; 8] = [
        Variant::DirectF,
        Variant::Direct3d,
        Variant::NoGlobalTokens,
        Variant::PoseOnly,
        Variant::NoUncertaintyBias,
        Variant::SharedK,
        Variant::FreeK,
        Variant::Full,
    ];

    /// The command-line name (`full`, `direct-f`, ...).
    ///
    /// Example: [the module's](crate::learned::ttr#example).
    pub fn name(&self) -> &'static str {
        match self {
            Variant::DirectF => "direct-f",
            Variant::Direct3d => "direct-3d",
            Variant::NoGlobalTokens => "no-global-tokens",
            Variant::PoseOnly => "pose-only",
            Variant::NoUncertaintyBias => "no-uncertainty-bias",
            Variant::SharedK => "shared-k",
            Variant::FreeK => "free-k",
            Variant::Full => "full",
        }
    }

    /// The variant of a command-line name; the error lists the valid names.
    ///
    /// Example: [the module's](crate::learned::ttr#example).
    pub fn from_name(s: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|v| v.name() == s)
            .ok_or_else(|| {
                Error::Invalid(format!(
                    "unknown TTR variant `{s}` (valid: {})",
                    Self::ALL.map(|v| v.name()).join(", ")
                ))
            })
    }

    fn uses_bias(&self) -> bool {
        !matches!(self, Variant::NoUncertaintyBias | Variant::Direct3d)
    }

    /// Whether the variant predicts cameras `(K, R, t)` (all but Direct-F and Direct-3D).
    ///
    /// Example: [the module's](crate::learned::ttr#example).
    pub fn predicts_cameras(&self) -> bool {
        !matches!(self, Variant::DirectF | Variant::Direct3d)
    }
}

/// How `K` is formed (the table's K-mode column).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum KMode {
    SharedDelta,
    Shared,
    Fixed,
    Free,
}

impl Variant {
    fn k_mode(&self) -> KMode {
        match self {
            Variant::PoseOnly => KMode::Fixed,
            Variant::SharedK => KMode::Shared,
            Variant::FreeK | Variant::NoGlobalTokens => KMode::Free,
            _ => KMode::SharedDelta,
        }
    }
}

/// Hyper-parameters of the TTR.
///
/// Example: [the module's](crate::learned::ttr#example).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Config {
    /// The ablation variant. Default full.
    pub variant: Variant,
    /// Token width `d`. Default 64.
    pub dim: i64,
    /// Attention heads `H` (`d` must be a multiple). Default 4.
    pub heads: i64,
    /// Attention blocks `L`. Default 2.
    pub blocks: i64,
    /// Hidden width of the feed-forward networks and heads. Default 128.
    pub hidden: i64,
    /// Keypoints per frame of the layout (joint embeddings). Default 17.
    pub joints: i64,
    /// Normalized focal `f̃ = 2 f / max(w, h)` the shared `K` starts at, and the fixed `K`
    /// of [`Variant::PoseOnly`] (the mean of the training scenes: `f = 1.5 w`). Default 3.
    pub focal_prior: f64,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            variant: Variant::Full,
            dim: 64,
            heads: 4,
            blocks: 2,
            hidden: 128,
            joints: 17,
            focal_prior: 3.0,
        }
    }
}

impl Config {
    /// Positive sizes, `dim` a multiple of `heads`, a positive focal prior.
    ///
    /// Example: [the module's](crate::learned::ttr#example).
    pub fn validate(&self) -> Result<()> {
        if self.dim <= 0 || self.heads <= 0 || self.dim % self.heads != 0 {
            return Err(Error::Invalid(format!(
                "TTR config: dim {} must be a positive multiple of heads {}",
                self.dim, self.heads
            )));
        }
        if self.blocks <= 0 || self.hidden <= 0 || self.joints <= 0 {
            return Err(Error::Invalid(format!(
                "TTR config: blocks {}, hidden {}, joints {} must be positive",
                self.blocks, self.hidden, self.joints
            )));
        }
        if !(self.focal_prior.is_finite() && self.focal_prior > 0.0) {
            return Err(Error::Invalid(format!(
                "TTR config: focal_prior {} must be positive",
                self.focal_prior
            )));
        }
        Ok(())
    }
}

/// The observations of one rig as the TTR reads them.
///
/// Example: [the module's](crate::learned::ttr#example).
#[derive(Debug)]
pub struct Views {
    /// Normalized homogeneous points `[C, N, 3]`.
    pub m: Tensor,
    /// Confidences `[C, N]`, 0 for a missing keypoint.
    pub confidence: Tensor,
    /// Per-axis variance in normalized units `[C, N]`.
    pub variance: Tensor,
    /// The layout index of each joint `[N]` (int64).
    pub joint: Tensor,
    /// Image sizes `[C, 2]`.
    pub image_size: Tensor,
    /// The normalizations `N` `[C, 3, 3]`.
    pub normalization: Tensor,
}

impl Views {
    /// From pixels and confidences `[camera][frame * joints + joint] = [x, y, c]` (`c = 0`:
    /// missing), the image sizes and the joints per frame. Errors name the camera whose size
    /// or counts are wrong.
    ///
    /// Example: [the module's](crate::learned::ttr#example).
    pub fn new(
        observations: &[Vec<[f64; 3]>],
        image_sizes: &[[f64; 2]],
        joints_per_frame: usize,
    ) -> Result<Self> {
        let c = observations.len();
        if c < 2 || image_sizes.len() != c {
            return Err(Error::Invalid(format!(
                "TTR: {c} cameras of observations and {} image sizes (need at least 2)",
                image_sizes.len()
            )));
        }
        let n = observations[0].len();
        if joints_per_frame == 0 || n % joints_per_frame != 0 {
            return Err(Error::Invalid(format!(
                "TTR: {n} observations per camera is not a whole number of frames of \
                 {joints_per_frame} joints"
            )));
        }
        let mut m = Vec::with_capacity(c * n * 3);
        let mut conf = Vec::with_capacity(c * n);
        let mut var = Vec::with_capacity(c * n);
        let mut norms = Vec::with_capacity(c * 9);
        for (i, (obs, size)) in observations.iter().zip(image_sizes).enumerate() {
            let nz = ImageNormalization::from_image_size(*size)
                .map_err(|e| Error::Invalid(format!("TTR camera {i}: {e}")))?;
            if obs.len() != n {
                return Err(Error::Invalid(format!(
                    "TTR camera {i}: {} observations, camera 0 has {n}",
                    obs.len()
                )));
            }
            let nm = nz.matrix();
            norms.extend((0..9).map(|k| nm[(k / 3, k % 3)]));
            for o in obs {
                let ok = o.iter().all(|v| v.is_finite()) && o[2] > 0.0;
                let p = if ok {
                    nz.point(&nalgebra::Vector2::new(o[0], o[1]))
                } else {
                    Vector3::new(0.0, 0.0, 1.0)
                };
                m.extend([p.x, p.y, p.z]);
                let cf = if ok { o[2].min(1.0) } else { 0.0 };
                conf.push(cf);
                let px2 =
                    SIGMA_FLOOR_PX.powi(2) + CONFIDENCE_SCALE_PX.powi(2) * (-(cf.max(1e-3)).ln());
                var.push(px2 * nz.scale * nz.scale);
            }
        }
        let (ci, ni) = (c as i64, n as i64);
        let f = |v: &[f64]| Tensor::from_slice(v).to_kind(Kind::Float);
        let joint: Vec<i64> = (0..n).map(|k| (k % joints_per_frame) as i64).collect();
        Ok(Self {
            m: f(&m).view([ci, ni, 3]),
            confidence: f(&conf).view([ci, ni]),
            variance: f(&var).view([ci, ni]),
            joint: Tensor::from_slice(&joint),
            image_size: f(&image_sizes.iter().flatten().copied().collect::<Vec<_>>()).view([ci, 2]),
            normalization: f(&norms).view([ci, 3, 3]),
        })
    }

    /// The views of detections as the OpenPose reader returns them: at most `max_frames`
    /// evenly spaced frames and, per camera and frame, the most confident person (`0 0 0`
    /// where a keypoint or the person is missing). `calibrate --init ttr` and the repro's TTR
    /// rows read the detections this way.
    ///
    /// Example: [the module's](crate::learned::ttr#example).
    pub fn from_detections(
        det: &crate::io::openpose::Detections,
        image_sizes: &[[f64; 2]],
        joints: usize,
        max_frames: usize,
    ) -> Result<Self> {
        let nf = det.frames.len();
        let step = nf.div_ceil(max_frames.max(1)).max(1);
        let obs: Vec<Vec<[f64; 3]>> = det
            .cameras
            .iter()
            .map(|c| {
                (0..nf)
                    .step_by(step)
                    .flat_map(|f| {
                        let best = c.frames.get(f).and_then(|people| {
                            people.iter().max_by(|a, b| {
                                a.confidence_score(0.0).total_cmp(&b.confidence_score(0.0))
                            })
                        });
                        (0..joints).map(move |j| {
                            best.and_then(|p| p.keypoints.get(j))
                                .map_or([0.0; 3], |k| [k.x, k.y, k.confidence])
                        })
                    })
                    .collect()
            })
            .collect();
        Self::new(&obs, image_sizes, joints)
    }

    /// The views of a synthetic scene.
    ///
    /// Example: [the module's](crate::learned::ttr#example).
    pub fn from_scene(scene: &Scene) -> Result<Self> {
        let c = scene.rig.len();
        let mut obs = vec![Vec::new(); c];
        for frame in &scene.detections {
            for (i, d) in frame.iter().enumerate() {
                obs[i].extend(d.openpose_triplets());
            }
        }
        let sizes: Vec<[f64; 2]> = scene.rig.cameras.iter().map(|c| c.image_size).collect();
        Self::new(&obs, &sizes, scene.layout.num_keypoints())
    }

    /// Number of cameras.
    ///
    /// Example: [the module's](crate::learned::ttr#example).
    pub fn cameras(&self) -> i64 {
        self.m.size()[0]
    }

    /// The mask `[C, N]`: 1 where a keypoint was detected.
    ///
    /// Example: [the module's](crate::learned::ttr#example).
    pub fn mask(&self) -> Tensor {
        self.confidence.gt(0.0).to_kind(Kind::Float)
    }
}

/// What the TTR predicts for one rig. Cameras in camera 0's frame, unit baseline 0-1.
///
/// Example: [the module's](crate::learned::ttr#example).
#[derive(Debug)]
pub struct Output {
    /// Normalized intrinsics `K̃ = N K` `[C, 3, 3]` (cameras variants).
    pub k: Option<Tensor>,
    /// Rotations `[C, 3, 3]` (camera 0: identity).
    pub r: Option<Tensor>,
    /// Translations `[C, 3]` (camera 0: zero; `||t_1|| = 1`).
    pub t: Option<Tensor>,
    /// Fundamental matrices of the pairs `(0, c)` in normalized coordinates `[C-1, 3, 3]`,
    /// unit Frobenius norm (Direct-F only).
    pub f: Option<Tensor>,
    /// 3D joints `[N, 3]` in camera 0's frame: triangulated, or regressed (Direct-3D).
    pub joints: Option<Tensor>,
}

impl Output {
    /// The normalized camera matrices `P̃ = K̃ [R | t]` `[C, 3, 4]`.
    ///
    /// Example: [the module's](crate::learned::ttr#example).
    pub fn projections(&self) -> Option<Tensor> {
        Some(gc_loss::projection(
            self.k.as_ref()?,
            self.r.as_ref()?,
            self.t.as_ref()?,
        ))
    }
}

/// One attention block (eq. 10-12) of the global tokens over the pair tokens.
#[derive(Debug)]
struct Block {
    q: nn::Linear,
    k: nn::Linear,
    v: nn::Linear,
    o: nn::Linear,
    ln1: nn::LayerNorm,
    ff1: nn::Linear,
    ff2: nn::Linear,
    ln2: nn::LayerNorm,
}

impl Block {
    fn new(p: &nn::Path, c: &Config) -> Self {
        let d = c.dim;
        Self {
            q: nn::linear(p / "q", d, d, Default::default()),
            k: nn::linear(p / "k", d, d, Default::default()),
            v: nn::linear(p / "v", d, d, Default::default()),
            o: nn::linear(p / "o", d, d, Default::default()),
            ln1: nn::layer_norm(p / "ln1", vec![d], Default::default()),
            ff1: nn::linear(p / "ff1", d, c.hidden, Default::default()),
            ff2: nn::linear(p / "ff2", c.hidden, d, Default::default()),
            ln2: nn::layer_norm(p / "ln2", vec![d], Default::default()),
        }
    }

    /// `g` `[P, G, d]` global tokens, `z` the pair tokens `[P, N, d]` in factored form,
    /// `bias` `[P, N]` (the uncertainty bias plus the mask's `-inf`).
    ///
    /// Only `G` (two) queries attend to the `N` pair tokens (thousands), so the keys and values
    /// of every token, `W_k z + b_k` and `W_v z + b_v`, are never formed: per head the logits
    /// are `q·(W_k z + b_k) = (W_kᵀ q)·z + q·b_k`, and the attention's output is
    /// `Σ a (W_v z + b_v) = W_v (Σ a z) + b_v` (the weights `a` sum to one), with `·z` and
    /// `Σ a z` taken through [`PairTokens`]. The same function as the textbook block
    /// ([`Block::forward_materialized`], tested to agree), at a sixth of the multiply-adds.
    fn forward(&self, g: &Tensor, z: &PairTokens, bias: &Tensor, heads: i64) -> Tensor {
        let (p, gn, d) = (g.size()[0], g.size()[1], g.size()[2]);
        let n = bias.size()[1];
        let dk = d / heads;
        let q = self.q.forward(g).view([p, gn, heads, dk]).transpose(1, 2); // [P, H, G, dk]
        let per_head = |w: &Tensor| w.view([heads, dk, d]); // W's rows of each head
        let qk = q.matmul(&per_head(&self.k.ws)); // [P, H, G, d] = W_kᵀ q per head
        let mut logits = z
            .dot(&qk.reshape([p, heads * gn, d]))
            .view([p, heads, gn, n]);
        if let Some(bk) = &self.k.bs {
            logits +=
                (&q * bk.view([1, heads, 1, dk])).sum_dim_intlist([-1i64].as_slice(), true, None);
        }
        let logits = logits / (dk as f64).sqrt() + bias.view([p, 1, 1, n]); // [P, H, G, N]
        let a = logits.softmax(-1, Kind::Float);
        let pooled = z.pool(&a.view([p, heads * gn, n])).view([p, heads, gn, d]); // Σ a z
        let mut a = pooled.matmul(&per_head(&self.v.ws).transpose(-1, -2)); // [P, H, G, dk]
        if let Some(bv) = &self.v.bs {
            a += bv.view([1, heads, 1, dk]);
        }
        let a = a.transpose(1, 2).reshape([p, gn, d]);
        let g = self.ln1.forward(&(g + self.o.forward(&a)));
        let ff = self.ff2.forward(&self.ff1.forward(&g).relu());
        self.ln2.forward(&(&g + ff))
    }

    /// [`Block::forward`] as written in the paper: the keys and values of every pair token.
    /// Training runs this one (see [`Ttr::forward`]).
    fn forward_materialized(&self, g: &Tensor, z: &Tensor, bias: &Tensor, heads: i64) -> Tensor {
        let (p, gn, d) = (g.size()[0], g.size()[1], g.size()[2]);
        let n = z.size()[1];
        let dk = d / heads;
        let q = self.q.forward(g).view([p, gn, heads, dk]).transpose(1, 2); // [P, H, G, dk]
        let k = self.k.forward(z).view([p, n, heads, dk]).transpose(1, 2); // [P, H, N, dk]
        let v = self.v.forward(z).view([p, n, heads, dk]).transpose(1, 2); // [P, H, N, dk]
        let logits = q.matmul(&k.transpose(-1, -2)) / (dk as f64).sqrt() + bias.view([p, 1, 1, n]); // [P, H, G, N]
        let a = logits.softmax(-1, Kind::Float).matmul(&v); // [P, H, G, dk]
        let a = a.transpose(1, 2).reshape([p, gn, d]);
        let g = self.ln1.forward(&(g + self.o.forward(&a)));
        let ff = self.ff2.forward(&self.ff1.forward(&g).relu());
        self.ln2.forward(&(&g + ff))
    }
}

/// The pair tokens `z = h W₂ᵀ + b₂ + E[joint]` `[P, N, d]` without forming them: the
/// embedding's hidden layer `h` `[P, N, hidden]`, its output layer (`W₂` `[d, hidden]`, `b₂`),
/// and the joint embedding `E` `[J, d]` with each token's joint as a one-hot row of `O`
/// `[N, J]`. The attention needs only `x·z` and `Σ a z` for a few vectors (two queries a
/// head), which cost `hidden` multiply-adds a token each this way, against `d · hidden` a token
/// to form `z` and `d · d` more to project it.
struct PairTokens<'a> {
    h: Tensor,
    l2: &'a nn::Linear,
    joint: &'a nn::Embedding,
    index: &'a Tensor,
    o: Tensor,
}

impl PairTokens<'_> {
    /// `z` itself `[P, N, d]`, as the embedding computes it: `l2(h) + E[joint]`.
    fn materialize(&self) -> Tensor {
        self.l2.forward(&self.h) + self.joint.forward(self.index).unsqueeze(0)
    }

    /// `x zᵀ` `[P, M, N]` for `x` `[P, M, d]`: `(x W₂) hᵀ + (x Eᵀ) Oᵀ + x·b₂`.
    fn dot(&self, x: &Tensor) -> Tensor {
        let out = x.matmul(&self.l2.ws).matmul(&self.h.transpose(1, 2))
            + x.matmul(&self.joint.ws.tr()).matmul(&self.o.tr());
        match &self.l2.bs {
            Some(b) => out + x.matmul(b).unsqueeze(-1),
            None => out,
        }
    }

    /// `a z` `[P, M, d]` for weights `a` `[P, M, N]`: `(a h) W₂ᵀ + (a O) E + (Σ a) b₂`.
    fn pool(&self, a: &Tensor) -> Tensor {
        let out =
            a.matmul(&self.h).matmul(&self.l2.ws.tr()) + a.matmul(&self.o).matmul(&self.joint.ws);
        match &self.l2.bs {
            Some(b) => out + a.sum_dim_intlist([-1i64].as_slice(), true, None) * b,
            None => out,
        }
    }
}

/// The pair-token embedding: `l2(relu(l1(x)))`, kept as its two layers so that
/// [`PairTokens`] can use the hidden layer.
#[derive(Debug)]
struct Embed {
    l1: nn::Linear,
    l2: nn::Linear,
}

impl Embed {
    fn new(p: &nn::Path, d_in: i64, hidden: i64, d_out: i64) -> Self {
        Self {
            l1: nn::linear(p / "l1", d_in, hidden, Default::default()),
            l2: nn::linear(p / "l2", hidden, d_out, Default::default()),
        }
    }
}

fn mlp(p: &nn::Path, d_in: i64, hidden: i64, d_out: i64) -> nn::Sequential {
    nn::seq()
        .add(nn::linear(p / "l1", d_in, hidden, Default::default()))
        .add_fn(|x| x.relu())
        .add(nn::linear(p / "l2", hidden, d_out, Default::default()))
}

/// The TTR's weights.
///
/// Example: [the module's](crate::learned::ttr#example).
#[derive(Debug)]
pub struct Ttr {
    config: Config,
    embed: Embed,
    joint: nn::Embedding,
    pose_token: Tensor,
    k_token: Tensor,
    blocks: Vec<Block>,
    ext: nn::Sequential,
    int: nn::Sequential,
    /// `[log f̃x, log f̃y, c̃x, c̃y]` of the shared `K`.
    k_shared: Tensor,
    point: nn::Sequential,
}

/// A 6D rotation `[..., 6]` to a rotation matrix `[..., 3, 3]` by Gram-Schmidt on its two
/// columns (Zhou et al., CVPR 2019): `b1 = a1 / |a1|`, `b2 ∝ a2 - (b1·a2) b1`, `b3 = b1 × b2`.
///
/// Example: [the module's](crate::learned::ttr#example).
pub fn rotation_from_6d(x: &Tensor) -> Tensor {
    let a1 = x.narrow(-1, 0, 3);
    let a2 = x.narrow(-1, 3, 3);
    let unit = |v: &Tensor| {
        v / v
            .square()
            .sum_dim_intlist([-1i64].as_slice(), true, None)
            .sqrt()
            .clamp_min(1e-8)
    };
    let b1 = unit(&a1);
    let b2 = unit(&(&a2 - &b1 * (&b1 * &a2).sum_dim_intlist([-1i64].as_slice(), true, None)));
    let b3 = b1.linalg_cross(&b2, -1);
    Tensor::stack(&[b1, b2, b3], -1) // columns
}

impl Ttr {
    /// Builds the weights under `p`.
    ///
    /// Example: [the module's](crate::learned::ttr#example).
    pub fn new(p: &nn::Path, config: Config) -> Result<Self> {
        config.validate()?;
        let d = config.dim;
        let l = config.focal_prior.ln();
        Ok(Self {
            config,
            embed: Embed::new(&(p / "embed"), TOKEN_FEATURES, config.hidden, d),
            joint: nn::embedding(p / "joint", config.joints, d, Default::default()),
            pose_token: p.var(
                "pose_token",
                &[d],
                nn::Init::Randn {
                    mean: 0.0,
                    stdev: 0.02,
                },
            ),
            k_token: p.var(
                "k_token",
                &[d],
                nn::Init::Randn {
                    mean: 0.0,
                    stdev: 0.02,
                },
            ),
            blocks: (0..config.blocks)
                .map(|i| Block::new(&(p / format!("block{i}")), &config))
                .collect(),
            ext: mlp(&(p / "ext"), d, config.hidden, 9),
            int: mlp(&(p / "int"), d, config.hidden, 8),
            k_shared: p.var_copy(
                "k_shared",
                &Tensor::from_slice(&[l as f32, l as f32, 0.0, 0.0]),
            ),
            point: mlp(&(p / "point"), d, config.hidden, 3),
        })
    }

    /// The configuration.
    ///
    /// Example: [the module's](crate::learned::ttr#example).
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The pair tokens `[P, N, 10]`, the bias `[P, N]` (uncertainty bias where the variant
    /// uses it, `-1e9` where the joint is not seen by both cameras) and the mask `[P, N]`.
    fn pair_inputs(&self, v: &Views) -> (Tensor, Tensor, Tensor) {
        let c = v.cameras();
        let m0 = v.m.narrow(0, 0, 1); // [1, N, 3]
        let mc = v.m.narrow(0, 1, c - 1); // [P, N, 3]
        let (x0, y0) = (m0.select(-1, 0), m0.select(-1, 1)); // [1, N]
        let (xc, yc) = (mc.select(-1, 0), mc.select(-1, 1)); // [P, N]
        let var = v.variance.narrow(0, 0, 1) + v.variance.narrow(0, 1, c - 1); // [P, N]
        // Centred: a confident keypoint of a 1000 px image gives about 0, instead of the
        // -10 of the raw log that the embedding's first layer would have to cancel.
        let logd = var.log() - LOG_VARIANCE_REF;
        let p = c - 1;
        let n = v.m.size()[1];
        let e = |t: &Tensor| t.expand([p, n], false);
        let feats = Tensor::stack(
            &[
                e(&x0),
                e(&y0),
                xc.shallow_clone(),
                yc.shallow_clone(),
                &x0 * &xc,
                &x0 * &yc,
                &y0 * &xc,
                &y0 * &yc,
                logd.shallow_clone(),
                logd.shallow_clone(),
            ],
            -1,
        ); // [P, N, 10]
        let mask = v.mask().narrow(0, 0, 1) * v.mask().narrow(0, 1, c - 1); // [P, N]
        // B_g = log(1 / tr(Σ0 + Σc)) with tr = 2 var per axis.
        let u = if self.config.variant.uses_bias() {
            -(&var * 2.0).log()
        } else {
            var.zeros_like()
        };
        let bias = u + (1.0 - &mask) * -1e9;
        (feats, bias, mask)
    }

    /// The pair tokens of `feats` `[P, N, 10]`, factored ([`PairTokens`]).
    fn pair_tokens<'a>(&'a self, feats: &Tensor, v: &'a Views) -> PairTokens<'a> {
        PairTokens {
            h: self.embed.l1.forward(feats).relu(),
            l2: &self.embed.l2,
            joint: &self.joint,
            index: &v.joint,
            o: v.joint.one_hot(self.config.joints).to_kind(Kind::Float),
        }
    }

    /// The forward pass on one rig's views: cameras (and 3D joints by triangulation), or the
    /// variant's direct outputs. Pure: no state changes.
    ///
    /// Example: [the module's](crate::learned::ttr#example).
    pub fn forward(&self, v: &Views) -> Output {
        let c = v.cameras();
        let (feats, bias, mask) = self.pair_inputs(v);
        let p = c - 1;
        let n = feats.size()[1];
        let d = self.config.dim;
        let tokens = self.pair_tokens(&feats, v);
        let variant = self.config.variant;
        if variant == Variant::Direct3d {
            // Per pair token a 3D point; the joint is the mean over the pairs that see it.
            let x = self.point.forward(&tokens.materialize()); // [P, N, 3]
            let w = mask.unsqueeze(-1);
            let joints = (x * &w).sum_dim_intlist([0i64].as_slice(), false, None)
                / w.sum_dim_intlist([0i64].as_slice(), false, None)
                    .clamp_min(1.0);
            return Output {
                k: None,
                r: None,
                t: None,
                f: None,
                joints: Some(joints),
            };
        }
        let (pose, ktok) = if variant == Variant::NoGlobalTokens {
            let a = bias.softmax(-1, Kind::Float).unsqueeze(-1); // [P, N, 1]
            let pooled = (tokens.materialize() * a).sum_dim_intlist([1i64].as_slice(), false, None); // [P, d]
            (pooled.shallow_clone(), pooled)
        } else {
            let g = Tensor::stack(&[&self.pose_token, &self.k_token], 0)
                .unsqueeze(0)
                .expand([p, 2, d], false); // [P, 2, d]
            let mut g = g.shallow_clone();
            // Training (a graph to differentiate) runs the textbook block, so that a training
            // run repeats the one that made the shipped weights step for step (the factored
            // block has the same gradient to f32 rounding, tested, but rounding compounds over
            // thousands of steps); inference runs the factored one.
            let z = tokens.h.requires_grad().then(|| tokens.materialize());
            for b in &self.blocks {
                g = match &z {
                    Some(z) => b.forward_materialized(&g, z, &bias, self.config.heads),
                    None => b.forward(&g, &tokens, &bias, self.config.heads),
                };
            }
            (g.select(1, 0), g.select(1, 1)) // [P, d] each
        };
        let ext = self.ext.forward(&pose); // [P, 9]
        if variant == Variant::DirectF {
            let f = ext.view([p, 3, 3]);
            let norm = f
                .square()
                .sum_dim_intlist([-1i64, -2].as_slice(), true, None)
                .sqrt()
                .clamp_min(1e-8);
            let _ = n;
            return Output {
                k: None,
                r: None,
                t: None,
                f: Some(f / norm),
                joints: None,
            };
        }
        let eye = Tensor::eye(3, (Kind::Float, Device::Cpu)).unsqueeze(0);
        // The 6D head's output is an offset from the identity's two columns: an untrained
        // head (outputs near 0) predicts R = I, not a random rotation whose Gram-Schmidt
        // derivative is as random as it is.
        let r6 = ext.narrow(-1, 0, 6) + Tensor::from_slice(&[1.0f32, 0.0, 0.0, 0.0, 1.0, 0.0]);
        let r = Tensor::cat(&[eye, rotation_from_6d(&r6)], 0); // [C, 3, 3]
        let t_pairs = ext.narrow(-1, 6, 3); // [P, 3]
        let baseline = t_pairs
            .select(0, 0)
            .square()
            .sum(Kind::Float)
            .sqrt()
            .clamp_min(1e-6);
        let t = Tensor::cat(
            &[t_pairs.zeros_like().narrow(0, 0, 1), t_pairs / baseline],
            0,
        );
        let k = self.intrinsics(&ktok, c);
        let pm = gc_loss::projection(&k, &r, &t); // [C, 3, 4]
        // Triangulate in normalized coordinates with Iskakov's confidences.
        let pix = v.m.narrow(-1, 0, 2).unsqueeze(0); // [1, C, N, 2]
        let joints = triangulation::triangulate(&pm.unsqueeze(0), &pix, &v.confidence.unsqueeze(0))
            .squeeze_dim(0); // [N, 3]
        Output {
            k: Some(k),
            r: Some(r),
            t: Some(t),
            f: None,
            joints: Some(joints),
        }
    }

    /// `K̃` `[C, 3, 3]` from the `[K]` tokens `[P, d]` by the variant's K-mode.
    fn intrinsics(&self, ktok: &Tensor, c: i64) -> Tensor {
        let p = c - 1;
        let prior = self.config.focal_prior.ln() as f32;
        let params = match self.config.variant.k_mode() {
            KMode::Fixed => Tensor::from_slice(&[prior, prior, 0.0, 0.0])
                .unsqueeze(0)
                .expand([c, 4], false),
            KMode::Shared => self.k_shared.unsqueeze(0).expand([c, 4], false),
            mode => {
                let delta = self.int.forward(ktok).view([p, 2, 4]); // [P, (0, c), 4]
                let d0 = delta
                    .select(1, 0)
                    .mean_dim([0i64].as_slice(), true, Kind::Float);
                let all = Tensor::cat(&[d0, delta.select(1, 1)], 0); // [C, 4]
                if mode == KMode::Free {
                    // No shared base: the head's output is K itself, about the prior.
                    all + Tensor::from_slice(&[prior, prior, 0.0, 0.0]).unsqueeze(0)
                } else {
                    all + self.k_shared.unsqueeze(0)
                }
            }
        };
        // log f̃ within ±LOG_FOCAL_LIMIT: a diverging head cannot overflow the exponential.
        let fx = params
            .select(1, 0)
            .clamp(-LOG_FOCAL_LIMIT, LOG_FOCAL_LIMIT)
            .exp();
        let fy = params
            .select(1, 1)
            .clamp(-LOG_FOCAL_LIMIT, LOG_FOCAL_LIMIT)
            .exp();
        let (cx, cy) = (params.select(1, 2), params.select(1, 3));
        let o = fx.zeros_like();
        let one = fx.ones_like();
        Tensor::stack(
            &[
                Tensor::stack(&[&fx, &o, &cx], -1),
                Tensor::stack(&[&o, &fy, &cy], -1),
                Tensor::stack(&[&o, &o, &one], -1),
            ],
            -2,
        )
    }
}

/// The training targets of a scene, in the TTR's frame (camera 0, unit baseline 0-1).
///
/// Example: [the module's](crate::learned::ttr#example).
#[derive(Debug)]
pub struct Targets {
    /// `K̃ = N K` `[C, 3, 3]`.
    pub k: Tensor,
    /// `R_c R_0ᵀ` `[C, 3, 3]`.
    pub r: Tensor,
    /// `(t_c - R_c R_0ᵀ t_0) / b`, `b` the baseline 0-1 `[C, 3]`.
    pub t: Tensor,
    /// The true joints in camera 0's frame over `b` `[N, 3]`.
    pub joints: Tensor,
    /// The true `F̃` of the pairs `(0, c)`, unit norm `[C-1, 3, 3]`.
    pub f: Tensor,
    /// The baseline `b`, m.
    pub baseline: f64,
}

impl Targets {
    /// The targets of a scene. `Err` when cameras 0 and 1 share their centre.
    ///
    /// Example: [the module's](crate::learned::ttr#example).
    pub fn from_scene(scene: &Scene) -> Result<Self> {
        let cams = &scene.rig.cameras;
        let p0 = &cams[0].pose;
        let b = (cams[1].center() - cams[0].center()).norm();
        if !(b.is_finite() && b > 1e-9) {
            return Err(Error::Degenerate(
                "TTR targets: cameras 0 and 1 share their centre".into(),
            ));
        }
        let mut k = Vec::new();
        let mut r = Vec::new();
        let mut t = Vec::new();
        let mut f = Vec::new();
        let mats =
            |m: &Matrix3<f64>| -> Vec<f32> { (0..9).map(|i| m[(i / 3, i % 3)] as f32).collect() };
        let rel: Vec<Pose> = cams.iter().map(|c| p0.relative_to(&c.pose)).collect();
        for (cam, rp) in cams.iter().zip(&rel) {
            let nz = ImageNormalization::from_image_size(cam.image_size)?;
            k.extend(mats(&(nz.matrix() * cam.intrinsics.matrix())));
            r.extend(mats(&rp.r));
            t.extend((rp.t / b).iter().map(|v| *v as f32));
        }
        for (c, cam) in cams.iter().enumerate().skip(1) {
            let n0 = ImageNormalization::from_image_size(cams[0].image_size)?;
            let nc = ImageNormalization::from_image_size(cam.image_size)?;
            let fm = crate::geometry::fundamental::from_calibrated(
                &cams[0].intrinsics,
                &cam.intrinsics,
                &Pose::identity(),
                &rel[c],
            );
            // In normalized coordinates: F̃ = N_c^-T F N_0^-1.
            let inv = |m: Matrix3<f64>| m.try_inverse().unwrap_or_else(Matrix3::identity);
            let ft = inv(nc.matrix()).transpose() * fm * inv(n0.matrix());
            f.extend(mats(&(ft / ft.norm())));
        }
        let joints: Vec<f32> = scene
            .joints
            .iter()
            .flatten()
            .flat_map(|x| {
                (p0.transform(x) / b)
                    .iter()
                    .map(|v| *v as f32)
                    .collect::<Vec<_>>()
            })
            .collect();
        let c = cams.len() as i64;
        let n = (joints.len() / 3) as i64;
        Ok(Self {
            k: Tensor::from_slice(&k).view([c, 3, 3]),
            r: Tensor::from_slice(&r).view([c, 3, 3]),
            t: Tensor::from_slice(&t).view([c, 3]),
            joints: Tensor::from_slice(&joints).view([n, 3]),
            f: Tensor::from_slice(&f).view([c - 1, 3, 3]),
            baseline: b,
        })
    }
}

/// The weights of the training loss `L_POSE + L_GC + L_cam`.
///
/// Example: [the module's](crate::learned::ttr#example).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LossWeights {
    /// Weight of `L_POSE` (eq. 13, L1, per joint, in baseline units; a joint's error `e`
    /// enters as `c ln(1 + e / c)`, `c =` [`LossWeights::pose_cap`]: L1 for `e << c`, and a
    /// joint triangulated near infinity early in training does not dominate). Default 1.
    pub pose: f64,
    /// Scale `c` beyond which a joint's error counts logarithmically, baseline units.
    /// Default 10.
    pub pose_cap: f64,
    /// `L_GC` terms (GB-2, GB-3, GB-4, Sampson), summed over subsets, divided by the number
    /// of joints. Default: GB-2 + GB-3 + GB-4, weight 1 each.
    pub gc: GcTerms,
    /// Camera supervision: L1 between predicted and true rotation entries, translations
    /// (baseline units), log normalized focals and normalized principal points. Default 1.
    pub camera: f64,
}

impl Default for LossWeights {
    fn default() -> Self {
        Self {
            pose: 1.0,
            pose_cap: 10.0,
            gc: GcTerms::default(),
            camera: 1.0,
        }
    }
}

/// The loss of one scene and its parts (scalars).
///
/// Example: [the module's](crate::learned::ttr#example).
#[derive(Debug)]
pub struct Loss {
    /// The weighted total.
    pub total: Tensor,
    /// `L_POSE` (mean per joint of the softened L1).
    pub pose: f64,
    /// `L_GC` per joint.
    pub gc: f64,
    /// Camera supervision.
    pub camera: f64,
}

/// The training loss of one scene (see [`LossWeights`]; Direct-F is trained on its `F̃`:
/// L1 to the true `F̃` up to sign plus the GB-2 residuals of its pairs).
///
/// Example: [the module's](crate::learned::ttr#example).
pub fn loss(out: &Output, v: &Views, tg: &Targets, w: &LossWeights, seed: u64) -> Loss {
    let zero = || Tensor::zeros([], (Kind::Float, Device::Cpu));
    let n = v.m.size()[1] as f64;
    let mut total = zero();
    let (mut pose, mut gc, mut cam) = (0.0, 0.0, 0.0);
    if let Some(f) = &out.f {
        // Sign-aligned L1 on F̃ and the bilinear residuals of each pair.
        let d1 = (f - &tg.f)
            .abs()
            .sum_dim_intlist([-1i64, -2].as_slice(), false, None);
        let d2 = (f + &tg.f)
            .abs()
            .sum_dim_intlist([-1i64, -2].as_slice(), false, None);
        let lf = d1.minimum(&d2).mean(Kind::Float);
        let c = v.cameras();
        let mask = v.mask();
        let m0 = v.m.select(0, 0); // [N, 3]
        let mut r2 = zero();
        for i in 1..c {
            let mi = v.m.select(0, i);
            let fi = f.select(0, i - 1);
            let e = (mi.matmul(&fi) * &m0).sum_dim_intlist([-1i64].as_slice(), false, None);
            r2 += (e.square() * mask.select(0, 0) * mask.select(0, i)).sum(Kind::Float);
        }
        let r2 = r2 / n;
        cam = f64::try_from(&lf).unwrap_or(f64::NAN);
        gc = f64::try_from(&r2).unwrap_or(f64::NAN);
        total = lf * w.camera + r2 * w.gc.gb2;
        return Loss {
            total,
            pose,
            gc,
            camera: cam,
        };
    }
    if let Some(j) = &out.joints {
        // Joints seen by at least two cameras.
        let seen = v
            .mask()
            .sum_dim_intlist([0i64].as_slice(), false, None)
            .ge(2.0);
        let e = (j - &tg.joints)
            .abs()
            .sum_dim_intlist([-1i64].as_slice(), false, None); // [N]
        // L1 below the cap, logarithmic beyond: c ln(1 + e / c).
        let e = (e / w.pose_cap).log1p() * w.pose_cap;
        let seen = seen.to_kind(Kind::Float);
        let l = (e * &seen).sum(Kind::Float) / seen.sum(Kind::Float).clamp_min(1.0);
        pose = f64::try_from(&l).unwrap_or(f64::NAN);
        total += l * w.pose;
    }
    if let (Some(k), Some(r), Some(t)) = (&out.k, &out.r, &out.t) {
        let lk = |k: &Tensor| {
            Tensor::stack(
                &[
                    k.select(-2, 0).select(-1, 0).log(),
                    k.select(-2, 1).select(-1, 1).log(),
                    k.select(-2, 0).select(-1, 2),
                    k.select(-2, 1).select(-1, 2),
                ],
                -1,
            )
        };
        let lc = (r - &tg.r).abs().mean(Kind::Float)
            + (t - &tg.t).abs().mean(Kind::Float)
            + (lk(k) - lk(&tg.k)).abs().mean(Kind::Float);
        cam = f64::try_from(&lc).unwrap_or(f64::NAN);
        total += lc * w.camera;
        let g = &w.gc;
        if g.gb2 != 0.0 || g.gb3 != 0.0 || g.gb4 != 0.0 || g.sampson != 0.0 {
            let p = gc_loss::projection(k, r, t).unsqueeze(0);
            let parts = gc_loss::gc_loss(&p, &v.m.unsqueeze(0), &v.mask().unsqueeze(0), g, seed);
            let l = parts.total.squeeze_dim(0) / n;
            gc = f64::try_from(&l).unwrap_or(f64::NAN);
            total += l;
        }
    }
    Loss {
        total,
        pose,
        gc,
        camera: cam,
    }
}

/// Camera errors of a prediction against the truth. A figure the variant cannot give is
/// `NaN`: the camera errors of Direct-F and Direct-3D (no cameras), the MPJPE of Direct-F
/// (no joints).
///
/// Example: [the module's](crate::learned::ttr#example).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct CameraErrors {
    /// Worst rotation error over cameras 1.., degrees.
    pub worst_rotation_deg: f64,
    /// Worst relative focal error over all cameras (mean of fx, fy).
    pub worst_focal: f64,
    /// Worst translation direction error over cameras 1.., degrees.
    pub worst_translation_deg: f64,
    /// MPJPE of the 3D joints (triangulated, or regressed by Direct-3D) seen by two or more
    /// cameras, mm (baseline units times the true baseline).
    pub mpjpe_mm: f64,
}

/// The rig a prediction describes, in camera 0's frame with the unit baseline scaled by
/// `baseline_m` (take it from a known length; 1 gives the unit frame), with the image sizes
/// of `sizes`. `None` for a variant without cameras.
///
/// Example: [the module's](crate::learned::ttr#example).
pub fn predicted_rig(out: &Output, sizes: &[[f64; 2]], baseline_m: f64) -> Option<Rig> {
    let k = Vec::<f64>::try_from(out.k.as_ref()?.to_kind(Kind::Double).flatten(0, -1)).ok()?;
    let r = Vec::<f64>::try_from(out.r.as_ref()?.to_kind(Kind::Double).flatten(0, -1)).ok()?;
    let t = Vec::<f64>::try_from(out.t.as_ref()?.to_kind(Kind::Double).flatten(0, -1)).ok()?;
    let cams = sizes
        .iter()
        .enumerate()
        .map(|(c, size)| {
            let nz = ImageNormalization::from_image_size(*size).ok()?;
            let kt = Matrix3::from_row_slice(&k[9 * c..9 * c + 9]);
            let km = nz.matrix().try_inverse()? * kt;
            let intr = Intrinsics {
                fx: km[(0, 0)],
                fy: km[(1, 1)],
                cx: km[(0, 2)],
                cy: km[(1, 2)],
                skew: 0.0,
            };
            let rm = Matrix3::from_row_slice(&r[9 * c..9 * c + 9]);
            let tv = Vector3::new(t[3 * c], t[3 * c + 1], t[3 * c + 2]) * baseline_m;
            Some(Camera::new(
                format!("cam_{c:02}"),
                intr,
                Pose::new(rm, tv),
                *size,
            ))
        })
        .collect::<Option<Vec<_>>>()?;
    Some(Rig::new(cams))
}

/// The camera errors and MPJPE of `out` on a scene with targets `tg`, for every variant
/// (what a variant does not predict is `NaN`; see [`CameraErrors`]). `None` only when a
/// tensor cannot be read back.
///
/// Example: [the module's](crate::learned::ttr#example).
pub fn camera_errors(out: &Output, v: &Views, tg: &Targets) -> Option<CameraErrors> {
    let to = |x: &Tensor| Vec::<f64>::try_from(x.to_kind(Kind::Double).flatten(0, -1)).ok();
    let mut e = CameraErrors {
        worst_rotation_deg: f64::NAN,
        worst_focal: f64::NAN,
        worst_translation_deg: f64::NAN,
        mpjpe_mm: f64::NAN,
    };
    if let Some(j) = &out.joints {
        let d = to(&(j - &tg.joints)
            .square()
            .sum_dim_intlist([-1i64].as_slice(), false, None)
            .sqrt())?;
        let seen = to(&v.mask().sum_dim_intlist([0i64].as_slice(), false, None))?;
        let (mut s, mut n) = (0.0f64, 0.0f64);
        for (d, c) in d.iter().zip(&seen) {
            if *c >= 2.0 {
                s += d;
                n += 1.0;
            }
        }
        if n > 0.0 {
            e.mpjpe_mm = 1000.0 * tg.baseline * s / n;
        }
    }
    let (Some(k), Some(r), Some(t)) = (&out.k, &out.r, &out.t) else {
        return Some(e);
    };
    let (k, r, t) = (to(k)?, to(r)?, to(t)?);
    let (kt, rt, tt) = (to(&tg.k)?, to(&tg.r)?, to(&tg.t)?);
    let c = v.cameras() as usize;
    e.worst_rotation_deg = 0.0;
    e.worst_focal = 0.0;
    e.worst_translation_deg = 0.0;
    for i in 0..c {
        let f = (k[9 * i] + k[9 * i + 4]) / 2.0;
        let ft = (kt[9 * i] + kt[9 * i + 4]) / 2.0;
        e.worst_focal = e.worst_focal.max((f / ft - 1.0).abs());
        if i == 0 {
            continue;
        }
        let ri = Matrix3::from_row_slice(&r[9 * i..9 * i + 9]);
        let rti = Matrix3::from_row_slice(&rt[9 * i..9 * i + 9]);
        // The angle of R Rtᵀ by atan2 of its skew and symmetric parts: accurate at small
        // angles, where acos of the trace loses half the digits (f32 weights).
        let d = ri * rti.transpose();
        let sin = Vector3::new(
            d[(2, 1)] - d[(1, 2)],
            d[(0, 2)] - d[(2, 0)],
            d[(1, 0)] - d[(0, 1)],
        )
        .norm()
            / 2.0;
        let cos = (d.trace() - 1.0) / 2.0;
        e.worst_rotation_deg = e.worst_rotation_deg.max(sin.atan2(cos).to_degrees());
        let a = Vector3::new(t[3 * i], t[3 * i + 1], t[3 * i + 2]);
        let b = Vector3::new(tt[3 * i], tt[3 * i + 1], tt[3 * i + 2]);
        e.worst_translation_deg = e.worst_translation_deg.max(a.angle(&b).to_degrees());
    }
    Some(e)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learned::scenes::{
        SceneOptions, SceneSource, Split, SyntheticScenes, motion_dir_for_tests,
    };

    fn scene() -> Option<Scene> {
        let dir = motion_dir_for_tests()?;
        let s = SyntheticScenes::new(Split::Train, &dir, SceneOptions::default(), 1).unwrap();
        Some(s.scene(2).unwrap())
    }

    #[test]
    fn gram_schmidt_gives_rotations() {
        let x = {
            let _rng = crate::learned::torch_rng_lock();
            tch::manual_seed(1);
            Tensor::randn([5, 6], (Kind::Float, Device::Cpu))
        };
        let r = rotation_from_6d(&x);
        let rtr = r.transpose(-1, -2).matmul(&r);
        let eye = Tensor::eye(3, (Kind::Float, Device::Cpu));
        assert!(f64::try_from((rtr - eye).abs().max()).unwrap() < 1e-5);
        let det = Tensor::linalg_det(&r);
        assert!(f64::try_from((det - 1.0).abs().max()).unwrap() < 1e-5);
    }

    #[test]
    fn targets_make_the_true_cameras_consistent_with_the_data() {
        let Some(sc) = scene() else { return };
        let v = Views::from_scene(&sc).unwrap();
        let tg = Targets::from_scene(&sc).unwrap();
        // Feeding the truth as the output: the triangulated joints are near the truth,
        // the camera errors vanish, and L_GC is small against a perturbed rig.
        let exact = |perturb: f64| {
            let t = &tg.t + perturb * Tensor::ones_like(&tg.t);
            let t = Tensor::cat(&[tg.t.narrow(0, 0, 2), t.narrow(0, 2, t.size()[0] - 2)], 0);
            let p = gc_loss::projection(&tg.k, &tg.r, &t);
            let pix = v.m.narrow(-1, 0, 2).unsqueeze(0);
            let j = triangulation::triangulate(&p.unsqueeze(0), &pix, &v.confidence.unsqueeze(0))
                .squeeze_dim(0);
            Output {
                k: Some(tg.k.shallow_clone()),
                r: Some(tg.r.shallow_clone()),
                t: Some(t),
                f: None,
                joints: Some(j),
            }
        };
        let out = exact(0.0);
        let e = camera_errors(&out, &v, &tg).unwrap();
        assert!(e.worst_rotation_deg < 1e-3 && e.worst_focal < 1e-5, "{e:?}");
        // 3 px noise, 10 % outliers weighted by confidence: tens of millimetres.
        assert!(e.mpjpe_mm < 150.0, "{e:?}");
        let w = LossWeights::default();
        let good = loss(&out, &v, &tg, &w, 0);
        let bad = loss(&exact(0.3), &v, &tg, &w, 0);
        if sc.rig.len() > 2 {
            assert!(bad.gc > good.gc, "{} vs {}", bad.gc, good.gc);
            assert!(bad.camera > good.camera);
        }
        assert!(good.camera < 1e-5, "{}", good.camera);
        // The predicted rig of the truth is the true rig, up to the unit.
        let sizes: Vec<[f64; 2]> = sc.rig.cameras.iter().map(|c| c.image_size).collect();
        let rig = predicted_rig(&out, &sizes, tg.baseline).unwrap();
        for (a, b) in rig.cameras.iter().zip(&sc.rig.cameras) {
            assert!((a.intrinsics.fx - b.intrinsics.fx).abs() < 1e-3 * b.intrinsics.fx);
        }
    }

    #[test]
    fn every_variant_runs_and_its_loss_has_gradients() {
        let Some(sc) = scene() else { return };
        let v = Views::from_scene(&sc).unwrap();
        let tg = Targets::from_scene(&sc).unwrap();
        for variant in Variant::ALL {
            assert_eq!(Variant::from_name(variant.name()).unwrap(), variant);
            let vs = nn::VarStore::new(Device::Cpu);
            let cfg = Config {
                variant,
                dim: 16,
                heads: 2,
                blocks: 1,
                hidden: 16,
                ..Config::default()
            };
            let m = {
                let _rng = crate::learned::torch_rng_lock();
                tch::manual_seed(0);
                Ttr::new(&vs.root(), cfg).unwrap()
            };
            let out = m.forward(&v);
            assert_eq!(out.k.is_some(), variant.predicts_cameras(), "{variant:?}");
            let l = loss(&out, &v, &tg, &LossWeights::default(), 0);
            let value = f64::try_from(&l.total).unwrap();
            assert!(value.is_finite() && value > 0.0, "{variant:?}: {value}");
            l.total.backward();
            let g: f64 = vs
                .trainable_variables()
                .iter()
                .map(|t| {
                    let g = t.grad();
                    if g.defined() {
                        f64::try_from(g.abs().sum(Kind::Float)).unwrap()
                    } else {
                        0.0
                    }
                })
                .sum();
            assert!(g > 0.0 && g.is_finite(), "{variant:?}: gradient {g}");
        }
        assert!(
            Variant::from_name("nope")
                .unwrap_err()
                .to_string()
                .contains("full")
        );
    }
    #[test]
    fn the_factored_attention_is_the_textbook_block() {
        let Some(sc) = scene() else { return };
        let v = Views::from_scene(&sc).unwrap();
        let weights =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("weights/ttr.safetensors");
        let shipped = crate::learned::train::load(&weights).unwrap();
        let vs = nn::VarStore::new(Device::Cpu);
        let fresh = {
            let _rng = crate::learned::torch_rng_lock();
            tch::manual_seed(3);
            Ttr::new(&vs.root(), Config::default()).unwrap()
        };
        for m in [&shipped.model, &fresh] {
            let (feats, bias, _) = m.pair_inputs(&v);
            let tokens = m.pair_tokens(&feats, &v);
            // The tokens are the embedding's output plus the joint embedding, and the factored
            // products are those of the formed tokens.
            let z = m.embed.l2.forward(&m.embed.l1.forward(&feats).relu())
                + m.joint.forward(&v.joint).unsqueeze(0);
            assert_eq!(
                f64::try_from((tokens.materialize() - &z).abs().max()).unwrap(),
                0.0
            );
            let p = v.cameras() - 1;
            let d = m.config.dim;
            let n = z.size()[1];
            let (x, a) = {
                let _rng = crate::learned::torch_rng_lock();
                tch::manual_seed(6);
                let x = Tensor::randn([p, 8, d], (Kind::Float, Device::Cpu));
                let a = (Tensor::randn([p, 8, n], (Kind::Float, Device::Cpu)) * 3.0)
                    .softmax(-1, Kind::Float);
                (x, a)
            };
            let close = |fast: Tensor, slow: Tensor, what: &str| {
                let scale = f64::try_from(slow.abs().max()).unwrap();
                let diff = f64::try_from((fast - slow).abs().max()).unwrap();
                assert!(diff <= 1e-5 * scale, "{what}: {diff} of {scale}");
            };
            close(tokens.dot(&x), x.matmul(&z.transpose(1, 2)), "x·z");
            close(tokens.pool(&a), a.matmul(&z), "Σ a z");
            let mut g = Tensor::stack(&[&m.pose_token, &m.k_token], 0)
                .unsqueeze(0)
                .expand([p, 2, d], false);
            for b in &m.blocks {
                let fast = b.forward(&g, &tokens, &bias, m.config.heads);
                let slow = b.forward_materialized(&g, &z, &bias, m.config.heads);
                // Layer-normed outputs (order 1): f32 rounding of a different summation order.
                let diff = f64::try_from((&fast - &slow).abs().max()).unwrap();
                assert!(diff < 1e-4, "block output differs by {diff}");
                g = slow;
            }
        }
    }
    #[test]
    fn the_factored_attention_has_the_textbook_gradient() {
        let Some(sc) = scene() else { return };
        let v = Views::from_scene(&sc).unwrap();
        let vs = nn::VarStore::new(Device::Cpu);
        let m = {
            let _rng = crate::learned::torch_rng_lock();
            tch::manual_seed(4);
            Ttr::new(&vs.root(), Config::default()).unwrap()
        };
        let (feats, bias, _) = m.pair_inputs(&v);
        let p = v.cameras() - 1;
        let g = Tensor::stack(&[&m.pose_token, &m.k_token], 0)
            .unsqueeze(0)
            .expand([p, 2, m.config.dim], false);
        let probe = {
            let _rng = crate::learned::torch_rng_lock();
            tch::manual_seed(5);
            Tensor::randn([p, 2, m.config.dim], (Kind::Float, Device::Cpu))
        };
        let grads = |fast: bool| -> Vec<(String, Tensor)> {
            for t in vs.trainable_variables() {
                let mut g = t.grad();
                if g.defined() {
                    let _ = g.zero_();
                }
            }
            let tokens = m.pair_tokens(&feats, &v);
            let out = if fast {
                m.blocks[0].forward(&g, &tokens, &bias, m.config.heads)
            } else {
                m.blocks[0].forward_materialized(&g, &tokens.materialize(), &bias, m.config.heads)
            };
            (out * &probe).sum(Kind::Float).backward();
            let mut named: Vec<(String, Tensor)> = vs
                .variables()
                .into_iter()
                .filter(|(_, t)| t.grad().defined())
                .map(|(n, t)| (n, t.grad().copy()))
                .collect();
            named.sort_by(|a, b| a.0.cmp(&b.0));
            named
        };
        let (fast, slow) = (grads(true), grads(false));
        assert_eq!(fast.len(), slow.len());
        assert!(
            fast.iter().any(|(n, _)| n.starts_with("embed")),
            "the embedding gets a gradient"
        );
        // Relative to each parameter's gradient, or to the largest where it is rounding: the
        // key bias has none (the softmax does not see a shift common to every key).
        let largest = slow
            .iter()
            .map(|(_, b)| f64::try_from(b.abs().max()).unwrap())
            .fold(0.0, f64::max);
        for ((n, a), (_, b)) in fast.iter().zip(&slow) {
            let scale = f64::try_from(b.abs().max()).unwrap().max(1e-3 * largest);
            let diff = f64::try_from((a - b).abs().max()).unwrap();
            assert!(
                diff <= 1e-4 * scale,
                "{n}: gradient differs by {diff} of {scale}"
            );
        }
    }
}
