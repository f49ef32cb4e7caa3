//! `gcpose eval`: compare an estimated calibration (and optionally estimated 3D keypoints) with
//! a reference.

use super::{Failure, emit};
use gcpose::camera::so3;
use gcpose::eval::pose::pose_errors;
use gcpose::eval::{RigErrors, Similarity, compare_rigs};
use gcpose::io::{calibration, points3d};
use nalgebra::Vector3;
use serde::Serialize;
use std::fmt::Write;
use std::path::{Path, PathBuf};

/// Arguments of `gcpose eval`.
#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    /// The estimated calibration (Pose2Sim/Anipose TOML).
    #[arg(long, value_name = "EST.toml")]
    calibration: PathBuf,
    /// The reference calibration, cameras in the same order.
    #[arg(long, value_name = "REF.toml")]
    reference: PathBuf,
    /// Estimated 3D keypoints (points3d JSON), in the estimated calibration's world.
    #[arg(long, value_name = "EST.json", requires = "truth")]
    points: Option<PathBuf>,
    /// True 3D keypoints (points3d JSON), in the reference calibration's world.
    #[arg(long, value_name = "GT.json", requires = "points")]
    truth: Option<PathBuf>,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    json: bool,
}

/// 3D keypoint errors, millimetres.
#[derive(Serialize)]
struct PointErrors {
    points: String,
    truth: String,
    layout: &'static str,
    frames: usize,
    joints: usize,
    mpjpe_mm: f64,
    pa_mpjpe_mm: f64,
    n_mpjpe_mm: f64,
}

/// The JSON output.
#[derive(Serialize)]
struct JsonOutput<'a> {
    calibration: String,
    reference: String,
    #[serde(flatten)]
    rig: &'a RigErrors,
    points: Option<PointErrors>,
}

fn similarity(rig: &RigErrors) -> Similarity {
    Similarity {
        scale: rig.alignment.scale,
        r: so3::exp(&Vector3::from(rig.alignment.rotation)),
        t: Vector3::from(rig.alignment.translation),
    }
}

/// Estimated points are mapped into the reference world by the rig's alignment, then compared
/// frame by frame (matched by frame number) with the truth.
fn point_errors(est: &Path, truth: &Path, align: &Similarity) -> Result<PointErrors, Failure> {
    let e = points3d::read(est)?;
    let g = points3d::read(truth)?;
    if e.layout != g.layout {
        return Err(Failure::Input(format!(
            "{} holds layout {}, but {} holds layout {}: the keypoints must be of one layout",
            est.display(),
            e.layout,
            truth.display(),
            g.layout
        )));
    }
    let (mut est_frames, mut gt_frames) = (Vec::new(), Vec::new());
    for (n, frame) in e.frame_numbers.iter().zip(&e.frames) {
        if let Some(gt) = g.frame(*n) {
            est_frames.push(frame.iter().map(|p| p.map(|p| align.apply(&p))).collect());
            gt_frames.push(gt.to_vec());
        }
    }
    let errors = pose_errors(&est_frames, &gt_frames).ok_or_else(|| {
        Failure::Input(format!(
            "{} and {} have no keypoint in common (frames are matched by number), or a \
             frame has fewer than 3 non-collinear common keypoints",
            est.display(),
            truth.display()
        ))
    })?;
    Ok(PointErrors {
        points: est.display().to_string(),
        truth: truth.display().to_string(),
        layout: e.layout.name(),
        frames: est_frames.len(),
        joints: errors.joints,
        mpjpe_mm: 1000.0 * errors.mpjpe,
        pa_mpjpe_mm: 1000.0 * errors.pa_mpjpe,
        n_mpjpe_mm: 1000.0 * errors.n_mpjpe,
    })
}

