//! Training and evaluation of the TER ([`super::ter`]) on triangulated synthetic sequences
//! ([`super::sequences`]).
//!
//! The loss is `L_POSE + λ_vel L_vel + λ_jerk L_jerk + λ_equiv L_equiv` (paper eqs. 13 and
//! 32-35): the paper's `L_TER` alone has no data term (a constant output minimizes it), so
//! the L1 distance to the true joints anchors the output, and the variants switch the other
//! terms off ([`Variant`]). The optimizer is Adam, written here over the model's variables so
//! that its moments go into the checkpoint and a resumed run continues bit for bit. Each step
//! draws its batch (and its random rigid transforms) from `(seed, step)` alone.
//!
//! Determinism: one thread (`tch::set_num_threads(1)`, set by [`Trainer::new`]), CPU, a
//! seed for the initial weights (`tch::manual_seed`) and for every draw.
//!
//! # Example
//!
//! A few steps of training on two synthetic sequences, a checkpoint and its resumption, the
//! weights saved and loaded, and the shipped TER on a sequence:
//!
//! ```
//! use gcpose::learned::scenes::{Provenance, Scene, default_motion_dir};
//! use gcpose::learned::sequences::{TriangulationOptions, triangulate_scene};
//! use gcpose::learned::ter::{Config, Variant};
//! use gcpose::learned::ter_train::{
//!     HELD_OUT_SCENES, HELD_OUT_SEED, LossWeights, Metrics, Prepared, StepLosses, TrainOptions, Trainer, evaluate,
//!     held_out_set, load, load_with_manifest, manifest_path, prepare, rectify, scene_options, training_set,
//! };
//! // `cap`: 12 frames of a synthetic capture of the Human3.6M rig, Human3.6M-17 keypoints,
//! // 3 px of noise (hidden lines; see `calibrate`'s example).
//! # use gcpose::layout::Layout;
//! # use gcpose::rigs::spec::RigSpec;
//! # use gcpose::synth::capture::{CaptureOptions, capture};
//! # use gcpose::synth::noise::NoiseOptions;
//! # let cap = capture(&CaptureOptions {
//! #     rig: RigSpec::H36m("S1".into()),
//! #     motion: "data/mocap/cmu/01_01_first360.bvh".into(),
//! #     unit: gcpose::motion::CMU_UNIT_METRES,
//! #     layout: Layout::H36m17,
//! #     frames: 12,
//! #     fps: Some(30.0),
//! #     noise: NoiseOptions { sigma_px: 3.0, ..NoiseOptions::ideal() },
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
//!     provenance: Provenance { index: 0, rig: "h36m:S1".into(), motion: "01_01".into(), start_s: 0.0, speed: 1.0, yaw_deg: 0.0 },
//! };
//! let seqs = vec![triangulate_scene(&scene, &TriangulationOptions::default()); 2];
//! let data: Prepared = prepare(&seqs)?;
//! assert_eq!((data.input.size(), data.skipped), (vec![2, 12, 17, 3], 0));
//!
//! let config = Config { hidden: 16, ..Config::new(17) };
//! let opts = TrainOptions { batch: 2, ..TrainOptions::new(config, 4, 1) };
//! let mut trainer = Trainer::new(opts.clone())?;
//! let losses: Vec<StepLosses> = (0..2).map(|_| trainer.step(&data)).collect();
//! assert!(losses.iter().all(|l| l.total.is_finite() && l.pose > 0.0) && trainer.steps_done() == 2);
//! let dir = tempfile::tempdir().expect("a temporary folder");
//! let checkpoint = dir.path().join("ter.ckpt.safetensors");
//! trainer.save_checkpoint(&checkpoint)?;
//! let mut resumed = Trainer::resume(opts.clone(), &checkpoint)?;
//! assert_eq!((resumed.steps_done(), resumed.options().steps), (2, 4));
//! // The same next step whether the run went on or was resumed.
//! assert!((resumed.step(&data).total - trainer.step(&data).total).abs() < 1e-9);
//! let weights = dir.path().join("ter.safetensors");
//! trainer.save_weights(&weights)?;
//! let (_vs, ter) = load(&weights, config)?;
//! assert_eq!(ter.config(), trainer.ter().config());
//! assert_eq!(manifest_path(&weights), dir.path().join("ter.json"));
//! // Variants train with the loss terms they keep.
//! assert_eq!(LossWeights::default().for_variant(Variant::NoSmoothness).vel, 0.0);
//!
//! // The shipped TER on the sequence: every joint the triangulation gave, rectified.
//! let (_vs, shipped) = load_with_manifest("weights/ter.safetensors".as_ref())?;
//! let rectified = rectify(&shipped, &seqs[0].triangulated)?;
//! assert_eq!(rectified.iter().flatten().flatten().count(), seqs[0].triangulated.iter().flatten().flatten().count());
//! let m: Metrics = evaluate(&shipped, &seqs)?;
//! assert!(m.sequences == 2 && m.per_frame_mm > 0.0 && m.ter_mm > 0.0 && m.butterworth_mm > 0.0);
//! // Its scenes: 64 frames at 60 Hz; the held-out figure is on held_out_set (HELD_OUT_SCENES
//! // scenes drawn with HELD_OUT_SEED), too many for an example.
//! assert_eq!((scene_options().frames, scene_options().fps), (64, vec![60.0]));
//! if let Some(dir) = default_motion_dir() {
//!     let (train, manifest) = training_set(&dir, 2, 9)?;
//!     assert!(train.len() == 2 && manifest.is_object());
//! }
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::loss_equiv::{apply_rigid, equivariance, random_rigid};
use super::loss_jerk::jerk;
use super::loss_pose::pose_l1;
use super::loss_vel::velocity;
use super::scenes::{SceneOptions, SceneSource, Split, SyntheticScenes};
use super::sequences::{Sequence, TriangulationOptions, fill_gaps, sequences};
use super::ter::{Config, KIND, Ter, Variant};
use crate::motion::butterworth::{Butterworth, POSE2SIM_CUTOFF_HZ, smooth_trajectories};
use crate::{Error, Result};
use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;
use tch::{Device, Tensor, nn};

