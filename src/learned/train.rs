//! Training of the TTR: a seeded loop over a [`SceneSource`], Adam written out here so that
//! its moments go into the checkpoint (a resumed run continues exactly where it stopped), a
//! held-out evaluation, and a manifest beside every weight file.
//!
//! Determinism. Step `s` trains on scenes `s k .. s k + k - 1` of the source (`k` =
//! [`TrainOptions::scenes_per_step`]); weights start from [`init_weights`] with the seed; libtorch
//! runs on one thread ([`train`] sets it). So a seed gives the same weights bit for bit, and a
//! run resumed from a checkpoint gives the weights of the uninterrupted run (tested).
//!
//! Files. `--out W.safetensors` gets the weights (written atomically), `W.manifest.json` the
//! manifest (command, seed, split, commit, configuration, options, metrics), and
//! `W.ckpt.safetensors` with `W.ckpt.json` the checkpoint (weights, Adam moments, step),
//! rewritten every [`TrainOptions::checkpoint_every`] steps and kept after the run, so that a
//! longer run with the same options resumes from it.
//!
//! Placement. The shipped weights train on a mixture of subject placements rather than on
//! an input normalized against placement: of the Human3.6M-rig scenes (60 % of the training
//! scenes, `--h36m-fraction 0.6`), half keep the subject within 0.5 m of where the optical
//! axes meet and half put it up to 2.5 m off (`--h36m-reach 2.5 --h36m-off-centre 0.5`,
//! [`SceneOptions::h36m_off_centre_fraction`]). One reach for every scene fails one side:
//! 0.5 m, the repro's walks 1.4 to 2.2 m off the centre (worst rotation 179°); 2.5 m, the
//! centred held-out cuts (16.2°). The mixture keeps as many centred Human3.6M scenes as the
//! 0.5 m run had (30 % of all) and adds as many off-centre ones. Normalizing the TTR's input
//! against placement was not tried: it changes the model's tokens, the mixture only the data.
//! The figures are in the README (Learned path: the TTR).
//!
//! # Example
//!
//! Three steps on a source of one's own, written with its manifest and checkpoint, loaded
//! back and evaluated:
//!
//! ```
//! use gcpose::learned::scenes::{Provenance, Scene, SceneSource};
//! use gcpose::learned::train::{
//!     HeldOutMetrics, LrSchedule, MAX_GRAD_NORM, Manifest, StepReport, TrainOptions, Trained, evaluate,
//!     held_out_scene_options, init_weights, load, manifest_path, train,
//! };
//! use gcpose::learned::ttr::{Config, Ttr};
//! // `cap`: 6 frames of a synthetic capture of the Human3.6M rig, Human3.6M-17 keypoints
//! // (hidden lines; see `calibrate`'s example): every scene of the source below.
//! # use gcpose::layout::Layout;
//! # use gcpose::rigs::spec::RigSpec;
//! # use gcpose::synth::capture::{CaptureOptions, capture};
//! # use gcpose::synth::noise::NoiseOptions;
//! # let cap = capture(&CaptureOptions {
//! #     rig: RigSpec::H36m("S1".into()),
//! #     motion: "data/mocap/cmu/01_01_first360.bvh".into(),
//! #     unit: gcpose::motion::CMU_UNIT_METRES,
//! #     layout: Layout::H36m17,
//! #     frames: 6,
//! #     fps: Some(30.0),
//! #     noise: NoiseOptions { sigma_px: 2.0, ..NoiseOptions::ideal() },
//! #     seed: 1,
//! #     k1: None,
//! #     k2: None,
//! #     time_offsets: None,
//! # })?;
//! # let det = cap.subject_detections(Layout::H36m17);
//! struct One(Scene);
//! impl SceneSource for One {
//!     fn scene(&self, index: u64) -> gcpose::Result<Scene> {
//!         Ok(Scene { provenance: Provenance { index, ..self.0.provenance.clone() }, ..self.0.clone() })
//!     }
//!     fn describe(&self) -> serde_json::Value {
//!         serde_json::json!("one bundled scene")
//!     }
//! }
//! let source = One(Scene {
//!     rig: cap.rig.clone(),
//!     joints: cap.truth.clone(),
//!     detections: cap.views.iter().map(|v| v.iter().map(|d| d.subject.clone()).collect()).collect(),
//!     fps: cap.fps,
//!     layout: Layout::H36m17,
//!     provenance: Provenance { index: 0, rig: "h36m:S1".into(), motion: "01_01".into(), start_s: 0.0, speed: 1.0, yaw_deg: 0.0 },
//! });
//! let opts = TrainOptions {
//!     config: Config { dim: 16, heads: 2, blocks: 1, hidden: 32, ..Config::default() },
//!     steps: 3,
//!     scenes_per_step: 1,
//!     checkpoint_every: 2,
//!     eval_scenes: 1,
//!     lr_schedule: LrSchedule::from_name("cosine")?,
//!     ..TrainOptions::default()
//! };
//! opts.validate()?;
//! assert!(TrainOptions { steps: 0, ..opts.clone() }.validate().is_err());
//! // The cosine schedule: the base rate at step 0, half of it half way.
//! let s = opts.lr_schedule;
//! assert_eq!((s.name(), s.rate(1e-3, 0, 10)), ("cosine", 1e-3));
//! assert!((s.rate(1e-3, 5, 10) - 5e-4).abs() < 1e-12);
//!
//! let dir = tempfile::tempdir().expect("a temporary folder");
//! let out = dir.path().join("ttr.safetensors");
//! let mut reports: Vec<StepReport> = Vec::new();
//! // Each step's gradient is clipped to a global norm of MAX_GRAD_NORM.
//! let manifest: Manifest = train(&opts, &source, &source, &out, vec!["doc".into()], |r| reports.push(r.clone()))?;
//! assert_eq!((reports.len(), reports[2].step, reports[2].steps), (3, 3, 3));
//! assert!(manifest.final_loss.is_finite() && manifest.options == opts && manifest.resumed_from == 0);
//! assert!(manifest_path(&out).is_file());
//! let trained: Trained = load(&out)?;
//! assert_eq!(trained.manifest.seed, opts.seed);
//! let m: HeldOutMetrics = evaluate(&trained.model, &source, 1, &opts.loss)?;
//! assert!(m.scenes == 1 && m.loss.is_finite());
//!
//! // Weights drawn from a seed, not from libtorch's shared generator.
//! let (a, b) = (tch::nn::VarStore::new(tch::Device::Cpu), tch::nn::VarStore::new(tch::Device::Cpu));
//! let (_ma, _mb) = (Ttr::new(&a.root(), opts.config)?, Ttr::new(&b.root(), opts.config)?);
//! init_weights(&a, 5);
//! init_weights(&b, 5);
//! let (va, vb) = (a.variables(), b.variables());
//! assert!(va.iter().all(|(name, t)| (t - &vb[name]).abs().max().double_value(&[]) == 0.0));
//! assert_eq!(held_out_scene_options(), gcpose::learned::scenes::SceneOptions::default());
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::scenes::{SceneOptions, SceneSource};
use super::ttr::{self, Config, LossWeights, Targets, Ttr, Views};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use tch::{Device, Tensor, nn};

/// Options of a training run.
///
/// Example: [the module's](crate::learned::train#example).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainOptions {
    /// The model.
    pub config: Config,
    /// The loss.
    pub loss: LossWeights,
    /// Optimizer steps. Default 2000.
    pub steps: usize,
    /// Seed of the weights' initialization and of the scenes. Default 0.
    pub seed: u64,
    /// Adam's learning rate (the paper's 4e-4; more suits short CPU runs). Default 1e-3.
    pub learning_rate: f64,
    /// Scenes whose gradients are summed per step. Default 4.
    pub scenes_per_step: usize,
    /// Steps between checkpoints. Default 100.
    pub checkpoint_every: usize,
    /// Held-out scenes of the final evaluation. Default 32.
    pub eval_scenes: usize,
    /// The first steps train on the camera supervision alone (`L_POSE` and `L_GC` weighted
    /// 0): both go through the joints triangulated on the predicted cameras, and on the
    /// cameras of an untrained model those are far off and their gradients point anywhere
    /// (measured on four training scenes at the initial weights: gradient norms 270-2800
    /// for `L_POSE`, 40-310 for `L_GC`, 7-14 for the camera term; after clipping the camera
    /// term is lost, and in 20 such steps the camera loss stayed at 1.3 while `L_POSE` fell
    /// from 6.2 to 0.7). Default 0 (older manifests lack it).
    #[serde(default)]
    pub camera_warmup_steps: usize,
    /// How the learning rate changes over the run. Default constant (older manifests lack
    /// it).
    #[serde(default)]
    pub lr_schedule: LrSchedule,
}

