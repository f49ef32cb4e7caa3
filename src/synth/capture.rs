//! A synthetic multi-view capture from motion capture: a rig, a BVH motion mapped to a keypoint
//! layout and placed in the rig, and detector-like noise on its projections. `gcpose synth`
//! writes it to files; the Python bindings return it as arrays.
//!
//! # Example
//!
//! Five frames of the bundled CMU walk in a ring of four cameras:
//!
//! ```
//! use gcpose::layout::Layout;
//! use gcpose::motion::CMU_UNIT_METRES;
//! use gcpose::rigs::spec::RigSpec;
//! use gcpose::synth::capture::{
//!     Capture, CaptureOptions, bvh_rate, capture, openpose_person, rig_order_names, subject_detections, torso,
//! };
//! use gcpose::synth::noise::NoiseOptions;
//!
//! let opts = CaptureOptions {
//!     rig: RigSpec::Ring(4),
//!     motion: "data/mocap/cmu/01_01_first360.bvh".into(),
//!     unit: CMU_UNIT_METRES,
//!     layout: Layout::Coco17,
//!     frames: 5,
//!     fps: Some(30.0),
//!     noise: NoiseOptions::ideal(),
//!     seed: 1,
//!     k1: None,
//!     k2: None,
//!     time_offsets: None,
//! };
//! let cap: Capture = capture(&opts)?;
//! assert_eq!((cap.truth.len(), cap.views.len(), cap.views[0].len()), (5, 5, 4));
//! assert_eq!(cap.rig.names(), rig_order_names(4));
//! assert_eq!(rig_order_names(12)[0], "cam_01");
//! assert_eq!((cap.fps, bvh_rate(0.008333)), (30.0, 120.0));
//! // Ideal detections are the exact projections of the truth.
//! let (frame, cam) = (2, 3);
//! let p = openpose_person(&cap.views[frame][cam].subject);
//! let k = &p.keypoints[0];
//! assert!((k.pixel() - cap.rig.cameras[cam].project(&cap.truth[frame][0])).norm() < 1e-6);
//! let det = cap.subject_detections(Layout::Coco17);
//! assert_eq!((det.num_cameras(), det.frames.len()), (4, 5));
//! assert_eq!(det.cameras[cam].frames[frame][0], p);
//! let by_hand: Vec<Vec<_>> = cap.views.iter().map(|v| v.iter().map(|d| &d.subject).collect()).collect();
//! assert_eq!(subject_detections(&cap.rig, Layout::Coco17, &by_hand), det);
//! assert_eq!(torso(Layout::Coco17).len(), 4);
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::noise::{
    BodyParts, NoiseOptions, PersonDetection, ViewDetections, detect_sequence,
    detect_sequence_per_camera,
};
use crate::camera::{Distortion, DistortionModel, Rig};
use crate::io::openpose;
use crate::layout::Layout;
use crate::motion::resample::resample_linear_from;
use crate::motion::{Bvh, Motion, mapping};
use crate::rigs::spec::{RigSpec, axes_convergence, mean_camera_up};
use crate::{Error, Result};
use nalgebra::Vector3;
use std::path::PathBuf;

/// What to synthesize.
///
/// Example: [the module's](crate::synth::capture#example).
#[derive(Clone, Debug)]
pub struct CaptureOptions {
    /// The rig (`h36m`, `ring:N`, `toml:PATH`, ...).
    pub rig: RigSpec,
    /// BVH motion-capture file (CMU skeleton).
    pub motion: PathBuf,
    /// Length of one BVH unit, metres ([`crate::motion::CMU_UNIT_METRES`] for CMU files).
    pub unit: f64,
    /// Keypoint layout.
    pub layout: Layout,
    /// Frames to make (at least 1).
    pub frames: usize,
    /// Output frame rate, Hz; `None`: the BVH's. The motion is resampled linearly.
    pub fps: Option<f64>,
    /// The detector noise.
    pub noise: NoiseOptions,
    /// Seed of every random draw.
    pub seed: u64,
    /// Radial distortion k1 of each camera in rig order (OpenCV's model), replacing the rig's.
    pub k1: Option<Vec<f64>>,
    /// Radial distortion k2 of each camera in rig order, replacing the rig's.
    pub k2: Option<Vec<f64>>,
    /// Time offset of each camera in frames at `fps`, rig order: camera `c`'s frame `k` is
    /// exposed at `(k + offset_c) / fps` on the truth's clock (fractions allowed). `None`:
    /// synchronized. The motion starts late enough for the most negative offset.
    pub time_offsets: Option<Vec<f64>>,
}

