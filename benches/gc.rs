//! Per joint cost of the Gröbner-basis residuals with their Jacobians with respect to the 11
//! parameters of each camera (`[δr, t, fx, fy, cx, cy, skew]`), on a realistic scene: cameras
//! about 5 m from a person-sized cloud, f ≈ 1150 px, 1000x1000 images. The per subset work
//! (`F`, `T`, `Q`, `dP̃/dθ`) is done once outside the timed loop, as a solver would.

use criterion::{Criterion, criterion_group, criterion_main};
use gcpose::camera::{Camera, Intrinsics, Pose};
use gcpose::gc::bilinear::Gb2;
use gcpose::gc::corrector::mean_gb_losses;
use gcpose::gc::quadrilinear::Gb4;
use gcpose::gc::trilinear::Gb3;
use gcpose::gc::view::{ImageNormalization, NormalizedCamera};
use nalgebra::{Matrix3x4, SMatrix, SVector, Vector2, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

const JOINTS: usize = 17;

struct Scene {
    cameras: Vec<Camera>,
    p: Vec<Matrix3x4<f64>>,
    dp: Vec<[Matrix3x4<f64>; 11]>,
    /// Per camera, per joint: normalized point of the projection plus 1 px noise.
    m: Vec<Vec<Vector3<f64>>>,
    pixels: Vec<Vec<Option<Vector2<f64>>>>,
    exact: Vec<Vec<Option<Vector2<f64>>>>,
}

fn scene() -> Scene {
    let mut rng = ChaCha8Rng::seed_from_u64(0x6bec);
    let cameras: Vec<Camera> = (0..4)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / 4.0 + rng.random_range(-0.2..0.2);
            let eye = Vector3::new(5.0 * a.cos(), rng.random_range(-0.5..0.5), 5.0 * a.sin());
            let pose = Pose::look_at(&eye, &Vector3::zeros(), &Vector3::new(0.0, -1.0, 0.0))
                .expect("eye is not the target");
            Camera::new(
                format!("cam{i}"),
                Intrinsics::new(1150.0, 500.0, 500.0),
                pose,
                [1000.0, 1000.0],
            )
        })
        .collect();
    let points: Vec<Vector3<f64>> = (0..JOINTS)
        .map(|_| {
            Vector3::new(
                rng.random_range(-0.3..0.3),
                rng.random_range(-0.9..0.9),
                rng.random_range(-0.2..0.2),
            )
        })
        .collect();
    let n: Vec<ImageNormalization> = cameras
        .iter()
        .map(|c| ImageNormalization::from_image_size(c.image_size).expect("valid size"))
        .collect();
    let exact: Vec<Vec<Option<Vector2<f64>>>> = cameras
        .iter()
        .map(|c| points.iter().map(|x| Some(c.project(x))).collect())
        .collect();
    let pixels: Vec<Vec<Option<Vector2<f64>>>> = exact
        .iter()
        .map(|v| {
            v.iter()
                .map(|x| {
                    x.map(|x| {
                        x + Vector2::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0))
                    })
                })
                .collect()
        })
        .collect();
    let m = pixels
        .iter()
        .zip(&n)
        .map(|(v, n)| v.iter().map(|x| n.point(&x.expect("all seen"))).collect())
        .collect();
    Scene {
        p: cameras
            .iter()
            .map(|c| NormalizedCamera::from_camera(c).expect("valid").p)
            .collect(),
        dp: cameras
            .iter()
            .zip(&n)
            .map(|(c, n)| n.camera_derivatives(c))
            .collect(),
        cameras,
        m,
        pixels,
        exact,
    }
}

fn bench_gc(c: &mut Criterion) {
    let s = scene();
    // Accuracy next to speed: mean per joint losses on exact and on 1 px noisy detections.
    let pm: Vec<_> = s.cameras.iter().map(Camera::projection_matrix).collect();
    let sizes: Vec<_> = s.cameras.iter().map(|c| c.image_size).collect();
    let exact = mean_gb_losses(&pm, &sizes, &s.exact).expect("valid");
    let noisy = mean_gb_losses(&pm, &sizes, &s.pixels).expect("valid");
    eprintln!(
        "mean per joint loss, exact: GB-2 {:.2e} GB-3 {:.2e} GB-4 {:.2e}; 1 px noise: GB-2 {:.2e} GB-3 {:.2e} GB-4 {:.2e}",
        exact.gb2.unwrap_or(f64::NAN),
        exact.gb3.unwrap_or(f64::NAN),
        exact.gb4.unwrap_or(f64::NAN),
        noisy.gb2.unwrap_or(f64::NAN),
        noisy.gb3.unwrap_or(f64::NAN),
        noisy.gb4.unwrap_or(f64::NAN),
    );

    let gb2 = Gb2::new(&s.p[0], &s.p[1]).expect("generic");
    let mut j = 0;
    c.bench_function("gb2/residual_jacobian", |b| {
        let mut jac = [SMatrix::<f64, 1, 11>::zeros(); 2];
        b.iter(|| {
            j = (j + 1) % JOINTS;
            let r =
                gb2.residual_and_jacobian(&s.m[0][j], &s.m[1][j], [&s.dp[0], &s.dp[1]], &mut jac);
            black_box((r, &jac));
        })
    });

    let gb3 = Gb3::new([&s.p[0], &s.p[1], &s.p[2]]).expect("generic");
    c.bench_function("gb3/residual_jacobian", |b| {
        let mut r = SVector::<f64, 9>::zeros();
        let mut jac = [SMatrix::<f64, 9, 11>::zeros(); 3];
        b.iter(|| {
            j = (j + 1) % JOINTS;
            gb3.residuals_and_jacobian(
                [&s.m[0][j], &s.m[1][j], &s.m[2][j]],
                [&s.dp[0], &s.dp[1], &s.dp[2]],
                &mut r,
                &mut jac,
            );
            black_box((&r, &jac));
        })
    });

    let gb4 = Gb4::new([&s.p[0], &s.p[1], &s.p[2], &s.p[3]]).expect("generic");
    c.bench_function("gb4/residual_jacobian", |b| {
        let mut r = SVector::<f64, 81>::zeros();
        let mut jac = [SMatrix::<f64, 81, 11>::zeros(); 4];
        b.iter(|| {
            j = (j + 1) % JOINTS;
            gb4.residuals_and_jacobian(
                [&s.m[0][j], &s.m[1][j], &s.m[2][j], &s.m[3][j]],
                [&s.dp[0], &s.dp[1], &s.dp[2], &s.dp[3]],
                &mut r,
                &mut jac,
            );
            black_box((&r, &jac));
        })
    });

    // Residuals only, and the per subset precomputation, for scale.
    c.bench_function("gb4/residual", |b| {
        b.iter(|| {
            j = (j + 1) % JOINTS;
            black_box(gb4.residuals([&s.m[0][j], &s.m[1][j], &s.m[2][j], &s.m[3][j]]))
        })
    });
    c.bench_function("gb3/new", |b| {
        b.iter(|| black_box(Gb3::new([&s.p[0], &s.p[1], &s.p[2]]).expect("generic")))
    });
    c.bench_function("gb4/new", |b| {
        b.iter(|| black_box(Gb4::new([&s.p[0], &s.p[1], &s.p[2], &s.p[3]]).expect("generic")))
    });
}

criterion_group!(benches, bench_gc);
criterion_main!(benches);