/// The balance weights of the loss.
///
/// Example: [the module's](crate::learned::ter_train#example).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LossWeights {
    /// `λ_vel`. Default 0.001. At σ = 3 px the per-frame noise of `ȳ` (about 0.03 per
    /// coordinate, joints in units of the mean joint distance) gives `L_vel ≈ 0.09` and
    /// `L_jerk ≈ 0.9` against `L_POSE ≈ 0.03` m: larger weights drown the data term, and the
    /// true motion has velocity too.
    pub vel: f64,
    /// `λ_jerk`. Default 0.003 (see `vel`).
    pub jerk: f64,
    /// `λ_equiv` (m⁻², on joints in metres). Default 1.
    pub equiv: f64,
}

impl Default for LossWeights {
    fn default() -> Self {
        Self {
            vel: 0.001,
            jerk: 0.003,
            equiv: 1.0,
        }
    }
}

impl LossWeights {
    /// The weights that `variant` trains with: zero for the terms it leaves out.
    ///
    /// Example: [the module's](crate::learned::ter_train#example).
    pub fn for_variant(&self, variant: Variant) -> Self {
        let smooth = variant.smoothness_loss();
        Self {
            vel: if smooth { self.vel } else { 0.0 },
            jerk: if smooth { self.jerk } else { 0.0 },
            equiv: if variant.equivariance_loss() {
                self.equiv
            } else {
                0.0
            },
        }
    }
}

