//! The learned rows (cargo feature `learned`): the shipped TTR and TER on the benchmark's
//! scenes (Tables 1, 6, 7), and the ablations (Tables 3, 4, 5) trained here, each variant on
//! the fly with a fixed step budget and seed through `gcpose::learned`'s own training entry
//! points ([`train::train`], [`ter_train::Trainer`]).
//!
//! The shipped weights read the Human3.6M-17 layout: on the dome's COCO-19 scenes the learned
//! rows say so instead of giving a number.

use super::bench::Scene;
use super::methods::{self, Estimate, Points};
use super::table::{Cell, Row};
use gcpose::camera::Rig;
use gcpose::learned::scenes::{SceneOptions, Split, SyntheticScenes, default_motion_dir};
use gcpose::learned::sequences::{Sequence, TriangulationOptions, sequences};
use gcpose::learned::{gc_loss::GcTerms, ter, ter_train, train, ttr};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Frames the TTR reads at most, evenly spaced over the scene (as `calibrate --init ttr`).
pub const TTR_FRAMES: usize = 100;

/// The shipped weights: TTR, TER.
pub fn shipped(root: &Path) -> (PathBuf, PathBuf) {
    (
        root.join("weights/ttr.safetensors"),
        root.join("weights/ter.safetensors"),
    )
}

/// The shipped models, loaded once per run.
pub struct Models {
    /// The TTR.
    pub ttr: train::Trained,
    /// The TER (its variable store kept alive beside it).
    pub ter: (tch::nn::VarStore, ter::Ter),
}

/// Loads the shipped TTR and TER. Errors name the file.
pub fn load(root: &Path) -> Result<Models, String> {
    let (t, e) = shipped(root);
    Ok(Models {
        ttr: train::load(&t).map_err(|err| format!("{}: {err}", t.display()))?,
        ter: ter_train::load_with_manifest(&e).map_err(|err| format!("{}: {err}", e.display()))?,
    })
}

/// The TTR's observations of a scene: per camera, at most [`TTR_FRAMES`] evenly spaced
/// frames of the most confident person's keypoints `[x, y, c]` (`c = 0`: missing), as
/// `gcpose calibrate --init ttr` reads its detections (`src/cli/calibrate.rs`).
fn ttr_views(model: &ttr::Ttr, scene: &Scene) -> Result<ttr::Views, String> {
    let joints = model.config().joints as usize;
    let det = &scene.det;
    if det.num_keypoints != joints {
        return Err(format!(
            "the TTR reads {joints} keypoints per person (Human3.6M-17), this scene's layout has {}",
            det.num_keypoints
        ));
    }
    let sizes: Vec<[f64; 2]> = scene.truth.cameras.iter().map(|c| c.image_size).collect();
    ttr::Views::from_detections(det, &sizes, joints, TTR_FRAMES).map_err(|e| e.to_string())
}

/// "TTR alone": the rig a TTR predicts from the scene's detections (camera 0's frame, unit
/// baseline; the evaluation's similarity alignment fixes the gauge), no refinement.
pub fn ttr_alone(model: &ttr::Ttr, scene: &Scene) -> Result<Estimate, String> {
    let start = Instant::now();
    let views = ttr_views(model, scene)?;
    let out = tch::no_grad(|| model.forward(&views));
    let sizes: Vec<[f64; 2]> = scene.truth.cameras.iter().map(|c| c.image_size).collect();
    let mut rig = ttr::predicted_rig(&out, &sizes, 1.0).ok_or_else(|| {
        format!(
            "the TTR variant {} predicts no cameras",
            model.config().variant.name()
        )
    })?;
    for (c, t) in rig.cameras.iter_mut().zip(&scene.truth.cameras) {
        c.name = t.name.clone();
    }
    Ok(Estimate {
        rig,
        points: None,
        time_s: start.elapsed().as_secs_f64(),
    })
}

