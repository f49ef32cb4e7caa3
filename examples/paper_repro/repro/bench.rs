//! The benchmark: keypoint-level synthetic scenes built from real parts. Rigs: the Human3.6M
//! test subjects' rigs (S9, S11) and a Panoptic-style 31-camera dome of which 4 views are
//! evaluated; motions: CMU clips held out from any training (`gcpose::learned::split`);
//! detections: the crate's detector noise (`gcpose synth`'s library functions). With
//! `--h36m` / `--panoptic` the 3D poses (and the Panoptic rig) come from the user's data.

use gcpose::camera::{Distortion, Rig};
use gcpose::io::openpose::{CameraDetections, Detections, Keypoint, Person};
use gcpose::layout::Layout;
use gcpose::learned::split::{HELD_OUT_H36M_SUBJECTS, HELD_OUT_MOTIONS};
use gcpose::motion::resample::resample_linear;
use gcpose::motion::{Bvh, CMU_UNIT_METRES, Motion, mapping};
use gcpose::rigs::spec::axes_convergence;
use gcpose::rigs::{DomeOptions, Lens, dome};
use gcpose::synth::noise::{BodyParts, NoiseOptions, ViewDetections, detect_sequence};
use nalgebra::Vector3;
use std::path::{Path, PathBuf};

/// True joints `[frame][joint]`, metres.
pub type Joints = Vec<Vec<Vector3<f64>>>;

/// The rig family a scene belongs to (the paper's two datasets).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Group {
    /// Human3.6M rigs (paper Table 1).
    H36m,
    /// The Panoptic-style dome (paper Table 2).
    Panoptic,
}

impl Group {
    /// Name in the tables.
    pub fn name(self) -> &'static str {
        match self {
            Group::H36m => "Human3.6M rigs (S9, S11)",
            Group::Panoptic => "Panoptic-style dome (4 of 31 views)",
        }
    }
}

/// One scene: the true rig and joints, the noisy detections.
pub struct Scene {
    /// `S9/01_01`, `dome/05_02`, ...
    pub name: String,
    /// The motion's name (column of the MPJPE tables).
    pub motion: String,
    /// Rig family.
    pub group: Group,
    /// Keypoint layout.
    pub layout: Layout,
    /// The true rig (pinhole).
    pub truth: Rig,
    /// The true joints `[frame][joint]`, metres.
    pub joints: Vec<Vec<Vector3<f64>>>,
    /// The detections as `gcpose calibrate` reads them.
    pub det: Detections,
}

/// Where the scenes come from.
pub struct Sources {
    /// The repository root.
    pub root: PathBuf,
    /// `--quick`: one rig and one motion per rig family, 360 frames.
    pub quick: bool,
    /// `--h36m PATH` (VideoPose3D's `data_3d_h36m.npz`).
    pub h36m: Option<PathBuf>,
    /// `--panoptic PATH` (a Panoptic sequence folder).
    pub panoptic: Option<PathBuf>,
}

/// The detector noise of issue 12: σ = 3 px (Gaussian), 10% outliers, 5% left/right swaps,
/// occlusion behind the torso (and the crate's default dropout and confidences).
pub fn noise() -> NoiseOptions {
    NoiseOptions {
        sigma_px: 3.0,
        student_t_nu: None,
        outlier_rate: 0.10,
        swap_rate: 0.05,
        occlusion: true,
        ..NoiseOptions::default()
    }
}

/// Frames per scene and the frame rate they are sampled at.
pub fn frames_and_rate(quick: bool) -> (usize, f64) {
    if quick { (360, 120.0) } else { (500, 50.0) }
}

/// The held-out CMU clips of a full run (a jump, a walk, a hop, a dance: four of the six
/// held-out clips, to keep the full run near 20 minutes on two cores).
pub const FULL_MOTIONS: [&str; 4] = ["01_01", "06_01", "131_03", "05_02"];

/// The held-out clip of `--quick`: a walk (a straight walk across the capture area
/// determines the focal lengths; the bundled 01_01 cut, standing and jumping on the spot,
/// does not on the Human3.6M rigs).
pub const QUICK_MOTION: &str = "06_01";

/// The held-out CMU clips found on this machine, `(name, path)`: from the shared folder beside
/// the repository, else the bundled cut of 01_01 (held out too).
pub fn held_out_motions(root: &Path, quick: bool) -> Vec<(String, PathBuf)> {
    let shared = [
        root.join("../shared/data/mocap/cmu"),
        root.join("../../shared/data/mocap/cmu"),
    ];
    let wanted: &[&str] = if quick {
        &[QUICK_MOTION]
    } else {
        &FULL_MOTIONS
    };
    let mut out = Vec::new();
    if let Some(dir) = shared.iter().find(|d| d.is_dir()) {
        for m in wanted {
            debug_assert!(HELD_OUT_MOTIONS.contains(m));
            let p = dir.join(format!("{m}.bvh"));
            if p.is_file() {
                out.push((m.to_string(), p));
            }
        }
    }
    if out.is_empty() {
        out.push((
            "01_01 (first 360)".into(),
            root.join("data/mocap/cmu/01_01_first360.bvh"),
        ));
    }
    out
}

