//! Never a silent wrong rig at few frames (issues 11 and 15): over seeded short cuts of
//! held-out scenes (`learned::scenes`, the S9/S11 Human3.6M rigs, held-out clips, σ 3 px,
//! 10 % outliers, 5 % swaps, seed 2026: the cuts of `examples/few_frames.rs`), every rig that
//! `calibrate` returns (what `gcpose calibrate` writes with exit 0) is within 5° of the truth
//! for every camera. Before the rotation-σ diagnosis
//! ([`gcpose::calibrate::diagnosis::MAX_ROTATION_SIGMA_DEG`]), cuts 3 and 8 of 5 frames at
//! 10 Hz were returned 13.1° and 5.6° off. Before the kept-share diagnosis
//! ([`gcpose::calibrate::diagnosis::MIN_KEPT_FRACTION`]), cut 18 of 20 frames at 10 Hz (7.8°
//! off, rotation σ 1.2°) and cut 10 of 50 frames at 10 Hz (5.8°, σ 0.55°) were returned: wrong
//! minima with a small σ, whose bundle adjustment kept 65% and 64% of the detections.

use gcpose::calibrate::diagnosis::{FinalReprojection, MIN_KEPT_FRACTION, bad_camera};
use gcpose::calibrate::pipeline::{
    CalibrateOptions, MAX_FOCAL_SIGMA_PCT, MAX_ROTATION_SIGMA_DEG, calibrate,
};
use gcpose::eval::rig::compare_rigs;
use gcpose::layout::Layout;
use gcpose::learned::scenes::{SceneOptions, SceneSource, Split, SyntheticScenes};

/// `(cut, Ok(worst rotation error, degrees) or Err(diagnosis))` of the first `cuts` cuts of
/// `frames` frames at `fps`.
fn runs(frames: usize, fps: f64, cuts: u64) -> Vec<(u64, Result<f64, String>)> {
    runs_of(frames, fps, 0..cuts)
}

/// [`runs`] of the given cuts.
fn runs_of(
    frames: usize,
    fps: f64,
    cuts: impl Iterator<Item = u64>,
) -> Vec<(u64, Result<f64, String>)> {
    let dir = gcpose::learned::scenes::default_motion_dir()
        .expect("the CMU clips (shared/data/mocap/cmu, or GCPOSE_MOCAP_DIR)");
    let opts = SceneOptions {
        frames,
        fps: vec![fps],
        ..SceneOptions::default()
    };
    let source = SyntheticScenes::new(Split::HeldOut, &dir, opts, 2026).expect("scenes");
    cuts.map(|cut| {
        let scene = source.scene(cut).expect("scene");
        let sizes = scene.rig.cameras.iter().map(|c| c.image_size).collect();
        let opts = CalibrateOptions::for_layout(Layout::H36m17, sizes);
        let out = match calibrate(&scene.openpose_detections(), &opts) {
            Ok(cal) => Ok(compare_rigs(&cal.rig, &scene.rig)
                .expect("same cameras")
                .rotation_deg
                .expect("cameras")
                .max),
            Err(f) => Err(f.error.to_string()),
        };
        (cut, out)
    })
    .collect()
}

/// Whether `e` is the diagnosis of a focal length whose σ is above `MAX_FOCAL_SIGMA_PCT`,
/// naming the camera and saying what would help.
fn undetermined_focal(e: &str) -> bool {
    e.contains("camera ")
        && e.contains("do not determine its focal length")
        && e.contains(&format!("above {MAX_FOCAL_SIGMA_PCT}%"))
        && e.contains("give --focal-px")
}

#[test]
fn no_rig_written_from_few_frames_is_more_than_five_degrees_off() {
    let five = runs(5, 10.0, 10);
    let twenty = runs(20, 10.0, 4);
    for (cut, r) in five.iter().chain(&twenty) {
        match r {
            Ok(rot) => assert!(*rot <= 5.0, "cut {cut}: a rig {rot:.2}° off was returned"),
            // The rotation diagnosis names the camera and says what would help.
            Err(e) if e.contains("do not determine its rotation") => assert!(
                e.contains("camera ")
                    && e.contains("record more frames")
                    && e.contains(&format!("{MAX_ROTATION_SIGMA_DEG}°")),
                "cut {cut}: {e}"
            ),
            Err(_) => {}
        }
    }
    // The diagnosis stops the two cuts that were returned more than 5° off (cut 3 is stopped
    // first by the focal-σ bar since it is 10%, `MAX_FOCAL_SIGMA_PCT`: 1048 px ± 12%)...
    for cut in [3, 8] {
        let e = five[cut].1.as_ref().expect_err("diagnosed");
        assert!(
            e.contains("do not determine its rotation") || undetermined_focal(e),
            "cut {cut}: {e}"
        );
    }
    // ... and not the 2 s cuts, which the data determine (1.2° to 1.5° before the change).
    let ok = twenty.iter().filter(|(_, r)| r.is_ok()).count();
    assert!(ok >= 3, "{twenty:?}");
}