/// Settings of a training run.
///
/// Example: [the module's](crate::learned::ter_train#example).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TrainOptions {
    /// The model.
    pub config: Config,
    /// Optimizer steps.
    pub steps: usize,
    /// Sequences per step. Default 16.
    pub batch: usize,
    /// Adam's learning rate. Default 1e-3.
    pub learning_rate: f64,
    /// The global norm the gradient is clipped to. Default 1.
    pub clip_norm: f64,
    /// The loss weights (before [`LossWeights::for_variant`]).
    pub weights: LossWeights,
    /// Largest translation of `L_equiv`'s random rigid transforms, m. Default 2.
    pub equiv_translation_m: f64,
    /// Seed of the initial weights, the batches and the transforms.
    pub seed: u64,
}

impl TrainOptions {
    /// Defaults for `config`, `steps` and `seed`.
    ///
    /// Example: [the module's](crate::learned::ter_train#example).
    pub fn new(config: Config, steps: usize, seed: u64) -> Self {
        Self {
            config,
            steps,
            batch: 16,
            learning_rate: 1e-3,
            clip_norm: 1.0,
            weights: LossWeights::default(),
            equiv_translation_m: 2.0,
            seed,
        }
    }
}

/// The scenes the TER trains and is measured on: 64 frames at 60 Hz (the default `--fps` of
/// `calibrate`), everything else the generator's defaults (σ = 3 px, 10% outliers, 5%
/// swaps).
///
/// Example: [the module's](crate::learned::ter_train#example).
pub fn scene_options() -> SceneOptions {
    SceneOptions {
        frames: 64,
        fps: vec![60.0],
        ..SceneOptions::default()
    }
}

/// Seed of the held-out set.
///
/// Example: [the module's](crate::learned::ter_train#example).
pub const HELD_OUT_SEED: u64 = 2026;
/// Scenes in the held-out set.
///
/// Example: [the module's](crate::learned::ter_train#example).
pub const HELD_OUT_SCENES: u64 = 24;

/// The fixed held-out set: [`HELD_OUT_SCENES`] scenes of the held-out split (S9 and S11 rigs,
/// held-out motions) drawn with [`HELD_OUT_SEED`], triangulated.
///
/// Example: [the module's](crate::learned::ter_train#example).
pub fn held_out_set(motion_dir: &Path) -> Result<Vec<Sequence>> {
    let src = SyntheticScenes::new(Split::HeldOut, motion_dir, scene_options(), HELD_OUT_SEED)?;
    sequences(&src, 0..HELD_OUT_SCENES, &TriangulationOptions::default())
}

/// Sequences as tensors: the filled triangulation and the truth, both `[N, T, J, 3]`.
///
/// Example: [the module's](crate::learned::ter_train#example).
pub struct Prepared {
    /// Inputs (missing joints filled by [`fill_gaps`]), metres.
    pub input: Tensor,
    /// True joints, metres.
    pub truth: Tensor,
    /// Sequences left out because a joint was never triangulated.
    pub skipped: usize,
}

fn frames_tensor(frames: &[Vec<Vector3<f64>>]) -> Tensor {
    let (t, j) = (frames.len() as i64, frames[0].len() as i64);
    let flat: Vec<f32> = frames
        .iter()
        .flatten()
        .flat_map(|x| [x.x as f32, x.y as f32, x.z as f32])
        .collect();
    Tensor::from_slice(&flat).view([t, j, 3])
}

/// Stacks `seqs` (one frame count and joint count) into [`Prepared`].
///
/// Example: [the module's](crate::learned::ter_train#example).
pub fn prepare(seqs: &[Sequence]) -> Result<Prepared> {
    let mut inputs = Vec::new();
    let mut truths = Vec::new();
    let mut skipped = 0;
    for s in seqs {
        match fill_gaps(&s.triangulated) {
            Ok(filled) => {
                inputs.push(frames_tensor(&filled));
                truths.push(frames_tensor(&s.truth));
            }
            Err(_) => skipped += 1,
        }
    }
    if inputs.is_empty() {
        return Err(Error::Degenerate(format!(
            "none of the {} sequences has every joint triangulated in some frame",
            seqs.len()
        )));
    }
    let shape = inputs[0].size();
    if inputs.iter().any(|t| t.size() != shape) {
        return Err(Error::Invalid(
            "TER training sequences differ in frame or joint count".into(),
        ));
    }
    Ok(Prepared {
        input: Tensor::stack(&inputs, 0),
        truth: Tensor::stack(&truths, 0),
        skipped,
    })
}

