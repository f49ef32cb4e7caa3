//! `gcpose synth`: a synthetic multi-view capture from motion capture: a rig, a BVH motion
//! mapped to a keypoint layout, detector-like noise; written as OpenPose JSON folders, the true
//! calibration, the true 3D keypoints and a manifest (issue #3).

use super::staging::{Staging, output_error};
use super::{Failure, emit_after, say};
use gcpose::io::{calibration, openpose, points3d};
use gcpose::layout::Layout;
use gcpose::motion::CMU_UNIT_METRES;
use gcpose::rigs::spec::RigSpec;
use gcpose::synth::capture::{Capture, CaptureOptions, capture, openpose_person};
use gcpose::synth::noise::NoiseOptions;
use serde_json::json;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Arguments of `gcpose synth`.
#[derive(clap::Args, Debug)]
pub struct SynthArgs {
    /// The rig: h36m (subject S1), h36m:S9, toml:PATH, panoptic:PATH, ring:N, dome:N, webcam
    /// (four distorted 1280x720 webcams, issue 15).
    #[arg(long, value_name = "SPEC")]
    rig: String,
    /// BVH motion-capture file (CMU skeleton).
    #[arg(long, value_name = "FILE.bvh")]
    motion: PathBuf,
    /// Length of one BVH unit in metres (default: CMU's, 0.056444).
    #[arg(long, value_name = "M", default_value_t = CMU_UNIT_METRES)]
    unit: f64,
    /// Keypoint layout: coco17, h36m17, body25, body25b, coco19, halpe26.
    #[arg(long, value_name = "L")]
    layout: String,
    /// Number of frames to write.
    #[arg(long, value_name = "N")]
    frames: usize,
    /// Output frame rate, Hz; the motion is resampled from the BVH rate by linear
    /// interpolation (default: the BVH rate).
    #[arg(long, value_name = "F")]
    fps: Option<f64>,
    /// Seed of every random draw.
    #[arg(long, value_name = "S", default_value_t = 0)]
    seed: u64,
    /// No noise at all: exact projections, confidence 1 (a second person may still be added).
    #[arg(long, conflicts_with_all = ["noise", "sigma", "student_t", "outliers", "swaps", "dropout", "occlusion", "no_occlusion"])]
    ideal: bool,
    /// Noise options as key=value pairs over the defaults (`ideal` starts from no noise), e.g.
    /// `ideal,sigma_px=2`; the flags below override it.
    #[arg(long, value_name = "KEY=V,...")]
    noise: Option<String>,
    /// Per-axis standard deviation of the keypoint error, px.
    #[arg(long, value_name = "PX")]
    sigma: Option<f64>,
    /// Student-t degrees of freedom of the keypoint error, or `none` for Gaussian.
    #[arg(long, value_name = "NU")]
    student_t: Option<String>,
    /// Outlier rate per keypoint.
    #[arg(long, value_name = "RATE")]
    outliers: Option<f64>,
    /// Left/right swap rate per person and view.
    #[arg(long, value_name = "RATE")]
    swaps: Option<f64>,
    /// Dropout rate per keypoint.
    #[arg(long, value_name = "RATE")]
    dropout: Option<f64>,
    /// Hide keypoints behind the torso.
    #[arg(long, conflicts_with = "no_occlusion")]
    occlusion: bool,
    /// Do not hide keypoints behind the torso.
    #[arg(long)]
    no_occlusion: bool,
    /// Add a second person (a displaced, time-shifted copy of the subject).
    #[arg(long)]
    second_person: bool,
    /// Radial distortion k1 of each camera, in rig order (OpenCV's model), replacing the
    /// rig's: `-0.35,-0.2,0.15,0`.
    #[arg(
        long,
        value_name = "K1,...",
        value_delimiter = ',',
        allow_hyphen_values = true
    )]
    k1: Option<Vec<f64>>,
    /// Radial distortion k2 of each camera, in rig order, replacing the rig's.
    #[arg(
        long,
        value_name = "K2,...",
        value_delimiter = ',',
        allow_hyphen_values = true
    )]
    k2: Option<Vec<f64>>,
    /// Time offset of each camera, in frames at --fps, in rig order: camera c's frame k is
    /// exposed at (k + offset_c) / fps on the clock of points3d.json (fractions allowed, e.g.
    /// `0,0.4,-2.3,4.7`). The motion starts late enough for the most negative offset.
    #[arg(
        long,
        value_name = "FRAMES,...",
        value_delimiter = ',',
        allow_hyphen_values = true
    )]
    time_offsets: Option<Vec<f64>>,
    /// Output folder (must not exist, or be empty).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
}

