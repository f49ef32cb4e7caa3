//! `gcpose check`: read a calibration and a keypoint folder, print the check report.

use super::{Failure, emit, say, table};
use gcpose::check::{CheckOptions, CheckReport};
use gcpose::io::{calibration, openpose};
use gcpose::layout::Layout;
use serde::Serialize;
use std::path::PathBuf;

/// Arguments of `gcpose check`.
#[derive(clap::Args, Debug)]
pub struct CheckArgs {
    /// Calibration file (Pose2Sim/Anipose TOML, one table per camera).
    #[arg(long, value_name = "CAL.toml")]
    calibration: PathBuf,
    /// Folder of per-camera subfolders of OpenPose JSON files (sorted by name, matched to the
    /// calibration's tables in order).
    #[arg(long, value_name = "DIR")]
    keypoints: PathBuf,
    /// Keypoint layout the detections must have: coco17, h36m17, body25, body25b, coco19,
    /// halpe26 (default: take the count from the files).
    #[arg(long, value_name = "L", value_parser = parse_layout)]
    layout: Option<Layout>,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    json: bool,
    /// Keypoints are used when their confidence is above this.
    #[arg(long, value_name = "C", default_value_t = 0.3)]
    confidence: f64,
}

fn parse_layout(s: &str) -> Result<Layout, String> {
    Layout::from_name(s).map_err(|e| e.to_string())
}

/// The JSON output: the inputs, then the report's fields.
#[derive(Serialize)]
struct JsonOutput<'a> {
    calibration: String,
    keypoints: String,
    #[serde(flatten)]
    report: &'a CheckReport,
}

/// Runs `gcpose check`.
pub fn run(args: &CheckArgs) -> Result<(), Failure> {
    let options = CheckOptions {
        confidence: args.confidence,
    };
    options
        .validate()
        .map_err(|e| Failure::Input(format!("--confidence: {e}")))?;
    let rig = calibration::read(&args.calibration)?;
    let (detections, notes) = openpose::read_folder_with_notes(&args.keypoints, args.layout)?;
    for m in notes.messages() {
        say(&format!("gcpose check: note: {m}"));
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
    let report = gcpose::check::check(&rig, &detections, &options)?;
    let text = if args.json {
        let out = JsonOutput {
            calibration: args.calibration.display().to_string(),
            keypoints: args.keypoints.display().to_string(),
            report: &report,
        };
        let mut s = serde_json::to_string_pretty(&out)
            .map_err(|e| Failure::Output(std::io::Error::other(e)))?;
        s.push('\n');
        s
    } else {
        table::render(&args.calibration, &args.keypoints, &report)
    };
    emit(&text)
}