/// A scene's joints from a BVH clip: mapped to `layout`, resampled to `fps`, `frames` long
/// (fewer if the clip is shorter), centred horizontally where the rig's optical axes meet.
fn clip_joints(
    path: &Path,
    layout: Layout,
    frames: usize,
    fps: f64,
    rig: &Rig,
) -> Result<Vec<Vec<Vector3<f64>>>, String> {
    let bvh = Bvh::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let motion = Motion::from_bvh(&bvh, CMU_UNIT_METRES);
    let keypoints =
        mapping::keypoints(&motion, layout).map_err(|e| format!("{}: {e}", path.display()))?;
    let source = (1.0 / bvh.frame_time).round();
    let available = ((keypoints.len().saturating_sub(1)) as f64 * fps / source).floor() as usize;
    let mut joints = resample_linear(&keypoints, source, fps, frames.min(available.max(1)))
        .map_err(|e| format!("{}: {e}", path.display()))?;
    place(&mut joints, rig);
    Ok(joints)
}

/// Moves the mean of the joints horizontally to where the rig's optical axes converge (as
/// `gcpose synth` places a subject); heights are kept.
fn place(joints: &mut [Vec<Vector3<f64>>], rig: &Rig) {
    let n: usize = joints.iter().map(Vec::len).sum();
    let centre = joints.iter().flatten().sum::<Vector3<f64>>() / n.max(1) as f64;
    let target = axes_convergence(&rig.cameras).unwrap_or_else(Vector3::zeros);
    let offset = Vector3::new(target.x - centre.x, target.y - centre.y, 0.0);
    for f in joints.iter_mut() {
        for p in f.iter_mut() {
            *p += offset;
        }
    }
}

/// The Human3.6M rig of `subject`, its pinhole part (the Human3.6M distortion model is
/// dropped, as `gcpose synth` does, so that the detections are exact pinhole projections plus
/// noise).
pub fn h36m_rig(subject: &str) -> Result<Rig, String> {
    let mut rig = gcpose::rigs::h36m_rig(subject).map_err(|e| e.to_string())?;
    for c in &mut rig.cameras {
        c.distortion = Distortion::none();
    }
    Ok(rig)
}

/// Indices of the 4 evaluation views of the dome: the middle ring, a quarter turn apart (the
/// other 27 are the training views of the paper's Panoptic split; nothing here trains).
pub fn dome_eval_views(opts: &DomeOptions) -> Vec<usize> {
    let counts = opts.ring_counts();
    let first = counts[0];
    let ring = counts[1];
    (0..4).map(|k| first + k * ring / 4).collect()
}

/// The Panoptic-style dome (31 HD cameras, 1920 x 1080, f = 1400 px, 3 m from the subject)
/// and its 4 evaluation views as a rig.
pub fn dome_rig() -> Result<Rig, String> {
    let opts = DomeOptions::default();
    let lens = Lens {
        image_size: [1920.0, 1080.0],
        focal_px: 1400.0,
    };
    let full = dome(&opts, &lens).map_err(|e| e.to_string())?;
    Ok(Rig::new(
        dome_eval_views(&opts)
            .into_iter()
            .map(|i| full.cameras[i].clone())
            .collect(),
    ))
}

