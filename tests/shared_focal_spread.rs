//! Issue 15, `--focal shared` misuse: cameras whose focal lengths are 10% apart, forced to
//! share one, are detected from the residuals (the shared-focal test's likelihood ratio and the
//! per-camera fit's spread) and warned about; cameras of one model are not.

use gcpose::calibrate::pipeline::{CalibrateOptions, CalibrationReport, calibrate};
use gcpose::io::calibration;
use gcpose::layout::Layout;
use gcpose::rigs::spec::RigSpec;
use gcpose::solve::Freedom;
use gcpose::synth::capture::{CaptureOptions, capture};
use gcpose::synth::noise::NoiseOptions;
use std::path::Path;

/// The report of `calibrate` with one focal length for the rig, on 300 frames of `131_01`
/// (Body25B, the default detector noise, seed 3) seen by the Human3.6M S9 rig with its focal
/// lengths scaled by `scales`.
fn shared_run(work: &Path, scales: [f64; 4]) -> CalibrationReport {
    let mut rig = gcpose::rigs::h36m_rig("S9").expect("S9");
    for (c, s) in rig.cameras.iter_mut().zip(scales) {
        c.intrinsics.fx *= s;
        c.intrinsics.fy *= s;
        c.distortion = gcpose::camera::Distortion::default();
    }
    let toml = work.join(format!("rig{:?}.toml", scales));
    std::fs::write(&toml, calibration::to_toml_string(&rig).expect("TOML")).expect("write");
    let cap = capture(&CaptureOptions {
        rig: RigSpec::Toml(toml),
        motion: Path::new(env!("CARGO_MANIFEST_DIR")).join("data/mocap/cmu/131_01.bvh"),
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
    let mut opts = CalibrateOptions::for_layout(
        Layout::Body25b,
        cap.rig.cameras.iter().map(|c| c.image_size).collect(),
    );
    opts.focal = Freedom::Shared;
    match calibrate(&det, &opts) {
        Ok(cal) => cal.report,
        Err(f) => f.report,
    }
}

fn warned(r: &CalibrationReport) -> bool {
    r.warnings
        .iter()
        .any(|w| w.contains("may not share one focal length"))
}

#[test]
fn focal_lengths_ten_percent_apart_forced_to_share_one_are_warned_about() {
    let work = tempfile::tempdir().expect("temp dir");
    for scales in [[1.0, 1.1, 1.05, 1.0], [1.0, 0.9, 0.95, 1.0]] {
        let r = shared_run(work.path(), scales);
        assert_eq!(r.status, "ok", "{scales:?}: {:?}", r.error);
        let t = r.shared_focal_test.as_ref().expect("the shared-focal test");
        assert_eq!(t.verdict, "warned", "{scales:?}: {t:?}");
        assert!(warned(&r), "{scales:?}: {:?}", r.warnings);
    }
    // One model at one zoom (the S9 cameras are 1145-1150 px): no warning.
    let r = shared_run(work.path(), [1.0; 4]);
    let t = r.shared_focal_test.as_ref().expect("the shared-focal test");
    assert_eq!(t.verdict, "ok", "{t:?}");
    assert!(!warned(&r), "{:?}", r.warnings);
}

/// The Pose2Sim demo's four cameras are one model (the reference's focal lengths are
/// 1674-1682 px): `--focal shared` draws no warning there.
#[test]
fn the_demo_with_one_focal_length_is_not_warned_about() {
    let demo = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/pose2sim-demo/pose");
    let det = gcpose::io::openpose::read_folder(&demo, Some(Layout::Body25b)).expect("demo");
    let mut opts = CalibrateOptions::for_layout(Layout::Body25b, vec![[1088.0, 1920.0]; 4]);
    opts.focal = Freedom::Shared;
    let cal = calibrate(&det, &opts).unwrap_or_else(|f| panic!("{}", f.error));
    let t = cal.report.shared_focal_test.as_ref().expect("the test");
    assert_eq!(t.verdict, "ok", "{t:?}");
    assert!(!warned(&cal.report), "{:?}", cal.report.warnings);
}
