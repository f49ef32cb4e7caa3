//! `gcpose calibrate`: a rig and the 3D motion from keypoint detections alone.

use super::staging::{Replacing, output_error};
use super::{Failure, say};
use gcpose::calibrate::pipeline::{
    CalibrateOptions, CalibrationReport, MotionPass, Smoothness, calibrate_observed,
};
use gcpose::calibrate::temporal::Temporal;
use gcpose::calibrate::timing::{Progress, StageTime};
use gcpose::calibrate::world_frame::BodyModel;
use gcpose::figure::{FigureOptions, Skeleton, rig_svg};
use gcpose::io::trc::{Axes, TrcHeader, format_trc};
use gcpose::io::{calibration, openpose, write_atomic};
use gcpose::layout::Layout;
use gcpose::robust::loss::Loss;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Arguments of `gcpose calibrate`.
#[derive(clap::Args, Debug)]
pub struct CalibrateArgs {
    /// Folder of per-camera subfolders of OpenPose JSON files (one subfolder per camera,
    /// sorted by name), or a file of MediaPipe pose landmarks: FreeMoCap's `.npy` or a
    /// caliscope-style `.csv` (pixels or normalized coordinates; mapped onto --layout).
    #[arg(long, value_name = "DIR|FILE")]
    keypoints: PathBuf,
    /// Keypoint layout: coco17, h36m17, body25, body25b, coco19, halpe26. It gives the bones
    /// that set the metric scale and the keypoints that set the vertical and the floor.
    #[arg(long, value_name = "L", value_parser = parse_layout)]
    layout: Layout,
    /// Image size `WxH` in px, for every camera, or one per camera separated by commas.
    #[arg(long, value_name = "WxH[,WxH...]")]
    image_size: String,
    /// Output folder: calibration.toml, points3d.trc, report.json, rig.svg.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// A known focal length (px) shared by every camera: the focal search is skipped and the
    /// focal lengths stay fixed. Not with `--intrinsics`, which gives them.
    #[arg(long, value_name = "F", conflicts_with = "intrinsics")]
    focal_px: Option<f64>,
    /// Known intrinsics: a Pose2Sim/Anipose calibration whose `matrix` entries are used (and
    /// held fixed) for the cameras in order; its extrinsics are ignored.
    #[arg(long, value_name = "FILE")]
    intrinsics: Option<PathBuf>,
    /// The subject's height in metres: the metric scale then comes from their standing height
    /// (per frame, the head top's, or the eyes', height above the lower heel or ankle; its 95th
    /// percentile over frames, so the subject should stand upright at some point), not from a
    /// default adult's bone lengths (1.75 m), whatever their proportions.
    #[arg(long, value_name = "M")]
    height: Option<f64>,
    /// Keypoints are used when their confidence is above this.
    #[arg(long, value_name = "C", default_value_t = 0.3)]
    confidence: f64,
    /// Robust loss of the bundle adjustment, e.g. `soft_l1:5`, `huber:5`, `cauchy:3`.
    #[arg(long, value_name = "LOSS", default_value = "soft_l1:5")]
    loss: String,
    /// Outlier thresholds of the bundle adjustment, px, comma separated (Anipose-style
    /// rounds).
    #[arg(long, value_name = "PX,...", default_value = "30")]
    outliers: String,
    /// Add a Gröbner-basis pass: the last bundle-adjustment pass once more with the families
    /// any of 2, 3, 4, comma separated (weight 1 each, residuals in about pixels, the `--loss`
    /// robust loss), kept only when it stays with the detections (`report.json` `gc_pass`).
    #[arg(long, value_name = "LIST")]
    gc: Option<String>,
    /// Add bone-length constancy to the bundle adjustment.
    #[arg(long)]
    bone_lengths: bool,
    /// Known principal point(s), px: `CX:CY` for every camera, or one per camera separated by
    /// commas. Default: the image centres. Human motion seldom determines the principal point,
    /// and each pixel it is off tilts that camera by about 1/f rad.
    #[arg(long, value_name = "CX:CY[,CX:CY...]", conflicts_with = "intrinsics")]
    principal_point_px: Option<String>,
    /// How the focal lengths move in the bundle adjustment: `per-camera`, or `shared` (one
    /// focal length for cameras of one model at one zoom).
    #[arg(long, value_name = "HOW", default_value = "per-camera", value_parser = parse_focal_freedom)]
    focal: gcpose::solve::Freedom,
    /// How the principal point moves in the bundle adjustment: `fixed` (at the image centre,
    /// or at `--principal-point-px`),
    /// `shared` (one offset for every camera) or `per-camera`.
    #[arg(long, value_name = "HOW", default_value = "fixed", value_parser = parse_freedom)]
    principal_point: gcpose::solve::Freedom,
    /// Skip the final bundle-adjustment pass (Huber at 2 σ̂ and outlier rounds at 6, 4, 3 σ̂,
    /// σ̂ the noise the second pass measured).
    #[arg(long)]
    no_final_pass: bool,
    /// How the focal lengths' uncertainty (`report.json` `focal_uncertainty`) is estimated:
    /// `profile` (the cost's profile, `1 + 2 × cameras` more solves; the default) or
    /// `covariance` (the last pass's covariance, no solve).
    #[arg(long, default_value = "profile", value_parser = parse_focal_uncertainty)]
    focal_uncertainty: gcpose::calibrate::pipeline::FocalUncertaintyFrom,
    /// Camera pairs of the field-of-view search's candidate rigs (issue 16, scale):
    /// `spanning` (a spanning tree of the view graph plus each camera's 3 pairs of the most
    /// inliers, each candidate scored on 1200 / cameras frames; the pick is rebuilt from every
    /// pair; the default) or `all` (every pair, 300 frames: the exhaustive search). The same
    /// on rigs of up to 4 cameras.
    #[arg(long, value_name = "spanning|all", default_value = "spanning", value_parser = parse_search_pairs)]
    search_pairs: gcpose::calibrate::pipeline::SearchPairs,
    /// Estimate the rig (pairwise geometry, focal lengths, initial rig) on at most N frames of
    /// a longer take, spread by the subject's place in every image and its pose; every frame
    /// is then triangulated and refined on that rig. `all`: every frame, in every stage (the
    /// exhaustive path, whatever `--refine-frames` says).
    #[arg(long, value_name = "N|all", default_value = "300", value_parser = parse_rig_frames)]
    rig_frames: std::option::Option<usize>, // a value of its own (`all`: None), not clap's optional
    /// Refine the rig (robust triangulation, bundle-adjustment passes, focal profile) on at
    /// most N spread frames of a longer take; every frame is then triangulated on the
    /// settled rig and the motion pass runs on every frame. `all`: the refinement on every
    /// frame.
    #[arg(long, value_name = "N|all", default_value = "1200", value_parser = parse_rig_frames)]
    refine_frames: std::option::Option<usize>,
    /// Free the radial distortion k1 in the bundle adjustment (the same as `--distortion k1`).
    #[arg(long)]
    free_k1: bool,
    /// Radial distortion per camera in the bundle adjustment (OpenCV's model): none (held at
    /// 0, or at --intrinsics' values), k1, k1k2, or auto (k1 kept only where the data
    /// determine it: (k1/σ)² > 10.83 and σ <= 0.05, else held at 0 with a warning).
    #[arg(
        long,
        value_name = "none|k1|k1k2|auto",
        default_value = "none",
        conflicts_with = "free_k1"
    )]
    distortion: gcpose::calibrate::distortion::DistortionMode,
    /// Time offsets between the cameras' streams, camera 0 the reference (report.json
    /// `sync`): `frames` (an integer offset per camera from the epipolar cost of shifted
    /// frames, applied by re-indexing), `subframe` (a fractional offset, applied by
    /// interpolating the detections in time), or `none` (taken as synchronized; a stream that
    /// looks offset by whole frames fails the run with exit 3).
    #[arg(long, value_name = "none|frames|subframe", default_value = "frames")]
    sync: gcpose::calibrate::sync::SyncMode,
    /// Largest time offset searched by --sync, frames (at most a third of the frames).
    #[arg(long, value_name = "N", default_value_t = gcpose::calibrate::sync::DEFAULT_MAX_OFFSET)]
    max_offset: usize,
    /// How --sync searches the whole-frame offsets: `local` (offsets 0 and ±1 first, the rest
    /// only where 0 is not clearly settled at the noise floor) or `exhaustive` (every offset
    /// up to --max-offset).
    #[arg(long, value_name = "local|exhaustive", default_value = "local")]
    sync_search: gcpose::calibrate::sync::SyncSearch,
    /// Frame rate of the cameras, Hz, for every camera, or one per camera folder separated by
    /// commas (in the folders' order). Where the rates differ, the frames are put on one
    /// timeline at their least common multiple (60 and 30 Hz: 60 Hz, the 30 Hz camera's
    /// frame k is timeline frame 2k; at most 1000 Hz; report.json `frame_rates`), and every
    /// frame count (`--max-offset`, the sync offsets, points3d.trc) is in timeline frames. The
    /// timeline's rate is the `DataRate` of points3d.trc, the time step of `--smooth`, and the
    /// ms of the --sync offsets.
    #[arg(long, value_name = "HZ[,HZ...]", default_value = "60")]
    fps: String,
    /// Add temporal smoothness to the motion pass: an acceleration of A m/s² costs as much as
    /// one pixel of reprojection error (Huber loss at 3 A, so impacts pull linearly). The time step
    /// is 1 / --fps, so give the true frame rate.
    #[arg(long, value_name = "A")]
    smooth: Option<f64>,
    /// Skip the motion pass (the joints refined once more on the settled rig under
    /// bone-length constancy, and --smooth).
    #[arg(long, conflicts_with_all = ["smooth", "temporal"])]
    no_motion_pass: bool,
    /// A temporal filter of the 3D joints after the motion pass: `butterworth` (Pose2Sim's
    /// zero-phase 4th-order low-pass at 6 Hz, at --fps) or `ter` (the learned Temporal
    /// Equivariant Rectifier; needs the cargo feature `learned`).
    #[arg(long, value_name = "NAME")]
    temporal: Option<String>,
    /// The TER's weights (with their manifest NAME.json beside them). Default: the shipped
    /// weights/ter.safetensors.
    #[arg(long, value_name = "FILE", requires = "temporal")]
    ter_weights: Option<PathBuf>,
    /// Seed of the random choices.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Initial rig: `classical` (pairwise geometry, rotation and translation averaging) or
    /// `ttr` (the TTR's rig is scored beside the classical one, the better starts the bundle
    /// adjustment; report.json `initialization` says which and why). `ttr` needs the cargo
    /// feature `learned`.
    #[arg(long, value_name = "HOW", default_value = "classical")]
    init: String,
    /// TTR weights for `--init ttr` (default: the shipped `weights/ttr.safetensors`).
    #[arg(long, value_name = "FILE")]
    weights: Option<PathBuf>,
    /// No progress on stderr.
    #[arg(long)]
    quiet: bool,
}

