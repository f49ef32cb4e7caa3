//! `gcpose refine`: refine a calibration on 2D keypoint detections by bundle adjustment
//! ([`gcpose::solve::refine`]) and write the refined calibration, the 3D keypoints and a report
//! (issue #4).

use super::staging::{Staging, output_error};
use super::{Failure, emit_after, say};
use gcpose::check::CheckReport;
use gcpose::eval::divergence::{RefineSettings, refine_checked};
use gcpose::io::trc::{Axes, TrcHeader, format_trc};
use gcpose::io::{calibration, openpose, points3d};
use gcpose::layout::Layout;
use gcpose::robust::loss::Loss;
use gcpose::solve::RefineOptions;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::PathBuf;

/// Arguments of `gcpose refine`.
#[derive(clap::Args, Debug)]
pub struct RefineArgs {
    /// Initial calibration (Pose2Sim/Anipose TOML).
    #[arg(long, value_name = "INIT.toml")]
    calibration: PathBuf,
    /// Folder of per-camera subfolders of OpenPose JSON files (sorted by name, matched to the
    /// calibration's tables in order).
    #[arg(long, value_name = "DIR")]
    keypoints: PathBuf,
    /// Keypoint layout of the detections: coco17, h36m17, body25, body25b, coco19, halpe26.
    #[arg(long, value_name = "L")]
    layout: String,
    /// Output folder (must not exist, or be empty).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Intrinsics estimated per camera, comma separated from focal, pp, k1, k2 (or `none`);
    /// the others are held.
    #[arg(long, value_name = "LIST", default_value = "focal")]
    free: String,
    /// Intrinsics estimated as one update shared by every camera (the paper's shared base of
    /// S+Δ: the differences between the cameras stay as given), from the same names; a name
    /// may not be in both lists. For a rig of one camera model.
    #[arg(long, value_name = "LIST", default_value = "")]
    shared: String,
    /// Robust loss on the squared reprojection error: trivial, huber:A, cauchy:A, soft_l1:A,
    /// tukey:A (A in px). The default is `gcpose calibrate`'s first-pass loss: detections have
    /// gross outliers and left/right swaps, and under a squared loss they pull the rig away
    /// (on Human3.6M S11 from the true rig: 27.5° and 1727% of focal off).
    #[arg(long, value_name = "LOSS", default_value = "soft_l1:5")]
    loss: String,
    /// Gröbner-basis residual families to add next to the reprojection error: any of 2
    /// (GB-2 over camera pairs), 3 (GB-3 over triples), 4 (GB-4 over quadruples), comma
    /// separated.
    #[arg(long, value_name = "LIST")]
    gc: Option<String>,
    /// Weight of each GC family (its residuals are in about pixels).
    #[arg(long, value_name = "W", default_value_t = 1.0)]
    gc_weight: f64,
    /// Outlier-rejection thresholds, px, decreasing: after each solve, observations above the
    /// next threshold are dropped and the problem solved again; `none` for one solve on every
    /// observation. The default is `gcpose calibrate`'s first pass's.
    #[arg(long, value_name = "PX,...|none", default_value = "30")]
    outliers: String,
    /// Keypoints are used when their confidence is above this.
    #[arg(long, value_name = "C", default_value_t = 0.3)]
    confidence: f64,
    /// Frame rate, Hz: written in the TRC header, and the time step of `--smooth`.
    #[arg(long, value_name = "F", default_value_t = 60.0)]
    fps: f64,
    /// Hold every camera pose (and, with `--free none`, the whole rig): the 3D motion alone is
    /// refined on a settled calibration.
    #[arg(long)]
    hold_rig: bool,
    /// Add bone-length constancy over frames (the layout's bones, σ = 2% of each length).
    #[arg(long)]
    bone_lengths: bool,
    /// Add temporal smoothness: an acceleration of A m/s² costs as much as one pixel (σ of the
    /// second difference A / fps², Huber loss at 3 σ). It is in metres, so it needs the scale
    /// held: only with `--hold-rig` and `--free none`.
    #[arg(long, value_name = "A")]
    smooth: Option<f64>,
    /// Print the report as JSON instead of a summary.
    #[arg(long)]
    json: bool,
}

/// A comma-separated list, blanks dropped.
fn list(text: &str) -> Vec<String> {
    text.split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(String::from)
        .collect()
}

