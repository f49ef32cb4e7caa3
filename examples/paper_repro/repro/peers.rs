//! The peers of Table 2: `paper-repro/peers.py` (OpenCV, PoseLib, pycolmap) reads the
//! observations exported here and writes its estimates; the errors are computed here, by the
//! same code as ours.

use super::bench::Scene;
use super::methods::Init;
use nalgebra::{Matrix3, Vector3};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

/// The RANSAC threshold every peer and ours use for a pair, px: 0.6% of the image diagonal
/// (`gcpose calibrate`'s default).
pub fn pair_threshold(scene: &Scene, i: usize, j: usize) -> f64 {
    let d = |c: usize| {
        let [w, h] = scene.truth.cameras[c].image_size;
        (w * w + h * h).sqrt()
    };
    0.006 * 0.5 * (d(i) + d(j))
}

fn mat(m: &Matrix3<f64>) -> Value {
    json!(
        (0..3)
            .map(|i| (0..3).map(|j| m[(i, j)]).collect::<Vec<_>>())
            .collect::<Vec<_>>()
    )
}

/// One scene's part of the export: cameras (true `K` for the methods that take it), every
/// pair's pooled correspondences, and the bundle-adjustment problem of the 8-point start.
pub fn export_scene(scene: &Scene, init: &Init) -> Value {
    let cameras: Vec<Value> = scene
        .truth
        .cameras
        .iter()
        .map(|c| {
            json!({
                "name": c.name,
                "width": c.image_size[0],
                "height": c.image_size[1],
                "K": mat(&c.intrinsics.matrix()),
            })
        })
        .collect();
    let pairs: Vec<Value> = init
        .corr
        .iter()
        .zip(&init.pairs)
        .map(|(c, g)| {
            json!({
                "i": g.i, "j": g.j,
                "threshold_px": pair_threshold(scene, g.i, g.j),
                "x1": c.x1.iter().map(|p| [p.x, p.y]).collect::<Vec<_>>(),
                "x2": c.x2.iter().map(|p| [p.x, p.y]).collect::<Vec<_>>(),
            })
        })
        .collect();
    // The bundle-adjustment problem: the 8-point rig, its triangulated joints, the inlier
    // observations (as `paper-repro/ceres_ba.py` reads them).
    let mut points = Vec::new();
    let mut observations = Vec::new();
    for (f, frame) in init.points.iter().enumerate() {
        for (j, p) in frame.iter().enumerate() {
            let Some(p) = p else { continue };
            let obs: Vec<(usize, f64, f64)> = (0..scene.truth.len())
                .filter_map(|c| init.detections[c][f][j].map(|(px, _)| (c, px.x, px.y)))
                .collect();
            if obs.len() < 2 {
                continue;
            }
            let id = points.len();
            points.push([p.x, p.y, p.z]);
            for (c, u, v) in obs {
                observations.push(json!([id, c, u, v]));
            }
        }
    }
    let ba_cameras: Vec<Value> = init
        .rig
        .cameras
        .iter()
        .map(|c| {
            json!({
                "name": c.name, "f": c.intrinsics.fx, "cx": c.intrinsics.cx, "cy": c.intrinsics.cy,
                "width": c.image_size[0], "height": c.image_size[1],
                "R": mat(&c.pose.r), "t": [c.pose.t.x, c.pose.t.y, c.pose.t.z],
            })
        })
        .collect();
    json!({
        "name": scene.name,
        "cameras": cameras,
        "pairs": pairs,
        "ba": {
            "loss": "huber:5",
            "cameras": ba_cameras,
            "points": points,
            "observations": observations,
        },
    })
}

/// The Python that runs the peers: `paper-repro/.venv/bin/python` when the venv exists, else
/// `python3` on the path.
pub fn python(root: &Path) -> PathBuf {
    let venv = root.join("paper-repro/.venv/bin/python");
    if venv.is_file() {
        venv
    } else {
        PathBuf::from("python3")
    }
}

/// What the peers script returned, or why there is nothing.
pub enum PeerRun {
    /// Its JSON (`versions`, `missing`, `scenes`).
    Done(Value),
    /// It could not run at all.
    Failed(String),
}

/// Runs `peers.py IN OUT`; never fails the run.
pub fn run(root: &Path, input: &Path, output: &Path) -> PeerRun {
    let script = root.join("paper-repro/peers.py");
    let py = python(root);
    let out = std::process::Command::new(&py)
        .arg(&script)
        .arg(input)
        .arg(output)
        .output();
    match out {
        Err(e) => PeerRun::Failed(format!("{} could not start: {e}", py.display())),
        Ok(o) if !o.status.success() => PeerRun::Failed(format!(
            "{} {} exited with {}: {}",
            py.display(),
            script.display(),
            o.status,
            String::from_utf8_lossy(&o.stderr)
                .lines()
                .last()
                .unwrap_or("")
        )),
        Ok(_) => match std::fs::read_to_string(output)
            .map_err(|e| e.to_string())
            .and_then(|t| serde_json::from_str(&t).map_err(|e| e.to_string()))
        {
            Ok(v) => PeerRun::Done(v),
            Err(e) => PeerRun::Failed(format!("{}: {e}", output.display())),
        },
    }
}

/// A 3x3 matrix from JSON rows.
pub fn matrix(v: &Value) -> Option<Matrix3<f64>> {
    let rows = v.as_array()?;
    let mut m = Matrix3::zeros();
    for i in 0..3 {
        let r = rows.get(i)?.as_array()?;
        for j in 0..3 {
            m[(i, j)] = r.get(j)?.as_f64()?;
        }
    }
    Some(m)
}

/// A 3-vector from JSON.
pub fn vector(v: &Value) -> Option<Vector3<f64>> {
    let a = v.as_array()?;
    Some(Vector3::new(
        a.first()?.as_f64()?,
        a.get(1)?.as_f64()?,
        a.get(2)?.as_f64()?,
    ))
}