fn parse_focal_uncertainty(
    s: &str,
) -> Result<gcpose::calibrate::pipeline::FocalUncertaintyFrom, String> {
    use gcpose::calibrate::pipeline::FocalUncertaintyFrom;
    match s {
        "profile" => Ok(FocalUncertaintyFrom::Profile),
        "covariance" => Ok(FocalUncertaintyFrom::Covariance),
        _ => Err(format!("`{s}`: expected profile or covariance")),
    }
}

fn parse_rig_frames(s: &str) -> Result<Option<usize>, String> {
    match s {
        "all" => Ok(None),
        _ => match s.parse::<usize>() {
            Ok(m) if m >= 2 => Ok(Some(m)),
            _ => Err(format!(
                "`{s}`: expected a number of frames (at least 2) or all"
            )),
        },
    }
}

fn parse_search_pairs(s: &str) -> Result<gcpose::calibrate::pipeline::SearchPairs, String> {
    use gcpose::calibrate::pipeline::SearchPairs;
    match s {
        "spanning" => Ok(SearchPairs::default()),
        "all" => Ok(SearchPairs::All),
        _ => Err(format!("`{s}`: expected spanning or all")),
    }
}

fn parse_freedom(s: &str) -> Result<gcpose::solve::Freedom, String> {
    use gcpose::solve::Freedom;
    match s {
        "fixed" => Ok(Freedom::Fixed),
        "shared" => Ok(Freedom::Shared),
        "per-camera" => Ok(Freedom::PerCamera),
        other => Err(format!("`{other}`: expected fixed, shared or per-camera")),
    }
}