/// `--outliers`: `none`, or numbers (their order and sign are [`RefineSettings`]' checks).
fn thresholds(text: &str) -> Result<Vec<f64>, Failure> {
    if text.trim() == "none" {
        return Ok(Vec::new());
    }
    list(text)
        .iter()
        .map(|s| {
            s.parse::<f64>().map_err(|_| {
                Failure::Input(format!("--outliers: `{s}` is not a positive number of px"))
            })
        })
        .collect()
}

/// Per camera median reprojection error before and after, as `gcpose check` measures it
/// (DLT-triangulated joints, so both figures are computed the same way).
#[derive(Serialize)]
struct CameraChange {
    name: String,
    before_px: Option<f64>,
    after_px: Option<f64>,
}

#[derive(Serialize)]
struct Report<'a> {
    calibration: String,
    keypoints: String,
    layout: &'static str,
    frames: usize,
    options: &'a RefineOptions,
    /// Median over all cameras' reprojection observations, `gcpose check`'s figure.
    median_reprojection_before_px: Option<f64>,
    median_reprojection_after_px: Option<f64>,
    median_sampson_before_px: Option<f64>,
    median_sampson_after_px: Option<f64>,
    cameras: Vec<CameraChange>,
    solve: &'a gcpose::solve::RefineReport,
}

/// Runs `gcpose refine`.
pub fn run(args: &RefineArgs) -> Result<(), Failure> {
    let layout =
        Layout::from_name(&args.layout).map_err(|e| Failure::Input(format!("--layout: {e}")))?;
    let loss: Loss = args
        .loss
        .parse()
        .map_err(|e: String| Failure::Input(format!("--loss: {e}")))?;
    let gc = args
        .gc
        .as_deref()
        .map(super::parse_gc_orders)
        .transpose()?
        .unwrap_or_default();
    let settings = RefineSettings {
        free: list(&args.free),
        shared: list(&args.shared),
        loss,
        gc,
        gc_weight: args.gc_weight,
        outliers_px: thresholds(&args.outliers)?,
        confidence: args.confidence,
        fps: args.fps,
        hold_rig: args.hold_rig,
        bone_lengths: args.bone_lengths.then_some(layout),
        smooth: args.smooth,
    };
    let (options, check_options) = settings
        .options_named(|f| format!("--{}", f.replace('_', "-")))
        .map_err(|e| Failure::Input(e.to_string()))?;

    let rig = calibration::read(&args.calibration)?;
    let (detections, notes) = openpose::read_folder_with_notes(&args.keypoints, Some(layout))?;
    for m in notes.messages() {
        say(&format!("gcpose refine: note: {m}"));
    }
    if rig.len() != detections.num_cameras() {
        return Err(Failure::Input(format!(
            "{}: {} cameras ({}), but {} holds {} camera folders ({}); calibration tables and \
             keypoint folders are matched in order, so the counts must agree",
            args.calibration.display(),
            rig.len(),
            rig.names().join(", "),
            args.keypoints.display(),
            detections.num_cameras(),
            detections.camera_names().join(", ")
        )));
    }
    // The keypoints must be pixels of the calibration's images (its `size` entries).
    let sizes: Vec<[f64; 2]> = rig.cameras.iter().map(|c| c.image_size).collect();
    detections.check_image_extent_from(
        &sizes,
        args.confidence,
        &format!(
            "the `size` entries of {} (matched to the camera folders in order)",
            args.calibration.display()
        ),
    )?;
    let checked = refine_checked(&rig, &detections, &options, &check_options)?;
    // A rig that is bad by this run's own figures is a failure, and nothing is written: the
    // user's earlier output stays as it was.
    if !checked.divergence.is_empty() {
        let problems: Vec<String> = checked.divergence.iter().map(ToString::to_string).collect();
        return Err(Failure::Calibration(format!(
            "the refinement of {} on {} diverged, nothing was written: {}; try a more robust \
             --loss (e.g. soft_l1:5, cauchy:5) with --outliers, or --free none",
            args.calibration.display(),
            args.keypoints.display(),
            problems.join("; ")
        )));
    }
    let (before, after, refined) = (&checked.before, &checked.after, &checked.refinement);

    let report = Report {
        calibration: args.calibration.display().to_string(),
        keypoints: args.keypoints.display().to_string(),
        layout: layout.name(),
        frames: detections.frames.len(),
        options: &options,
        median_reprojection_before_px: before.median_reprojection_px,
        median_reprojection_after_px: after.median_reprojection_px,
        median_sampson_before_px: before.median_sampson_px,
        median_sampson_after_px: after.median_sampson_px,
        cameras: changes(before, after),
        solve: &refined.report,
    };
    let mut report_text = serde_json::to_string_pretty(&report)
        .map_err(|e| Failure::Output(std::io::Error::other(e)))?;
    report_text.push('\n');
    let calibration_text = calibration::to_toml_string(&refined.rig)?;
    let header = TrcHeader {
        markers: layout
            .keypoint_names()
            .iter()
            .map(|s| s.to_string())
            .collect(),
        rate_hz: args.fps,
        start_frame: detections.frames.first().copied().unwrap_or(0) as usize,
        axes: Axes::AsIs,
    };
    let trc_text = format_trc("points3d.trc", &header, &refined.points)?;
    let points = points3d::Points3d {
        layout,
        fps: args.fps,
        frame_numbers: detections.frames.clone(),
        frames: refined.points.clone(),
    };
    let points_text = points3d::to_json_string(&points)?;

    let staging = Staging::new(&args.out)?;
    for (name, text) in [
        ("calibration.toml", &calibration_text),
        ("points3d.trc", &trc_text),
        ("points3d.json", &points_text),
        ("report.json", &report_text),
    ] {
        gcpose::io::write_atomic(&staging.path().join(name), text.as_bytes())
            .map_err(output_error)?;
    }
    staging.commit()?;
    if args.json {
        return emit_after(&report_text, &args.out);
    }
    emit_after(&summary(args, &report), &args.out)
}

