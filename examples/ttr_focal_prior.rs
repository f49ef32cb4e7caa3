//! Issue 11: how far the shipped TTR's focal length is from the truth, per camera, on scenes
//! it was not trained on: the held-out Human3.6M rigs (S9, S11, whose focal lengths are close
//! to the training subjects') and procedural rigs (2 to 8 cameras, focal 0.5 to 2.5 times
//! the image side, drawn with a seed the training did not use). The spread of the relative
//! error measured here is the σ of the focal prior that `gcpose calibrate --init ttr` puts on
//! each camera (`calibrate::focal_prior::TTR_FOCAL_SIGMA`).
//!
//! ```sh
//! cargo run --release --features learned --example ttr_focal_prior [-- --scenes 200 --weights W]
//! ```

use gcpose::learned::scenes::{SceneOptions, SceneSource, Split, SyntheticScenes};
use gcpose::learned::{train, ttr};
use std::path::PathBuf;

fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// The shipped TTR's focal error on scenes it was not trained on (module documentation).
#[derive(clap::Parser)]
struct Args {
    /// Scenes per row.
    #[arg(long, default_value_t = 200)]
    scenes: u64,
    /// TTR weights (default: the shipped ones).
    #[arg(long)]
    weights: Option<PathBuf>,
}

fn main() {
    let Args { scenes, weights } = clap::Parser::parse();
    let weights = weights.unwrap_or_else(|| {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("weights/ttr.safetensors")
    });
    let trained = train::load(&weights).expect("weights");
    let dir = gcpose::learned::scenes::default_motion_dir().expect("the CMU clips");
    println!(
        "| scenes | frames | cameras | median abs | 90th pct | 95th pct | max | log-error sd |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for (name, split, h36m) in [
        ("held-out Human3.6M (S9, S11)", Split::HeldOut, 1.0),
        ("procedural rings and domes", Split::Train, 0.0),
    ] {
        for frames in [5usize, 20, 100] {
            let opts = SceneOptions {
                frames,
                h36m_fraction: h36m,
                ..SceneOptions::default()
            };
            let source = SyntheticScenes::new(split, &dir, opts, 90_210).expect("scenes");
            let mut rel = Vec::new();
            for i in 0..scenes {
                let scene = source.scene(i).expect("scene");
                let sizes: Vec<[f64; 2]> = scene.rig.cameras.iter().map(|c| c.image_size).collect();
                let views = ttr::Views::from_scene(&scene).expect("views");
                let out = tch::no_grad(|| trained.model.forward(&views));
                let rig = ttr::predicted_rig(&out, &sizes, 1.0).expect("a rig");
                for (p, t) in rig.cameras.iter().zip(&scene.rig.cameras) {
                    rel.push((p.intrinsics.fx / t.intrinsics.fx).ln());
                }
            }
            let n = rel.len() as f64;
            let mean = rel.iter().sum::<f64>() / n;
            let sd = (rel.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n).sqrt();
            let mut abs: Vec<f64> = rel.iter().map(|r| 100.0 * r.abs()).collect();
            println!(
                "| {name} | {frames} | {} | {:.2} % | {:.2} % | {:.2} % | {:.2} % | {:.3} |",
                abs.len(),
                quantile(&mut abs, 0.5),
                quantile(&mut abs, 0.9),
                quantile(&mut abs, 0.95),
                quantile(&mut abs, 1.0),
                sd
            );
        }
    }
}
