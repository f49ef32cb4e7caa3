//! Benchmarks of the two-view geometry: `eight_point/1000` and `ransac_f/8500` on the reference
//! scene of issue #2 (4 cameras 5 m from a person, f = 1150 px, 1000x1000 px, sigma = 2 px,
//! 10 % outliers per view, the pair 90 degrees apart, 8500 correspondences). The accuracy of
//! the estimate is printed before timing, so speed and accuracy are reported together.
//! `msac_score/8500` times one model's score, sequential and with rayon.

use criterion::{Criterion, criterion_group, criterion_main};
use gcpose::geometry::eight_point::fundamental_8pt;
use gcpose::geometry::fundamental::{sampson, sampson_squared};
use gcpose::robust::fundamental::{
    FundamentalOptions, SampleSolver, estimate_fundamental_with, refine_fundamental,
};
use gcpose::robust::ransac::RansacOptions;
use gcpose::synth::scene::{Correspondences, ReferenceScene};
use nalgebra::{Matrix3, Vector2};
use rayon::prelude::*;
use std::hint::black_box;

fn clean_errors(f: &Matrix3<f64>, c: &Correspondences) -> (f64, f64) {
    let mut d: Vec<f64> = (0..c.x1.len())
        .filter(|&i| !c.bad[i])
        .map(|i| sampson(f, &c.clean1[i], &c.clean2[i]))
        .collect();
    let rms = (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt();
    d.sort_by(f64::total_cmp);
    (rms, d[d.len() / 2])
}

fn eight_point(c: &mut Criterion) {
    let scene = ReferenceScene::standard(2);
    let corr = scene.pair(0, 1);
    let (x1, x2): (Vec<_>, Vec<_>) = (0..corr.x1.len())
        .filter(|&i| !corr.bad[i])
        .take(1000)
        .map(|i| (corr.x1[i], corr.x2[i]))
        .unzip();
    let f = fundamental_8pt(&x1, &x2).expect("1000 good correspondences");
    let (rms, med) = clean_errors(&f, &corr);
    println!(
        "eight_point/1000 (noisy inliers, no outliers): clean Sampson RMS {rms:.4} px, median {med:.4} px"
    );
    let mut g = c.benchmark_group("eight_point");
    g.bench_function("1000", |b| {
        b.iter(|| fundamental_8pt(black_box(&x1), black_box(&x2)))
    });
    g.finish();
}

fn ransac_f(c: &mut Criterion) {
    let scene = ReferenceScene::standard(1);
    let corr = scene.pair(0, 1);
    let opts = RansacOptions::default();
    let good = corr.bad.iter().filter(|b| !**b).count();
    println!(
        "reference scene: {} correspondences, {} bad ({:.1} %), threshold {} px, confidence {}",
        corr.x1.len(),
        corr.x1.len() - good,
        100.0 * (corr.x1.len() - good) as f64 / corr.x1.len() as f64,
        opts.threshold,
        opts.confidence
    );
    // Oracle for context: Sampson refinement on exactly the good correspondences.
    let (gx1, gx2): (Vec<_>, Vec<_>) = (0..corr.x1.len())
        .filter(|&i| !corr.bad[i])
        .map(|i| (corr.x1[i], corr.x2[i]))
        .unzip();
    let f8 = fundamental_8pt(&gx1, &gx2).expect("good correspondences");
    let (f_oracle, _) = refine_fundamental(&f8, &gx1, &gx2, None, 100).expect("valid");
    let (rms, med) = clean_errors(&f_oracle, &corr);
    println!(
        "oracle (Sampson LM on the {good} good correspondences): clean RMS {rms:.4} px, median {med:.4} px"
    );
    let solvers = [
        ("8500", SampleSolver::SevenPoint),
        ("8500_eight_point_samples", SampleSolver::EightPoint),
    ];
    for (name, solver) in solvers {
        let fopts = FundamentalOptions {
            solver,
            ..Default::default()
        };
        let (f, rep) =
            estimate_fundamental_with(&corr.x1, &corr.x2, &opts, &fopts).expect("enough data");
        let (rms, med) = clean_errors(&f, &corr);
        println!(
            "ransac_f/{name}: clean Sampson RMS {rms:.4} px, median {med:.4} px, inliers {}, iterations {}, LO runs {}, {:?}",
            rep.num_inliers, rep.iterations, rep.lo_runs, rep.termination
        );
    }
    // One seed can flatter; summarize the default estimator over 20 scenes.
    let (mut rms_all, mut med_all, mut oracle_all) = (Vec::new(), Vec::new(), Vec::new());
    for seed in 100..120 {
        let corr = ReferenceScene::standard(seed).pair(0, 1);
        let (f, _) =
            estimate_fundamental_with(&corr.x1, &corr.x2, &opts, &FundamentalOptions::default())
                .expect("enough data");
        let (rms, med) = clean_errors(&f, &corr);
        let (gx1, gx2): (Vec<_>, Vec<_>) = (0..corr.x1.len())
            .filter(|&i| !corr.bad[i])
            .map(|i| (corr.x1[i], corr.x2[i]))
            .unzip();
        let (fo, _) = refine_fundamental(&f, &gx1, &gx2, None, 100).expect("valid");
        rms_all.push(rms);
        med_all.push(med);
        oracle_all.push(clean_errors(&fo, &corr).0);
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    println!(
        "ransac_f/8500 over seeds 100..120: clean Sampson RMS mean {:.4} px (worst {:.4}), median mean {:.4} px; oracle RMS mean {:.4} px",
        mean(&rms_all),
        rms_all.iter().cloned().fold(0.0, f64::max),
        mean(&med_all),
        mean(&oracle_all)
    );
    let mut g = c.benchmark_group("ransac_f");
    g.sample_size(30);
    for (name, solver) in solvers {
        let fopts = FundamentalOptions {
            solver,
            ..Default::default()
        };
        g.bench_function(name, |b| {
            b.iter(|| {
                estimate_fundamental_with(black_box(&corr.x1), black_box(&corr.x2), &opts, &fopts)
            })
        });
    }
    g.finish();
}

/// The MSAC score of one model over 8500 correspondences, sequential and with rayon: the
/// measurement behind keeping the RANSAC loop sequential.
fn msac_score(c: &mut Criterion) {
    let corr = ReferenceScene::standard(1).pair(0, 1);
    let (f, _) = estimate_fundamental_with(
        &corr.x1,
        &corr.x2,
        &RansacOptions::default(),
        &FundamentalOptions::default(),
    )
    .expect("enough data");
    let tau_sq = 36.0;
    let score = |a: &[Vector2<f64>], b: &[Vector2<f64>]| -> f64 {
        a.iter()
            .zip(b)
            .map(|(p, q)| sampson_squared(&f, p, q).min(tau_sq))
            .sum()
    };
    let mut g = c.benchmark_group("msac_score");
    g.bench_function("8500", |b| {
        b.iter(|| score(black_box(&corr.x1), black_box(&corr.x2)))
    });
    g.bench_function("8500_rayon", |b| {
        b.iter(|| {
            black_box(&corr.x1)
                .par_chunks(1024)
                .zip(black_box(&corr.x2).par_chunks(1024))
                .map(|(p, q)| score(p, q))
                .sum::<f64>()
        })
    });
    g.finish();
}

criterion_group!(benches, eight_point, ransac_f, msac_score);
criterion_main!(benches);
