//! The TER figure (issue 11, target 3): MPJPE on the held-out synthetic set (S9 and S11 rigs,
//! held-out CMU motions, σ = 3 px, 10% outliers, 5% swaps, 64 frames at 60 Hz) of
//! 1. the per-frame robust triangulation on the true rig;
//! 2. Pose2Sim's zero-phase 4th-order Butterworth at 6 Hz on those joints;
//! 3. the classical motion pass on the true rig (`calibrate --smooth`): the joints refined by
//!    bundle adjustment with every camera held, under bone-length constancy (σ 2%) and
//!    smoothness (20 m/s² per px at 60 Hz), Huber at 6 px with outlier rounds at 18, 12 and
//!    9 px (calibrate's final pass at σ = 3 px);
//! 4. the TER on the per-frame joints (the shipped weights, or `--weights FILE`);
//!
//! and, with `--variants DIR`, every `DIR/ter-<variant>.safetensors` found (the TER ablation
//! rows b-h). All on the same scenes, over the joints the per-frame triangulation gives.
//!
//! Run: `cargo run --release --features learned --example ter_figure [-- --weights FILE]
//! [--variants DIR]`

use gcpose::calibrate::world_frame::BodyModel;
use gcpose::camera::Rig;
use gcpose::layout::Layout;
use gcpose::learned::scenes::{SceneSource, Split, SyntheticScenes, default_motion_dir};
use gcpose::learned::sequences::{Sequence, TriangulationOptions, triangulate_scene};
use gcpose::learned::ter::Variant;
use gcpose::learned::ter_train::{
    HELD_OUT_SCENES, HELD_OUT_SEED, evaluate, load_with_manifest, scene_options,
};
use gcpose::robust::loss::Loss;
use gcpose::solve::{
    BoneLengthOptions, RefineOptions, ReprojectionOptions, SmoothnessOptions, refine,
};
use nalgebra::Vector3;
use std::path::PathBuf;

type Points = Vec<Vec<Option<Vector3<f64>>>>;

fn motion_pass(
    rig: &Rig,
    detections: &gcpose::solve::DetectionGrid,
    fps: f64,
) -> gcpose::Result<Points> {
    let body = BodyModel::for_layout(Layout::H36m17, None)
        .ok_or_else(|| gcpose::Error::Invalid("no body model for h36m17".into()))?;
    let mut o = RefineOptions::default();
    o.problem.hold_rig();
    o.problem.reprojection = Some(ReprojectionOptions {
        loss: Loss::Huber(6.0),
        ..ReprojectionOptions::default()
    });
    o.problem.bone_length = Some(BoneLengthOptions {
        sigma_rel: 0.02,
        ..body.bone_length_family()
    });
    o.problem.smoothness = Some(SmoothnessOptions {
        sigma_m: 20.0 / (fps * fps),
        weight: 1.0,
        loss: Loss::Huber(3.0),
    });
    o.outlier_thresholds_px = vec![18.0, 12.0, 9.0];
    o.min_confidence = 0.3;
    Ok(refine(rig, detections, &o)?.points)
}

fn main() -> gcpose::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let flag = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .map(PathBuf::from)
    };
    let weights = flag("--weights").unwrap_or_else(|| {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("weights/ter.safetensors")
    });
    let dir = default_motion_dir()
        .ok_or_else(|| gcpose::Error::Invalid("no CMU motion folder (GCPOSE_MOCAP_DIR)".into()))?;
    let src = SyntheticScenes::new(Split::HeldOut, &dir, scene_options(), HELD_OUT_SEED)?;
    let mut seqs: Vec<Sequence> = Vec::new();
    let (mut mp_points, mut mp_truth): (Points, Points) = (Vec::new(), Vec::new());
    let (mut pf_points, mut mp_failed) = (Points::new(), 0);
    for i in 0..HELD_OUT_SCENES {
        let scene = src.scene(i)?;
        let seq = triangulate_scene(&scene, &TriangulationOptions::default());
        // [camera][frame][joint]
        let det: gcpose::solve::DetectionGrid = (0..scene.rig.len())
            .map(|c| {
                scene
                    .detections
                    .iter()
                    .map(|views| {
                        views[c]
                            .keypoints
                            .iter()
                            .map(|k| k.map(|k| (k.pixel, k.confidence)))
                            .collect()
                    })
                    .collect()
            })
            .collect();
        match motion_pass(&scene.rig, &det, scene.fps) {
            Ok(p) => {
                // Compared on the joints the per-frame triangulation gives.
                for (f, frame) in p.iter().enumerate() {
                    mp_points.push(
                        frame
                            .iter()
                            .zip(&seq.triangulated[f])
                            .map(|(a, b)| b.and(*a))
                            .collect(),
                    );
                    pf_points.push(seq.triangulated[f].clone());
                }
                mp_truth.extend(seq.truth_options());
            }
            Err(e) => {
                mp_failed += 1;
                eprintln!("scene {i}: the motion pass failed: {e}");
            }
        }
        seqs.push(seq);
    }
    let (_vs, ter) = load_with_manifest(&weights)?;
    let m = evaluate(&ter, &seqs)?;
    let mm = |e: &Points| gcpose::eval::pose::mpjpe(e, &mp_truth).map_or(f64::NAN, |v| 1000.0 * v);
    println!(
        "TER figure: {} held-out scenes (S9/S11 rigs, held-out motions), 64 frames at 60 Hz, MPJPE mm\n",
        m.sequences
    );
    println!("| method | MPJPE (mm) | vs per-frame |");
    println!("|---|---|---|");
    let row = |name: &str, v: f64, base: f64| {
        println!("| {name} | {v:.2} | {:+.1}% |", 100.0 * (v / base - 1.0));
    };
    row(
        "(a) per-frame triangulation",
        m.per_frame_mm,
        m.per_frame_mm,
    );
    row(
        "Butterworth 6 Hz (Pose2Sim)",
        m.butterworth_mm,
        m.per_frame_mm,
    );
    row(
        &format!("TER ({})", ter.config().variant.name()),
        m.ter_mm,
        m.per_frame_mm,
    );
    let (pf_mp, mp) = (mm(&pf_points), mm(&mp_points));
    println!(
        "\nclassical motion pass (true rig, bones + smoothness), on the {} scenes where it ran ({} failed): {mp:.2} mm against {pf_mp:.2} mm per-frame ({:+.1}%)",
        HELD_OUT_SCENES as usize - mp_failed,
        mp_failed,
        100.0 * (mp / pf_mp - 1.0)
    );
    if let Some(vdir) = flag("--variants") {
        println!(
            "\nTER ablation (rows b-h):\n\n| row | variant | MPJPE (mm) | vs per-frame |\n|---|---|---|---|"
        );
        for v in Variant::ALL {
            let path = vdir.join(format!("ter-{}.safetensors", v.name()));
            if !path.is_file() {
                println!("| ({}) | {} | not trained | |", v.row(), v.name());
                continue;
            }
            let (_vs, t) = load_with_manifest(&path)?;
            let r = evaluate(&t, &seqs)?;
            println!(
                "| ({}) | {} | {:.2} | {:+.1}% |",
                v.row(),
                v.name(),
                r.ter_mm,
                100.0 * (r.ter_mm / r.per_frame_mm - 1.0)
            );
        }
    }
    Ok(())
}
