//! `calibrate_scale/SCENE`: the whole `calibrate` pipeline on `gcpose synth` scenes of growing
//! size, each with its accuracy against the true rig and the report's time per stage printed
//! first. The cheap scenes run by default (`dome4_240`: `dome:4`, CMU 131_01, COCO-17, 240
//! frames at 30 Hz; `h36m_300`: the Human3.6M S11 rig, BODY_25B, 300 frames at 120 Hz);
//! `GCPOSE_SCALE_BENCH=all` adds `h36m_960` (the clip holds 8.3 s) and `dome16_240` (minutes per sample on this
//! machine, so not under `cargo test --all-targets`). README "Scale" lists the commands.

use criterion::{Criterion, criterion_group, criterion_main};
use gcpose::calibrate::pipeline::{CalibrateOptions, calibrate};
use gcpose::eval::compare_rigs;
use gcpose::io::{calibration, openpose};
use gcpose::layout::Layout;
use std::path::Path;
use std::process::Command;

/// A scene: name, `--rig`, layout, frames, frame rate.
type Scene = (&'static str, &'static str, Layout, usize, u32);

fn bench(c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let clip = root.join("data/mocap/cmu/131_01.bvh");
    let mut scenes: Vec<Scene> = vec![
        ("dome4_240", "dome:4", Layout::Coco17, 240, 30),
        ("h36m_300", "h36m:S11", Layout::Body25b, 300, 120),
    ];
    if std::env::var("GCPOSE_SCALE_BENCH").is_ok_and(|v| v == "all") {
        scenes.push(("h36m_960", "h36m:S11", Layout::Body25b, 960, 120));
        scenes.push(("dome16_240", "dome:16", Layout::Coco17, 240, 30));
    }
    let work = tempfile::tempdir().expect("temp dir");
    let mut g = c.benchmark_group("calibrate_scale");
    g.sample_size(10);
    for (name, rig, layout, frames, fps) in scenes {
        let dir = work.path().join(name);
        let out = Command::new(env!("CARGO_BIN_EXE_gcpose"))
            .args(["synth", "--rig", rig, "--motion"])
            .arg(&clip)
            .args(["--layout", layout.name(), "--frames", &frames.to_string()])
            .args(["--fps", &fps.to_string(), "--out"])
            .arg(&dir)
            .output()
            .expect("gcpose synth runs");
        assert!(
            out.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let truth = calibration::read(&dir.join("calibration.toml")).expect("true rig");
        let det = openpose::read_folder(&dir.join("pose"), Some(layout)).expect("detections");
        let opts = CalibrateOptions::for_layout(
            layout,
            truth.cameras.iter().map(|c| c.image_size).collect(),
        );
        let cal = calibrate(&det, &opts).expect("calibrates");
        let e = compare_rigs(&cal.rig, &truth).expect("same size");
        println!(
            "calibrate_scale/{name}: worst rotation {:.3} deg, worst focal {:.2}%, median reprojection {:.2} px; time {}",
            e.rotation_deg.expect("cameras").max,
            e.focal_pct.expect("cameras").max,
            cal.report
                .final_reprojection
                .as_ref()
                .and_then(|r| r.overall_median_px)
                .unwrap_or(f64::NAN),
            cal.report.timing.summary()
        );
        g.bench_function(name, |b| {
            b.iter(|| calibrate(&det, &opts).expect("calibrates"))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