/// Runs `gcpose eval`.
pub fn run(args: &EvalArgs) -> Result<(), Failure> {
    let est = calibration::read(&args.calibration)?;
    let reference = calibration::read(&args.reference)?;
    if est.len() != reference.len() {
        return Err(Failure::Input(format!(
            "{} has {} cameras ({}), but {} has {} ({}); cameras are compared in order, so the \
             counts must agree",
            args.calibration.display(),
            est.len(),
            est.names().join(", "),
            args.reference.display(),
            reference.len(),
            reference.names().join(", ")
        )));
    }
    let rig = compare_rigs(&est, &reference)?;
    let points = match (&args.points, &args.truth) {
        (Some(p), Some(t)) => Some(point_errors(p, t, &similarity(&rig))?),
        _ => None,
    };
    let text = if args.json {
        let out = JsonOutput {
            calibration: args.calibration.display().to_string(),
            reference: args.reference.display().to_string(),
            rig: &rig,
            points,
        };
        let mut s = serde_json::to_string_pretty(&out)
            .map_err(|e| Failure::Output(std::io::Error::other(e)))?;
        s.push('\n');
        s
    } else {
        render(args, &est.names(), &rig, points.as_ref())
    };
    emit(&text)
}

fn stat_row(s: &mut String, name: &str, v: Option<gcpose::eval::rig::Stats>) {
    let _ = match v {
        Some(v) => writeln!(
            s,
            "{name:<28} {:>10.3} {:>10.3} {:>10.3}",
            v.median, v.mean, v.max
        ),
        None => writeln!(s, "{name:<28} {:>10} {:>10} {:>10}", "-", "-", "-"),
    };
}

/// The readable table.
fn render(args: &EvalArgs, names: &[&str], r: &RigErrors, p: Option<&PointErrors>) -> String {
    let mut s = String::new();
    let a = &r.alignment;
    let angle = Vector3::from(a.rotation).norm().to_degrees();
    let t = a.translation;
    // `write!` into a String cannot fail.
    let _ = writeln!(s, "estimate:  {}", args.calibration.display());
    let _ = writeln!(s, "reference: {}", args.reference.display());
    let _ = writeln!(
        s,
        "alignment (estimate to reference): {}, scale {:.6}, rotation {angle:.3} deg, \
         translation [{:.4}, {:.4}, {:.4}] m",
        a.method, a.scale, t[0], t[1], t[2]
    );
    let _ = writeln!(s, "reference rig diameter: {:.4} m", r.diameter_m);
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "{:<14} {:>12} {:>10} {:>10} {:>9} {:>12}",
        "camera", "rotation deg", "centre m", "centre %", "focal %", "pp error px"
    );
    for c in &r.cameras {
        let _ = writeln!(
            s,
            "{:<14} {:>12.4} {:>10.4} {:>10.3} {:>9.3} {:>12.2}",
            c.name,
            c.rotation_deg,
            c.centre_m,
            c.centre_pct_of_diameter,
            c.focal_pct,
            c.principal_point_px
        );
    }
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "{:<30} {:>21} {:>27}",
        "camera pair", "relative rotation deg", "translation direction deg"
    );
    for pair in &r.pairs {
        let name = format!("{} - {}", names[pair.i], names[pair.j]);
        let _ = writeln!(
            s,
            "{name:<30} {:>21.4} {:>27.4}",
            pair.relative_rotation_deg, pair.translation_direction_deg
        );
    }
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "{:<28} {:>10} {:>10} {:>10}",
        "summary", "median", "mean", "max"
    );
    stat_row(&mut s, "rotation deg", r.rotation_deg);
    stat_row(&mut s, "centre % of diameter", r.centre_pct);
    stat_row(&mut s, "focal %", r.focal_pct);
    stat_row(&mut s, "relative rotation deg", r.relative_rotation_deg);
    stat_row(
        &mut s,
        "translation direction deg",
        r.translation_direction_deg,
    );
    if let Some(p) = p {
        let _ = writeln!(s);
        let _ = writeln!(
            s,
            "points: {} against {} (layout {}, {} frames, {} joints)",
            p.points, p.truth, p.layout, p.frames, p.joints
        );
        let _ = writeln!(
            s,
            "MPJPE (rig alignment) {:.2} mm   PA-MPJPE {:.2} mm   N-MPJPE {:.2} mm",
            p.mpjpe_mm, p.pa_mpjpe_mm, p.n_mpjpe_mm
        );
    }
    s
}