/// "TTR + BA": `gcpose calibrate --init ttr`, i.e. the TTR's rig scored beside the classical
/// initial rig, the better one starting the bundle adjustment. Returns the estimate (its time
/// includes the TTR's) and `report.json`'s `initialization` in words.
pub fn ttr_then_calibrate(
    scene: &Scene,
    ttr: &Estimate,
    seed: u64,
) -> Result<(Estimate, String), String> {
    let (mut est, init) =
        methods::calibrate_scene_with(scene, false, seed, Some(("ttr".into(), ttr.rig.clone())))?;
    est.time_s += ttr.time_s;
    let why = init.map_or("no initialization report".into(), |r| {
        format!("{} won: {}", r.chosen, r.reason)
    });
    Ok((est, why))
}

/// MPJPE (mm) of the TER run on the per-frame robust triangulation with `rig`, after the
/// rig's similarity alignment onto the truth (the alignment every uncalibrated MPJPE uses;
/// the TER was trained on joints in a z-up world in metres) unless `truth_world` (the rig is
/// the true one).
pub fn ter_mpjpe(
    ter: &ter::Ter,
    scene: &Scene,
    rig: &Rig,
    truth_world: bool,
) -> Result<f64, String> {
    let j = ter.config().num_joints;
    if scene.det.num_keypoints != j {
        return Err(format!(
            "the TER reads {j} joints per frame (Human3.6M-17), this scene's layout has {}",
            scene.det.num_keypoints
        ));
    }
    let (points, _) = methods::triangulate(scene, rig);
    let points: Points = if truth_world {
        points
    } else {
        let s = methods::alignment(rig, &scene.truth).ok_or("no alignment of the rig")?;
        points
            .iter()
            .map(|f| f.iter().map(|p| p.map(|p| s.apply(&p))).collect())
            .collect()
    };
    let rect = ter_train::rectify(ter, &points).map_err(|e| format!("TER: {e}"))?;
    methods::mpjpe_mm(&rect, &scene.joints, None).ok_or_else(|| "no joint to measure".into())
}

/// The step budget of the ablations' training runs (a fixed seed for every variant).
#[derive(Clone, Copy, Debug)]
pub struct Budget {
    /// TTR optimizer steps per variant.
    pub ttr_steps: usize,
    /// Training scenes per TTR step.
    pub ttr_scenes_per_step: usize,
    /// Held-out scenes of the TTR's evaluation (`train::evaluate`).
    pub ttr_eval_scenes: usize,
    /// TER optimizer steps per variant.
    pub ter_steps: usize,
    /// Training sequences of the TER (64 frames at 60 Hz each).
    pub ter_train_scenes: u64,
    /// Sequences per TER step.
    pub ter_batch: usize,
    /// Held-out sequences of the TER's evaluation (S9/S11 rigs, held-out motions).
    pub ter_eval_scenes: u64,
    /// Seed of every run (initial weights, scenes, batches).
    pub seed: u64,
}

impl Budget {
    /// The budget of `--quick` (a smoke run: every row computed, nothing ranked) or of the
    /// full run.
    pub fn new(quick: bool) -> Self {
        if quick {
            Self {
                ttr_steps: 3,
                ttr_scenes_per_step: 2,
                ttr_eval_scenes: 4,
                ter_steps: 3,
                ter_train_scenes: 8,
                ter_batch: 4,
                ter_eval_scenes: 6,
                seed: 0,
            }
        } else {
            Self {
                ttr_steps: 30,
                ttr_scenes_per_step: 4,
                ttr_eval_scenes: 16,
                ter_steps: 25,
                ter_train_scenes: 64,
                ter_batch: 16,
                ter_eval_scenes: 24,
                seed: 0,
            }
        }
    }

    /// In words, for the tables' notes.
    pub fn describe_ttr(&self) -> String {
        format!(
            "{} Adam steps of {} training scenes each (seed {}, lr 1e-3, the shipped model's size; the first half of the steps on the camera supervision alone, then L_POSE + L_GC + camera), held-out metrics on {} scenes",
            self.ttr_steps, self.ttr_scenes_per_step, self.seed, self.ttr_eval_scenes
        )
    }