/// The two wrong minima of 20 and 50 frames at 10 Hz, returned 7.8° and 5.8° off with a
/// rotation σ of 1.2° and 0.55° before, are stopped by the kept-share diagnosis, which names a
/// camera and says what would help; cuts of the same length that the data determine are still
/// returned (the diagnosis does not stop everything).
#[test]
fn a_wrong_minimum_with_a_small_sigma_is_diagnosed_by_what_it_kept() {
    let twenty = runs_of(20, 10.0, [1, 2, 18].into_iter());
    let fifty = runs_of(50, 10.0, [2, 10].into_iter());
    for (frames, (cut, r)) in twenty
        .iter()
        .map(|r| (20, r))
        .chain(fifty.iter().map(|r| (50, r)))
    {
        if let Ok(rot) = r {
            assert!(
                *rot <= 5.0,
                "{frames} frames, cut {cut}: a rig {rot:.2}° off"
            );
        }
    }
    // The kept share, or the focal-σ bar, which comes first in the checks and since it is
    // 10% (`MAX_FOCAL_SIGMA_PCT`) stops cut 18 of 20 frames (1738 px ± 11%, 52% off); the
    // kept share on cut 18's own figures is `the_kept_share_reads_every_camera_together`.
    let needle = format!("below {:.0}%", 100.0 * MIN_KEPT_FRACTION);
    for e in [&twenty[2].1, &fifty[1].1] {
        let e = e.as_ref().expect_err("diagnosed");
        let kept_share = e.contains("camera ")
            && e.contains("fits only part of the detections")
            && e.contains(&needle)
            && e.contains("record more frames");
        assert!(kept_share || undetermined_focal(e), "{e}");
    }
    // Cuts 1 and 2 of 20 frames (1.5° and 1.2° off) and cut 2 of 50 (1.3°) stay returned.
    for (cut, r) in twenty[..2].iter().chain(&fifty[..1]) {
        assert!(r.is_ok(), "cut {cut}: {r:?}");
    }
}

/// The kept-share check on its figures alone: the Pose2Sim demo's (87% kept, every camera over
/// 75%) pass, cut 18's of 20 frames at 10 Hz (65%, the rig 7.8° off) are diagnosed naming the
/// camera that kept the least, and one camera more kept would not change that.
#[test]
fn the_kept_share_reads_every_camera_together() {
    let names: Vec<String> = (1..=4).map(|c| format!("cam{c}")).collect();
    let diag = vec![1414.0; 4];
    let demo = FinalReprojection {
        median_px: vec![Some(4.47), Some(5.51), Some(6.68), Some(5.22)],
        observations: vec![2361, 2427, 2086, 2111],
        overall_median_px: Some(5.3),
    };
    assert!(bad_camera(&demo, &[2223, 2147, 1618, 1856], &diag, &names).is_none());
    let cut18 = FinalReprojection {
        median_px: vec![Some(1.4); 4],
        observations: vec![287, 283, 272, 280],
        overall_median_px: Some(1.39),
    };
    let e = bad_camera(&cut18, &[175, 183, 182, 184], &diag, &names)
        .expect("65% kept")
        .to_string();
    assert!(
        e.contains("camera cam1") && e.contains("(65%; this camera 61%"),
        "{e}"
    );
    // At 70% and above it passes: the bar is the share over every camera.
    assert!(bad_camera(&cut18, &[200, 200, 200, 200], &diag, &names).is_none());
}

/// No whole-frame time offset on synchronized takes too short for the motion to tell the
/// instants apart: the 20 cuts each of 20 and 50 frames at 120 Hz (0.17 and 0.42 s).
/// Before `sync::identified`, the integer search re-indexed 7 of their 60 cameras at 20
/// frames and 6 of 60 at 50 frames by 1 to 15 frames (the cost at 0 above 1.25 times the
/// least of a profile without a valley), and one of those rigs was written 6.5° off.
#[test]
fn synchronized_short_takes_get_no_whole_frame_offset() {
    use gcpose::calibrate::pipeline::CalibrationReport;
    let dir = gcpose::learned::scenes::default_motion_dir()
        .expect("the CMU clips (shared/data/mocap/cmu, or GCPOSE_MOCAP_DIR)");
    let mut unidentified = 0;
    for frames in [20, 50] {
        let opts = SceneOptions {
            frames,
            fps: vec![120.0],
            ..SceneOptions::default()
        };
        let source = SyntheticScenes::new(Split::HeldOut, &dir, opts, 2026).expect("scenes");
        for cut in 0..20 {
            let scene = source.scene(cut).expect("scene");
            let sizes = scene.rig.cameras.iter().map(|c| c.image_size).collect();
            let opts = CalibrateOptions::for_layout(Layout::H36m17, sizes);
            let mut report = CalibrationReport {
                cameras: scene.rig.cameras.iter().map(|c| c.name.clone()).collect(),
                ..CalibrationReport::default()
            };
            let det = scene.openpose_detections();
            gcpose::calibrate::sync::stage(&det, &opts, &mut report).expect("the sync stage");
            for c in &report.sync.as_ref().expect("a sync report").cameras {
                assert_eq!(
                    c.integer_frames,
                    0.0,
                    "{frames} frames, cut {cut}, camera {}: {} frames applied (cost {:.2} px² at 0, {:.2} at best, {:?} two or more frames from it)",
                    c.camera,
                    c.integer_frames,
                    c.cost_at_zero_px2,
                    c.cost_at_best_px2,
                    c.cost_rival_px2
                );
            }
            unidentified += report
                .warnings
                .iter()
                .filter(|w| w.contains("hardly depends on the time offset"))
                .count();
        }
    }
    // The cameras that the old rule re-indexed are now said to be taken as synchronized.
    assert!(unidentified > 0, "no warning about an unidentified offset");
}