/// A synthetic capture.
///
/// Example: [the module's](crate::synth::capture#example).
#[derive(Clone, Debug)]
pub struct Capture {
    /// The rig as written: cameras renamed `cam_01`, ... in rig order, and a distortion model
    /// the Pose2Sim/Anipose schema cannot hold (Human3.6M's) dropped (the detections are then
    /// the exact pinhole projections), so that file and detections agree.
    pub rig: Rig,
    /// The rig as the spec gives it (original names and distortion).
    pub source_rig: Rig,
    /// The source cameras whose distortion was dropped.
    pub dropped_distortion: Vec<String>,
    /// BVH frames read.
    pub bvh_frames: usize,
    /// BVH frame time, s.
    pub bvh_frame_time_s: f64,
    /// The BVH's frame rate ([`bvh_rate`]).
    pub source_fps: f64,
    /// The capture's frame rate.
    pub fps: f64,
    /// The point nearest every camera's optical axis (the origin when there is none).
    pub axes_convergence_m: Vector3<f64>,
    /// Angle between the cameras' mean up direction and +z, degrees.
    pub camera_up_tilt_deg: f64,
    /// The horizontal offset that moved the mean hip midpoint to the axes' convergence.
    pub offset_m: Vector3<f64>,
    /// Time offset of each camera, frames (zeros when synchronized).
    pub time_offsets_frames: Vec<f64>,
    /// Where the truth's clock starts in the motion, s (late enough for the most negative
    /// time offset).
    pub truth_start_s: f64,
    /// The subject's true keypoints `[frame][keypoint]`, metres, z up, floor at z = 0.
    pub truth: Vec<Vec<Vector3<f64>>>,
    /// The detections `[frame][camera]`.
    pub views: Vec<Vec<ViewDetections>>,
}

impl Capture {
    /// The subject's detections as the OpenPose reader returns them ([`subject_detections`]);
    /// the second person, if any, is left out.
    ///
    /// Example: [the module's](crate::synth::capture#example).
    pub fn subject_detections(&self, layout: Layout) -> openpose::Detections {
        let frames: Vec<Vec<&PersonDetection>> = self
            .views
            .iter()
            .map(|v| v.iter().map(|d| &d.subject).collect())
            .collect();
        subject_detections(&self.rig, layout, &frames)
    }
}

/// Camera names `cam_01`, `cam_02`, ... (zero-padded to the rig size) so that sorting the
/// keypoint folders by name gives the rig order.
///
/// Example: [the module's](crate::synth::capture#example).
pub fn rig_order_names(n: usize) -> Vec<String> {
    let width = n.to_string().len().max(2);
    (1..=n).map(|i| format!("cam_{i:0width$}")).collect()
}

/// The joints of the torso proxy that hides keypoints: the hips and shoulders the layout has.
///
/// Example: [the module's](crate::synth::capture#example).
pub fn torso(layout: Layout) -> Vec<usize> {
    ["LHip", "RHip", "LShoulder", "RShoulder"]
        .iter()
        .filter_map(|k| layout.index_of(k))
        .collect()
}

/// The BVH frame rate `1 / frame_time`, rounded to the nearest integer when within 0.01 Hz
/// of it: BVH files print the frame time with 6 decimals (`0.008333` for 120 Hz), and taking
/// 120.00048 Hz literally would make every resampled frame a blend of two source frames.
///
/// Example: [the module's](crate::synth::capture#example).
pub fn bvh_rate(frame_time: f64) -> f64 {
    let rate = 1.0 / frame_time;
    if (rate - rate.round()).abs() < 0.01 {
        rate.round()
    } else {
        rate
    }
}

/// A synthetic detection as an OpenPose person (`0 0 0` where the keypoint is missing).
///
/// Example: [the module's](crate::synth::capture#example).
pub fn openpose_person(d: &PersonDetection) -> openpose::Person {
    openpose::Person {
        keypoints: d
            .openpose_triplets()
            .iter()
            .map(|&[x, y, confidence]| openpose::Keypoint { x, y, confidence })
            .collect(),
    }
}