/// The detections of `views` (`[frame][camera]`) as `calibrate` reads them: one person per
/// camera and frame.
pub fn detections(layout: Layout, views: &[Vec<ViewDetections>], cameras: usize) -> Detections {
    let cams = (0..cameras)
        .map(|c| CameraDetections {
            name: format!("cam_{:02}_json", c + 1),
            folder: PathBuf::from("synthetic"),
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
    Detections {
        folder: PathBuf::from("synthetic"),
        layout: Some(layout),
        num_keypoints: layout.num_keypoints(),
        frames: (0..views.len() as u64).collect(),
        dropped_frames: Vec::new(),
        cameras: cams,
    }
}

/// A scene from a rig and true joints: detector noise with `seed`.
pub fn scene(
    name: String,
    motion: String,
    group: Group,
    layout: Layout,
    truth: Rig,
    joints: Vec<Vec<Vector3<f64>>>,
    seed: u64,
) -> Result<Scene, String> {
    let pairs: Vec<(usize, usize)> = layout
        .left_right_pairs()
        .iter()
        .map(|p| (p[0], p[1]))
        .collect();
    let torso: Vec<usize> = ["LHip", "RHip", "LShoulder", "RShoulder"]
        .iter()
        .filter_map(|n| layout.index_of(n))
        .collect();
    let views = detect_sequence(
        &truth,
        &joints,
        &BodyParts {
            left_right: &pairs,
            torso: &torso,
        },
        &noise(),
        seed,
    )
    .map_err(|e| format!("{name}: {e}"))?;
    let det = detections(layout, &views, truth.len());
    Ok(Scene {
        name,
        motion,
        group,
        layout,
        truth,
        joints,
        det,
    })
}

/// Every scene of the run, in order: Human3.6M rigs first, then the dome.
pub fn scenes(src: &Sources) -> Result<Vec<Scene>, String> {
    let (frames, fps) = frames_and_rate(src.quick);
    let mut out = Vec::new();
    let mut seed = 12_000;
    let subjects: &[&str] = if src.quick {
        &HELD_OUT_H36M_SUBJECTS[..1]
    } else {
        &HELD_OUT_H36M_SUBJECTS
    };
    // Human3.6M rigs: CMU clips, or the user's Human3.6M poses.
    for s in subjects {
        let rig = h36m_rig(s)?;
        let clips: Vec<(String, Vec<Vec<Vector3<f64>>>)> = match &src.h36m {
            Some(path) => user_h36m(path, s, frames, src.quick)?,
            None => held_out_motions(&src.root, src.quick)
                .into_iter()
                .map(|(m, p)| Ok((m, clip_joints(&p, Layout::H36m17, frames, fps, &rig)?)))
                .collect::<Result<_, String>>()?,
        };
        for (m, joints) in clips {
            seed += 1;
            out.push(scene(
                format!("{s}/{m}"),
                m,
                Group::H36m,
                Layout::H36m17,
                rig.clone(),
                joints,
                seed,
            )?);
        }
    }
    // The dome: CMU clips in the Panoptic COCO-19 layout, or the user's Panoptic sequence.
    match &src.panoptic {
        Some(dir) => {
            let (rig, joints) = user_panoptic(dir, frames)?;
            seed += 1;
            let m = dir
                .file_name()
                .map_or("panoptic".into(), |n| n.to_string_lossy().into_owned());
            out.push(scene(
                format!("panoptic/{m}"),
                m,
                Group::Panoptic,
                Layout::Coco19,
                rig,
                joints,
                seed,
            )?);
        }
        None => {
            let rig = dome_rig()?;
            for (m, p) in held_out_motions(&src.root, src.quick) {
                let joints = clip_joints(&p, Layout::Coco19, frames, fps, &rig)?;
                seed += 1;
                out.push(scene(
                    format!("dome/{m}"),
                    m,
                    Group::Panoptic,
                    Layout::Coco19,
                    rig.clone(),
                    joints,
                    seed,
                )?);
            }
        }
    }
    Ok(out)
}

/// The user's Human3.6M 3D poses (`data_3d_h36m.npz`) of `subject`: the first action(s),
/// every second frame (50 Hz to 25 Hz, for more motion per frame), 17 joints, in the
/// subject's own rig's world.
fn user_h36m(
    path: &Path,
    subject: &str,
    frames: usize,
    quick: bool,
) -> Result<Vec<(String, Joints)>, String> {
    let poses = gcpose::datasets::h36m::H36mPoses3d::read(path)
        .and_then(|p| p.to_17_joints())
        .map_err(|e| format!("--h36m {}: {e}", path.display()))?;
    let actions = poses.subjects.get(subject).ok_or_else(|| {
        format!(
            "--h36m {}: no subject {subject} (the held-out test subjects are {:?})",
            path.display(),
            HELD_OUT_H36M_SUBJECTS
        )
    })?;
    let take = if quick { 1 } else { 3 };
    Ok(actions
        .iter()
        .take(take)
        .map(|(a, seq)| {
            (
                a.clone(),
                seq.iter().step_by(2).take(frames).cloned().collect(),
            )
        })
        .collect())
}

/// The user's Panoptic sequence folder: `calibration_<name>.json` (its 4 HD evaluation views
/// `00_03`, `00_06`, `00_12`, `00_13`, those of the usual 4-view protocol) and
/// `hdPose3d_stage1_coco19/`, first body of each frame.
fn user_panoptic(dir: &Path, frames: usize) -> Result<(Rig, Joints), String> {
    let bad = |e: String| format!("--panoptic {}: {e}", dir.display());
    let calib = std::fs::read_dir(dir)
        .map_err(|e| bad(e.to_string()))?
        .flatten()
        .map(|e| e.path())
        .find(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("calibration_") && n.ends_with(".json"))
        })
        .ok_or_else(|| bad("no calibration_<sequence>.json in the folder".into()))?;
    let rig = gcpose::rigs::read_panoptic_rig(&calib, Some(&["00_03", "00_06", "00_12", "00_13"]))
        .map_err(|e| bad(e.to_string()))?;
    let seq = gcpose::datasets::panoptic::read_sequence(&dir.join("hdPose3d_stage1_coco19"))
        .map_err(|e| bad(e.to_string()))?;
    let joints: Vec<Vec<Vector3<f64>>> = seq
        .iter()
        .filter_map(|f| f.bodies.first().map(|b| b.joints.clone()))
        .take(frames)
        .collect();
    if joints.len() < 50 {
        return Err(bad(format!(
            "{} frames with a body; the benchmark needs at least 50",
            joints.len()
        )));
    }
    Ok((rig, joints))
}