/// The noise options: `--ideal` (with `--second-person` if given), else `--noise` over the defaults, then each flag.
fn noise_options(args: &SynthArgs) -> Result<NoiseOptions, Failure> {
    if args.ideal {
        return Ok(NoiseOptions {
            second_person: args.second_person,
            ..NoiseOptions::ideal()
        });
    }
    let bad = |flag: &str, e: gcpose::Error| Failure::Input(format!("{flag}: {e}"));
    let mut o: NoiseOptions = match &args.noise {
        Some(s) => s.parse().map_err(|e| bad("--noise", e))?,
        None => NoiseOptions::default(),
    };
    let flags: [(&str, &str, Option<String>); 5] = [
        ("--sigma", "sigma_px", args.sigma.map(|v| v.to_string())),
        ("--student-t", "student_t_nu", args.student_t.clone()),
        (
            "--outliers",
            "outlier_rate",
            args.outliers.map(|v| v.to_string()),
        ),
        ("--swaps", "swap_rate", args.swaps.map(|v| v.to_string())),
        (
            "--dropout",
            "dropout_rate",
            args.dropout.map(|v| v.to_string()),
        ),
    ];
    for (flag, key, value) in flags {
        if let Some(v) = value {
            o.set(key, &v)
                .and_then(|()| o.validate())
                .map_err(|e| bad(flag, e))?;
        }
    }
    if args.occlusion {
        o.occlusion = true;
    }
    if args.no_occlusion {
        o.occlusion = false;
    }
    if args.second_person {
        o.second_person = true;
    }
    o.validate().map_err(|e| bad("noise options", e))?;
    Ok(o)
}

fn noise_json(o: &NoiseOptions) -> serde_json::Value {
    json!({
        "sigma_px": o.sigma_px,
        "student_t_nu": o.student_t_nu,
        "outlier_rate": o.outlier_rate,
        "swap_rate": o.swap_rate,
        "whole_body_swap_fraction": o.whole_body_swap_fraction,
        "dropout_rate": o.dropout_rate,
        "occlusion": o.occlusion,
        "torso_radius_m": o.torso_radius_m,
        "confidence_scale_px": o.confidence_scale_px,
        "confidence_noise": o.confidence_noise,
        "second_person": o.second_person,
        "second_person_distance_m": o.second_person_distance_m,
        "second_person_time_shift": o.second_person_time_shift,
    })
}

/// Above this angle between the cameras' mean up direction and +z, the rig's world is probably
/// not z up: warn.
const MAX_TILT_DEG: f64 = 30.0;