fn parse_focal_freedom(s: &str) -> Result<gcpose::solve::Freedom, String> {
    match parse_freedom(s)? {
        gcpose::solve::Freedom::Fixed => {
            Err("`fixed`: give the focal length with --focal-px instead".into())
        }
        f => Ok(f),
    }
}

/// `--temporal` and `--ter-weights` at the frame rate `rate_hz`. Without the feature
/// `learned`, `--temporal ter` is bad input (exit 2) whose message names the feature.
fn temporal(args: &CalibrateArgs, rate_hz: f64) -> Result<Option<Temporal>, Failure> {
    match args.temporal.as_deref() {
        None => Ok(None),
        Some("butterworth") => Ok(Some(Temporal::Butterworth {
            cutoff_hz: gcpose::motion::butterworth::POSE2SIM_CUTOFF_HZ,
            frame_rate_hz: rate_hz,
        })),
        Some("ter") => {
            if !cfg!(feature = "learned") {
                return Err(Failure::Input(
                    "--temporal ter needs the cargo feature `learned` (libtorch): build with --features learned, see README \"Learned path\"".into(),
                ));
            }
            let weights = args.ter_weights.clone().unwrap_or_else(|| {
                Path::new(env!("CARGO_MANIFEST_DIR")).join("weights/ter.safetensors")
            });
            Ok(Some(Temporal::Ter { weights }))
        }
        Some(other) => Err(Failure::Input(format!(
            "--temporal {other}: expected butterworth or ter"
        ))),
    }
}