/// The loss terms of one step.
///
/// Example: [the module's](crate::learned::ter_train#example).
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct StepLosses {
    /// `L_POSE`, m.
    pub pose: f64,
    /// `L_vel`.
    pub vel: f64,
    /// `L_jerk`.
    pub jerk: f64,
    /// `L_equiv`, m² (0 when the variant leaves it out).
    pub equiv: f64,
    /// The weighted sum.
    pub total: f64,
}

/// Adam's constants (Kingma & Ba's defaults).
const BETA1: f64 = 0.9;
const BETA2: f64 = 0.999;
const ADAM_EPS: f64 = 1e-8;

/// A TER under training, with its optimizer state.
///
/// Example: [the module's](crate::learned::ter_train#example).
pub struct Trainer {
    opts: TrainOptions,
    /// Owns the variables that `params` share.
    _vs: nn::VarStore,
    ter: Ter,
    names: Vec<String>,
    params: Vec<Tensor>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
    step: usize,
}

impl Trainer {
    /// A fresh TER (weights from `opts.seed`), on one CPU thread.
    ///
    /// Example: [the module's](crate::learned::ter_train#example).
    pub fn new(opts: TrainOptions) -> Result<Self> {
        tch::set_num_threads(1);
        let vs = nn::VarStore::new(Device::Cpu);
        let ter = {
            let _rng = super::torch_rng_lock();
            tch::manual_seed(opts.seed as i64);
            Ter::new(&vs.root(), opts.config)?
        };
        let mut vars: Vec<(String, Tensor)> = vs.variables().into_iter().collect();
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        let (names, params): (Vec<String>, Vec<Tensor>) = vars.into_iter().unzip();
        let m = params.iter().map(Tensor::zeros_like).collect();
        let v = params.iter().map(Tensor::zeros_like).collect();
        Ok(Self {
            opts,
            _vs: vs,
            ter,
            names,
            params,
            m,
            v,
            step: 0,
        })
    }

    /// Steps taken.
    ///
    /// Example: [the module's](crate::learned::ter_train#example).
    pub fn steps_done(&self) -> usize {
        self.step
    }

    /// The options.
    ///
    /// Example: [the module's](crate::learned::ter_train#example).
    pub fn options(&self) -> &TrainOptions {
        &self.opts
    }

    /// The model.
    ///
    /// Example: [the module's](crate::learned::ter_train#example).
    pub fn ter(&self) -> &Ter {
        &self.ter
    }

