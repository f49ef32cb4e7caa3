//! `gcpose train ttr|ter`: trains a learned model on synthetic scenes and writes its weights,
//! manifest and checkpoints (library: `gcpose::learned::train`). Needs the cargo feature
//! `learned`; without it the command exits 2 naming the feature.

use super::Failure;
use std::path::PathBuf;

/// Arguments of `gcpose train`.
#[derive(clap::Args, Debug)]
pub struct TrainArgs {
    /// The model to train.
    #[command(subcommand)]
    model: Model,
}

/// The models `gcpose train` knows.
#[derive(clap::Subcommand, Debug)]
enum Model {
    /// The Triangulation with Transformer Regressor (paper section 3.3).
    Ttr(TtrArgs),
    /// The Temporal Equivariant Rectifier (paper section 3.5) on triangulated joints.
    Ter(TerArgs),
}

/// Arguments of `gcpose train ttr`.
#[derive(clap::Args, Debug)]
pub struct TtrArgs {
    /// Weight file to write (`.safetensors`); its manifest goes to `FILE.manifest.json`, the
    /// checkpoint to `FILE.ckpt.safetensors` (a later run with the same options resumes it).
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// Ablation variant: full, direct-f, direct-3d, no-global-tokens, pose-only,
    /// no-uncertainty-bias, shared-k, free-k.
    #[arg(long, value_name = "NAME", default_value = "full")]
    variant: String,
    /// GC loss setting (the GC ablation rows): pose-only, sampson, gb2, gb3, gb4, gb2+gb3,
    /// gb2+gb4, gb3+gb4, full.
    #[arg(long, value_name = "SETTING", default_value = "full")]
    gc: String,
    /// Optimizer steps.
    #[arg(long, value_name = "N", default_value_t = 2000)]
    steps: usize,
    /// Seed of the weights and the scenes.
    #[arg(long, value_name = "S", default_value_t = 0)]
    seed: u64,
    /// Token width of the model.
    #[arg(long, value_name = "D", default_value_t = 64)]
    dim: i64,
    /// Attention blocks.
    #[arg(long, value_name = "L", default_value_t = 2)]
    blocks: i64,
    /// Adam's learning rate.
    #[arg(long, value_name = "LR", default_value_t = 1e-3)]
    lr: f64,
    /// Learning-rate schedule: constant, or cosine (decays to 0 over the run).
    #[arg(long, value_name = "SCHEDULE", default_value = "constant")]
    lr_schedule: String,
    /// How far (m) a training scene's subject may stand from where a Human3.6M rig's
    /// optical axes meet (default: 0.5, as on the other rigs).
    #[arg(long, value_name = "M")]
    h36m_reach: Option<f64>,
    /// Of the training scenes on a Human3.6M rig, the fraction placed within --h36m-reach;
    /// the others stay within 0.5 m (a mixture of centred and off-centre walks).
    #[arg(long, value_name = "P", default_value_t = 1.0)]
    h36m_off_centre: f64,
    /// Fraction of the training scenes on a Human3.6M training rig rather than a procedural
    /// ring or dome.
    #[arg(long, value_name = "P", default_value_t = 0.3)]
    h36m_fraction: f64,
    /// Scenes per step.
    #[arg(long, value_name = "K", default_value_t = 4)]
    scenes_per_step: usize,
    /// Held-out scenes of the final metric.
    #[arg(long, value_name = "N", default_value_t = 32)]
    eval_scenes: usize,
    /// Steps at the start that train on the camera supervision alone (L_POSE and L_GC
    /// weighted 0).
    #[arg(long, value_name = "N", default_value_t = 0)]
    camera_warmup: usize,
    /// Folder of the CMU BVH clips (default: `$GCPOSE_MOCAP_DIR`, else the first
    /// `shared/data/mocap/cmu` beside the crate or above it).
    #[arg(long, value_name = "DIR")]
    mocap: Option<PathBuf>,
}

/// Runs `gcpose train`.
pub fn run(args: &TrainArgs) -> Result<(), Failure> {
    match &args.model {
        Model::Ttr(a) => ttr(a),
        Model::Ter(a) => ter(a),
    }
}