fn parse_layout(s: &str) -> Result<Layout, String> {
    Layout::from_name(s).map_err(|e| e.to_string())
}

/// A comma-separated list of one value for every camera, or one per camera: each item read by
/// `one` (`None` when malformed, reported as not `form`); `noun` names the items in the count
/// error.
fn per_camera(
    s: &str,
    n: usize,
    flag: &str,
    form: &str,
    noun: &str,
    one: impl Fn(&str) -> Option<[f64; 2]>,
) -> Result<Vec<[f64; 2]>, Failure> {
    let items: Vec<[f64; 2]> = s
        .split(',')
        .map(|t| one(t).ok_or_else(|| Failure::Input(format!("{flag}: `{t}` is not {form}"))))
        .collect::<Result<_, _>>()?;
    match items.len() {
        1 => Ok(vec![items[0]; n]),
        k if k == n => Ok(items),
        k => Err(Failure::Input(format!(
            "{flag}: {k} {noun} for {n} cameras (give one for all, or one per camera)"
        ))),
    }
}

fn parse_sizes(s: &str, n: usize) -> Result<Vec<[f64; 2]>, Failure> {
    per_camera(
        s,
        n,
        "--image-size",
        "WxH (for example 1920x1080)",
        "sizes",
        |t| {
            let (w, h) = t.trim().split_once(['x', 'X'])?;
            let (w, h): (f64, f64) = (w.parse().ok()?, h.parse().ok()?);
            (w > 0.0 && h > 0.0 && w.is_finite() && h.is_finite()).then_some([w, h])
        },
    )
}

fn parse_principal_points(s: &str, n: usize) -> Result<Vec<[f64; 2]>, Failure> {
    per_camera(
        s,
        n,
        "--principal-point-px",
        "CX:CY (for example 960:540)",
        "points",
        |t| {
            let (x, y) = t.trim().split_once(':')?;
            let (x, y): (f64, f64) = (x.trim().parse().ok()?, y.trim().parse().ok()?);
            (x.is_finite() && y.is_finite()).then_some([x, y])
        },
    )
}

/// `--fps`: the numbers as given, before the camera count is known.
fn parse_rates(s: &str) -> Result<Vec<f64>, Failure> {
    s.split(',')
        .map(|t| {
            t.trim().parse::<f64>().map_err(|_| {
                Failure::Input(format!(
                    "--fps: `{t}` is not a frame rate in Hz (for example 30)"
                ))
            })
        })
        .collect()
}

/// `--fps` for the `names` cameras, one rate for all or one per camera, as their timeline
/// ([`gcpose::io::timeline::Timeline::for_cameras`], which checks every rate); the errors name
/// `--fps` and the camera as the user counts them (from 1) and its folder.
fn timeline_for(given: &[f64], names: &[&str]) -> Result<gcpose::io::timeline::Timeline, Failure> {
    gcpose::io::timeline::Timeline::for_cameras(given, names)
        .map_err(|e| Failure::Input(format!("--fps: {e}")))
}