    /// One optimizer step on a batch drawn from `(seed, step)`.
    ///
    /// Example: [the module's](crate::learned::ter_train#example).
    pub fn step(&mut self, data: &Prepared) -> StepLosses {
        let n = data.input.size()[0];
        let mut rng = ChaCha8Rng::seed_from_u64(self.opts.seed);
        rng.set_stream(self.step as u64 + 1);
        let idx: Vec<i64> = (0..self.opts.batch)
            .map(|_| rng.random_range(0..n))
            .collect();
        let idx = Tensor::from_slice(&idx);
        let input = data.input.index_select(0, &idx); // [B, T, J, 3]
        let truth = data.truth.index_select(0, &idx); // [B, T, J, 3]
        let w = self.opts.weights.for_variant(self.opts.config.variant);
        let out = self.ter.forward(&input);
        let pose = pose_l1(&out.joints, &truth);
        let mut total = pose.shallow_clone();
        let mut losses = StepLosses::default();
        if w.vel > 0.0 || w.jerk > 0.0 {
            let (lv, lj) = (velocity(&out.normalized), jerk(&out.normalized));
            losses.vel = lv.double_value(&[]);
            losses.jerk = lj.double_value(&[]);
            total = &total + lv * w.vel + lj * w.jerk;
        }
        if w.equiv > 0.0 {
            let g = random_rigid(
                rng.random::<u64>(),
                self.opts.batch,
                self.opts.equiv_translation_m,
                KIND,
            );
            let moved = self.ter.forward(&apply_rigid(&input, &g)).joints;
            let le = equivariance(&moved, &out.joints, &g);
            losses.equiv = le.double_value(&[]);
            total = &total + le * w.equiv;
        }
        losses.pose = pose.double_value(&[]);
        losses.total = total.double_value(&[]);
        for p in &mut self.params {
            p.zero_grad();
        }
        total.backward();
        self.adam_update();
        self.step += 1;
        losses
    }

    fn adam_update(&mut self) {
        let t = (self.step + 1) as i32;
        let lr = self.opts.learning_rate;
        tch::no_grad(|| {
            let grads: Vec<Tensor> = self.params.iter().map(Tensor::grad).collect();
            let norm2: f64 = grads
                .iter()
                .filter(|g| g.defined())
                .map(|g| g.square().sum(tch::Kind::Double).double_value(&[]))
                .sum();
            let clip = (self.opts.clip_norm / (norm2.sqrt() + 1e-12)).min(1.0);
            for (((p, g), m), v) in self
                .params
                .iter_mut()
                .zip(grads)
                .zip(&mut self.m)
                .zip(&mut self.v)
            {
                if !g.defined() {
                    continue;
                }
                let g = g * clip;
                *m = &*m * BETA1 + &g * (1.0 - BETA1);
                *v = &*v * BETA2 + g.square() * (1.0 - BETA2);
                let mhat = &*m / (1.0 - BETA1.powi(t));
                let vhat = &*v / (1.0 - BETA2.powi(t));
                let update = mhat / (vhat.sqrt() + ADAM_EPS) * lr;
                let _ = p.f_sub_(&update);
            }
        });
    }

    /// Writes the weights, the Adam moments and the step count to `path` (safetensors),
    /// atomically.
    ///
    /// Example: [the module's](crate::learned::ter_train#example).
    pub fn save_checkpoint(&self, path: &Path) -> Result<()> {
        let mut named: Vec<(String, Tensor)> = Vec::new();
        for ((name, p), (m, v)) in self
            .names
            .iter()
            .zip(&self.params)
            .zip(self.m.iter().zip(&self.v))
        {
            named.push((format!("param/{name}"), p.detach()));
            named.push((format!("adam_m/{name}"), m.shallow_clone()));
            named.push((format!("adam_v/{name}"), v.shallow_clone()));
        }
        named.push(("step".into(), Tensor::from_slice(&[self.step as i64])));
        write_atomic_tensors(path, &named)
    }

    /// A trainer that continues the run whose checkpoint is `path` (written by
    /// [`Trainer::save_checkpoint`] with the same options).
    ///
    /// Example: [the module's](crate::learned::ter_train#example).
    pub fn resume(opts: TrainOptions, path: &Path) -> Result<Self> {
        let mut tr = Self::new(opts)?;
        let named: std::collections::HashMap<String, Tensor> = Tensor::read_safetensors(path)
            .map_err(|e| Error::parse(path, format!("not a TER checkpoint: {e}")))?
            .into_iter()
            .collect();
        let get = |key: String| {
            named
                .get(&key)
                .ok_or_else(|| Error::parse(path, format!("checkpoint lacks `{key}`")))
        };
        tch::no_grad(|| -> Result<()> {
            for (i, name) in tr.names.iter().enumerate() {
                for (prefix, dst) in [
                    ("param", &mut tr.params[i]),
                    ("adam_m", &mut tr.m[i]),
                    ("adam_v", &mut tr.v[i]),
                ] {
                    let src = get(format!("{prefix}/{name}"))?;
                    if src.size() != dst.size() {
                        return Err(Error::parse(
                            path,
                            format!(
                                "`{prefix}/{name}` has shape {:?}, the model {:?}",
                                src.size(),
                                dst.size()
                            ),
                        ));
                    }
                    dst.copy_(src);
                }
            }
            Ok(())
        })?;
        tr.step = get("step".into())?.int64_value(&[0]) as usize;
        Ok(tr)
    }

