//! Issue 15, `--focal shared` misuse: the Human3.6M S9 rig (four cameras of one model,
//! 1145-1150 px) with its focal lengths scaled apart by 0 to 40 %, 300 frames of `131_01`
//! (Body25B, the default detector noise, seed 3), calibrated with one focal length for the rig
//! (`CalibrateOptions::focal = Freedom::Shared`); and the Pose2Sim demo the same way. Prints
//! the shared-focal test (the likelihood ratio, its critical value, the per-camera fit's
//! spread, the verdict), the run's outcome and the rig's worst rotation error; and the demo
//! with one focal length per camera (the README's run), with its figures.
//!
//! ```sh
//! cargo run --profile test --example shared_focal_spread
//! ```

use gcpose::calibrate::pipeline::{CalibrateOptions, calibrate};
use gcpose::eval::rig::compare_rigs;
use gcpose::io::calibration;
use gcpose::io::openpose::Detections;
use gcpose::layout::Layout;
use gcpose::rigs::spec::RigSpec;
use gcpose::solve::Freedom;
use gcpose::synth::capture::{CaptureOptions, capture};
use gcpose::synth::noise::NoiseOptions;
use std::path::Path;

fn run(det: &Detections, truth: &gcpose::camera::Rig, label: &str, focal: Freedom) {
    let sizes = truth.cameras.iter().map(|c| c.image_size).collect();
    let mut opts = CalibrateOptions::for_layout(Layout::Body25b, sizes);
    opts.focal = focal;
    let (report, rot) = match calibrate(det, &opts) {
        Ok(cal) => {
            let e = compare_rigs(&cal.rig, truth).expect("same cameras");
            let rot = e.rotation_deg.map_or(f64::NAN, |s| s.max);
            let rel = e.relative_rotation_deg.map_or(f64::NAN, |s| s.median);
            let foc = e.focal_pct.map_or([f64::NAN; 2], |s| [s.median, s.max]);
            let rsig = cal
                .report
                .refinement
                .as_ref()
                .and_then(|x| x.uncertainty.as_ref())
                .map_or(f64::NAN, |u| {
                    u.cameras
                        .iter()
                        .filter_map(|c| c.rotation_deg)
                        .fold(0.0, f64::max)
                });
            let rep = cal
                .report
                .final_reprojection
                .as_ref()
                .and_then(|r| r.overall_median_px)
                .unwrap_or(f64::NAN);
            (
                cal.report,
                format!(
                    "exit 0, worst rotation {rot:.2}°, median relative rotation {rel:.3}°, reprojection {rep:.2} px, focal {:.2}% median / {:.2}% worst, covariance σR {rsig:.2}°",
                    foc[0], foc[1]
                ),
            )
        }
        Err(f) => (f.report, format!("exit 3: {}", f.error)),
    };
    match &report.shared_focal_test {
        Some(t) => println!(
            "{label}: LR {:.0} (critical {:.1}), free focal {:?} spread {:.1}% -> {} | {rot}",
            t.statistic,
            t.critical,
            t.free_focal_px
                .iter()
                .map(|f| f.round())
                .collect::<Vec<_>>(),
            t.spread_pct,
            t.verdict
        ),
        None => println!("{label}: {rot}"),
    }
    for w in &report.warnings {
        println!("    warning: {w}");
    }
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let work = tempfile::tempdir().expect("temp dir");
    let s9 = gcpose::rigs::h36m_rig("S9").expect("S9");
    for scales in [
        [1.0, 1.0, 1.0, 1.0],
        [1.0, 1.05, 1.0, 0.97],
        [1.0, 1.1, 1.05, 1.0],
        [1.0, 0.9, 0.95, 1.0],
        [1.0, 1.2, 1.1, 0.95],
        [1.0, 1.4, 1.2, 0.9],
    ] {
        let mut rig = s9.clone();
        for (c, s) in rig.cameras.iter_mut().zip(scales) {
            c.intrinsics.fx *= s;
            c.intrinsics.fy *= s;
            // The detections are pinhole projections (as `gcpose synth` writes the rig).
            c.distortion = gcpose::camera::Distortion::default();
        }
        let toml = work.path().join("rig.toml");
        std::fs::write(&toml, calibration::to_toml_string(&rig).expect("TOML")).expect("write");
        let cap = capture(&CaptureOptions {
            rig: RigSpec::Toml(toml),
            motion: root.join("data/mocap/cmu/131_01.bvh"),
            unit: gcpose::motion::CMU_UNIT_METRES,
            layout: Layout::Body25b,
            frames: 300,
            fps: None,
            noise: NoiseOptions::default(),
            seed: 3,
            k1: None,
            k2: None,
            time_offsets: None,
        })
        .expect("capture");
        let det = cap.subject_detections(Layout::Body25b);
        run(
            &det,
            &cap.rig,
            &format!("S9 focal x {scales:?}"),
            Freedom::Shared,
        );
    }
    let demo = root.join("data/pose2sim-demo");
    let det = gcpose::io::openpose::read_folder(&demo.join("pose"), Some(Layout::Body25b))
        .expect("demo keypoints");
    let reference =
        calibration::read(&demo.join("calibration/Calib_qualisys.toml")).expect("demo reference");
    run(&det, &reference, "Pose2Sim demo", Freedom::PerCamera);
    run(
        &det,
        &reference,
        "Pose2Sim demo, --focal shared",
        Freedom::Shared,
    );
}
