//! Issue 11, target 1 (few frames): `gcpose calibrate --init ttr` against the classical
//! pipeline (`--init classical`) on short cuts of held-out scenes (the S9/S11 Human3.6M rigs,
//! held-out clips, sigma 3 px, 10 % outliers, 5 % swaps; `learned::scenes`, seed 2026, so
//! not the scenes of the weights' held-out metric). 20 cuts each of 5, 20 and 50 frames at
//! 10 Hz and at 120 Hz. Each cut is written as OpenPose folders and calibrated by the
//! `gcpose` binary beside this example (build it first with the same profile and features),
//! so what is measured is what the command does, exit status included.
//!
//! Success: exit 0 and, after the similarity alignment of `eval::rig::compare_rigs`, worst
//! camera rotation <= 2 deg and worst focal error <= 5 %. `bad_ok` counts the runs that exit 0
//! with a worst rotation over 5 deg (the issue asks for none).
//!
//! ```sh
//! cargo build --release --features learned --bin gcpose
//! cargo run --release --features learned --example ttr_few_frames [-- --cuts 20 --weights W
//!     --frames 5,20,50 --keep DIR]
//! ```

use gcpose::eval::rig::compare_rigs;
use gcpose::io::{calibration, openpose};
use gcpose::learned::scenes::{SceneOptions, SceneSource, Split, SyntheticScenes};
use std::path::{Path, PathBuf};
use std::process::Command;

#[derive(Default)]
struct Tally {
    runs: usize,
    ok: usize,
    success: usize,
    bad_ok: usize,
    ttr_won: usize,
    rot: Vec<f64>,
    focal: Vec<f64>,
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn write_scene(scene: &gcpose::learned::scenes::Scene, dir: &Path) -> String {
    let pose = dir.join("pose");
    for (c, cam) in scene.rig.cameras.iter().enumerate() {
        let frames: Vec<(u64, Vec<openpose::Person>)> = scene
            .detections
            .iter()
            .enumerate()
            .map(|(f, views)| {
                let keypoints = views[c]
                    .openpose_triplets()
                    .iter()
                    .map(|&[x, y, confidence]| openpose::Keypoint { x, y, confidence })
                    .collect();
                (f as u64, vec![openpose::Person { keypoints }])
            })
            .collect();
        openpose::write_camera(&pose, &cam.name, &frames).expect("write keypoints");
    }
    scene
        .rig
        .cameras
        .iter()
        .map(|c| format!("{}x{}", c.image_size[0], c.image_size[1]))
        .collect::<Vec<_>>()
        .join(",")
}

/// `gcpose calibrate --init ttr` against `--init classical` on short held-out cuts (module
/// documentation).
#[derive(clap::Parser)]
struct Args {
    /// Cuts per frame count and rate.
    #[arg(long, default_value_t = 20)]
    cuts: u64,
    /// TTR weights for `--init ttr` (default: the shipped ones).
    #[arg(long)]
    weights: Option<String>,
    /// Only these cut lengths, frames.
    #[arg(long, value_delimiter = ',', default_value = "5,20,50")]
    frames: Vec<usize>,
    /// Keep every cut, its outputs, its truth.toml and each run's exit status and stderr here.
    #[arg(long)]
    keep: Option<PathBuf>,
}

fn main() {
    let Args {
        cuts,
        weights,
        frames: lengths,
        keep,
    } = clap::Parser::parse();
    let exe = std::env::current_exe().expect("own path");
    let bin: PathBuf = exe
        .parent()
        .and_then(|p| p.parent())
        .map(|p| p.join("gcpose"))
        .expect("target folder");
    assert!(
        bin.exists(),
        "{} not found: build the gcpose binary with the same profile and features first",
        bin.display()
    );
    let dir = gcpose::learned::scenes::default_motion_dir().expect("the CMU clips");
    let temp = tempfile::tempdir().expect("temp dir");
    let work = keep.as_deref().unwrap_or(temp.path());
    println!(
        "| frames | rate | init | exit 0 | success | median worst rot (deg) | median worst focal (%) | exit 0 with rot > 5 deg | ttr rig chosen |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for frames in lengths {
        for fps in [10.0, 120.0] {
            let opts = SceneOptions {
                frames,
                fps: vec![fps],
                ..SceneOptions::default()
            };
            let source = SyntheticScenes::new(Split::HeldOut, &dir, opts, 2026).expect("scenes");
            let mut tallies = [Tally::default(), Tally::default()];
            for cut in 0..cuts {
                let scene = source.scene(cut).expect("scene");
                let sdir = work.join(format!("s{frames}_{fps}_{cut}"));
                let sizes = write_scene(&scene, &sdir);
                if keep.is_some() {
                    calibration::write(&sdir.join("truth.toml"), &scene.rig).expect("truth");
                }
                for (i, init) in ["classical", "ttr"].iter().enumerate() {
                    let out = sdir.join(format!("out_{init}"));
                    let mut cmd = Command::new(&bin);
                    cmd.args(["calibrate", "--keypoints"])
                        .arg(sdir.join("pose"))
                        .args(["--layout", "h36m17", "--image-size", &sizes, "--fps"])
                        .arg(format!("{fps}"))
                        .args(["--init", init, "--quiet", "--out"])
                        .arg(&out);
                    if let (Some(w), true) = (&weights, *init == "ttr") {
                        cmd.args(["--weights", w]);
                    }
                    let status = cmd.output().expect("run gcpose");
                    if keep.is_some() {
                        let log = format!(
                            "exit {:?}\n{}",
                            status.status.code(),
                            String::from_utf8_lossy(&status.stderr)
                        );
                        std::fs::write(sdir.join(format!("{init}.log")), log).expect("write log");
                    }
                    let t = &mut tallies[i];
                    t.runs += 1;
                    if !status.status.success() {
                        continue;
                    }
                    t.ok += 1;
                    let est = calibration::read(&out.join("calibration.toml")).expect("rig");
                    let e = compare_rigs(&est, &scene.rig).expect("same cameras");
                    let rot = e.rotation_deg.map_or(f64::INFINITY, |s| s.max);
                    let foc = e.focal_pct.map_or(f64::INFINITY, |s| s.max);
                    t.rot.push(rot);
                    t.focal.push(foc);
                    t.success += (rot <= 2.0 && foc <= 5.0) as usize;
                    t.bad_ok += (rot > 5.0) as usize;
                    let report: serde_json::Value =
                        std::fs::read_to_string(out.join("report.json"))
                            .ok()
                            .and_then(|s| serde_json::from_str(&s).ok())
                            .unwrap_or_default();
                    t.ttr_won += (report["initialization"]["chosen"] == "ttr") as usize;
                }
            }
            for (init, t) in ["classical", "ttr"].iter().zip(&mut tallies) {
                println!(
                    "| {frames} | {fps} Hz | {init} | {}/{} | {}/{} | {:.2} | {:.1} | {} | {} |",
                    t.ok,
                    t.runs,
                    t.success,
                    t.runs,
                    median(&mut t.rot),
                    median(&mut t.focal),
                    t.bad_ok,
                    if *init == "ttr" {
                        t.ttr_won.to_string()
                    } else {
                        "-".into()
                    }
                );
            }
        }
    }
}
