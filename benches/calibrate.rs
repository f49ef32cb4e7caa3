//! `calibrate/pose2sim_demo`: the whole `gcpose calibrate` pipeline on the bundled demo (4
//! cameras, 100 frames of real BODY_25B detections), with its accuracy against the reference
//! calibration printed first; `calibrate/pose2sim_demo_shared_focal_bones` the same with
//! `--focal shared --bone-lengths`.

use criterion::{Criterion, criterion_group, criterion_main};
use gcpose::calibrate::pipeline::{CalibrateOptions, calibrate};
use gcpose::eval::compare_rigs;
use gcpose::io::{calibration, openpose};
use gcpose::layout::Layout;
use gcpose::solve::Freedom;
use std::path::Path;

fn bench(c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/pose2sim-demo");
    let reference =
        calibration::read(&root.join("calibration/Calib_qualisys.toml")).expect("reference");
    let det = openpose::read_folder(&root.join("pose"), Some(Layout::Body25b)).expect("demo");
    let opts =
        CalibrateOptions::for_layout(Layout::Body25b, vec![[1088.0, 1920.0]; det.num_cameras()]);
    // The default, and one focal length for the rig with bone-length constancy (the demo's
    // cameras are one model).
    let mut shared = opts.clone();
    shared.focal = Freedom::Shared;
    shared.bone_length = true;
    let mut g = c.benchmark_group("calibrate");
    g.sample_size(10);
    for (name, o) in [
        ("pose2sim_demo", &opts),
        ("pose2sim_demo_shared_focal_bones", &shared),
    ] {
        let cal = calibrate(&det, o).expect("calibrates");
        let e = compare_rigs(&cal.rig, &reference).expect("same size");
        println!(
            "calibrate/{name}: median relative rotation {:.2} deg, worst centre {:.2}% of diameter, focal error median {:.2}% worst {:.2}%, median reprojection {:.2} px",
            e.relative_rotation_deg.expect("pairs").median,
            e.centre_pct.expect("cameras").max,
            e.focal_pct.expect("cameras").median,
            e.focal_pct.expect("cameras").max,
            cal.report
                .final_reprojection
                .as_ref()
                .and_then(|r| r.overall_median_px)
                .unwrap_or(f64::NAN)
        );
        g.bench_function(name, |b| b.iter(|| calibrate(&det, o).expect("calibrates")));
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