#[cfg(not(feature = "learned"))]
fn ttr(_: &TtrArgs) -> Result<(), Failure> {
    Err(Failure::Input(
        "gcpose train ttr needs the cargo feature `learned` (libtorch): build with \
         `cargo build --release --features learned` (see README, Learned path)"
            .into(),
    ))
}

/// The GC loss setting of a GC ablation row.
#[cfg(feature = "learned")]
pub fn gc_setting(name: &str) -> Result<gcpose::learned::gc_loss::GcTerms, Failure> {
    use gcpose::learned::gc_loss::GcTerms;
    let none = GcTerms::none();
    let mut t = none;
    if name == "pose-only" {
        return Ok(none);
    }
    if name == "full" {
        return Ok(GcTerms::default());
    }
    for part in name.split('+') {
        match part {
            "sampson" => t.sampson = 1.0,
            "gb2" => t.gb2 = 1.0,
            "gb3" => t.gb3 = 1.0,
            "gb4" => t.gb4 = 1.0,
            _ => {
                return Err(Failure::Input(format!(
                    "--gc {name}: expected pose-only, sampson, full or a `+` list of gb2, gb3, gb4"
                )));
            }
        }
    }
    Ok(t)
}

#[cfg(feature = "learned")]
fn ttr(a: &TtrArgs) -> Result<(), Failure> {
    use gcpose::learned::scenes::{SceneOptions, Split, SyntheticScenes, default_motion_dir};
    use gcpose::learned::train::{TrainOptions, train};
    use gcpose::learned::ttr::{Config, LossWeights, Variant};
    use indicatif::{ProgressBar, ProgressStyle};

    let variant =
        Variant::from_name(&a.variant).map_err(|e| Failure::Input(format!("--variant: {e}")))?;
    let gc = gc_setting(&a.gc)?;
    let dir = a
        .mocap
        .clone()
        .or_else(default_motion_dir)
        .ok_or_else(|| Failure::Input("no CMU clips found: give --mocap DIR".into()))?;
    if a.out.extension().and_then(|e| e.to_str()) != Some("safetensors") {
        return Err(Failure::Input(format!(
            "--out {}: the weight file must end in .safetensors",
            a.out.display()
        )));
    }
    let options = TrainOptions {
        config: Config {
            variant,
            dim: a.dim,
            blocks: a.blocks,
            ..Config::default()
        },
        loss: LossWeights {
            gc,
            ..LossWeights::default()
        },
        steps: a.steps,
        seed: a.seed,
        learning_rate: a.lr,
        scenes_per_step: a.scenes_per_step,
        eval_scenes: a.eval_scenes,
        camera_warmup_steps: a.camera_warmup,
        lr_schedule: gcpose::learned::train::LrSchedule::from_name(&a.lr_schedule)?,
        ..TrainOptions::default()
    };
    options.validate()?;
    let train_opts = SceneOptions {
        h36m_translation_m: a.h36m_reach,
        h36m_off_centre_fraction: a.h36m_off_centre,
        h36m_fraction: a.h36m_fraction,
        ..SceneOptions::default()
    };
    train_opts.validate()?;
    let train_src = SyntheticScenes::new(Split::Train, &dir, train_opts, a.seed)?;
    let held_out = SyntheticScenes::new(Split::HeldOut, &dir, SceneOptions::default(), 0)?;
    for s in train_src.skipped() {
        eprintln!("note: clip skipped: {s}");
    }
    let bar = ProgressBar::new(a.steps as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} steps  {per_sec}  eta {eta}  {msg}")
            .map_err(|e| Failure::Input(format!("progress bar: {e}")))?,
    );
    let manifest = train(
        &options,
        &train_src,
        &held_out,
        &a.out,
        std::env::args().collect(),
        |r| {
            bar.set_position(r.step as u64);
            bar.set_message(format!(
                "loss {:.4} (pose {:.3}, gc {:.2e}, cam {:.3})",
                r.loss, r.pose, r.gc, r.camera
            ));
        },
    )?;
    bar.finish_and_clear();
    let m = &manifest.metrics;
    println!(
        "wrote {}: held-out ({} scenes) median worst rotation {:.2} deg, median worst focal \
         {:.1} %, MPJPE {:.0} mm, success {:.0} %",
        a.out.display(),
        m.scenes,
        m.median_worst_rotation_deg,
        100.0 * m.median_worst_focal,
        m.mean_mpjpe_mm,
        100.0 * m.success_rate
    );
    Ok(())
}

