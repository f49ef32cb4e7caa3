//! Regenerates the paper's tables on the keypoint-level synthetic benchmark (issue 12):
//!
//! ```text
//! cargo run --release --example paper_repro -- --out DIR [--quick] [--h36m PATH] [--panoptic PATH]
//! ```
//!
//! Writes each table as Markdown, JSON and CSV, the frustum figures as SVG and `DIR/INDEX.md`
//! (command, commit, links). See `paper-repro/README.md` for the protocol. Exit status: 0 on
//! success, 2 on bad arguments or input (nothing written), 1 when the run itself failed.

mod repro;

use clap::Parser;
use std::path::PathBuf;

/// The paper-repro runner.
#[derive(Parser, Debug)]
#[command(about = "Regenerates the paper's tables on gcpose's synthetic keypoint benchmark")]
struct Args {
    /// Output folder: absent, empty, or a previous run's (it holds INDEX.md).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// The small cut: one rig and motion per rig family, 360 frames (every table, in minutes).
    #[arg(long)]
    quick: bool,
    /// VideoPose3D's data_3d_h36m.npz: the Human3.6M scenes use its S9/S11 poses.
    #[arg(long, value_name = "PATH")]
    h36m: Option<PathBuf>,
    /// A CMU Panoptic sequence folder (calibration_<seq>.json, hdPose3d_stage1_coco19/): the
    /// dome scene uses its 4 evaluation HD cameras and its poses.
    #[arg(long, value_name = "PATH")]
    panoptic: Option<PathBuf>,
}

fn main() {
    let args = Args::parse();
    if let Err(e) = repro::check_out(&args.out) {
        eprintln!("error: {e}");
        std::process::exit(2);
    }
    for (flag, p) in [("--h36m", &args.h36m), ("--panoptic", &args.panoptic)] {
        if let Some(p) = p.as_ref().filter(|p| !p.exists()) {
            eprintln!("error: {flag} {}: no such file or folder", p.display());
            std::process::exit(2);
        }
    }
    let cfg = repro::Config {
        out: args.out.clone(),
        quick: args.quick,
        h36m: args.h36m,
        panoptic: args.panoptic,
        command: std::env::args().collect::<Vec<_>>().join(" "),
        progress: true,
    };
    match repro::run(&cfg) {
        Ok(w) => {
            println!(
                "{}: {} files ({} tables); see {}/INDEX.md",
                args.out.display(),
                w.files.len(),
                w.tables.len(),
                args.out.display()
            );
        }
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}