    /// Writes the model's weights to `path` (safetensors), atomically.
    ///
    /// Example: [the module's](crate::learned::ter_train#example).
    pub fn save_weights(&self, path: &Path) -> Result<()> {
        let named: Vec<(String, Tensor)> = self
            .names
            .iter()
            .zip(&self.params)
            .map(|(n, p)| (n.clone(), p.detach()))
            .collect();
        write_atomic_tensors(path, &named)
    }
}

fn write_atomic_tensors(path: &Path, named: &[(String, Tensor)]) -> Result<()> {
    let tmp = path.with_extension("tmp.safetensors");
    let refs: Vec<(&str, &Tensor)> = named.iter().map(|(n, t)| (n.as_str(), t)).collect();
    Tensor::write_safetensors(&refs, &tmp)
        .map_err(|e| Error::io(&tmp, std::io::Error::other(e.to_string())))?;
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

/// A trained TER loaded from `path` (written by [`Trainer::save_weights`]) for `config`.
///
/// Example: [the module's](crate::learned::ter_train#example).
pub fn load(path: &Path, config: Config) -> Result<(nn::VarStore, Ter)> {
    let mut vs = nn::VarStore::new(Device::Cpu);
    let ter = {
        let _rng = super::torch_rng_lock();
        Ter::new(&vs.root(), config)?
    };
    vs.load(path)
        .map_err(|e| Error::parse(path, format!("not TER weights for {config:?}: {e}")))?;
    Ok((vs, ter))
}

/// The manifest beside a weights file: `ter.safetensors` has `ter.json`.
///
/// Example: [the module's](crate::learned::ter_train#example).
pub fn manifest_path(weights: &Path) -> std::path::PathBuf {
    weights.with_extension("json")
}

/// A trained TER loaded from `weights`, its configuration read from the manifest beside it
/// ([`manifest_path`]). Errors name the file that is missing or malformed.
///
/// Example: [the module's](crate::learned::ter_train#example).
pub fn load_with_manifest(weights: &Path) -> Result<(nn::VarStore, Ter)> {
    let mp = manifest_path(weights);
    let text = std::fs::read_to_string(&mp).map_err(|e| Error::io(&mp, e))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| Error::parse(&mp, e.to_string()))?;
    let config: Config = serde_json::from_value(v["config"].clone())
        .map_err(|e| Error::parse(&mp, format!("field `config`: {e}")))?;
    load(weights, config)
}