/// The learning rate over a run of `steps` steps.
///
/// Example: [the module's](crate::learned::train#example).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LrSchedule {
    /// [`TrainOptions::learning_rate`] throughout.
    #[default]
    Constant,
    /// Cosine decay (Loshchilov & Hutter 2017, one cycle, no restart): step `s` of `S` runs
    /// at `lr (1 + cos(π s / S)) / 2`, from `lr` down to near 0 at the last step. It depends
    /// on `S`: a checkpoint resumes only into a run of the same length.
    Cosine,
}

impl LrSchedule {
    /// The command-line name (`constant`, `cosine`).
    ///
    /// Example: [the module's](crate::learned::train#example).
    pub fn name(&self) -> &'static str {
        match self {
            LrSchedule::Constant => "constant",
            LrSchedule::Cosine => "cosine",
        }
    }

    /// The schedule of a command-line name; the error lists the valid names.
    ///
    /// Example: [the module's](crate::learned::train#example).
    pub fn from_name(s: &str) -> Result<Self> {
        [LrSchedule::Constant, LrSchedule::Cosine]
            .into_iter()
            .find(|v| v.name() == s)
            .ok_or_else(|| {
                Error::Invalid(format!(
                    "unknown learning-rate schedule `{s}` (valid: constant, cosine)"
                ))
            })
    }

    /// The learning rate of step `step` (0-based) of `steps` from the base rate `lr`.
    ///
    /// Example: [the module's](crate::learned::train#example).
    pub fn rate(&self, lr: f64, step: usize, steps: usize) -> f64 {
        match self {
            LrSchedule::Constant => lr,
            LrSchedule::Cosine => {
                let x = step as f64 / steps.max(1) as f64;
                lr * 0.5 * (1.0 + (std::f64::consts::PI * x).cos())
            }
        }
    }
}

impl Default for TrainOptions {
    fn default() -> Self {
        Self {
            config: Config::default(),
            loss: LossWeights::default(),
            steps: 2000,
            seed: 0,
            learning_rate: 1e-3,
            scenes_per_step: 4,
            checkpoint_every: 100,
            eval_scenes: 32,
            camera_warmup_steps: 0,
            lr_schedule: LrSchedule::Constant,
        }
    }
}

impl TrainOptions {
    /// A valid configuration, at least one step and scene, a positive learning rate.
    ///
    /// Example: [the module's](crate::learned::train#example).
    pub fn validate(&self) -> Result<()> {
        self.config.validate()?;
        if self.steps == 0 || self.scenes_per_step == 0 || self.checkpoint_every == 0 {
            return Err(Error::Invalid(format!(
                "train options: steps {}, scenes_per_step {} and checkpoint_every {} must be \
                 at least 1",
                self.steps, self.scenes_per_step, self.checkpoint_every
            )));
        }
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return Err(Error::Invalid(format!(
                "train options: learning_rate {} must be positive",
                self.learning_rate
            )));
        }
        Ok(())
    }
}

/// One step's figures, for a progress bar.
///
/// Example: [the module's](crate::learned::train#example).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct StepReport {
    /// Steps done.
    pub step: usize,
    /// Of how many.
    pub steps: usize,
    /// Mean total loss over the step's scenes.
    pub loss: f64,
    /// Mean `L_POSE`.
    pub pose: f64,
    /// Mean `L_GC` per joint.
    pub gc: f64,
    /// Mean camera supervision.
    pub camera: f64,
    /// Steps skipped so far in this run (a non-finite loss or gradient).
    pub skipped: usize,
}

/// The held-out figures of a model. A figure the variant cannot give is `NaN` (JSON has no
/// `NaN`: it is written `null` and read back as `NaN`): the camera figures of Direct-F and
/// Direct-3D, the MPJPE of Direct-F.
///
/// Example: [the module's](crate::learned::train#example).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct HeldOutMetrics {
    /// Scenes evaluated.
    pub scenes: usize,
    /// Mean training loss on them.
    #[serde(deserialize_with = "nan_if_null")]
    pub loss: f64,
    /// Median over scenes of the worst camera rotation error, degrees (camera variants).
    #[serde(deserialize_with = "nan_if_null")]
    pub median_worst_rotation_deg: f64,
    /// Median over scenes of the worst relative focal error (camera variants).
    #[serde(deserialize_with = "nan_if_null")]
    pub median_worst_focal: f64,
    /// Mean MPJPE of the TTR's own 3D joints (triangulated on its cameras, or regressed by
    /// Direct-3D), mm.
    #[serde(deserialize_with = "nan_if_null")]
    pub mean_mpjpe_mm: f64,
    /// Fraction of scenes with worst rotation <= 2 degrees and worst focal <= 5 % (camera
    /// variants).
    #[serde(deserialize_with = "nan_if_null")]
    pub success_rate: f64,
}

/// An `f64` written by `serde_json`, which writes a non-finite number as `null`: `null`
/// reads back as `NaN`.
fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> std::result::Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// The manifest written beside a weight file.
///
/// Example: [the module's](crate::learned::train#example).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Manifest {
    /// `gcpose-ttr-weights`.
    pub format: String,
    /// The command line that produced the weights.
    pub command: Vec<String>,
    /// The seed.
    pub seed: u64,
    /// The git commit of the source (`GCPOSE_COMMIT` at build time, else `git rev-parse
    /// HEAD` at run time, else `unknown`).
    pub commit: String,
    /// The training options (model configuration included).
    pub options: TrainOptions,
    /// The training data (the source's description: split, clips, rigs, options).
    pub train_data: serde_json::Value,
    /// The held-out data the metrics come from.
    pub held_out_data: serde_json::Value,
    /// Held-out figures of the final weights.
    pub metrics: HeldOutMetrics,
    /// Loss of the last step.
    pub final_loss: f64,
    /// The step a resumed run started from (0 for a fresh run).
    pub resumed_from: usize,
}

/// Where the manifest of a weight file goes: `W.manifest.json` beside `W.safetensors`.
///
/// Example: [the module's](crate::learned::train#example).
pub fn manifest_path(weights: &Path) -> PathBuf {
    weights.with_extension("manifest.json")
}

fn checkpoint_paths(weights: &Path) -> (PathBuf, PathBuf) {
    (
        weights.with_extension("ckpt.safetensors"),
        weights.with_extension("ckpt.json"),
    )
}