fn changes(before: &CheckReport, after: &CheckReport) -> Vec<CameraChange> {
    before
        .cameras
        .iter()
        .zip(&after.cameras)
        .map(|(b, a)| CameraChange {
            name: b.name.clone(),
            before_px: b.median_reprojection_px,
            after_px: a.median_reprojection_px,
        })
        .collect()
}

fn px(v: Option<f64>) -> String {
    v.map_or("-".into(), |v| format!("{v:.3}"))
}

fn summary(args: &RefineArgs, r: &Report) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{} refined on {} ({} frames): {:?} after {} iterations, cost {:.6e} -> {:.6e}",
        args.calibration.display(),
        args.keypoints.display(),
        r.frames,
        r.solve.termination,
        r.solve.iterations,
        r.solve.initial_cost,
        r.solve.final_cost
    );
    let _ = writeln!(s, "median reprojection, px (as gcpose check measures it):");
    let _ = writeln!(s, "  {:<16} {:>10} {:>10}", "camera", "before", "after");
    for c in &r.cameras {
        let _ = writeln!(
            s,
            "  {:<16} {:>10} {:>10}",
            c.name,
            px(c.before_px),
            px(c.after_px)
        );
    }
    let _ = writeln!(
        s,
        "  {:<16} {:>10} {:>10}",
        "all",
        px(r.median_reprojection_before_px),
        px(r.median_reprojection_after_px)
    );
    match &r.solve.uncertainty {
        Some(u) => {
            let _ = writeln!(
                s,
                "how well each camera is determined (one σ, relative to the gauge; σ̂ = {:.2} px):",
                u.sigma
            );
            let _ = writeln!(
                s,
                "  {:<16} {:>12} {:>12} {:>10} {:>10} {:>10}",
                "camera", "rotation °", "centre", "fx px", "fx %", "cx, cy px"
            );
            let f = |v: Option<f64>, p: usize| v.map_or("held".into(), |v| format!("{v:.p$}"));
            for c in &u.cameras {
                let pp = match (c.cx_px, c.cy_px) {
                    (Some(x), Some(y)) => format!("{x:.1}, {y:.1}"),
                    _ => "held".into(),
                };
                let _ = writeln!(
                    s,
                    "  {:<16} {:>12} {:>12} {:>10} {:>10} {:>10}",
                    c.name,
                    f(c.rotation_deg, 4),
                    f(c.centre, 4),
                    f(c.fx_px, 1),
                    f(c.fx_pct, 2),
                    pp
                );
            }
        }
        None => {
            let _ = writeln!(
                s,
                "uncertainty: not available (the reduced system is singular at the solution: some parameter combination is not determined)"
            );
        }
    }
    let _ = writeln!(s, "written: {}", args.out.display());
    s
}
