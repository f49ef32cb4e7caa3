//! Detector-like noise on real motion (CMU 131_01, walking) seen by a procedural dome: the
//! rates of each corruption on a real body, and the occlusion model hiding some joints in
//! some views only.

use gcpose::motion::{Bvh, CMU_UNIT_METRES, Motion};
use gcpose::rigs::{DomeOptions, Lens, dome};
use gcpose::synth::noise::{BodyParts, Fate, NoiseOptions, detect_sequence};
use nalgebra::Vector3;
use std::path::Path;

fn walk() -> Motion {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/mocap/cmu/131_01.bvh");
    Motion::from_bvh(&Bvh::read(&path).unwrap(), CMU_UNIT_METRES)
}

#[test]
fn default_noise_on_a_walk_in_a_dome() {
    let m = walk();
    let names = [
        "Head",
        "LeftHip",
        "RightHip",
        "LeftKnee",
        "RightKnee",
        "LeftAnkle",
        "RightAnkle",
        "LeftShoulder",
        "RightShoulder",
        "LeftElbow",
        "RightElbow",
        "LeftWrist",
        "RightWrist",
    ];
    let idx: Vec<usize> = names.iter().map(|n| m.joint(n).expect(n)).collect();
    // Every 8th frame, joints re-centred horizontally on the hips so that the walk stays
    // inside the dome.
    let frames: Vec<Vec<Vector3<f64>>> = m
        .positions
        .iter()
        .step_by(8)
        .map(|f| {
            let hips = (f[idx[1]] + f[idx[2]]) / 2.0;
            let shift = Vector3::new(hips.x, hips.y, 0.0);
            idx.iter().map(|&i| f[i] - shift).collect()
        })
        .collect();
    let pairs = [(1, 2), (3, 4), (5, 6), (7, 8), (9, 10), (11, 12)];
    let torso = [1, 2, 7, 8];
    let parts = BodyParts {
        left_right: &pairs,
        torso: &torso,
    };
    let rig = dome(&DomeOptions::default(), &Lens::default()).unwrap();
    let opts = NoiseOptions::default();
    let views = detect_sequence(&rig, &frames, &parts, &opts, 131).unwrap();
    let mut counts = std::collections::BTreeMap::new();
    let mut total = 0usize;
    let mut occluded_views = 0usize;
    let mut per_joint = vec![0usize; names.len()];
    for frame in &views {
        for v in frame {
            for &f in &v.subject.fate {
                *counts.entry(format!("{f:?}")).or_insert(0usize) += 1;
                total += 1;
            }
            occluded_views += v.subject.fate.contains(&Fate::Occluded) as usize;
            for (j, &f) in v.subject.fate.iter().enumerate() {
                per_joint[j] += (f == Fate::Occluded) as usize;
            }
        }
    }
    let rate = |k: &str| *counts.get(k).unwrap_or(&0) as f64 / total as f64;
    eprintln!(
        "{} views, {total} keypoints: {counts:?}",
        views.len() * rig.len()
    );
    eprintln!(
        "occluded per joint: {:?}",
        names.iter().zip(&per_joint).collect::<Vec<_>>()
    );
    // The dome frames the whole body: nothing leaves the image.
    assert_eq!(rate("OutsideImage") + rate("BehindCamera"), 0.0);
    // Arms swing behind the torso in some views only.
    let n_views = (views.len() * rig.len()) as f64;
    assert!(
        rate("Occluded") > 0.02 && rate("Occluded") < 0.15,
        "{counts:?}"
    );
    assert!((occluded_views as f64) < 0.9 * n_views && occluded_views > 0);
    assert!((rate("Dropped") - 0.02).abs() < 0.008, "{counts:?}");
    assert!(
        rate("Outlier") > 0.01 && rate("Outlier") < 0.03,
        "{counts:?}"
    );
}