fn commit() -> String {
    if let Some(c) = option_env!("GCPOSE_COMMIT") {
        return c.to_string();
    }
    std::process::Command::new("git")
        .args(["rev-parse", "HEAD"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".into())
}

/// Adam (Kingma & Ba 2015, β = (0.9, 0.999), ε = 1e-8) over named variables, with its
/// moments kept by name for checkpoints.
struct Adam {
    names: Vec<String>,
    vars: Vec<Tensor>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
    t: i64,
    lr: f64,
}

impl Adam {
    fn new(vs: &nn::VarStore, lr: f64) -> Self {
        let mut named: Vec<(String, Tensor)> = vs.variables().into_iter().collect();
        named.sort_by(|a, b| a.0.cmp(&b.0));
        let (names, vars): (Vec<_>, Vec<_>) = named.into_iter().unzip();
        let m = vars.iter().map(Tensor::zeros_like).collect();
        let v = vars.iter().map(Tensor::zeros_like).collect();
        Self {
            names,
            vars,
            m,
            v,
            t: 0,
            lr,
        }
    }

    fn zero_grad(&mut self) {
        for x in &mut self.vars {
            let mut g = x.grad();
            if g.defined() {
                let _ = g.zero_();
            }
        }
    }

    /// The global norm of the gradients (`NaN` when one is not finite).
    fn grad_norm(&self) -> f64 {
        let mut sq = 0.0;
        for x in &self.vars {
            let g = x.grad();
            if g.defined() {
                sq += f64::try_from(g.square().sum(tch::Kind::Double)).unwrap_or(f64::NAN);
            }
        }
        sq.sqrt()
    }

    /// Scales every gradient by `s`.
    fn scale_grad(&mut self, s: f64) {
        tch::no_grad(|| {
            for x in &self.vars {
                let mut g = x.grad();
                if g.defined() {
                    let _ = g.g_mul_scalar_(s);
                }
            }
        });
    }

    fn step(&mut self) {
        let (b1, b2, eps) = (0.9, 0.999, 1e-8);
        self.t += 1;
        let c1 = 1.0 - powi(b1, self.t);
        let c2 = 1.0 - powi(b2, self.t);
        tch::no_grad(|| {
            for ((x, m), v) in self.vars.iter_mut().zip(&mut self.m).zip(&mut self.v) {
                let g = x.grad();
                if !g.defined() {
                    continue;
                }
                let _ = m.g_mul_scalar_(b1).g_add_(&(&g * (1.0 - b1)));
                let _ = v.g_mul_scalar_(b2).g_add_(&(g.square() * (1.0 - b2)));
                let update = (&*m / c1) / ((&*v / c2).sqrt() + eps) * self.lr;
                let _ = x.g_sub_(&update);
            }
        });
    }

    fn tensors(&self) -> Vec<(String, Tensor)> {
        let mut out = Vec::new();
        for (i, n) in self.names.iter().enumerate() {
            out.push((format!("param/{n}"), self.vars[i].detach()));
            out.push((format!("adam_m/{n}"), self.m[i].shallow_clone()));
            out.push((format!("adam_v/{n}"), self.v[i].shallow_clone()));
        }
        out
    }

    fn restore(&mut self, saved: &[(String, Tensor)], t: i64) -> Result<()> {
        let find = |key: String| {
            saved
                .iter()
                .find(|(n, _)| *n == key)
                .map(|(_, t)| t.shallow_clone())
                .ok_or_else(|| Error::Invalid(format!("checkpoint lacks tensor `{key}`")))
        };
        for i in 0..self.names.len() {
            let n = &self.names[i];
            let (p, m, v) = (
                find(format!("param/{n}"))?,
                find(format!("adam_m/{n}"))?,
                find(format!("adam_v/{n}"))?,
            );
            if p.size() != self.vars[i].size() {
                return Err(Error::Invalid(format!(
                    "checkpoint tensor `{n}` has shape {:?}, the model {:?}",
                    p.size(),
                    self.vars[i].size()
                )));
            }
            tch::no_grad(|| self.vars[i].copy_(&p));
            self.m[i] = m;
            self.v[i] = v;
        }
        self.t = t;
        Ok(())
    }
}

/// Initializes every weight from a `ChaCha8Rng` seeded with `seed` (not from libtorch's
/// global generator, which other threads of the process may draw from), variables in name
/// order: matrices `U(±1/√fan_in)` (PyTorch's default bound for linear layers; the joint
/// embedding included), vectors `U(±0.02)` (biases and the query tokens), layer norms at
/// weight 1 and bias 0, the shared `K` at its prior.
///
/// Example: [the module's](crate::learned::train#example).
pub fn init_weights(vs: &nn::VarStore, seed: u64) {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut named: Vec<(String, Tensor)> = vs.variables().into_iter().collect();
    named.sort_by(|a, b| a.0.cmp(&b.0));
    for (name, mut t) in named {
        if name.ends_with("k_shared") || name.split('.').any(|p| p.starts_with("ln")) {
            continue;
        }
        let size = t.size();
        let n: i64 = size.iter().product();
        let bound = match size.as_slice() {
            [_, fan_in] => 1.0 / (*fan_in as f64).sqrt(),
            _ => 0.02,
        };
        let v: Vec<f32> = (0..n)
            .map(|_| rng.random_range(-bound..bound) as f32)
            .collect();
        tch::no_grad(|| t.copy_(&Tensor::from_slice(&v).reshape(size.as_slice())));
    }
}

/// Largest global gradient norm of a step; larger ones are scaled down to it.
///
/// Example: [the module's](crate::learned::train#example).
pub const MAX_GRAD_NORM: f64 = 5.0;

fn powi(b: f64, t: i64) -> f64 {
    b.powi(t as i32)
}

#[derive(Serialize, Deserialize)]
struct CheckpointState {
    step: usize,
    options: TrainOptions,
    last_loss: f64,
}

/// The loss and figures of one scene (forward and loss, no backward).
fn scene_loss(
    model: &Ttr,
    source: &dyn SceneSource,
    index: u64,
    w: &LossWeights,
) -> Result<(ttr::Loss, Views, Targets, ttr::Output)> {
    let scene = source.scene(index)?;
    let views = Views::from_scene(&scene)?;
    let targets = Targets::from_scene(&scene)?;
    let out = model.forward(&views);
    let l = ttr::loss(&out, &views, &targets, w, index);
    Ok((l, views, targets, out))
}

/// Evaluates `model` on the first `scenes` scenes of `source`, on one libtorch thread (the
/// GC term of a poor rig is ill-conditioned in f32, so the order of a threaded reduction
/// shows in the loss).
///
/// Example: [the module's](crate::learned::train#example).
pub fn evaluate(
    model: &Ttr,
    source: &dyn SceneSource,
    scenes: usize,
    w: &LossWeights,
) -> Result<HeldOutMetrics> {
    let mut rot = Vec::new();
    let mut foc = Vec::new();
    let (mut mpjpe, mut loss, mut ok, mut measured) = (0.0, 0.0, 0usize, 0usize);
    let cameras = model.config().variant.predicts_cameras();
    tch::set_num_threads(1);
    tch::no_grad(|| -> Result<()> {
        for i in 0..scenes as u64 {
            let (l, views, targets, out) = scene_loss(model, source, i, w)?;
            loss += f64::try_from(&l.total).unwrap_or(f64::NAN);
            let e = ttr::camera_errors(&out, &views, &targets).ok_or_else(|| {
                Error::Invalid(format!(
                    "held-out scene {i}: the TTR's output cannot be read"
                ))
            })?;
            if e.mpjpe_mm.is_finite() {
                mpjpe += e.mpjpe_mm;
                measured += 1;
            }
            if cameras {
                rot.push(e.worst_rotation_deg);
                foc.push(e.worst_focal);
                ok += (e.worst_rotation_deg <= 2.0 && e.worst_focal <= 0.05) as usize;
            }
        }
        Ok(())
    })?;
    let median = |v: &mut Vec<f64>| {
        if v.is_empty() {
            return f64::NAN;
        }
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let n = scenes.max(1) as f64;
    Ok(HeldOutMetrics {
        scenes,
        loss: loss / n,
        median_worst_rotation_deg: median(&mut rot),
        median_worst_focal: median(&mut foc),
        // Over the scenes with a joint seen twice (all of them but where the variant has no
        // joints, Direct-F: NaN).
        mean_mpjpe_mm: if measured > 0 {
            mpjpe / measured as f64
        } else {
            f64::NAN
        },
        success_rate: if cameras { ok as f64 / n } else { f64::NAN },
    })
}

/// Trains a TTR on `train` and writes `out` (weights), its manifest and checkpoints; resumes
/// from `out`'s checkpoint when one with the same options (but for the step count) exists.
/// `progress` is called after every step. Errors name the file that cannot be written.
///
/// Example: [the module's](crate::learned::train#example).
pub fn train(
    options: &TrainOptions,
    train: &dyn SceneSource,
    held_out: &dyn SceneSource,
    out: &Path,
    command: Vec<String>,
    mut progress: impl FnMut(&StepReport),
) -> Result<Manifest> {
    options.validate()?;
    tch::set_num_threads(1);
    let vs = nn::VarStore::new(Device::Cpu);
    let model = {
        let _rng = super::torch_rng_lock();
        Ttr::new(&vs.root(), options.config)?
    };
    init_weights(&vs, options.seed);
    let mut adam = Adam::new(&vs, options.learning_rate);
    let (ckpt, ckpt_json) = checkpoint_paths(out);
    let mut start = 0;
    let mut last = StepReport::default();
    if let Ok(text) = std::fs::read_to_string(&ckpt_json) {
        let state: CheckpointState =
            serde_json::from_str(&text).map_err(|e| Error::parse(&ckpt_json, e.to_string()))?;
        let same = TrainOptions {
            steps: options.steps,
            ..state.options.clone()
        };
        // A cosine schedule depends on the run's length: only the same length resumes.
        let length_ok =
            options.lr_schedule == LrSchedule::Constant || state.options.steps == options.steps;
        if same == *options && state.step <= options.steps && length_ok {
            let saved =
                Tensor::read_safetensors(&ckpt).map_err(|e| Error::parse(&ckpt, e.to_string()))?;
            adam.restore(&saved, state.step as i64)?;
            start = state.step;
            last.loss = state.last_loss;
        } else {
            return Err(Error::Invalid(format!(
                "{} holds a checkpoint of other training options (or more steps); remove it \
                 or choose another --out",
                ckpt_json.display()
            )));
        }
    }
    let k = options.scenes_per_step;
    let mut skipped = 0;
    let warmup = LossWeights {
        pose: 0.0,
        gc: super::gc_loss::GcTerms {
            gb2: 0.0,
            gb3: 0.0,
            gb4: 0.0,
            sampson: 0.0,
            ..options.loss.gc
        },
        ..options.loss
    };
    for step in start..options.steps {
        let weights = if step < options.camera_warmup_steps {
            warmup
        } else {
            options.loss
        };
        adam.lr = options
            .lr_schedule
            .rate(options.learning_rate, step, options.steps);
        adam.zero_grad();
        let mut r = StepReport {
            step: step + 1,
            steps: options.steps,
            ..StepReport::default()
        };
        for i in 0..k {
            let index = (step * k + i) as u64;
            let (l, ..) = scene_loss(&model, train, index, &weights)?;
            let total = &l.total / k as f64;
            r.loss += f64::try_from(&total).unwrap_or(f64::NAN);
            r.pose += l.pose / k as f64;
            r.gc += l.gc / k as f64;
            r.camera += l.camera / k as f64;
            total.backward();
        }
        // A step whose loss or gradient is not finite (the triangulation's eigenvectors are
        // ill-determined when two eigenvalues meet) is skipped; gradients are clipped to
        // MAX_GRAD_NORM.
        let norm = adam.grad_norm();
        if r.loss.is_finite() && norm.is_finite() {
            if norm > MAX_GRAD_NORM {
                adam.scale_grad(MAX_GRAD_NORM / norm);
            }
            adam.step();
        } else {
            skipped += 1;
            if skipped > options.steps / 10 + 5 {
                return Err(Error::Degenerate(format!(
                    "training diverged: {skipped} steps with a non-finite loss or gradient, the \
                     last at step {} (loss {}, gradient norm {norm})",
                    step + 1,
                    r.loss
                )));
            }
        }
        r.skipped = skipped;
        last = r;
        progress(&r);
        if (step + 1) % options.checkpoint_every == 0 || step + 1 == options.steps {
            write_checkpoint(&adam, options, step + 1, r.loss, &ckpt, &ckpt_json)?;
        }
    }
    let metrics = evaluate(&model, held_out, options.eval_scenes, &options.loss)?;
    let manifest = Manifest {
        format: "gcpose-ttr-weights".into(),
        command,
        seed: options.seed,
        commit: commit(),
        options: options.clone(),
        train_data: train.describe(),
        held_out_data: held_out.describe(),
        metrics,
        final_loss: last.loss,
        resumed_from: start,
    };
    save_weights(&vs, out)?;
    let text = serde_json::to_string_pretty(&manifest)
        .map_err(|e| Error::Invalid(format!("manifest: {e}")))?;
    crate::io::write_atomic(&manifest_path(out), text.as_bytes())?;
    Ok(manifest)
}

fn write_checkpoint(
    adam: &Adam,
    options: &TrainOptions,
    step: usize,
    loss: f64,
    ckpt: &Path,
    ckpt_json: &Path,
) -> Result<()> {
    let tmp = ckpt.with_extension("tmp.safetensors");
    Tensor::write_safetensors(&adam.tensors(), &tmp)
        .map_err(|e| Error::Invalid(format!("cannot write {}: {e}", tmp.display())))?;
    std::fs::rename(&tmp, ckpt).map_err(|e| Error::io(ckpt, e))?;
    let state = CheckpointState {
        step,
        options: options.clone(),
        last_loss: loss,
    };
    let text = serde_json::to_string_pretty(&state)
        .map_err(|e| Error::Invalid(format!("checkpoint: {e}")))?;
    crate::io::write_atomic(ckpt_json, text.as_bytes())
}

fn save_weights(vs: &nn::VarStore, out: &Path) -> Result<()> {
    let tmp = out.with_extension("tmp.safetensors");
    vs.save(&tmp)
        .map_err(|e| Error::Invalid(format!("cannot write {}: {e}", tmp.display())))?;
    std::fs::rename(&tmp, out).map_err(|e| Error::io(out, e))
}

/// A trained TTR with its manifest.
///
/// Example: [the module's](crate::learned::train#example).
pub struct Trained {
    /// The weights (keep alive while the model is used).
    pub vs: nn::VarStore,
    /// The model.
    pub model: Ttr,
    /// The manifest read beside the weights.
    pub manifest: Manifest,
}

/// Loads weights written by [`train`] and the manifest beside them. Errors name the file.
///
/// Example: [the module's](crate::learned::train#example).
pub fn load(weights: &Path) -> Result<Trained> {
    let mpath = manifest_path(weights);
    let text = std::fs::read_to_string(&mpath).map_err(|e| Error::io(&mpath, e))?;
    let manifest: Manifest =
        serde_json::from_str(&text).map_err(|e| Error::parse(&mpath, e.to_string()))?;
    let mut vs = nn::VarStore::new(Device::Cpu);
    let model = {
        let _rng = super::torch_rng_lock();
        Ttr::new(&vs.root(), manifest.options.config)?
    };
    vs.load(weights)
        .map_err(|e| Error::parse(weights, e.to_string()))?;
    Ok(Trained {
        vs,
        model,
        manifest,
    })
}

/// The scene options of the shipped weights' held-out metric (what [`train`] evaluates on
/// unless told otherwise): the defaults of [`SceneOptions`].
///
/// Example: [the module's](crate::learned::train#example).
pub fn held_out_scene_options() -> SceneOptions {
    SceneOptions::default()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learned::scenes::{Scene, Split, SyntheticScenes, motion_dir_for_tests};

    fn small() -> TrainOptions {
        TrainOptions {
            config: Config {
                dim: 16,
                heads: 2,
                blocks: 1,
                hidden: 16,
                ..Config::default()
            },
            steps: 6,
            scenes_per_step: 2,
            checkpoint_every: 3,
            eval_scenes: 2,
            seed: 5,
            ..TrainOptions::default()
        }
    }

    fn weights_of(path: &Path) -> Vec<(String, Vec<f32>)> {
        let mut v: Vec<(String, Vec<f32>)> = Tensor::read_safetensors(path)
            .unwrap()
            .into_iter()
            .map(|(n, t)| (n, Vec::<f32>::try_from(t.flatten(0, -1)).unwrap()))
            .collect();
        v.sort_by(|a, b| a.0.cmp(&b.0));
        v
    }

    #[test]
    fn training_is_deterministic_and_resumes_exactly() {
        let Some(dir) = motion_dir_for_tests() else {
            return;
        };
        let tr = SyntheticScenes::new(Split::Train, &dir, SceneOptions::default(), 5).unwrap();
        let ho = SyntheticScenes::new(Split::HeldOut, &dir, SceneOptions::default(), 5).unwrap();
        let tmp = tempfile::tempdir().unwrap();
        let a = tmp.path().join("a.safetensors");
        let b = tmp.path().join("b.safetensors");
        let ma = train(&small(), &tr, &ho, &a, vec!["test".into()], |_| {}).unwrap();
        // b: 3 steps, then resumed to 6.
        let three = TrainOptions {
            steps: 3,
            ..small()
        };
        train(&three, &tr, &ho, &b, vec!["test".into()], |_| {}).unwrap();
        let mb = train(&small(), &tr, &ho, &b, vec!["test".into()], |_| {}).unwrap();
        assert_eq!(mb.resumed_from, 3);
        assert_eq!(weights_of(&a), weights_of(&b));
        assert_eq!(ma.final_loss, mb.final_loss);
        assert_eq!(ma.metrics, mb.metrics);
        // The manifest is there and the weights load back to the same metric.
        let loaded = load(&a).unwrap();
        assert_eq!(loaded.manifest.seed, 5);
        let m = evaluate(&loaded.model, &ho, 2, &small().loss).unwrap();
        assert_eq!(m, ma.metrics);
        // Other options do not silently resume a foreign checkpoint.
        let other = TrainOptions { seed: 6, ..small() };
        let e = train(&other, &tr, &ho, &a, vec![], |_| {})
            .unwrap_err()
            .to_string();
        assert!(e.contains("checkpoint"), "{e}");
    }

    /// Median worst rotation (degrees) and focal error of the constant guess (every camera
    /// at `R = I`, `K` at the focal prior with the principal point centred) on the first
    /// `scenes` scenes of `source`.
    fn constant_guess(source: &dyn SceneSource, scenes: usize, focal_prior: f64) -> (f64, f64) {
        let (mut rot, mut foc) = (Vec::new(), Vec::new());
        for i in 0..scenes as u64 {
            let sc = source.scene(i).unwrap();
            let v = Views::from_scene(&sc).unwrap();
            let tg = Targets::from_scene(&sc).unwrap();
            let c = v.cameras();
            let f = focal_prior as f32;
            let k = Tensor::from_slice(&[f, 0.0, 0.0, 0.0, f, 0.0, 0.0, 0.0, 1.0])
                .view([1, 3, 3])
                .repeat([c, 1, 1]);
            let out = ttr::Output {
                k: Some(k),
                r: Some(Tensor::eye(3, (tch::Kind::Float, Device::Cpu)).repeat([c, 1, 1])),
                t: Some(tg.t.shallow_clone()),
                f: None,
                joints: None,
            };
            let e = ttr::camera_errors(&out, &v, &tg).unwrap();
            rot.push(e.worst_rotation_deg);
            foc.push(e.worst_focal);
        }
        rot.sort_by(f64::total_cmp);
        foc.sort_by(f64::total_cmp);
        (rot[rot.len() / 2], foc[foc.len() / 2])
    }

    #[test]
    fn shipped_weights_reproduce_their_held_out_metric() {
        let Some(dir) = motion_dir_for_tests() else {
            return;
        };
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("weights/ttr.safetensors");
        let t = load(&path).expect("the shipped weights and their manifest load");
        let m = &t.manifest;
        // The held-out set the CLI evaluates on: seed 0, default scene options.
        let ho = SyntheticScenes::new(Split::HeldOut, &dir, SceneOptions::default(), 0).unwrap();
        let got = evaluate(&t.model, &ho, m.metrics.scenes, &m.options.loss).unwrap();
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-4 * b.abs().max(1e-3);
        assert!(
            close(got.loss, m.metrics.loss),
            "{got:?} vs {:?}",
            m.metrics
        );
        assert!(close(got.mean_mpjpe_mm, m.metrics.mean_mpjpe_mm), "{got:?}");
        assert!(close(
            got.median_worst_rotation_deg,
            m.metrics.median_worst_rotation_deg
        ));
        assert!(close(got.median_worst_focal, m.metrics.median_worst_focal));
        assert_eq!(got.success_rate, m.metrics.success_rate);
        // The held-out data are what the manifest says, and not the training split.
        assert_eq!(m.held_out_data["split"], "held_out");
        // The weights know more than the constant guess on the same scenes.
        let (r0, f0) = constant_guess(&ho, m.metrics.scenes, m.options.config.focal_prior);
        assert!(
            got.median_worst_rotation_deg < r0,
            "{got:?}: constant guess {r0} deg"
        );
        assert!(got.median_worst_focal < f0, "{got:?}: constant guess {f0}");
        assert!(std::fs::metadata(&path).unwrap().len() <= 5 << 20);
    }

    #[test]
    fn a_few_steps_lower_the_training_loss() {
        let Some(dir) = motion_dir_for_tests() else {
            return;
        };
        let tr = SyntheticScenes::new(Split::Train, &dir, SceneOptions::default(), 9).unwrap();
        let ho = SyntheticScenes::new(Split::HeldOut, &dir, SceneOptions::default(), 9).unwrap();
        let tmp = tempfile::tempdir().unwrap();
        let opts = TrainOptions {
            steps: 40,
            checkpoint_every: 40,
            learning_rate: 3e-3,
            ..small()
        };
        let mut losses = Vec::new();
        train(
            &opts,
            &tr,
            &ho,
            &tmp.path().join("w.safetensors"),
            vec![],
            |r| losses.push(r.loss),
        )
        .unwrap();
        let first: f64 = losses[..10].iter().sum::<f64>() / 10.0;
        let last: f64 = losses[30..].iter().sum::<f64>() / 10.0;
        assert!(last < first, "loss {first} -> {last}");
    }

    const OVERFIT_STEPS: usize = 250;

    /// A source that repeats its first `k` scenes.
    struct Fixed<'a>(&'a dyn SceneSource, u64);
    impl SceneSource for Fixed<'_> {
        fn scene(&self, index: u64) -> Result<crate::learned::scenes::Scene> {
            self.0.scene(index % self.1)
        }
        fn describe(&self) -> serde_json::Value {
            serde_json::json!({"fixed": self.1, "of": self.0.describe()})
        }
    }

    /// The model can learn at all: on four fixed training scenes, a small TTR (camera
    /// supervision for 200 steps, then 50 of the full loss) brings the median worst camera
    /// rotation of those scenes below a tenth of the constant guess's (`R = I`) and the
    /// focal error under 5 %, with no step skipped. (At 150 + 150 steps it reached 5.3 deg
    /// and 3.0 %.)
    #[test]
    fn a_small_model_overfits_four_fixed_scenes() {
        let Some(dir) = motion_dir_for_tests() else {
            return;
        };
        let tr = SyntheticScenes::new(Split::Train, &dir, SceneOptions::default(), 3).unwrap();
        let fixed = Fixed(&tr, 4);
        let opts = TrainOptions {
            config: Config {
                dim: 32,
                heads: 4,
                blocks: 1,
                hidden: 64,
                ..Config::default()
            },
            steps: OVERFIT_STEPS,
            learning_rate: 3e-3,
            scenes_per_step: 4,
            checkpoint_every: OVERFIT_STEPS,
            eval_scenes: 4,
            camera_warmup_steps: OVERFIT_STEPS - 50,
            seed: 1,
            ..TrainOptions::default()
        };
        let tmp = tempfile::tempdir().unwrap();
        let mut reports = Vec::new();
        let m = train(
            &opts,
            &fixed,
            &fixed,
            &tmp.path().join("w.safetensors"),
            vec![],
            |r| reports.push(*r),
        )
        .unwrap();
        let last = reports.last().unwrap();
        assert_eq!(last.skipped, 0, "{last:?}");
        assert!(
            last.camera < 0.2 * reports[0].camera,
            "{:?} -> {last:?}",
            reports[0]
        );
        let (r0, _) = constant_guess(&fixed, 4, opts.config.focal_prior);
        assert!(
            m.metrics.median_worst_rotation_deg < r0 / 10.0,
            "{:?}: constant guess {r0} deg",
            m.metrics
        );
        assert!(m.metrics.median_worst_focal < 0.05, "{:?}", m.metrics);
    }

    #[test]
    fn the_cosine_schedule_decays_and_resumes_only_into_its_own_length() {
        let s = LrSchedule::Cosine;
        assert_eq!(s.rate(1e-3, 0, 100), 1e-3);
        assert!((s.rate(1e-3, 50, 100) - 5e-4).abs() < 1e-12);
        let r: Vec<f64> = (0..100).map(|i| s.rate(1e-3, i, 100)).collect();
        assert!(r.windows(2).all(|w| w[1] < w[0]) && r[99] > 0.0, "{r:?}");
        assert_eq!(LrSchedule::Constant.rate(1e-3, 99, 100), 1e-3);
        assert_eq!(LrSchedule::from_name("cosine").unwrap(), s);
        let e = LrSchedule::from_name("step").unwrap_err().to_string();
        assert!(e.contains("cosine") && e.contains("constant"), "{e}");
        let Some(dir) = motion_dir_for_tests() else {
            return;
        };
        let tr = SyntheticScenes::new(Split::Train, &dir, SceneOptions::default(), 5).unwrap();
        let ho = SyntheticScenes::new(Split::HeldOut, &dir, SceneOptions::default(), 5).unwrap();
        let tmp = tempfile::tempdir().unwrap();
        let w = tmp.path().join("w.safetensors");
        let cosine = TrainOptions {
            steps: 3,
            lr_schedule: LrSchedule::Cosine,
            ..small()
        };
        let m3 = train(&cosine, &tr, &ho, &w, vec![], |_| {}).unwrap();
        // The schedule changes the weights (against the constant rate, same seed).
        let c = tmp.path().join("c.safetensors");
        let constant = TrainOptions {
            lr_schedule: LrSchedule::Constant,
            ..cosine.clone()
        };
        let mc = train(&constant, &tr, &ho, &c, vec![], |_| {}).unwrap();
        assert_ne!(weights_of(&w), weights_of(&c));
        assert_ne!(m3.final_loss.to_bits(), 0);
        assert_ne!(mc.options.lr_schedule, m3.options.lr_schedule);
        // A longer cosine run would have run the first steps at other rates: refused.
        let longer = TrainOptions {
            steps: 6,
            ..cosine.clone()
        };
        let e = train(&longer, &tr, &ho, &w, vec![], |_| {})
            .unwrap_err()
            .to_string();
        assert!(e.contains("checkpoint"), "{e}");
        // The manifest names the schedule and loads back.
        assert_eq!(load(&w).unwrap().manifest.options.lr_schedule, s);
    }

    /// Issue 12's repro bugs: the Direct-F and Direct-3D variants (no cameras) get their
    /// MPJPE (Direct-3D: of its regressed joints, recomputed here from the model; Direct-F
    /// has no joints: NaN, not 0), and their manifests, whose camera figures are NaN and
    /// written `null`, load back.
    #[test]
    fn direct_variants_report_their_mpjpe_and_their_manifests_load() {
        let Some(dir) = motion_dir_for_tests() else {
            return;
        };
        let tr = SyntheticScenes::new(Split::Train, &dir, SceneOptions::default(), 5).unwrap();
        let ho = SyntheticScenes::new(Split::HeldOut, &dir, SceneOptions::default(), 5).unwrap();
        let tmp = tempfile::tempdir().unwrap();
        for variant in [ttr::Variant::Direct3d, ttr::Variant::DirectF] {
            let opts = TrainOptions {
                config: Config {
                    variant,
                    ..small().config
                },
                steps: 2,
                checkpoint_every: 2,
                ..small()
            };
            let out = tmp.path().join(format!("{}.safetensors", variant.name()));
            let m = train(&opts, &tr, &ho, &out, vec![], |_| {}).unwrap();
            let text = std::fs::read_to_string(manifest_path(&out)).unwrap();
            assert!(
                text.contains("\"median_worst_rotation_deg\": null"),
                "{variant:?}: {text}"
            );
            let loaded = load(&out).unwrap_or_else(|e| panic!("{variant:?}: {e}"));
            let g = loaded.manifest.metrics;
            assert!(
                g.median_worst_rotation_deg.is_nan()
                    && g.median_worst_focal.is_nan()
                    && g.success_rate.is_nan(),
                "{variant:?}: {g:?}"
            );
            assert_eq!(g.loss, m.metrics.loss);
            // The MPJPE by hand: the model's joints against the targets, joints seen twice.
            let mut sum = 0.0;
            for i in 0..opts.eval_scenes as u64 {
                let sc = ho.scene(i).unwrap();
                let v = Views::from_scene(&sc).unwrap();
                let tg = Targets::from_scene(&sc).unwrap();
                let o = tch::no_grad(|| loaded.model.forward(&v));
                let Some(j) = o.joints else { continue };
                let d = Vec::<f64>::try_from(
                    (j - &tg.joints)
                        .to_kind(tch::Kind::Double)
                        .square()
                        .sum_dim_intlist([-1i64].as_slice(), false, None)
                        .sqrt(),
                )
                .unwrap();
                let seen =
                    Vec::<f64>::try_from(v.mask().to_kind(tch::Kind::Double).sum_dim_intlist(
                        [0i64].as_slice(),
                        false,
                        None,
                    ))
                    .unwrap();
                let (mut s, mut n) = (0.0, 0.0);
                for (d, c) in d.iter().zip(&seen) {
                    if *c >= 2.0 {
                        s += d;
                        n += 1.0;
                    }
                }
                sum += 1000.0 * tg.baseline * s / n;
            }
            let want = sum / opts.eval_scenes as f64;
            match variant {
                ttr::Variant::Direct3d => {
                    assert!(want > 0.0, "{want}");
                    assert!(
                        (g.mean_mpjpe_mm - want).abs() <= 1e-3 * want,
                        "{g:?} vs {want} mm"
                    );
                }
                _ => assert!(g.mean_mpjpe_mm.is_nan(), "{g:?}"),
            }
        }
    }

    /// A scene built as the repro's benchmark builds its Human3.6M scenes
    /// (`examples/paper_repro/repro/bench.rs`: the held-out rig of `subject` without its
    /// distortion, the whole clip resampled to 50 Hz, at most 500 frames, its mean moved
    /// horizontally to where the optical axes meet, Gaussian σ = 3 px, 10 % outliers, 5 %
    /// swaps, occlusion), then thinned as `Views::from_detections` thins it for the TTR (at
    /// most 100 evenly spaced frames).
    /// `yaw_deg` turns the motion about the vertical through that point (0: as the repro).
    fn repro_scene(dir: &Path, subject: &str, clip: &str, seed: u64, yaw_deg: f64) -> Scene {
        use crate::layout::Layout;
        use crate::motion::{Bvh, CMU_UNIT_METRES, Motion, mapping, resample::resample_linear};
        use crate::synth::noise::{BodyParts, NoiseOptions, detect_sequence};
        use nalgebra::Vector3;
        let mut rig = crate::rigs::h36m_rig(subject).unwrap();
        for c in &mut rig.cameras {
            c.distortion = crate::camera::Distortion::none();
        }
        let bvh = Bvh::read(&dir.join(format!("{clip}.bvh"))).unwrap();
        let motion = Motion::from_bvh(&bvh, CMU_UNIT_METRES);
        let layout = Layout::H36m17;
        let kp = mapping::keypoints(&motion, layout).unwrap();
        let source = (1.0 / bvh.frame_time).round();
        let (frames, fps) = (500usize, 50.0);
        let available = ((kp.len() - 1) as f64 * fps / source).floor() as usize;
        let mut joints = resample_linear(&kp, source, fps, frames.min(available.max(1))).unwrap();
        let n: usize = joints.iter().map(Vec::len).sum();
        let centre = joints.iter().flatten().sum::<Vector3<f64>>() / n as f64;
        let target = crate::rigs::spec::axes_convergence(&rig.cameras).unwrap();
        let off = Vector3::new(target.x - centre.x, target.y - centre.y, 0.0);
        let turn = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), yaw_deg.to_radians());
        let axis = Vector3::new(target.x, target.y, 0.0);
        for p in joints.iter_mut().flatten() {
            *p = axis + turn * (*p + off - axis);
        }
        let pairs: Vec<(usize, usize)> = layout
            .left_right_pairs()
            .iter()
            .map(|p| (p[0], p[1]))
            .collect();
        let torso: Vec<usize> = ["LHip", "RHip", "LShoulder", "RShoulder"]
            .iter()
            .filter_map(|n| layout.index_of(n))
            .collect();
        let noise = NoiseOptions {
            sigma_px: 3.0,
            student_t_nu: None,
            outlier_rate: 0.10,
            swap_rate: 0.05,
            occlusion: true,
            ..NoiseOptions::default()
        };
        let parts = BodyParts {
            left_right: &pairs,
            torso: &torso,
        };
        let views = detect_sequence(&rig, &joints, &parts, &noise, seed).unwrap();
        let step = joints.len().div_ceil(100);
        Scene {
            rig,
            joints: joints.iter().step_by(step).cloned().collect(),
            detections: views
                .iter()
                .step_by(step)
                .map(|v| v.iter().map(|d| d.subject.clone()).collect())
                .collect(),
            fps: fps / step as f64,
            layout,
            provenance: crate::learned::scenes::Provenance {
                index: seed,
                rig: format!("h36m:{subject}"),
                motion: clip.into(),
                start_s: 0.0,
                speed: 1.0,
                yaw_deg: 0.0,
            },
        }
    }

    /// The first `frames` frames of a scene.
    fn first_frames(sc: &Scene, frames: usize) -> Scene {
        Scene {
            joints: sc.joints.iter().take(frames).cloned().collect(),
            detections: sc.detections.iter().take(frames).cloned().collect(),
            ..sc.clone()
        }
    }

    /// The errors of `model` on `sc`: the worst rotation in camera 0's gauge (the training
    /// metric), the median and worst rotation after `compare_rigs`' alignment of the centres
    /// (the repro's), the worst relative rotation over pairs, the worst focal error, the
    /// median centre error (% of the rig's diameter).
    fn probe_errors(model: &Ttr, sc: &Scene) -> [f64; 6] {
        let v = Views::from_scene(sc).unwrap();
        let tg = Targets::from_scene(sc).unwrap();
        let out = tch::no_grad(|| model.forward(&v));
        let e = ttr::camera_errors(&out, &v, &tg).unwrap();
        let sizes: Vec<[f64; 2]> = sc.rig.cameras.iter().map(|c| c.image_size).collect();
        let rig = ttr::predicted_rig(&out, &sizes, 1.0).unwrap();
        let ce = crate::eval::rig::compare_rigs(&rig, &sc.rig).unwrap();
        let rot = ce.rotation_deg.unwrap();
        [
            e.worst_rotation_deg,
            rot.median,
            rot.max,
            ce.relative_rotation_deg.map_or(f64::NAN, |s| s.max),
            e.worst_focal,
            ce.centre_pct.map_or(f64::NAN, |s| s.median),
        ]
    }

    /// Prints a set of scenes' errors both ways: medians over scenes (the held-out metric's
    /// way) and the repro's (mean of the per-scene median rotation, worst of the worst).
    fn probe_summary(name: &str, rows: &[[f64; 6]]) {
        let col = |i: usize| rows.iter().map(|r| r[i]).collect::<Vec<f64>>();
        let med = |mut v: Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let mean = |v: Vec<f64>| v.iter().sum::<f64>() / v.len() as f64;
        let max = |v: Vec<f64>| v.iter().copied().fold(f64::NAN, f64::max);
        let ok = rows.iter().filter(|r| r[2] <= 2.0 && r[4] <= 0.05).count();
        eprintln!(
            "{name} ({} scenes): medians: worst rot cam0 {:.1} deg, aligned {:.1} (median \
             {:.1}), pairs {:.1}, focal {:.1} %, centre {:.0} % | repro's aggregates: median \
             rot {:.1}, worst rot {:.1}, worst focal {:.1} % | success {ok}",
            rows.len(),
            med(col(0)),
            med(col(2)),
            med(col(1)),
            med(col(3)),
            100.0 * med(col(4)),
            med(col(5)),
            mean(col(1)),
            max(col(2)),
            100.0 * max(col(4)),
        );
    }

    /// Not a test: the measurement behind the gap between the shipped TTR's held-out metric
    /// (median worst rotation over 20-frame cuts) and the repro's "TTR alone" row (8 scenes of
    /// 100 frames read at 10 Hz; mean of the per-scene median rotation and worst of the worst
    /// after `compare_rigs`' similarity alignment). Held-out settings (S9/S11 rigs, held-out
    /// clips, seed 0) varying the frames and the rate, then the repro's own scenes rebuilt
    /// (per scene, then all of them and their first 20 frames). `TTR_WEIGHTS` picks the
    /// weights (default the shipped ones), `PROBE_SCENES` the held-out count (32). Run with
    /// `-- --ignored --exact learned::train::tests::probe_benchmark_gap --nocapture`.
    #[test]
    #[ignore]
    fn probe_benchmark_gap() {
        let dir = motion_dir_for_tests().expect("the CMU clips");
        let path = std::env::var("TTR_WEIGHTS").map_or_else(
            |_| Path::new(env!("CARGO_MANIFEST_DIR")).join("weights/ttr.safetensors"),
            PathBuf::from,
        );
        let n: u64 = std::env::var("PROBE_SCENES")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(32);
        let t = load(&path).unwrap();
        let settings: [(&str, usize, f64, f64); 6] = [
            (
                "held-out, 20 frames at 10 or 120 Hz (the held-out metric)",
                20,
                0.0,
                0.5,
            ),
            ("held-out, 20 frames at 10 Hz", 20, 10.0, 0.5),
            ("held-out, 100 frames at 50 Hz", 100, 50.0, 0.5),
            (
                "held-out, 100 frames at 10 Hz (the repro's rate)",
                100,
                10.0,
                0.5,
            ),
            (
                "held-out, subject up to 1.5 m off the rig's centre",
                20,
                0.0,
                1.5,
            ),
            (
                "held-out, subject up to 2.5 m off the rig's centre",
                20,
                0.0,
                2.5,
            ),
        ];
        for (name, frames, fps, reach) in settings {
            let opts = SceneOptions {
                frames,
                fps: if fps > 0.0 {
                    vec![fps]
                } else {
                    SceneOptions::default().fps
                },
                h36m_translation_m: Some(reach),
                ..SceneOptions::default()
            };
            let ho = SyntheticScenes::new(Split::HeldOut, &dir, opts, 0).unwrap();
            let rows: Vec<[f64; 6]> = (0..n)
                .map(|i| probe_errors(&t.model, &ho.scene(i).unwrap()))
                .collect();
            probe_summary(name, &rows);
        }
        let mut all = Vec::new();
        let mut short = Vec::new();
        let mut dropped = Vec::new();
        let mut seed = 12_000;
        for s in ["S9", "S11"] {
            for clip in ["01_01", "06_01", "131_03", "05_02"] {
                seed += 1;
                let sc = repro_scene(&dir, s, clip, seed, 0.0);
                let turned: Vec<String> = [90.0, 180.0, 270.0]
                    .iter()
                    .map(|y| {
                        let q = probe_errors(&t.model, &repro_scene(&dir, s, clip, seed, *y));
                        format!("{y:.0} deg: {:.1}", q[2])
                    })
                    .collect();
                eprintln!(
                    "  turned about the vertical, aligned worst {}",
                    turned.join(", ")
                );
                let r = probe_errors(&t.model, &sc);
                eprintln!(
                    "repro {s}/{clip} ({} frames at {:.1} Hz): rot cam0 {:.1}, aligned median \
                     {:.1} worst {:.1}, focal {:.1} %, centre {:.0} %",
                    sc.joints.len(),
                    sc.fps,
                    r[0],
                    r[1],
                    r[2],
                    100.0 * r[4],
                    r[5]
                );
                // Frame 0 of a cgspeed (MB) clip is the converter's T-pose, which
                // `SyntheticScenes` drops and the repro's `clip_joints` keeps.
                let rest = Scene {
                    joints: sc.joints[1..].to_vec(),
                    detections: sc.detections[1..].to_vec(),
                    ..sc.clone()
                };
                let mean = rest.joints.iter().flatten().sum::<nalgebra::Vector3<f64>>()
                    / (rest.joints.len() * rest.joints[0].len()) as f64;
                let f0 =
                    sc.joints[0].iter().sum::<nalgebra::Vector3<f64>>() / sc.joints[0].len() as f64;
                let seen0 = sc.detections[0]
                    .iter()
                    .map(|d| d.keypoints.iter().filter(|k| k.is_some()).count())
                    .sum::<usize>();
                let q = probe_errors(&t.model, &rest);
                eprintln!(
                    "  frame 0 {:.2} m from the others' mean ({seen0} keypoints seen); \
                     without it: rot cam0 {:.1}, aligned median {:.1} worst {:.1}, focal \
                     {:.1} %",
                    (f0 - mean).norm(),
                    q[0],
                    q[1],
                    q[2],
                    100.0 * q[4]
                );
                all.push(r);
                dropped.push(q);
                short.push(probe_errors(&t.model, &first_frames(&sc, 20)));
            }
        }
        probe_summary("the repro's scenes", &all);
        probe_summary("the repro's scenes, first 20 frames", &short);
        probe_summary("the repro's scenes without frame 0", &dropped);
    }

    /// Trains the shipped weights (`weights/ttr.safetensors`) with the options of `gcpose
    /// train ttr --out weights/ttr.safetensors --seed 0 --steps N --camera-warmup W --lr LR
    /// --lr-schedule SCHEDULE [--h36m-reach M] [--h36m-off-centre P] [--h36m-fraction P]`
    /// (`TTR_STEPS`, `TTR_WARMUP`, `TTR_LR`, `TTR_SCHEDULE`, `TTR_H36M_REACH`,
    /// `TTR_H36M_OFF_CENTRE`, `TTR_H36M_FRACTION`)
    /// (the same function on the same sources, so the same weights). Not a test: run with
    /// `-- --ignored --exact learned::train::tests::train_the_shipped_weights`, and the
    /// figures go to the manifest.
    #[test]
    #[ignore]
    fn train_the_shipped_weights() {
        let dir = motion_dir_for_tests().expect("the CMU clips");
        let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<f64>().ok());
        let steps = env("TTR_STEPS").expect("TTR_STEPS") as usize;
        let warmup = env("TTR_WARMUP").expect("TTR_WARMUP") as usize;
        let lr = env("TTR_LR").expect("TTR_LR");
        let schedule = std::env::var("TTR_SCHEDULE").unwrap_or_else(|_| "constant".into());
        let options = TrainOptions {
            steps,
            camera_warmup_steps: warmup,
            learning_rate: lr,
            lr_schedule: LrSchedule::from_name(&schedule).unwrap(),
            ..TrainOptions::default()
        };
        let out = Path::new(env!("CARGO_MANIFEST_DIR")).join("weights/ttr.safetensors");
        // The training scenes' reach of the subject on a Human3.6M rig (the held-out set
        // keeps the default).
        let reach = env("TTR_H36M_REACH");
        let off_centre = env("TTR_H36M_OFF_CENTRE");
        let fraction = env("TTR_H36M_FRACTION");
        let train_opts = SceneOptions {
            h36m_translation_m: reach,
            h36m_off_centre_fraction: off_centre.unwrap_or(1.0),
            h36m_fraction: fraction.unwrap_or(SceneOptions::default().h36m_fraction),
            ..SceneOptions::default()
        };
        let tr = SyntheticScenes::new(Split::Train, &dir, train_opts, 0).unwrap();
        let ho = SyntheticScenes::new(Split::HeldOut, &dir, SceneOptions::default(), 0).unwrap();
        let command = format!(
            "gcpose train ttr --out weights/ttr.safetensors --seed 0 --steps {steps} \
             --camera-warmup {warmup} --lr {lr} --lr-schedule {schedule}{}",
            [
                ("--h36m-reach", reach),
                ("--h36m-off-centre", off_centre),
                ("--h36m-fraction", fraction)
            ]
            .iter()
            .filter_map(|(flag, v)| v.map(|v| format!(" {flag} {v}")))
            .collect::<String>()
        );
        let t0 = std::time::Instant::now();
        let m = train(
            &options,
            &tr,
            &ho,
            &out,
            command.split_whitespace().map(String::from).collect(),
            |r| {
                if r.step % 25 == 0 {
                    eprintln!(
                        "step {} loss {:.4} pose {:.3} gc {:.3e} cam {:.4} skipped {} ({:.0} s)",
                        r.step,
                        r.loss,
                        r.pose,
                        r.gc,
                        r.camera,
                        r.skipped,
                        t0.elapsed().as_secs_f64()
                    );
                }
            },
        )
        .unwrap();
        eprintln!("{:?} in {:.0} s", m.metrics, t0.elapsed().as_secs_f64());
    }

    /// Not a test: the measurement behind [`TrainOptions::camera_warmup_steps`] (each loss
    /// part's gradient norm at the initial weights on four training scenes, then a short
    /// run on them; `P_STEPS`, `P_LR`, `P_K`, `P_POSE`, `P_CAM`, `P_GC` set the run). Run with
    /// `-- --ignored --exact learned::train::tests::probe_loss_scales --nocapture`.
    #[test]
    #[ignore]
    fn probe_loss_scales() {
        let dir = motion_dir_for_tests().unwrap();
        let tr = SyntheticScenes::new(Split::Train, &dir, SceneOptions::default(), 0).unwrap();
        let env = |k: &str, d: f64| {
            std::env::var(k)
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(d)
        };
        let opts = TrainOptions {
            steps: env("P_STEPS", 200.0) as usize,
            learning_rate: env("P_LR", 1e-3),
            scenes_per_step: env("P_K", 4.0) as usize,
            checkpoint_every: 100000,
            eval_scenes: env("P_K", 4.0) as usize,
            loss: LossWeights {
                pose: env("P_POSE", 1.0),
                camera: env("P_CAM", 1.0),
                gc: crate::learned::gc_loss::GcTerms {
                    gb2: env("P_GC", 1.0),
                    gb3: env("P_GC", 1.0),
                    gb4: env("P_GC", 1.0),
                    ..Default::default()
                },
                ..Default::default()
            },
            ..TrainOptions::default()
        };
        let fixed = Fixed(&tr, env("P_K", 4.0) as u64);
        // The gradient norm of each part of the loss at the initial weights.
        {
            let vs = nn::VarStore::new(Device::Cpu);
            let model = Ttr::new(&vs.root(), opts.config).unwrap();
            init_weights(&vs, 0);
            let mut a = Adam::new(&vs, 1e-3);
            let base = opts.loss;
            let none = LossWeights {
                pose: 0.0,
                camera: 0.0,
                gc: crate::learned::gc_loss::GcTerms {
                    gb2: 0.0,
                    gb3: 0.0,
                    gb4: 0.0,
                    ..base.gc
                },
                ..base
            };
            for (name, w) in [
                (
                    "camera",
                    LossWeights {
                        camera: 1.0,
                        ..none
                    },
                ),
                ("pose", LossWeights { pose: 1.0, ..none }),
                (
                    "gc",
                    LossWeights {
                        gc: crate::learned::gc_loss::GcTerms::default(),
                        ..none
                    },
                ),
            ] {
                for i in 0..4 {
                    a.zero_grad();
                    let (l, ..) = scene_loss(&model, &fixed, i, &w).unwrap();
                    l.total.backward();
                    eprintln!(
                        "scene {i} {name}: value {:.4} grad norm {:.4e}",
                        f64::try_from(&l.total).unwrap(),
                        a.grad_norm()
                    );
                }
            }
        }
        let tmp = tempfile::tempdir().unwrap();
        let t0 = std::time::Instant::now();
        let m = train(
            &opts,
            &fixed,
            &fixed,
            &tmp.path().join("w.safetensors"),
            vec![],
            |r| {
                if r.step % 10 == 0 || r.step < 5 {
                    eprintln!(
                        "{} loss {:.4} pose {:.4} gc {:.4} cam {:.4} skipped {} ({:.1}s)",
                        r.step,
                        r.loss,
                        r.pose,
                        r.gc,
                        r.camera,
                        r.skipped,
                        t0.elapsed().as_secs_f64()
                    );
                }
            },
        )
        .unwrap();
        eprintln!("{:?}", m.metrics);
    }
}
