//! Issue 11, target 1 (few frames), the classical column, without libtorch: `calibrate` (the
//! library call behind `gcpose calibrate`, with the command line's defaults for `h36m17`) on
//! short cuts of held-out scenes (the S9/S11 Human3.6M rigs, held-out clips, σ 3 px, 10 %
//! outliers, 5 % swaps; `learned::scenes`, seed 2026: the scenes of
//! `examples/ttr_few_frames.rs`). `Ok` is what `gcpose calibrate` writes with exit 0, `Err` its
//! exit 3.
//!
//! Success: `Ok` and, after the similarity alignment of `eval::rig::compare_rigs`, worst camera
//! rotation <= 2° and worst focal error <= 5 %. `bad ok` counts the `Ok` runs whose worst
//! rotation is over 5° (the issue asks for none). With `--runs` every run is printed with the
//! figures the diagnoses read (focal σ of the profile, the covariance's rotation σ, the share
//! of the detections the bundle adjustment kept) and other data-only figures that were tried
//! as signals of a wrong rig (see [`signals`]), and the diagnosis of a failed one.
//!
//! ```sh
//! cargo run --profile test --example few_frames [-- --cuts 20 --runs]
//! ```

use gcpose::calibrate::pipeline::{CalibrateOptions, calibrate};
use gcpose::eval::rig::compare_rigs;
use gcpose::layout::Layout;
use gcpose::learned::scenes::{SceneOptions, SceneSource, Split, SyntheticScenes};

#[derive(Default)]
struct Tally {
    runs: usize,
    ok: usize,
    success: usize,
    bad_ok: usize,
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

/// The data-only figures that could tell a wrong minimum: the share of the subject's
/// confident detections that the last bundle-adjustment round kept (what
/// `diagnosis::MIN_KEPT_FRACTION` reads), the world frame's bone figures (scale spread over
/// bones, length variation over frames, left/right asymmetry), the final median reprojection,
/// and the field-of-view search's runner-up (the best candidate at least 20 % away in field of
/// view: its reprojection over the best's). Of these, only the kept share separated the rigs
/// more than 5° off from the others.
fn signals(r: &gcpose::calibrate::pipeline::CalibrationReport) -> String {
    let kept: usize = r
        .refinement
        .as_ref()
        .map_or(0, |x| x.cameras.iter().map(|c| c.count).sum());
    let seen: usize = r
        .final_reprojection
        .as_ref()
        .map_or(0, |x| x.observations.iter().sum());
    let wf = r.world_frame.as_ref();
    let fs = &r.focal_search;
    let best = fs.iter().min_by(|a, b| a[1].total_cmp(&b[1]));
    let runner = best.and_then(|b| {
        fs.iter()
            .filter(|c| (c[0] / b[0]).ln().abs() > 0.2f64.ln_1p())
            .map(|c| c[1] / b[1])
            .min_by(f64::total_cmp)
    });
    format!(
        "kept {:4.1}% | ss {:5.3} bv {:5.3} lr {:5.3} reproj {:5.2} fov2 {:5.2}",
        100.0 * kept as f64 / seen.max(1) as f64,
        wf.map_or(f64::NAN, |w| w.scale_spread),
        wf.and_then(|w| w.bone_length_variation).unwrap_or(f64::NAN),
        wf.and_then(|w| w.left_right_bone_asymmetry)
            .unwrap_or(f64::NAN),
        r.final_reprojection
            .as_ref()
            .and_then(|f| f.overall_median_px)
            .unwrap_or(f64::NAN),
        runner.unwrap_or(f64::NAN),
    )
}

/// The classical pipeline on short held-out cuts (module documentation).
#[derive(clap::Parser)]
struct Args {
    /// Cuts per frame count and rate.
    #[arg(long, default_value_t = 20)]
    cuts: u64,
    /// Print each run with its figures and diagnosis.
    #[arg(long)]
    runs: bool,
}

fn main() {
    let Args { cuts, runs } = clap::Parser::parse();
    let dir = gcpose::learned::scenes::default_motion_dir().expect("the CMU clips");
    let mut table = Vec::new();
    for frames in [5usize, 20, 50] {
        for fps in [10.0, 120.0] {
            let opts = SceneOptions {
                frames,
                fps: vec![fps],
                ..SceneOptions::default()
            };
            let source = SyntheticScenes::new(Split::HeldOut, &dir, opts, 2026).expect("scenes");
            let mut t = Tally::default();
            for cut in 0..cuts {
                let scene = source.scene(cut).expect("scene");
                let sizes = scene.rig.cameras.iter().map(|c| c.image_size).collect();
                let opts = CalibrateOptions::for_layout(Layout::H36m17, sizes);
                t.runs += 1;
                let label = format!(
                    "{frames:>2} fr {fps:>3} Hz cut {cut:>2} {:<8} {}",
                    scene.provenance.rig, scene.provenance.motion
                );
                match calibrate(&scene.openpose_detections(), &opts) {
                    Err(f) => {
                        if runs {
                            println!("{label} exit 3: {} | {}", signals(&f.report), f.error);
                        }
                    }
                    Ok(cal) => {
                        t.ok += 1;
                        let e = compare_rigs(&cal.rig, &scene.rig).expect("same cameras");
                        let rot = e.rotation_deg.map_or(f64::INFINITY, |s| s.max);
                        let foc = e.focal_pct.map_or(f64::INFINITY, |s| s.max);
                        t.rot.push(rot);
                        t.focal.push(foc);
                        t.success += (rot <= 2.0 && foc <= 5.0) as usize;
                        t.bad_ok += (rot > 5.0) as usize;
                        if runs {
                            let r = &cal.report;
                            let fsig = r
                                .focal_uncertainty
                                .iter()
                                .map(|u| u.sigma_pct)
                                .fold(0.0, f64::max);
                            let unc = r.refinement.as_ref().and_then(|x| x.uncertainty.as_ref());
                            let rsig = unc.map_or(f64::NAN, |u| {
                                u.cameras
                                    .iter()
                                    .filter_map(|c| c.rotation_deg)
                                    .fold(0.0, f64::max)
                            });
                            let csig = unc.map_or(f64::NAN, |u| {
                                u.cameras
                                    .iter()
                                    .filter_map(|c| c.fx_pct)
                                    .fold(0.0, f64::max)
                            });
                            println!(
                                "{label} exit 0: rot {rot:6.2}° focal {foc:6.1}% | profile σf {fsig:5.1}% cov σf {csig:5.1}% cov σR {rsig:5.2}° | {} | {}",
                                signals(r),
                                r.warnings.join(" / ")
                            );
                        }
                    }
                }
            }
            table.push(format!(
                "| {frames} | {fps} Hz | classical | {}/{} | {}/{} | {:.2} | {:.1} | {} |",
                t.ok,
                t.runs,
                t.success,
                t.runs,
                median(&mut t.rot),
                median(&mut t.focal),
                t.bad_ok,
            ));
        }
    }
    println!(
        "| frames | rate | init | exit 0 | success | median worst rot (deg) | median worst focal (%) | exit 0 with rot > 5 deg |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for row in table {
        println!("{row}");
    }
}
