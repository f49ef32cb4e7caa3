//! `dlt/4_views` and `robust/4_views`: one point from the four cameras of the reference scene
//! of issue #2 (f = 1150 px, 5 m away, sigma = 2 px), with the 3D error printed first.

use criterion::{Criterion, criterion_group, criterion_main};
use gcpose::camera::Camera;
use gcpose::synth::scene::ReferenceScene;
use gcpose::triangulation::{dlt, robust};
use nalgebra::{Matrix3x4, Vector2, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

/// A triangulation method under test: pixels of the four views to a point.
type Method<'a> = &'a dyn Fn(&[Vector2<f64>]) -> Option<Vector3<f64>>;

fn bench(c: &mut Criterion) {
    let scene = ReferenceScene::standard(3);
    let cams: Vec<&Camera> = scene.cameras.iter().collect();
    let ps: Vec<Matrix3x4<f64>> = cams.iter().map(|c| c.projection_matrix()).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let noisy = |x: &Vector3<f64>, rng: &mut ChaCha8Rng| -> Vec<Vector2<f64>> {
        cams.iter()
            .map(|c| {
                c.project(x)
                    + Vector2::new(
                        gcpose::synth::scene::gaussian(rng),
                        gcpose::synth::scene::gaussian(rng),
                    ) * 2.0
            })
            .collect()
    };
    let points: Vec<(Vector3<f64>, Vec<Vector2<f64>>)> = scene
        .points
        .iter()
        .take(500)
        .map(|x| (*x, noisy(x, &mut rng)))
        .collect();
    let err = |f: Method| -> f64 {
        let e: Vec<f64> = points
            .iter()
            .filter_map(|(x, px)| Some((f(px)? - x).norm()))
            .collect();
        (e.iter().map(|v| v * v).sum::<f64>() / e.len() as f64).sqrt()
    };
    let dlt_f = |px: &[Vector2<f64>]| dlt::triangulate_dlt(&ps, px, None).ok();
    let rob_f = |px: &[Vector2<f64>]| {
        robust::triangulate_robust(&cams, px, &robust::RobustOptions::default())
            .ok()
            .map(|r| r.point)
    };
    println!(
        "dlt/4_views: RMS 3D error {:.2} mm over 500 points (sigma 2 px)",
        1e3 * err(&dlt_f)
    );
    println!(
        "robust/4_views: RMS 3D error {:.2} mm over 500 points (sigma 2 px)",
        1e3 * err(&rob_f)
    );
    let (_, px) = &points[0];
    c.bench_function("dlt/4_views", |b| {
        b.iter(|| dlt::triangulate_dlt(black_box(&ps), black_box(px), None))
    });
    c.bench_function("robust/4_views", |b| {
        b.iter(|| {
            robust::triangulate_robust(
                black_box(&cams),
                black_box(px),
                &robust::RobustOptions::default(),
            )
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