/// The keypoints of `--keypoints` at the rates of `--fps` ([`read_keypoints`]).
struct Keypoints {
    det: openpose::Detections,
    notes: openpose::ReadNotes,
    /// The rate of the frames, Hz: the cameras' one rate, or the timeline's.
    rate_hz: f64,
    /// Where the rates differ, the timeline's report.
    frame_rates: Option<gcpose::io::timeline::TimelineReport>,
    /// At one rate, a hint where the folders' frame spans suggest different rates.
    rate_hint: Option<String>,
}

/// The keypoints of `--keypoints` at the rates of `--fps`: at one rate, the frames every
/// camera has; at several, every camera on their common timeline
/// ([`gcpose::io::timeline::on_timeline`]), with its report.
fn read_keypoints(args: &CalibrateArgs) -> Result<Keypoints, Failure> {
    let given = parse_rates(&args.fps)?;
    if args.keypoints.is_file() {
        // MediaPipe landmarks: normalized coordinates need the image sizes before the
        // camera count is known, so they are parsed as many as given.
        let sizes = parse_sizes(&args.image_size, args.image_size.split(',').count())?;
        let det = gcpose::io::mediapipe::read(
            &args.keypoints,
            args.layout,
            gcpose::io::mediapipe::Coordinates::Auto,
            Some(&sizes),
        )?;
        let timeline = timeline_for(&given, &det.camera_names())?;
        if !timeline.is_single_rate() {
            return Err(Failure::Input(format!(
                "--fps: one rate per camera needs a folder of per-camera OpenPose JSON \
                 folders; {} holds every camera's frames on one clock (give one rate)",
                args.keypoints.display()
            )));
        }
        return Ok(Keypoints {
            det,
            notes: openpose::ReadNotes::default(),
            rate_hz: timeline.rate_hz,
            frame_rates: None,
            rate_hint: None,
        });
    }
    let (streams, notes) = openpose::read_streams_with_notes(&args.keypoints, Some(args.layout))?;
    let names: Vec<&str> = streams.cameras.iter().map(|c| c.name.as_str()).collect();
    let timeline = timeline_for(&given, &names)?;
    if timeline.is_single_rate() {
        let rate_hint = gcpose::io::timeline::rate_hint(&streams, timeline.rate_hz);
        return Ok(Keypoints {
            det: streams.common_frames()?,
            notes,
            rate_hz: timeline.rate_hz,
            frame_rates: None,
            rate_hint,
        });
    }
    let (det, report) = gcpose::io::timeline::on_timeline(streams, &timeline)
        .map_err(|e| Failure::Input(format!("--fps: {e}")))?;
    Ok(Keypoints {
        det,
        notes,
        rate_hz: timeline.rate_hz,
        frame_rates: Some(report),
        rate_hint: None,
    })
}

/// Every principal point inside its camera's image; the error names `--principal-point-px`,
/// the camera as the user counts them (from 1) and its folder.
fn principal_points_inside(
    pp: &[[f64; 2]],
    sizes: &[[f64; 2]],
    det: &openpose::Detections,
) -> Result<(), Failure> {
    for (c, ((p, s), cam)) in pp.iter().zip(sizes).zip(&det.cameras).enumerate() {
        if !(p[0] > 0.0 && p[0] < s[0] && p[1] > 0.0 && p[1] < s[1]) {
            return Err(Failure::Input(format!(
                "--principal-point-px: {}:{} for camera {} ({}) is not inside its {}x{} image",
                p[0],
                p[1],
                c + 1,
                cam.folder.display(),
                s[0],
                s[1]
            )));
        }
    }
    Ok(())
}

/// A stage that runs longer than this shows a progress bar (on a terminal).
const BAR_AFTER_S: f64 = 1.0;

/// The stages on stderr: a line as each starts; on a terminal, a progress bar with an ETA for
/// a stage that counts its work and runs longer than [`BAR_AFTER_S`]; nothing with `--quiet`.
struct StageProgress {
    quiet: bool,
    terminal: bool,
    started: std::time::Instant,
    bar: Option<indicatif::ProgressBar>,
}

impl StageProgress {
    fn new(quiet: bool) -> Self {
        use std::io::IsTerminal;
        Self {
            quiet,
            terminal: std::io::stderr().is_terminal(),
            started: std::time::Instant::now(),
            bar: None,
        }
    }