/// Runs `gcpose synth`.
pub fn run(args: &SynthArgs) -> Result<(), Failure> {
    let layout =
        Layout::from_name(&args.layout).map_err(|e| Failure::Input(format!("--layout: {e}")))?;
    let spec: RigSpec = args
        .rig
        .parse()
        .map_err(|e: gcpose::Error| Failure::Input(format!("--rig: {e}")))?;
    let noise = noise_options(args)?;
    if args.frames == 0 {
        return Err(Failure::Input("--frames must be at least 1".into()));
    }
    if let Some(f) = args.fps.filter(|f| !(f.is_finite() && *f > 0.0)) {
        return Err(Failure::Input(format!("--fps {f} must be positive")));
    }
    if !(args.unit.is_finite() && args.unit > 0.0) {
        return Err(Failure::Input(format!(
            "--unit {} must be positive",
            args.unit
        )));
    }
    let n_cams = spec.rig()?.len();
    for (flag, list) in [
        ("--k1", &args.k1),
        ("--k2", &args.k2),
        ("--time-offsets", &args.time_offsets),
    ] {
        if let Some(l) = list.as_ref().filter(|l| l.len() != n_cams) {
            return Err(Failure::Input(format!(
                "{flag}: {} values for the {n_cams} cameras of --rig {}",
                l.len(),
                args.rig
            )));
        }
    }
    let cap = capture(&CaptureOptions {
        rig: spec.clone(),
        motion: args.motion.clone(),
        unit: args.unit,
        layout,
        frames: args.frames,
        fps: args.fps,
        noise,
        seed: args.seed,
        k1: args.k1.clone(),
        k2: args.k2.clone(),
        time_offsets: args.time_offsets.clone(),
    })?;
    let Capture {
        rig,
        source_rig,
        dropped_distortion,
        source_fps,
        fps,
        axes_convergence_m: target,
        camera_up_tilt_deg: tilt_deg,
        offset_m: offset,
        time_offsets_frames: offsets,
        truth_start_s,
        truth: frames,
        views,
        bvh_frames,
        bvh_frame_time_s,
    } = cap;
    // The subject stands along +z; say so when the cameras disagree (a y-down world such as
    // Panoptic's): the result is then a tilted subject, not an error.
    if tilt_deg > MAX_TILT_DEG {
        say(&format!(
            "warning: --rig {}: the cameras' mean up direction is {tilt_deg:.0} deg from +z; the \
             subject is placed upright along +z (z-up world assumed)",
            args.rig
        ));
    }

    // Per-camera statistics for the manifest.
    let mut fates: BTreeMap<String, usize> = BTreeMap::new();
    let mut per_camera: Vec<(usize, usize)> = vec![(0, 0); rig.len()];
    for frame in &views {
        for (c, v) in frame.iter().enumerate() {
            for (&fate, k) in v.subject.fate.iter().zip(&v.subject.keypoints) {
                *fates.entry(format!("{fate:?}")).or_default() += 1;
                per_camera[c].0 += k.is_some() as usize;
                per_camera[c].1 += 1;
            }
        }
    }
    let manifest = json!({
        "format": "gcpose-synth",
        "version": 1,
        "gcpose_version": env!("CARGO_PKG_VERSION"),
        "command": std::env::args().collect::<Vec<_>>(),
        "seed": args.seed,
        "rig": {
            "spec": args.rig,
            "source": spec.source(),
            "cameras": rig.cameras.iter().zip(&source_rig.cameras).zip(&per_camera)
                .map(|((c, s), &(seen, total))| json!({
                    "name": c.name,
                    "source_name": s.name,
                    "keypoint_folder": openpose::camera_folder_name(&c.name),
                    "detected_fraction": seen as f64 / total.max(1) as f64,
                }))
                .collect::<Vec<_>>(),
            "distortion": if dropped_distortion.is_empty() {
                "as in the source rig (OpenCV model); detections are distorted pixels".to_string()
            } else {
                format!(
                    "the Human3.6M distortion model of camera(s) {} cannot be written in the \
                     Pose2Sim/Anipose schema: it is dropped, calibration.toml holds the undistorted \
                     cameras and the detections are their exact pinhole projections",
                    dropped_distortion.join(", ")
                )
            },
        },
        "motion": {
            "file": args.motion.display().to_string(),
            "unit_m": args.unit,
            "bvh_frames": bvh_frames,
            "bvh_frame_time_s": bvh_frame_time_s,
            "bvh_fps": source_fps,
            "resampling": "linear interpolation of keypoint positions from the first BVH frame",
            "truth_start_s": truth_start_s,
            "placement": "mean hip midpoint moved horizontally to the point nearest every \
                          camera's optical axis; heights unchanged (floor z = 0, z up)",
            "axes_convergence_m": [target.x, target.y, target.z],
            "camera_up_tilt_from_z_deg": tilt_deg,
            "offset_m": [offset.x, offset.y, offset.z],
        },
        "layout": layout.name(),
        "frames": args.frames,
        "fps": fps,
        "time_offsets_frames": offsets,
        "time_offsets": "camera c's frame k is exposed at (k + offset_c) / fps on the clock of \
                         points3d.json; camera 0 of a calibration is the reference, so the \
                         offsets a calibration reports are offset_c - offset_0",
        "distortion_k1": rig.cameras.iter().map(|c| c.distortion.k1).collect::<Vec<_>>(),
        "distortion_k2": rig.cameras.iter().map(|c| c.distortion.k2).collect::<Vec<_>>(),
        "noise": noise_json(&noise),
        "fates": fates,
        "files": {
            "keypoints": "pose/<camera>_json/<camera>_<frame>_keypoints.json (OpenPose)",
            "calibration": "calibration.toml (Pose2Sim/Anipose)",
            "truth": "points3d.json (gcpose-points3d, the subject)",
        },
    });
    let mut manifest_text = serde_json::to_string_pretty(&manifest)
        .map_err(|e| Failure::Output(std::io::Error::other(e)))?;
    manifest_text.push('\n');
    let truth = points3d::Points3d::from_positions(layout, fps, &frames);
    // Serialize everything before the first write, so that a bad value fails early.
    let calibration_text = calibration::to_toml_string(&rig)?;
    let truth_text = points3d::to_json_string(&truth)?;

    let staging = Staging::new(&args.out)?;
    let dir = staging.path();
    let pose = dir.join("pose");
    for (c, cam) in rig.cameras.iter().enumerate() {
        let frames: Vec<(u64, Vec<openpose::Person>)> = views
            .iter()
            .enumerate()
            .map(|(f, frame)| {
                let v = &frame[c];
                let mut people = vec![openpose_person(&v.subject)];
                if let Some(s) = &v.second_person {
                    people.push(openpose_person(s));
                }
                (f as u64, people)
            })
            .collect();
        openpose::write_camera(&pose, &cam.name, &frames).map_err(output_error)?;
    }
    write(dir, "calibration.toml", &calibration_text)?;
    write(dir, "points3d.json", &truth_text)?;
    write(dir, "manifest.json", &manifest_text)?;
    staging.commit()?;
    emit_after(
        &format!(
            "{}: {} cameras, {} frames at {fps} Hz, layout {}, seed {}\n",
            args.out.display(),
            rig.len(),
            args.frames,
            layout.name(),
            args.seed
        ),
        &args.out,
    )
}

fn write(dir: &Path, name: &str, text: &str) -> Result<(), Failure> {
    gcpose::io::write_atomic(&dir.join(name), text.as_bytes()).map_err(output_error)
}