    /// In words, for the tables' notes.
    pub fn describe_ter(&self) -> String {
        format!(
            "{} Adam steps of {} sequences drawn from {} training sequences (64 frames at 60 Hz; seed {}, lr 1e-3, d_h 96), held-out metrics on {} sequences of the S9/S11 rigs and held-out motions",
            self.ter_steps, self.ter_batch, self.ter_train_scenes, self.seed, self.ter_eval_scenes
        )
    }
}

/// One trained TTR: what the table shows of it.
pub struct TtrRun {
    /// The held-out metrics of `train::train` (its manifest).
    pub held_out: train::HeldOutMetrics,
    /// Training wall time, s.
    pub train_s: f64,
    /// Per benchmark scene (Human3.6M group), the variant's rig: its metrics input.
    pub estimates: Vec<Result<Estimate, String>>,
    /// The manifest, JSON.
    pub manifest: String,
}

/// The loss settings of the GC ablation as the TTR's training loss (Table 3's rows a to i):
/// weights of (pose, GB-2, GB-3, GB-4, Sampson).
pub fn gc_loss_setting(key: &str) -> (f64, GcTerms) {
    let g = |gb2: f64, gb3: f64, gb4: f64, sampson: f64| GcTerms {
        gb2,
        gb3,
        gb4,
        sampson,
        ..GcTerms::default()
    };
    match key {
        "a" => (1.0, g(0.0, 0.0, 0.0, 0.0)),
        "b" => (1.0, g(0.0, 0.0, 0.0, 1.0)),
        "c" => (1.0, g(1.0, 0.0, 0.0, 0.0)),
        "d" => (1.0, g(0.0, 1.0, 0.0, 0.0)),
        "e" => (1.0, g(0.0, 0.0, 1.0, 0.0)),
        "f" => (1.0, g(1.0, 1.0, 0.0, 0.0)),
        "g" => (1.0, g(1.0, 0.0, 1.0, 0.0)),
        "h" => (1.0, g(0.0, 1.0, 1.0, 0.0)),
        _ => (1.0, g(1.0, 1.0, 1.0, 0.0)),
    }
}

/// Trains one TTR (`variant`, loss `gc`) with `budget` into `dir`, then predicts each of
/// `scenes`' rigs with it.
pub fn train_ttr(
    variant: ttr::Variant,
    gc: GcTerms,
    budget: &Budget,
    dir: &Path,
    name: &str,
    scenes: &[&Scene],
) -> Result<TtrRun, String> {
    let motion = default_motion_dir().ok_or(
        "no motion-capture folder (shared/data/mocap/cmu above the crate, or GCPOSE_MOCAP_DIR)",
    )?;
    let options = train::TrainOptions {
        config: ttr::Config {
            variant,
            ..ttr::Config::default()
        },
        loss: ttr::LossWeights {
            gc,
            ..ttr::LossWeights::default()
        },
        steps: budget.ttr_steps,
        seed: budget.seed,
        scenes_per_step: budget.ttr_scenes_per_step,
        checkpoint_every: budget.ttr_steps,
        eval_scenes: budget.ttr_eval_scenes,
        camera_warmup_steps: budget.ttr_steps / 2,
        ..train::TrainOptions::default()
    };
    let err = |e: gcpose::Error| format!("TTR {name}: {e}");
    let train_src =
        SyntheticScenes::new(Split::Train, &motion, SceneOptions::default(), budget.seed)
            .map_err(err)?;
    let held_out =
        SyntheticScenes::new(Split::HeldOut, &motion, SceneOptions::default(), 0).map_err(err)?;
    let out = dir.join(format!("ttr_{name}.safetensors"));
    let start = Instant::now();
    let manifest = train::train(
        &options,
        &train_src,
        &held_out,
        &out,
        vec![format!("paper_repro: TTR {name}")],
        |_| {},
    )
    .map_err(err)?;
    let train_s = start.elapsed().as_secs_f64();
    // Loaded back from its files (a variant without cameras too: its manifest's camera
    // figures are NaN, written null, read back as NaN); such a variant gives no rig.
    let trained = train::load(&out).map_err(err)?;
    let estimates = scenes
        .iter()
        .map(|s| ttr_alone(&trained.model, s))
        .collect();
    Ok(TtrRun {
        held_out: manifest.metrics,
        train_s,
        estimates,
        manifest: serde_json::to_string_pretty(&manifest).unwrap_or_default(),
    })
}

