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
    /// Scenes per step.
    #[arg(long, value_name = "K", default_value_t = 4)]
    scenes_per_step: usize,
    /// Held-out scenes of the final metric.
    #[arg(long, value_name = "N", default_value_t = 32)]
    eval_scenes: usize,
    /// Folder of the CMU BVH clips (default: `$GCPOSE_MOCAP_DIR`, else the first
    /// `shared/data/mocap/cmu` beside the crate or above it).
    #[arg(long, value_name = "DIR")]
    mocap: Option<PathBuf>,
}

/// Runs `gcpose train`.
pub fn run(args: &TrainArgs) -> Result<(), Failure> {
    match &args.model {
        Model::Ttr(a) => ttr(a),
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
        ..TrainOptions::default()
    };
    options.validate()?;
    let train_src = SyntheticScenes::new(Split::Train, &dir, SceneOptions::default(), a.seed)?;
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
