//! The readable table of `gcpose check`.

use gcpose::check::CheckReport;
use std::fmt::Write;
use std::path::Path;

fn px(v: Option<f64>) -> String {
    v.map_or_else(|| "-".to_string(), |v| format!("{v:.2}"))
}

fn gb(v: Option<f64>) -> String {
    v.map_or_else(
        || "n/a (too few cameras or no joint)".to_string(),
        |v| format!("{v:.4e}"),
    )
}

/// The report as text: a header, the pair table, the camera table, the overall figures and
/// the notes.
pub fn render(calibration: &Path, keypoints: &Path, r: &CheckReport) -> String {
    let mut s = String::new();
    let layout = r.settings.layout.as_deref().unwrap_or("from the files");
    // `write!` into a String cannot fail.
    let _ = writeln!(s, "calibration: {}", calibration.display());
    let _ = writeln!(s, "keypoints:   {}", keypoints.display());
    let _ = writeln!(
        s,
        "{} cameras, {} frames used, {} frames dropped, {} observations (confidence > {}), \
         {} keypoints per person (layout {layout})",
        r.cameras.len(),
        r.frames_used,
        r.frames_dropped,
        r.observations,
        r.settings.confidence_threshold,
        r.settings.num_keypoints,
    );
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "{:<30} {:>18} {:>16}",
        "camera pair", "median Sampson px", "correspondences"
    );
    for p in &r.pairs {
        let name = format!("{} - {}", p.cameras[0], p.cameras[1]);
        let _ = writeln!(
            s,
            "{name:<30} {:>18} {:>16}",
            px(p.median_sampson_px),
            p.correspondences
        );
    }
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "{:<14} {:<15} {:>16} {:>13} {:>12}",
        "camera", "folder", "median reproj px", "observations", "reprojected"
    );
    for c in &r.cameras {
        let _ = writeln!(
            s,
            "{:<14} {:<15} {:>16} {:>13} {:>12}",
            c.name,
            c.keypoint_folder,
            px(c.median_reprojection_px),
            c.observations,
            c.reprojected
        );
    }
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "all cameras: median reprojection {} px over {} triangulated joints; all pairs: median Sampson {} px",
        px(r.median_reprojection_px),
        r.triangulated_joints,
        px(r.median_sampson_px)
    );
    let _ = writeln!(
        s,
        "GB-2 mean: {}   GB-3 mean: {}   GB-4 mean: {}",
        gb(r.gb2_mean),
        gb(r.gb3_mean),
        gb(r.gb4_mean)
    );
    if !r.notes.is_empty() {
        let _ = writeln!(s);
        let _ = writeln!(s, "notes:");
        for n in &r.notes {
            let _ = writeln!(s, "  - {n}");
        }
    }
    s
}