/// One trained TER.
pub struct TerRun {
    /// Held-out figures (`ter_train::evaluate`).
    pub held_out: ter_train::Metrics,
    /// Training wall time, s.
    pub train_s: f64,
    /// Per benchmark scene (Human3.6M group), MPJPE (mm) of the TER on the per-frame
    /// triangulation with the true rig.
    pub benchmark_mm: Vec<Result<f64, String>>,
}

/// The TER's data of a run: training tensors and held-out sequences, made once for every
/// variant.
pub struct TerData {
    train: ter_train::Prepared,
    held_out: Vec<Sequence>,
}

/// Makes [`TerData`] for `budget`.
pub fn ter_data(budget: &Budget) -> Result<TerData, String> {
    let motion = default_motion_dir().ok_or(
        "no motion-capture folder (shared/data/mocap/cmu above the crate, or GCPOSE_MOCAP_DIR)",
    )?;
    let e = |e: gcpose::Error| format!("TER data: {e}");
    let (train, _) =
        ter_train::training_set(&motion, budget.ter_train_scenes, budget.seed).map_err(e)?;
    let held = SyntheticScenes::new(
        Split::HeldOut,
        &motion,
        ter_train::scene_options(),
        ter_train::HELD_OUT_SEED,
    )
    .map_err(e)?;
    Ok(TerData {
        train: ter_train::prepare(&train).map_err(e)?,
        held_out: sequences(
            &held,
            0..budget.ter_eval_scenes,
            &TriangulationOptions::default(),
        )
        .map_err(e)?,
    })
}

/// Trains one TER variant with `budget` on `data`, and measures it.
pub fn train_ter(
    variant: ter::Variant,
    budget: &Budget,
    data: &TerData,
    scenes: &[&Scene],
) -> Result<TerRun, String> {
    let err = |e: gcpose::Error| format!("TER {}: {e}", variant.name());
    let opts = ter_train::TrainOptions {
        batch: budget.ter_batch,
        ..ter_train::TrainOptions::new(
            ter::Config {
                variant,
                ..ter::Config::new(17)
            },
            budget.ter_steps,
            budget.seed,
        )
    };
    let start = Instant::now();
    let mut trainer = ter_train::Trainer::new(opts).map_err(err)?;
    while trainer.steps_done() < budget.ter_steps {
        let l = trainer.step(&data.train);
        if !l.total.is_finite() {
            return Err(format!(
                "TER {}: training diverged at step {} ({l:?})",
                variant.name(),
                trainer.steps_done()
            ));
        }
    }
    let train_s = start.elapsed().as_secs_f64();
    let held_out = ter_train::evaluate(trainer.ter(), &data.held_out).map_err(err)?;
    let benchmark_mm = scenes
        .iter()
        .map(|s| ter_mpjpe(trainer.ter(), s, &s.truth, true))
        .collect();
    Ok(TerRun {
        held_out,
        train_s,
        benchmark_mm,
    })
}

/// A number cell, blank when not finite (a variant without cameras has no rotation).
pub fn num(v: f64) -> Cell {
    if v.is_finite() {
        Cell::Number(v)
    } else {
        Cell::Blank
    }
}

/// A row from cells, or the reason it has none.
pub fn row(label: &str, cells: Result<Vec<Cell>, String>) -> Row {
    match cells {
        Ok(c) => Row::computed(label, c),
        Err(e) => Row::unavailable(label, e),
    }
}