/// Arguments of `gcpose train ter`.
#[derive(clap::Args, Debug)]
pub struct TerArgs {
    /// The weights file to write (NAME.safetensors); the manifest goes to NAME.json beside it.
    /// A checkpoint NAME.checkpoint.safetensors is written as training goes, and a run with
    /// the same arguments (--steps may differ) resumes from it.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// Ablation variant: plain-gru, no-dynamic-input, no-innovation-gate, no-decomposition,
    /// no-equivariance, no-smoothness, full.
    #[arg(long, value_name = "NAME", default_value = "full")]
    variant: String,
    /// Optimizer steps.
    #[arg(long, value_name = "N", default_value_t = 4000)]
    steps: usize,
    /// Seed of the weights, the scenes and the batches.
    #[arg(long, value_name = "S", default_value_t = 0)]
    seed: u64,
    /// Training scenes (64 frames at 60 Hz each), triangulated once before training.
    #[arg(long, value_name = "N", default_value_t = 1200)]
    scenes: u64,
    /// Hidden state size d_h.
    #[arg(long, value_name = "D", default_value_t = 96)]
    hidden: usize,
    /// Steps between checkpoints.
    #[arg(long, value_name = "N", default_value_t = 250)]
    checkpoint_every: usize,
    /// Folder of the CMU BVH clips (default: $GCPOSE_MOCAP_DIR or shared/data/mocap/cmu).
    #[arg(long, value_name = "DIR")]
    motion_dir: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

#[cfg(not(feature = "learned"))]
fn ter(_: &TerArgs) -> Result<(), Failure> {
    Err(Failure::Input(
        "gcpose train ter needs the cargo feature `learned` (libtorch): build with `cargo build --release --features learned`, see README \"Learned path\"".into(),
    ))
}

#[cfg(feature = "learned")]
fn ter(args: &TerArgs) -> Result<(), Failure> {
    use gcpose::io::write_atomic;
    use gcpose::learned::scenes::default_motion_dir;
    use gcpose::learned::split;
    use gcpose::learned::ter::{Config, Variant};
    use gcpose::learned::ter_train::{
        HELD_OUT_SCENES, HELD_OUT_SEED, TrainOptions, Trainer, evaluate, held_out_set, prepare,
        training_set,
    };
    use indicatif::{ProgressBar, ProgressStyle};
    use serde_json::json;

    let start = std::time::Instant::now();
    let variant = Variant::from_name(&args.variant)?;
    if args.steps == 0 || args.scenes == 0 || args.checkpoint_every == 0 {
        return Err(Failure::Input(
            "--steps, --scenes and --checkpoint-every must be at least 1".into(),
        ));
    }
    let motion_dir = match &args.motion_dir {
        Some(d) => d.clone(),
        None => default_motion_dir().ok_or_else(|| {
            Failure::Input(
                "no motion folder: give --motion-dir or set GCPOSE_MOCAP_DIR to the CMU clips"
                    .into(),
            )
        })?,
    };
    let config = Config {
        hidden: args.hidden,
        variant,
        ..Config::new(gcpose::layout::Layout::H36m17.num_keypoints())
    };
    let opts = TrainOptions::new(config, args.steps, args.seed);
    let manifest_path = gcpose::learned::ter_train::manifest_path(&args.out);
    let ckpt = args.out.with_extension("checkpoint.safetensors");
    let ckpt_opts = args.out.with_extension("checkpoint.json");
    let opts_json = serde_json::to_value((&opts, args.scenes))
        .map_err(|e| Failure::Input(format!("options: {e}")))?;

    let say = |m: &str| {
        if !args.quiet {
            eprintln!("gcpose train ter: {m}");
        }
    };
    say(&format!(
        "triangulating {} training scenes and {HELD_OUT_SCENES} held-out scenes",
        args.scenes
    ));
    let (train, describe) = training_set(&motion_dir, args.scenes, args.seed)?;
    let data = prepare(&train)?;
    let held_out = held_out_set(&motion_dir)?;

    let mut trainer = if ckpt.exists() {
        let saved: serde_json::Value = std::fs::read_to_string(&ckpt_opts)
            .ok()
            .and_then(|s| serde_json::from_str(&s).ok())
            .ok_or_else(|| {
                Failure::Input(format!(
                    "{}: a checkpoint without its options file {}: remove it to start afresh",
                    ckpt.display(),
                    ckpt_opts.display()
                ))
            })?;
        // The step count only says where to stop (the learning rate is constant): a run may
        // be resumed towards another count, as long as it has not passed it.
        let without_steps = |v: &serde_json::Value| {
            let mut v = v.clone();
            if let Some(o) = v.get_mut(0).and_then(|o| o.as_object_mut()) {
                o.remove("steps");
            }
            v
        };
        if without_steps(&saved) != without_steps(&opts_json) {
            return Err(Failure::Input(format!(
                "{}: the checkpoint was written with other options ({saved}); remove it, or run with those",
                ckpt.display()
            )));
        }
        let t = Trainer::resume(opts.clone(), &ckpt)?;
        if t.steps_done() > args.steps {
            return Err(Failure::Input(format!(
                "{}: the checkpoint is at step {}, past --steps {}",
                ckpt.display(),
                t.steps_done(),
                args.steps
            )));
        }
        say(&format!("resuming at step {}", t.steps_done()));
        t
    } else {
        Trainer::new(opts.clone())?
    };

    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(args.steps as u64)
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} steps  {per_sec}  left {eta}  {msg}")
            .map_err(|e| Failure::Input(e.to_string()))?,
    );
    bar.set_position(trainer.steps_done() as u64);
    let mut last = None;
    while trainer.steps_done() < args.steps {
        let l = trainer.step(&data);
        if !l.total.is_finite() {
            return Err(Failure::Input(format!(
                "training diverged at step {} (loss {l:?})",
                trainer.steps_done()
            )));
        }
        bar.set_message(format!("loss {:.5} (L_POSE {:.5} m)", l.total, l.pose));
        bar.inc(1);
        if trainer.steps_done() % args.checkpoint_every == 0 {
            trainer.save_checkpoint(&ckpt)?;
            write_atomic(&ckpt_opts, format!("{opts_json}\n").as_bytes())?;
        }
        last = Some(l);
    }
    bar.finish_and_clear();
    let metrics = evaluate(trainer.ter(), &held_out)?;
    say(&format!(
        "held-out MPJPE: per-frame {:.2} mm, Butterworth 6 Hz {:.2} mm, TER {:.2} mm",
        metrics.per_frame_mm, metrics.butterworth_mm, metrics.ter_mm
    ));
    let commit = std::process::Command::new("git")
        .args(["rev-parse", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".into());
    let manifest = json!({
        "model": "ter",
        "weights": args.out.file_name().map(|n| n.to_string_lossy().into_owned()),
        "command": std::env::args().collect::<Vec<_>>().join(" "),
        "seed": args.seed,
        "commit": commit,
        "config": config,
        "train_options": opts,
        "training_scenes": args.scenes,
        "training_sequences_used": args.scenes as usize - data.skipped,
        "data": {
            "train": describe,
            "held_out": {
                "seed": HELD_OUT_SEED,
                "scenes": HELD_OUT_SCENES,
                "h36m_subjects": split::HELD_OUT_H36M_SUBJECTS,
                "motions": split::HELD_OUT_MOTIONS,
            },
            "split": {
                "train_h36m_subjects": split::TRAIN_H36M_SUBJECTS,
                "train_motions": split::TRAIN_MOTIONS,
            },
        },
        "metrics": {
            "held_out": metrics,
            "last_step_losses": last,
        },
        "threads": 1,
        "time_s": start.elapsed().as_secs_f64(),
    });
    trainer.save_weights(&args.out)?;
    let text = serde_json::to_string_pretty(&manifest)
        .map_err(|e| Failure::Output(std::io::Error::other(e)))?;
    write_atomic(&manifest_path, format!("{text}\n").as_bytes())?;
    let _ = std::fs::remove_file(&ckpt);
    let _ = std::fs::remove_file(&ckpt_opts);
    say(&format!(
        "wrote {} and {} in {:.0} s",
        args.out.display(),
        manifest_path.display(),
        start.elapsed().as_secs_f64()
    ));
    Ok(())
}
