//! Runs `examples/sfm_pipeline.rs` (issue 13: the six steps a pipeline needs) and checks each
//! step's figure against what the step must achieve on the Pose2Sim demo.

#[path = "../examples/sfm_pipeline.rs"]
mod sfm_pipeline;

#[test]
fn the_six_steps_run_and_each_does_its_job() {
    let s = sfm_pipeline::run().expect("the example runs");
    println!("{s:#?}");
    // 2. One person seen by two cameras: most matches are consistent with one F.
    assert!(s.matches > 1000, "{s:?}");
    assert!(s.f_inliers as f64 > 0.7 * s.matches as f64, "{s:?}");
    // 3. Triangulation on the motion-capture reference: within a detector's error.
    assert!(s.triangulated as f64 > 0.8 * s.candidates as f64, "{s:?}");
    assert!(s.triangulation_median_px < 10.0, "{s:?}");
    // 4. The bundle adjustment lowers the reprojection error of its own observations.
    assert!(s.ba_rms_px[1] < s.ba_rms_px[0], "{s:?}");
    // 5. The calibration from keypoints alone agrees with the reference (README: 1.66°).
    assert!(s.calibration_relative_rotation_deg < 3.0, "{s:?}");
    // 6. GB residuals of the calibrated rig on the detections: a few pixels, not hundreds.
    assert!(
        s.gb_median_px.iter().all(|v| v.is_finite() && *v < 10.0),
        "{s:?}"
    );
}