/// The TER on one sequence of triangulated joints `points[frame][joint]` (metres): missing
/// joints are filled ([`fill_gaps`]) for the model, and stay missing in the output.
///
/// Example: [the module's](crate::learned::ter_train#example).
pub fn rectify(
    ter: &Ter,
    points: &[Vec<Option<Vector3<f64>>>],
) -> Result<Vec<Vec<Option<Vector3<f64>>>>> {
    let j = ter.config().num_joints;
    if let Some((f, p)) = points.iter().enumerate().find(|(_, p)| p.len() != j) {
        return Err(Error::Invalid(format!(
            "TER: frame {f} has {} joints, the model was trained for {j}",
            p.len()
        )));
    }
    if points.is_empty() {
        return Ok(Vec::new());
    }
    let filled = fill_gaps(points)?;
    let out = tch::no_grad(|| ter.forward(&frames_tensor(&filled).unsqueeze(0)).joints);
    let v = Vec::<f32>::try_from(out.flatten(0, -1))
        .map_err(|e| Error::Invalid(format!("TER output: {e}")))?;
    Ok(points
        .iter()
        .enumerate()
        .map(|(f, frame)| {
            frame
                .iter()
                .enumerate()
                .map(|(k, p)| {
                    p.map(|_| {
                        let o = 3 * (f * j + k);
                        Vector3::new(v[o] as f64, v[o + 1] as f64, v[o + 2] as f64)
                    })
                })
                .collect()
        })
        .collect())
}

/// MPJPE (mm) of the held-out figure, each over the joints that the per-frame triangulation
/// gives (the others are missing from every method's output alike).
///
/// Example: [the module's](crate::learned::ter_train#example).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Metrics {
    /// Per-frame triangulation.
    pub per_frame_mm: f64,
    /// Zero-phase Butterworth at 6 Hz ([`crate::motion::butterworth`]).
    pub butterworth_mm: f64,
    /// The TER.
    pub ter_mm: f64,
    /// Sequences measured.
    pub sequences: usize,
}

/// [`Metrics`] of `ter` on `seqs`; sequences with a joint never triangulated are left out.
///
/// Example: [the module's](crate::learned::ter_train#example).
pub fn evaluate(ter: &Ter, seqs: &[Sequence]) -> Result<Metrics> {
    let (mut pf, mut bw, mut te) = (Vec::new(), Vec::new(), Vec::new());
    let mut truth = Vec::new();
    let mut measured = 0;
    for s in seqs {
        let Ok(rect) = rectify(ter, &s.triangulated) else {
            continue;
        };
        measured += 1;
        let filter = Butterworth::low_pass(POSE2SIM_CUTOFF_HZ, s.fps)?;
        bw.extend(smooth_trajectories(&filter, &s.triangulated)?);
        pf.extend(s.triangulated.iter().cloned());
        te.extend(rect);
        truth.extend(s.truth_options());
    }
    let mm = |est: &[Vec<Option<Vector3<f64>>>]| {
        crate::eval::pose::mpjpe(est, &truth)
            .map(|m| 1000.0 * m)
            .ok_or_else(|| Error::Degenerate("no joint to measure".into()))
    };
    Ok(Metrics {
        per_frame_mm: mm(&pf)?,
        butterworth_mm: mm(&bw)?,
        ter_mm: mm(&te)?,
        sequences: measured,
    })
}

