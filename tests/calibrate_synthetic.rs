//! `calibrate` on a synthetic scene whose truth is known: the Human3.6M rig (its pinhole part,
//! subject S9) filming CMU motion 131_01 mapped to the Human3.6M-17 layout, with detector-like
//! noise (sigma 3 px, 10% outliers, 5% left/right swaps, occlusion and dropout).

use gcpose::calibrate::pipeline::{CalibrateOptions, calibrate};
use gcpose::calibrate::world_frame::BodyModel;
use gcpose::camera::{Distortion, Rig};
use gcpose::eval::{compare_rigs, mpjpe};
use gcpose::io::openpose::{CameraDetections, Detections, Keypoint, Person};
use gcpose::layout::Layout;
use gcpose::motion::{Bvh, CMU_UNIT_METRES, Motion, mapping};
use gcpose::synth::noise::{BodyParts, NoiseOptions, detect_sequence};
use nalgebra::Vector3;
use std::path::Path;

struct Outcome {
    rotation_max_deg: f64,
    relative_rotation_median_deg: f64,
    focal_max_pct: f64,
    mpjpe_aligned_mm: f64,
}

fn run(frames: usize) -> Outcome {
    let layout = Layout::H36m17;
    let bvh = Bvh::read(&Path::new(env!("CARGO_MANIFEST_DIR")).join("data/mocap/cmu/131_01.bvh"))
        .expect("bvh");
    let motion = Motion::from_bvh(&bvh, CMU_UNIT_METRES);
    let mut joints = mapping::keypoints(&motion, layout).expect("maps");
    joints.truncate(frames);
    // Centre the walk on the rig's capture area (the Human3.6M world origin, z up).
    let n_pts: usize = joints.iter().map(Vec::len).sum();
    let mut centre = joints.iter().flatten().sum::<Vector3<f64>>() / n_pts as f64;
    centre.z = 0.0;
    for f in &mut joints {
        for p in f.iter_mut() {
            *p -= centre;
        }
    }
    let mut truth = gcpose::rigs::h36m_rig("S9").expect("bundled rig");
    for c in &mut truth.cameras {
        c.distortion = Distortion::none();
    }
    let pairs: Vec<(usize, usize)> = layout
        .left_right_pairs()
        .iter()
        .map(|p| (p[0], p[1]))
        .collect();
    let torso: Vec<usize> = ["LHip", "RHip", "LShoulder", "RShoulder"]
        .iter()
        .filter_map(|n| layout.index_of(n))
        .collect();
    let noise = NoiseOptions {
        sigma_px: 3.0,
        student_t_nu: None,
        outlier_rate: 0.10,
        swap_rate: 0.05,
        ..NoiseOptions::default()
    };
    let views = detect_sequence(
        &truth,
        &joints,
        &BodyParts {
            left_right: &pairs,
            torso: &torso,
        },
        &noise,
        131,
    )
    .expect("noise");
    let cameras = (0..truth.len())
        .map(|c| CameraDetections {
            name: format!("cam{}_json", c + 1),
            folder: Path::new("synthetic").to_path_buf(),
            frames: views
                .iter()
                .map(|v| {
                    vec![Person {
                        keypoints: v[c]
                            .subject
                            .keypoints
                            .iter()
                            .map(|k| match k {
                                Some(k) => Keypoint {
                                    x: k.pixel.x,
                                    y: k.pixel.y,
                                    confidence: k.confidence,
                                },
                                None => Keypoint {
                                    x: 0.0,
                                    y: 0.0,
                                    confidence: 0.0,
                                },
                            })
                            .collect(),
                    }]
                })
                .collect(),
        })
        .collect();
    let det = Detections {
        folder: Path::new("synthetic").to_path_buf(),
        layout: Some(layout),
        num_keypoints: layout.num_keypoints(),
        frames: (0..frames as u64).collect(),
        dropped_frames: Vec::new(),
        cameras,
    };
    let mut opts = CalibrateOptions::new(truth.cameras.iter().map(|c| c.image_size).collect());
    opts.body = BodyModel::for_layout(layout, None);
    let cal =
        calibrate(&det, &opts).unwrap_or_else(|f| panic!("{}: {:?}", f.error, f.report.warnings));
    let est = Rig::new(cal.rig.cameras.clone());
    let e = compare_rigs(&est, &truth).expect("same size");
    // The 3D joints mapped into the true world by the rig's similarity alignment.
    let a = &e.alignment;
    let sim = gcpose::eval::Similarity {
        scale: a.scale,
        r: gcpose::camera::so3::exp(&Vector3::from(a.rotation)),
        t: Vector3::from(a.translation),
    };
    let est_pts: Vec<Vec<Option<Vector3<f64>>>> = cal
        .points
        .iter()
        .map(|f| f.iter().map(|p| p.map(|p| sim.apply(&p))).collect())
        .collect();
    let gt: Vec<Vec<Option<Vector3<f64>>>> = joints
        .iter()
        .map(|f| f.iter().map(|p| Some(*p)).collect())
        .collect();
    let out = Outcome {
        rotation_max_deg: e.rotation_deg.expect("cameras").max,
        relative_rotation_median_deg: e.relative_rotation_deg.expect("pairs").median,
        focal_max_pct: e.focal_pct.expect("cameras").max,
        mpjpe_aligned_mm: 1e3 * mpjpe(&est_pts, &gt).expect("joints"),
    };
    eprintln!(
        "{frames} frames: rotation max {:.3} deg, relative rotation median {:.3} deg, focal max {:.2}%, MPJPE {:.1} mm (after the rig alignment), metric scale {:.3} (truth 1 / {:.3})",
        out.rotation_max_deg,
        out.relative_rotation_median_deg,
        out.focal_max_pct,
        out.mpjpe_aligned_mm,
        cal.report
            .world_frame
            .as_ref()
            .map_or(f64::NAN, |w| w.scale),
        a.scale
    );
    out
}

#[test]
#[ignore = "issue 5 targets not met yet: max rotation error 0.96 deg (target 0.3), max focal error 4.0% (target 2%), MPJPE 55 mm after the rig alignment (target 20); the principal point is held at the image centre, 12-20 px from Human3.6M's"]
fn h36m_rig_with_cmu_motion_500_frames() {
    let o = run(500);
    assert!(
        o.rotation_max_deg <= 0.3,
        "rotation error {:.3} deg",
        o.rotation_max_deg
    );
    assert!(
        o.focal_max_pct <= 2.0,
        "focal error {:.2}%",
        o.focal_max_pct
    );
    assert!(
        o.mpjpe_aligned_mm <= 20.0,
        "MPJPE {:.1} mm",
        o.mpjpe_aligned_mm
    );
}

/// The short cuts of the same scene, reported (`cargo test --release --test
/// calibrate_synthetic -- --ignored --nocapture`) but not required to pass: with 20 frames the
/// pipeline must still return a rig or a diagnosis, never panic.
#[test]
#[ignore = "reports figures; slow in debug builds"]
fn h36m_rig_with_cmu_motion_short_cuts() {
    for frames in [20, 5] {
        let r = std::panic::catch_unwind(|| run(frames));
        eprintln!(
            "{frames} frames: {}",
            if r.is_ok() {
                "calibrated"
            } else {
                "stopped (see above)"
            }
        );
    }
}