/// The subject's detections, `[frame][camera]`, as the OpenPose reader returns them: one person
/// per view, cameras named `<camera>_json` after `rig`'s, frames numbered from 0. The form
/// `calibrate` reads, for scenes built in code ([`Capture::subject_detections`],
/// `learned::scenes::Scene::openpose_detections`).
///
/// Example: [the module's](crate::synth::capture#example).
pub fn subject_detections(
    rig: &Rig,
    layout: Layout,
    frames: &[Vec<&PersonDetection>],
) -> openpose::Detections {
    let folder = std::path::PathBuf::from("synthetic");
    let cameras = rig
        .cameras
        .iter()
        .enumerate()
        .map(|(c, cam)| openpose::CameraDetections {
            name: format!("{}_json", cam.name),
            folder: folder.clone(),
            frames: frames
                .iter()
                .map(|views| {
                    views
                        .get(c)
                        .map(|d| openpose_person(d))
                        .into_iter()
                        .collect()
                })
                .collect(),
        })
        .collect();
    openpose::Detections {
        folder,
        layout: Some(layout),
        num_keypoints: layout.num_keypoints(),
        frames: (0..frames.len() as u64).collect(),
        dropped_frames: Vec::new(),
        cameras,
    }
}

/// Synthesizes a capture: the spec's rig, the BVH motion mapped to the layout, resampled, and
/// placed with its mean hip midpoint moved horizontally to where the cameras' optical axes
/// converge (heights kept: the BVH floor is the world floor z = 0), then detected with noise.
/// Errors name the field or the motion file.
///
/// Example: [the module's](crate::synth::capture#example).
pub fn capture(opts: &CaptureOptions) -> Result<Capture> {
    opts.noise.validate()?;
    if opts.frames == 0 {
        return Err(Error::Invalid("frames must be at least 1".into()));
    }
    if let Some(f) = opts.fps.filter(|f| !(f.is_finite() && *f > 0.0)) {
        return Err(Error::Invalid(format!("fps {f} must be positive")));
    }
    if !(opts.unit.is_finite() && opts.unit > 0.0) {
        return Err(Error::Invalid(format!(
            "unit {} must be positive",
            opts.unit
        )));
    }
    let source_rig = opts.rig.rig()?;
    let n_cams = source_rig.len();
    for (field, list) in [
        ("k1", &opts.k1),
        ("k2", &opts.k2),
        ("time_offsets", &opts.time_offsets),
    ] {
        if let Some(l) = list {
            if l.len() != n_cams {
                return Err(Error::Invalid(format!(
                    "{field}: {} values for the {n_cams} cameras of the rig",
                    l.len()
                )));
            }
            if let Some(v) = l.iter().find(|v| !v.is_finite()) {
                return Err(Error::Invalid(format!("{field}: {v} is not a number")));
            }
        }
    }
    let names = rig_order_names(source_rig.len());
    let mut dropped_distortion = Vec::new();
    let rig = Rig::new(
        source_rig
            .cameras
            .iter()
            .zip(&names)
            .map(|(c, name)| {
                let mut c = c.clone();
                if c.distortion.model != DistortionModel::OpenCv {
                    dropped_distortion.push(c.name.clone());
                    c.distortion = Distortion::none();
                }
                c.name = name.clone();
                c
            })
            .enumerate()
            .map(|(i, mut c)| {
                if let Some(k) = &opts.k1 {
                    c.distortion.k1 = k[i];
                }
                if let Some(k) = &opts.k2 {
                    c.distortion.k2 = k[i];
                }
                c
            })
            .collect(),
    );

    let motion_file =
        |e: &dyn std::fmt::Display| Error::Invalid(format!("{}: {e}", opts.motion.display()));
    let bvh = Bvh::read(&opts.motion)?;
    let motion = Motion::from_bvh(&bvh, opts.unit);
    let source_fps = bvh_rate(bvh.frame_time);
    let fps = opts.fps.unwrap_or(source_fps);
    let keypoints = mapping::keypoints(&motion, opts.layout).map_err(|e| motion_file(&e))?;
    if let Some(e) = mapping::implausible_keypoint(&keypoints, opts.layout) {
        return Err(motion_file(&e));
    }
    // The truth's clock starts late enough that the earliest camera still has motion.
    let offsets = opts
        .time_offsets
        .clone()
        .unwrap_or_else(|| vec![0.0; n_cams]);
    let lead = offsets.iter().cloned().fold(0.0f64, f64::min).min(0.0);
    let sample = |offset_frames: f64| {
        resample_linear_from(
            &keypoints,
            source_fps,
            fps,
            opts.frames,
            (offset_frames - lead) / fps,
        )
        .map_err(|e| motion_file(&e))
    };
    let mut frames = sample(0.0)?;
    let mut camera_frames: Vec<Vec<Vec<Vector3<f64>>>> = if opts.time_offsets.is_some() {
        offsets.iter().map(|&o| sample(o)).collect::<Result<_>>()?
    } else {
        Vec::new()
    };

    let hips: Vec<usize> = ["LHip", "RHip"]
        .iter()
        .filter_map(|k| opts.layout.index_of(k))
        .collect();
    let centre = frames
        .iter()
        .flat_map(|f| hips.iter().map(move |&j| f[j]))
        .sum::<Vector3<f64>>()
        / (frames.len() * hips.len()).max(1) as f64;
    let target = axes_convergence(&rig.cameras).unwrap_or_else(Vector3::zeros);
    let up = mean_camera_up(&rig.cameras).unwrap_or_else(Vector3::z);
    let tilt_deg = up.z.clamp(-1.0, 1.0).acos().to_degrees();
    let offset = Vector3::new(target.x - centre.x, target.y - centre.y, 0.0);
    for f in frames.iter_mut().chain(camera_frames.iter_mut().flatten()) {
        for x in f.iter_mut() {
            *x += offset;
        }
    }

    let pairs: Vec<(usize, usize)> = opts
        .layout
        .left_right_pairs()
        .iter()
        .map(|&[l, r]| (l, r))
        .collect();
    let torso = torso(opts.layout);
    let parts = BodyParts {
        left_right: &pairs,
        torso: &torso,
    };
    let views = if camera_frames.is_empty() {
        detect_sequence(&rig, &frames, &parts, &opts.noise, opts.seed)?
    } else {
        detect_sequence_per_camera(&rig, &camera_frames, &parts, &opts.noise, opts.seed)?
    };
    Ok(Capture {
        rig,
        source_rig,
        dropped_distortion,
        bvh_frames: bvh.frames.len(),
        bvh_frame_time_s: bvh.frame_time,
        source_fps,
        fps,
        axes_convergence_m: target,
        camera_up_tilt_deg: tilt_deg,
        offset_m: offset,
        time_offsets_frames: offsets,
        truth_start_s: -lead / fps,
        truth: frames,
        views,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::noise::second_person_offset;

    /// On a capture of 30 frames the default shift, 30 frames, is the subject's own instant:
    /// there the second person was the subject moved rigidly, which no epipolar test tells
    /// from a moved camera. In every view it is now the subject of another frame (half the
    /// capture later) moved by the offset, and not the subject of its own frame.
    #[test]
    fn the_second_person_of_a_30_frame_capture_is_another_instant() {
        let noise = NoiseOptions {
            second_person: true,
            ..NoiseOptions::ideal()
        };
        assert_eq!(noise.second_person_time_shift % 30, 0);
        let seed = 7;
        let cap = capture(&CaptureOptions {
            rig: RigSpec::Ring(4),
            motion: PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join("data/mocap/cmu/01_01_first360.bvh"),
            unit: crate::motion::CMU_UNIT_METRES,
            layout: Layout::Body25b,
            frames: 30,
            fps: Some(30.0),
            noise,
            seed,
            k1: None,
            k2: None,
            time_offsets: None,
        })
        .expect("capture");
        let offset = second_person_offset(&noise, seed);
        for (f, views) in cap.views.iter().enumerate() {
            for (c, view) in views.iter().enumerate() {
                let second = view.second_person.as_ref().expect("asked for");
                let cam = &cap.rig.cameras[c];
                // The largest pixel distance from the subject of frame `g` moved by the offset.
                let from = |g: usize| {
                    let d: Vec<f64> = second
                        .ideal
                        .iter()
                        .zip(&cap.truth[g])
                        .filter_map(|(p, x)| {
                            Some((p.as_ref()? - cam.project(&(x + offset))).norm())
                        })
                        .collect();
                    assert!(
                        d.len() > 5,
                        "frame {f}, camera {c}: {} joints seen",
                        d.len()
                    );
                    d.into_iter().fold(0.0, f64::max)
                };
                assert!(from((f + 15) % 30) < 1e-6, "frame {f}, camera {c}");
                let own = from(f);
                assert!(
                    own > 10.0,
                    "frame {f}, camera {c}: {own} px from the subject moved"
                );
            }
        }
    }
}
