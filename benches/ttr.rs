//! `ttr_forward/4x17x100`: the shipped TTR's forward pass (`weights/ttr.safetensors`, no
//! gradient, one libtorch thread) on 4 cameras x 17 joints x 100 frames of a held-out scene
//! (an S9/S11 Human3.6M rig, a held-out clip, sigma 3 px, 10 % outliers, 5 % swaps): the
//! issue's target is under 5 ms. Baseline in the same run, `algebraic_f64/4x17x100`: the
//! crate's confidence-weighted algebraic triangulation of the same 1700 joints on the true
//! rig (f64), the per-point work the classical pipeline does once it has cameras. The
//! TTR's camera errors on that scene are printed first (accuracy beside speed).
//! Needs the `learned` feature and the CMU clips (`../shared/data/mocap/cmu`).

use criterion::{Criterion, criterion_group, criterion_main};
use gcpose::camera::Camera;
use gcpose::learned::scenes::{SceneOptions, SceneSource, Split, SyntheticScenes};
use gcpose::learned::{train, ttr};
use gcpose::triangulation::algebraic;
use nalgebra::Vector2;
use std::hint::black_box;
use std::path::Path;

fn bench(c: &mut Criterion) {
    let Some(dir) = gcpose::learned::scenes::default_motion_dir() else {
        eprintln!("ttr bench: no CMU clips found, nothing measured");
        return;
    };
    tch::set_num_threads(1);
    let opts = SceneOptions {
        frames: 100,
        ..SceneOptions::default()
    };
    let source = SyntheticScenes::new(Split::HeldOut, &dir, opts, 0).expect("held-out scenes");
    let scene = source.scene(0).expect("a held-out scene");
    assert_eq!(
        scene.rig.len(),
        4,
        "the held-out rigs are Human3.6M's four cameras"
    );
    let views = ttr::Views::from_scene(&scene).expect("views");
    let targets = ttr::Targets::from_scene(&scene).expect("targets");
    let weights = Path::new(env!("CARGO_MANIFEST_DIR")).join("weights/ttr.safetensors");
    let trained = train::load(&weights).expect("the shipped TTR weights");
    let out = tch::no_grad(|| trained.model.forward(&views));
    if let Some(e) = ttr::camera_errors(&out, &views, &targets) {
        println!(
            "ttr_forward/4x17x100: worst rotation {:.2} deg, worst focal {:.1} %, MPJPE {:.0} mm",
            e.worst_rotation_deg,
            100.0 * e.worst_focal,
            e.mpjpe_mm
        );
    }
    let mut g = c.benchmark_group("ttr_forward");
    g.bench_function("4x17x100", |b| {
        b.iter(|| tch::no_grad(|| black_box(trained.model.forward(black_box(&views)))))
    });
    g.finish();

    let cams: Vec<&Camera> = scene.rig.cameras.iter().collect();
    let obs: Vec<Vec<[f64; 3]>> = (0..cams.len())
        .map(|i| {
            scene
                .detections
                .iter()
                .flat_map(|f| f[i].openpose_triplets())
                .collect()
        })
        .collect();
    let n = obs[0].len();
    let mut g = c.benchmark_group("algebraic_f64");
    g.bench_function("4x17x100", |b| {
        b.iter(|| {
            let mut found = 0usize;
            for j in 0..n {
                let px: Vec<Vector2<f64>> =
                    obs.iter().map(|o| Vector2::new(o[j][0], o[j][1])).collect();
                let w: Vec<f64> = obs.iter().map(|o| o[j][2]).collect();
                found += algebraic::triangulate_weighted(&cams, &px, &w, 0.0).is_ok() as usize;
            }
            black_box(found)
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
