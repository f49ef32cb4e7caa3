use gcpose::calibrate::pairwise::{correspondences, estimate_pair};
use gcpose::calibrate::subject::track_subjects;
use gcpose::camera::so3;
use gcpose::geometry::essential::pose_from_fundamental;
use gcpose::io::{calibration, openpose};
use gcpose::layout::Layout;
use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/pose2sim-demo");
    let reference = calibration::read(&root.join("calibration/Calib_qualisys.toml"))?;
    let det = openpose::read_folder(&root.join("pose"), Some(Layout::Body25b))?;
    let diag = vec![(1088f64.powi(2) + 1920f64.powi(2)).sqrt(); 4];
    let tracked = track_subjects(&det, &diag, 0.3);
    let selected = gcpose::check::select_subjects(&reference, &det, 0.3)?;
    for (name, subj) in [("tracked", &tracked), ("reference-selected", &selected)] {
        let agree: usize = (0..4)
            .map(|c| {
                tracked[c]
                    .iter()
                    .zip(&subj[c])
                    .filter(|(a, b)| a == b)
                    .count()
            })
            .sum();
        println!("== {name} (agree with tracked: {agree})");
        for i in 0..4 {
            for j in i + 1..4 {
                let c = correspondences(&det, subj, i, j, 0.3);
                for thr in [6.0, 13.0, 25.0] {
                    let g = estimate_pair(i, j, &c, thr, 30, 0);
                    let Some(f) = g.f else {
                        println!("{i}-{j}: failed");
                        continue;
                    };
                    let (x1, x2): (Vec<_>, Vec<_>) =
                        c.x1.iter()
                            .zip(&c.x2)
                            .zip(&g.inlier_mask)
                            .filter(|(_, m)| **m)
                            .map(|((a, b), _)| (*a, *b))
                            .unzip();
                    let (pose, _) = pose_from_fundamental(
                        &f,
                        &reference.cameras[i].intrinsics,
                        &reference.cameras[j].intrinsics,
                        &x1,
                        &x2,
                    )?;
                    let rr = reference.cameras[i]
                        .pose
                        .relative_to(&reference.cameras[j].pose);
                    let err = so3::angle_between(&pose.r, &rr.r).to_degrees();
                    let fb = gcpose::geometry::focal::bougnoux(
                        &f,
                        &nalgebra::Vector2::new(544.0, 960.0),
                        &nalgebra::Vector2::new(544.0, 960.0),
                    );
                    println!(
                        "{i}-{j} thr {thr}: corr {} inl {} rms {:.2} rot err (ref K) {:.2} deg bougnoux {:?}",
                        g.correspondences, g.inliers, g.inlier_rms_sampson_px, err, fb
                    );
                }
            }
        }
    }
    Ok(())
}