/// A training source: the triangulated sequences of the first `scenes` training scenes of
/// `seed`.
///
/// Example: [the module's](crate::learned::ter_train#example).
pub fn training_set(
    motion_dir: &Path,
    scenes: u64,
    seed: u64,
) -> Result<(Vec<Sequence>, serde_json::Value)> {
    let src = SyntheticScenes::new(Split::Train, motion_dir, scene_options(), seed)?;
    let seqs = sequences(&src, 0..scenes, &TriangulationOptions::default())?;
    Ok((seqs, src.describe()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learned::scenes::default_motion_dir;

    fn tiny_data() -> Option<Prepared> {
        let Some(dir) = default_motion_dir() else {
            assert!(
                std::env::var("CI").as_deref() != Ok("true"),
                "CI must have the shared mocap folder"
            );
            return None;
        };
        let src = SyntheticScenes::new(
            Split::Train,
            &dir,
            SceneOptions {
                frames: 12,
                ..scene_options()
            },
            3,
        )
        .unwrap();
        let seqs = sequences(&src, 0..4, &TriangulationOptions::default()).unwrap();
        Some(prepare(&seqs).unwrap())
    }

    fn options() -> TrainOptions {
        TrainOptions {
            batch: 3,
            learning_rate: 3e-3,
            ..TrainOptions::new(
                Config {
                    hidden: 8,
                    ..Config::new(17)
                },
                6,
                11,
            )
        }
    }

    fn weights(t: &Trainer) -> Vec<Vec<f32>> {
        t.params
            .iter()
            .map(|p| Vec::<f32>::try_from(p.flatten(0, -1)).unwrap())
            .collect()
    }

    /// Two runs with one seed agree bit for bit, and a run stopped at a checkpoint and resumed
    /// ends where the uninterrupted run ends; another seed ends elsewhere.
    #[test]
    fn training_is_deterministic_and_resumes_from_a_checkpoint() {
        let Some(data) = tiny_data() else {
            return;
        };
        let mut a = Trainer::new(options()).unwrap();
        let first = a.step(&data);
        for _ in 1..6 {
            a.step(&data);
        }
        let mut b = Trainer::new(options()).unwrap();
        for _ in 0..3 {
            b.step(&data);
        }
        let dir = tempfile::tempdir().unwrap();
        let ckpt = dir.path().join("ter.checkpoint.safetensors");
        b.save_checkpoint(&ckpt).unwrap();
        drop(b);
        let mut c = Trainer::resume(options(), &ckpt).unwrap();
        assert_eq!(c.steps_done(), 3);
        for _ in 0..3 {
            c.step(&data);
        }
        assert_eq!(weights(&a), weights(&c));
        let mut d = Trainer::new(TrainOptions {
            seed: 12,
            ..options()
        })
        .unwrap();
        for _ in 0..6 {
            d.step(&data);
        }
        assert_ne!(weights(&a), weights(&d));
        assert!(first.pose > 0.0 && first.equiv >= 0.0 && first.total.is_finite());
        // The saved weights load into a model that gives the trained model's output.
        let w = dir.path().join("ter.safetensors");
        a.save_weights(&w).unwrap();
        let (_vs, loaded) = load(&w, options().config).unwrap();
        let x = data.input.narrow(0, 0, 1);
        let (ya, yb) = tch::no_grad(|| (a.ter().forward(&x).joints, loaded.forward(&x).joints));
        assert!(ya.equal(&yb));
        // A checkpoint of another model is refused, naming the file.
        let other = TrainOptions {
            config: Config {
                hidden: 9,
                ..options().config
            },
            ..options()
        };
        let e = Trainer::resume(other, &ckpt).err().unwrap().to_string();
        assert!(e.contains("ter.checkpoint.safetensors"), "{e}");
    }

    /// The loss reaches the weights through the rigid head: on inputs that are the true
    /// poses turned by 0.3 rad about the vertical through their centroid, 150 steps take the
    /// pose loss well below the untrained TER's (the identity).
    #[test]
    fn training_learns_to_undo_a_constant_rotation() {
        let Some(data) = tiny_data() else {
            return;
        };
        let (sn, cs) = 0.3f32.sin_cos();
        let r = Tensor::from_slice(&[cs, -sn, 0.0, sn, cs, 0.0, 0.0, 0.0, 1.0]).view([3, 3]);
        let c = data.truth.mean_dim(2, true, KIND); // [N, T, 1, 3]
        let turned = Prepared {
            input: (&data.truth - &c).matmul(&r.tr()) + &c,
            truth: data.truth.shallow_clone(),
            skipped: 0,
        };
        let mut t = Trainer::new(TrainOptions {
            steps: 150,
            ..options()
        })
        .unwrap();
        let eval = |t: &Trainer| {
            tch::no_grad(|| {
                pose_l1(&t.ter().forward(&turned.input).joints, &turned.truth).double_value(&[])
            })
        };
        let before = eval(&t);
        for _ in 0..150 {
            t.step(&turned);
        }
        let after = eval(&t);
        assert!(after < 0.5 * before, "L_POSE {before} -> {after}");
    }
}