    fn line(&self, msg: &str) {
        let line = format!("gcpose calibrate: {msg}");
        match &self.bar {
            Some(b) => b.suspend(|| say(&line)),
            None => say(&line),
        }
    }

    fn clear(&mut self) {
        if let Some(b) = self.bar.take() {
            b.finish_and_clear();
        }
    }
}

impl Progress for StageProgress {
    fn stage(&mut self, stage: usize, of: usize, what: &str) {
        self.clear();
        self.started = std::time::Instant::now();
        if !self.quiet {
            self.line(&format!("[{stage}/{of}] {what}"));
        }
    }

    fn note(&mut self, what: &str) {
        if !self.quiet {
            self.line(what);
        }
    }

    fn advance(&mut self, done: usize, total: usize) {
        if self.quiet || !self.terminal || total == 0 {
            return;
        }
        if self.bar.is_none() && self.started.elapsed().as_secs_f64() > BAR_AFTER_S {
            let bar = indicatif::ProgressBar::new(total as u64);
            if let Ok(style) = indicatif::ProgressStyle::with_template(
                "gcpose calibrate: {bar:30} {pos}/{len} {elapsed} elapsed, ETA {eta}",
            ) {
                bar.set_style(style);
            }
            self.bar = Some(bar);
        }
        if let Some(b) = &self.bar {
            b.set_length(total as u64);
            b.set_position(done as u64);
        }
    }

    fn finished(&mut self, _time: &StageTime) {
        self.clear();
    }
}

impl Drop for StageProgress {
    fn drop(&mut self) {
        self.clear();
    }
}

#[derive(Serialize)]
struct ReportFile<'a> {
    keypoints: String,
    layout: &'static str,
    image_sizes: &'a [[f64; 2]],
    /// Only where the cameras' rates differ.
    #[serde(skip_serializing_if = "Option::is_none")]
    frame_rates: Option<&'a gcpose::io::timeline::TimelineReport>,
    #[serde(flatten)]
    report: &'a CalibrationReport,
}

fn write_json(path: &Path, value: &impl Serialize) -> Result<(), Failure> {
    let mut s = serde_json::to_string_pretty(value)
        .map_err(|e| Failure::Output(std::io::Error::other(e)))?;
    s.push('\n');
    write_atomic(path, s.as_bytes())
        .map_err(|e| Failure::Output(std::io::Error::other(e.to_string())))
}

#[cfg(not(feature = "learned"))]
fn ttr_rig(
    _: &CalibrateArgs,
    _: &openpose::Detections,
    _: &[[f64; 2]],
) -> Result<gcpose::camera::Rig, Failure> {
    Err(Failure::Input(
        "--init ttr needs the cargo feature `learned` (libtorch): build with `cargo build \
         --release --features learned` (see README, Learned path)"
            .into(),
    ))
}

/// Frames the TTR reads at most (evenly spaced over the take).
#[cfg(feature = "learned")]
const TTR_FRAMES: usize = 100;

/// The TTR's rig from the detections: per camera and frame the most confident person.
#[cfg(feature = "learned")]
fn ttr_rig(
    args: &CalibrateArgs,
    det: &openpose::Detections,
    sizes: &[[f64; 2]],
) -> Result<gcpose::camera::Rig, Failure> {
    use gcpose::learned::{train, ttr};
    let path = args
        .weights
        .clone()
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("weights/ttr.safetensors"));
    let trained = train::load(&path)?;
    let joints = trained.model.config().joints as usize;
    if det.num_keypoints != joints {
        return Err(Failure::Input(format!(
            "--init ttr: {} was trained on {joints} keypoints per person ({}), the detections \
             have {}",
            path.display(),
            trained.manifest.options.config.joints,
            det.num_keypoints
        )));
    }
    let views = ttr::Views::from_detections(det, sizes, joints, TTR_FRAMES)?;
    let out = tch::no_grad(|| trained.model.forward(&views));
    ttr::predicted_rig(&out, sizes, 1.0).ok_or_else(|| {
        Failure::Input(format!(
            "--init ttr: the model in {} ({:?}) predicts no cameras",
            path.display(),
            trained.manifest.options.config.variant
        ))
    })
}

/// The diagnosis of a failed run in a folder that holds an earlier run's results.
const FAILED_REPORT: &str = "report.failed.json";

