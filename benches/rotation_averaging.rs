//! `rotation_averaging/block_coordinate/N` (the default: the chordal SDP by row-block coordinate
//! descent, rounding, polish and dual certificate) and, with `--features sdp-clarabel`,
//! `rotation_averaging/clarabel/N` (the same SDP by Clarabel's interior point, then the same
//! rounding, polish and certificate), on N = 4, 16 and 31 cameras: every pair related, each
//! relative rotation off the truth by up to 3° per axis. Printed first, per solver and size:
//! the certificate, the SDP solver's iterations, and the mean angle to the truth.
//!
//! `cargo bench --bench rotation_averaging --features sdp-clarabel`

use criterion::{Criterion, criterion_group, criterion_main};
use gcpose::camera::so3;
use gcpose::global::rotation_averaging::{
    RelativeRotation, RotationAveragingReport, average_rotations,
};
use nalgebra::{Matrix3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

/// The truth (gauge `R_0 = I`) and the noisy relations of every pair.
fn problem(n: usize, seed: u64) -> (Vec<Matrix3<f64>>, Vec<RelativeRotation>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut rot = |scale: f64| {
        so3::exp(&Vector3::from_fn(|_, _| {
            rng.random_range(-1.0..1.0) * scale
        }))
    };
    let mut truth: Vec<Matrix3<f64>> = (0..n).map(|_| rot(3.0)).collect();
    let t0 = truth[0].transpose();
    for t in &mut truth {
        *t *= t0;
    }
    let mut rels = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            rels.push(RelativeRotation {
                i,
                j,
                r: rot(3f64.to_radians()) * truth[j] * truth[i].transpose(),
                weight: 1.0,
            });
        }
    }
    (truth, rels)
}

type Solver = fn(usize, &[RelativeRotation]) -> (Vec<Matrix3<f64>>, RotationAveragingReport);

fn block_coordinate(
    n: usize,
    rels: &[RelativeRotation],
) -> (Vec<Matrix3<f64>>, RotationAveragingReport) {
    average_rotations(n, rels).expect("solvable")
}

#[cfg(feature = "sdp-clarabel")]
fn clarabel(n: usize, rels: &[RelativeRotation]) -> (Vec<Matrix3<f64>>, RotationAveragingReport) {
    gcpose::global::rotation_averaging::average_rotations_clarabel(n, rels, &Default::default())
        .expect("solvable")
}

/// The largest rig Clarabel's SDP is benchmarked on.
const CLARABEL_MAX_CAMERAS: usize = 16;

fn bench(c: &mut Criterion) {
    let solvers: &[(&str, Solver)] = &[
        ("block_coordinate", block_coordinate),
        #[cfg(feature = "sdp-clarabel")]
        ("clarabel", clarabel),
    ];
    let mut group = c.benchmark_group("rotation_averaging");
    group.sample_size(10);
    for n in [4, 16, 31] {
        let (truth, rels) = problem(n, n as u64);
        for &(name, solve) in solvers {
            // Clarabel's interior point on the 93 x 93 SDP of 31 cameras runs for minutes per
            // solve (16 cameras: 7 s at load 16); its 4- and 16-camera rows make the comparison.
            if name == "clarabel" && n > CLARABEL_MAX_CAMERAS {
                continue;
            }
            let (est, rep) = solve(n, &rels);
            let err = (0..n)
                .map(|k| so3::angle_between(&est[k], &truth[k]).to_degrees())
                .sum::<f64>()
                / n as f64;
            eprintln!(
                "rotation_averaging/{name}/{n}: tight {}, λ_min(Λ-C) {:.2e} (ε {:.1e}), {} {} iterations + {} polish sweeps, SDP value {:.10}, rounded {:.10}, mean error {err:.4}°",
                rep.tight,
                rep.certificate_min_eigenvalue,
                rep.certificate_tolerance,
                rep.status,
                rep.iterations,
                rep.polish_sweeps,
                rep.sdp_objective,
                rep.rounded_objective,
            );
            group.bench_function(format!("{name}/{n}"), |b| {
                b.iter(|| black_box(solve(n, black_box(&rels))))
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
