use gcpose::prelude::*;

pub fn main() -> Result<(), Box<dyn std::error::Error>> {
    // The bundled demo's OpenPose keypoints; a pipeline may build `Detections` in code.
    let det = read_folder("data/pose2sim-demo/pose".as_ref(), Some(Layout::Body25b))?;
    // The command line's defaults, with the layout's body model (metric scale, floor, z up).
    let sizes = vec![[1088.0, 1920.0]; det.num_cameras()];
    let cal = calibrate(&det, &CalibrateOptions::for_layout(Layout::Body25b, sizes))?;
    for cam in &cal.rig.cameras {
        let c = cam.pose.center();
        println!(
            "{}: f = {:.0} px, centre ({:.2}, {:.2}, {:.2}) m",
            cam.name, cam.intrinsics.fx, c.x, c.y, c.z
        );
    }
    // How well the rig explains the detections (what `gcpose check` prints).
    let report = check(&cal.rig, &det, &CheckOptions::default())?;
    let median = report
        .median_reprojection_px
        .ok_or("no joint seen by two cameras")?;
    println!("median reprojection error {median:.2} px");
    assert!(median < 10.0);
    Ok(())
}