/// Runs `gcpose calibrate`. A successful run replaces `calibration.toml`, `points3d.trc`,
/// `rig.svg` and `report.json` in `--out` (other files stay), all four only once everything
/// is computed. A failed calibration (a diagnosis such as a static subject) exits with status
/// 3 and writes only its diagnosis: `report.json` in a folder without an earlier
/// calibration, [`FAILED_REPORT`] beside an earlier run's results, which it leaves as they
/// were.
pub fn run(args: &CalibrateArgs) -> Result<(), Failure> {
    let Keypoints {
        det,
        notes,
        rate_hz,
        frame_rates,
        rate_hint,
    } = read_keypoints(args)?;
    if !args.quiet {
        for m in notes.messages() {
            say(&format!("gcpose calibrate: note: {m}"));
        }
    }
    let n = det.num_cameras();
    let sizes = parse_sizes(&args.image_size, n)?;
    // Before any geometry: a wrong --image-size is bad input (exit 2), not a diagnosis.
    det.check_image_extent(&sizes, args.confidence)?;
    let mut opts = CalibrateOptions::for_layout(args.layout, sizes.clone());
    opts.confidence = args.confidence;
    opts.focal_px = args.focal_px;
    opts.loss = args
        .loss
        .parse::<Loss>()
        .map_err(|e| Failure::Input(format!("--loss: {e}")))?;
    opts.outlier_thresholds_px = args
        .outliers
        .split(',')
        .filter(|t| !t.trim().is_empty())
        .map(|t| t.trim().parse::<f64>().ok().filter(|v| *v > 0.0))
        .collect::<Option<Vec<f64>>>()
        .ok_or_else(|| {
            Failure::Input(format!(
                "--outliers: `{}` is not a list of positive px values",
                args.outliers
            ))
        })?;
    opts.bone_length = args.bone_lengths;
    // The Gröbner-basis residuals take the reprojection's robust loss: with a trivial loss,
    // gross outliers in the detections drive the rig to a degenerate solution.
    opts.gc = args
        .gc
        .as_deref()
        .map(|l| super::parse_gc(l, 1.0))
        .transpose()?
        .map(|mut g| {
            g.family.loss = opts.loss;
            g
        });
    opts.principal_points = args
        .principal_point_px
        .as_deref()
        .map(|s| parse_principal_points(s, n))
        .transpose()?;
    if let Some(pp) = &opts.principal_points {
        principal_points_inside(pp, &sizes, &det)?;
    }
    opts.principal_point = args.principal_point;
    opts.focal = args.focal;
    opts.focal_uncertainty_from = args.focal_uncertainty;
    opts.search_pairs = args.search_pairs;
    opts.rig_frames = args.rig_frames;
    opts.refine_frames = args.refine_frames;
    opts.free_k1 = args.free_k1;
    opts.distortion = args.distortion;
    if args.no_final_pass {
        opts.final_pass = None;
    }
    opts.sync = gcpose::calibrate::sync::SyncOptions {
        mode: args.sync,
        max_offset_frames: args.max_offset,
        frame_rate_hz: rate_hz,
        search: args.sync_search,
    };
    if args.no_motion_pass {
        opts.motion = None;
    } else {
        let mut pass = MotionPass::default();
        if let Some(a) = args.smooth {
            // `validate` below refuses a non-positive acceleration, naming --smooth.
            pass.smoothness = Some(Smoothness {
                frame_rate_hz: rate_hz,
                acceleration_m_s2: a,
            });
        }
        pass.temporal = temporal(args, rate_hz)?;
        opts.motion = Some(pass);
    }
    opts.seed = args.seed;
    if let Some(h) = args.height {
        if !(h > 0.5 && h < 2.8) {
            return Err(Failure::Input(format!(
                "--height: {h} m is not a human height"
            )));
        }
    }
    if args.height.is_some() {
        opts.body = BodyModel::for_layout(args.layout, args.height);
    }
    if let Some(path) = &args.intrinsics {
        let rig = calibration::read(path)?;
        if rig.len() != n {
            return Err(Failure::Input(format!(
                "{}: {} cameras, but {} holds {n} camera folders",
                path.display(),
                rig.len(),
                args.keypoints.display()
            )));
        }
        opts.intrinsics = Some(rig.cameras.iter().map(|c| c.intrinsics).collect());
    }
    match args.init.as_str() {
        "classical" => {}
        "ttr" => opts.initial_candidate = Some(("ttr".into(), ttr_rig(args, &det, &sizes)?)),
        other => {
            return Err(Failure::Input(format!(
                "--init {other}: expected classical or ttr"
            )));
        }
    }
    opts.validate(n)?;
    if let Some(t) = opts.motion.as_ref().and_then(|m| m.temporal.as_ref()) {
        gcpose::calibrate::temporal::validate_keypoints(t, det.num_keypoints)?;
    }
    // The new files are staged and replace the old ones only when this run succeeds.
    let staging = Replacing::new(&args.out)?;
    let quiet = args.quiet;
    let mut progress = StageProgress::new(quiet);
    let mut result = calibrate_observed(&det, &opts, &mut progress);
    drop(progress);
    // What the frame rates imply goes first among the warnings and hints.
    let report = match &mut result {
        Ok(cal) => &mut cal.report,
        Err(failure) => &mut failure.report,
    };
    if let Some(t) = &frame_rates {
        report.warnings.splice(0..0, t.warnings());
    }
    if let Some(h) = &rate_hint {
        report.hints.insert(0, h.clone());
    }
    let file = |name: &str| args.out.join(name);
    match result {
        Ok(cal) => {
            let text = calibration::to_toml_string(&cal.rig)?;
            let header = TrcHeader {
                markers: args
                    .layout
                    .keypoint_names()
                    .iter()
                    .map(|s| s.to_string())
                    .collect(),
                rate_hz,
                start_frame: det.frames.first().copied().unwrap_or(0) as usize,
                axes: Axes::AsIs,
            };
            let trc = format_trc("points3d.trc", &header, &cal.points)?;
            let bones: Vec<(usize, usize)> = args
                .layout
                .bones()
                .iter()
                .map(|b| (b.parent, b.child))
                .collect();
            let mid = cal.points.len() / 2;
            let svg = rig_svg(
                &cal.rig,
                None,
                cal.points
                    .get(mid)
                    .map(|j| Skeleton {
                        joints: j,
                        bones: &bones,
                    })
                    .as_ref(),
                &FigureOptions::default(),
            );
            // Everything is computed: now write, into the staging folder, then replace.
            let staged = |name: &str| staging.path().join(name);
            write_atomic(&staged("calibration.toml"), text.as_bytes()).map_err(output_error)?;
            write_atomic(&staged("points3d.trc"), trc.as_bytes()).map_err(output_error)?;
            write_atomic(&staged("rig.svg"), svg.as_bytes()).map_err(output_error)?;
            let rep = ReportFile {
                keypoints: args.keypoints.display().to_string(),
                layout: args.layout.name(),
                image_sizes: &sizes,
                frame_rates: frame_rates.as_ref(),
                report: &cal.report,
            };
            write_json(&staged("report.json"), &rep)?;
            staging.commit()?;
            // The diagnosis of an earlier failed run no longer applies.
            let _ = std::fs::remove_file(file(FAILED_REPORT));
            if !quiet {
                say(&format!(
                    "gcpose calibrate: done in {:.2} s; wrote {}",
                    cal.report.time_s,
                    args.out.display()
                ));
                for w in &cal.report.warnings {
                    say(&format!("gcpose calibrate: warning: {w}"));
                }
                for h in &cal.report.hints {
                    say(&format!("gcpose calibrate: hint: {h}"));
                }
                say(&format!(
                    "gcpose calibrate: time {}",
                    cal.report.timing.summary()
                ));
            }
            Ok(())
        }
        Err(failure) => {
            drop(staging);
            // An earlier run's results stay, untouched; the diagnosis goes beside them.
            let earlier = file("calibration.toml").exists();
            let name = if earlier {
                FAILED_REPORT
            } else {
                "report.json"
            };
            let rep = ReportFile {
                keypoints: args.keypoints.display().to_string(),
                layout: args.layout.name(),
                image_sizes: &sizes,
                frame_rates: frame_rates.as_ref(),
                report: &failure.report,
            };
            write_json(&file(name), &rep)?;
            // At one rate, frame spans that suggest different rates may be the cause.
            let rates = rate_hint.map_or_else(String::new, |h| format!("; {h}"));
            Err(Failure::Calibration(format!(
                "{}{rates} (diagnosis in {}{})",
                failure.error,
                file(name).display(),
                if earlier {
                    "; the earlier results beside it are kept"
                } else {
                    ""
                }
            )))
        }
    }
}
