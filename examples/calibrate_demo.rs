//! Calibrates the bundled Pose2Sim demo from its keypoints alone and compares the result with
//! the reference calibration (Qualisys): `cargo run --release --example calibrate_demo`.
//! For ablations, `GC_THR=20,12` sets the outlier thresholds, `GC_LOSS=huber:5` the loss,
//! `GC_BONES=1` turns the bone-length family on and `GC_SHARED=1` estimates one focal length
//! for the rig (the demo's cameras are one model).

use gcpose::calibrate::pipeline::{CalibrateOptions, calibrate};
use gcpose::eval::compare_rigs;
use gcpose::io::{calibration, openpose};
use gcpose::layout::Layout;
use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/pose2sim-demo");
    let reference = calibration::read(&root.join("calibration/Calib_qualisys.toml"))?;
    let det = openpose::read_folder(&root.join("pose"), Some(Layout::Body25b))?;
    let mut opts =
        CalibrateOptions::for_layout(Layout::Body25b, vec![[1088.0, 1920.0]; det.num_cameras()]);
    if let Ok(t) = std::env::var("GC_THR") {
        opts.outlier_thresholds_px = t
            .split(',')
            .filter(|s| !s.is_empty())
            .map(|v| v.parse().expect("px"))
            .collect();
    }
    if let Ok(l) = std::env::var("GC_LOSS") {
        opts.loss = l.parse()?;
    }
    if std::env::var("GC_BONES").is_ok() {
        opts.bone_length = true;
    }
    if std::env::var("GC_SHARED").is_ok() {
        opts.focal = gcpose::solve::Freedom::Shared;
    }
    let t = std::time::Instant::now();
    let cal =
        calibrate(&det, &opts).map_err(|f| format!("{}: {:#?}", f.error, f.report.warnings))?;
    println!("calibrated in {:.3} s", t.elapsed().as_secs_f64());
    let errors = compare_rigs(&cal.rig, &reference)?;
    println!("{}", serde_json::to_string_pretty(&errors)?);
    for (c, r) in cal.rig.cameras.iter().zip(&reference.cameras) {
        println!(
            "{}: f = {:.1} px (reference {:.1})",
            c.name, c.intrinsics.fx, r.intrinsics.fx
        );
    }
    let rep = cal.report.refinement.as_ref().expect("refined");
    for c in &rep.cameras {
        println!(
            "{}: median reprojection {:?} px over {}",
            c.name, c.median_px, c.count
        );
    }
    println!("focal search: {:?}", cal.report.focal_search);
    println!("world frame: {:?}", cal.report.world_frame);
    println!("warnings: {:?}", cal.report.warnings);
    Ok(())
}
