//! Time offsets between the cameras' streams (issue 15, `--sync`): webcams without a shared
//! clock pair frames by timestamps, so each camera samples the motion at its own instants and
//! the person moves in between. Every later stage assumes that frame `k` of every camera shows
//! one instant; on the synthetic webcam scene, offsets of 0.4 to 4.7 frames took the worst
//! rotation error from 0.5° to 3.4° with no warning.
//!
//! Camera 0 is the reference. Camera `c`'s offset `o_c` (frames) says that its frame `k` shows
//! the instant of camera 0's frame `k + o_c`. For each candidate `o`, camera 0's frame `k` is
//! paired with camera `c`'s frame `k - o` (for a fractional `o`, interpolated by the
//! Catmull-Rom cubic Hermite spline through its four neighbouring frames), a LO-RANSAC
//! fundamental matrix is fitted to the pooled keypoint correspondences of the most confident
//! person, and the cost is the mean truncated squared Sampson distance
//! `C(o) = mean_i min(d_i², τ²)` (`τ` the pairwise RANSAC threshold; the Sampson distance
//! weighted for the smaller noise of interpolated keypoints, [`sampson_squared_weighted`]): a time
//! offset moves the keypoints off the epipolar geometry by about the joints' image speed
//! times the mismatch, which no `F` absorbs while the person moves. The offset is the `o` of
//! least cost over the integers `|o| <= N` (`--max-offset`), and, in `subframe` mode, the
//! vertex of a parabola fitted to `C` on a 0.1-frame grid around it.
//!
//! The integers are not all scored by default ([`SyncSearch::Local`]): `C(-1)`, `C(0)` and
//! `C(+1)` come first, and the search stops there when offset 0 is at the pairwise noise
//! floor and a frame either way is clearly worse ([`settled_at_zero`]); the other `2 N - 2`
//! candidates are scored only where it is not. `--sync-search exhaustive` scores them all.
//!
//! Its σ comes from the cost's curvature: with `n` correspondences and the cost at the
//! minimum `C*` as the variance of one correspondence, the χ² `n C(o) / C*` rises by one at
//! `σ = sqrt(C* / (n a))`, `a` the parabola's quadratic coefficient. The keypoints of one frame
//! share the frame's timing, so σ is a lower bound.
//!
//! Whole offsets are applied by re-indexing each camera's frames onto camera 0's before every
//! other stage; frames that a camera's shifted stream does not cover are left without people
//! for that camera. In `subframe` mode the fraction left, `φ_c = o_c - round(o_c)`, is not
//! interpolated into the detections: it starts a continuous offset per camera that the
//! bundle adjustment estimates with the rig ([`crate::solve::time_offset`]: camera `c`
//! observes the joints at frame `f + τ_c`), and [`settle`] reports the offset
//! `round(o_c) + τ_c` with its σ from the solver's covariance. ([`shifted`] still
//! interpolates fractions for callers that want the detections themselves moved.)
//!
//! # Example
//!
//! A ring of four cameras whose streams are offset by 0, +2, 0 and −1.4 frames:
//!
//! ```
//! use gcpose::calibrate::pipeline::{CalibrateOptions, CalibrationReport};
//! use gcpose::calibrate::sync::{
//!     BundleOffset, CONFIRM_FRACTION, COST_CORRESPONDENCES, COST_RANSAC_ITERATIONS, CameraOffset, DEFAULT_MAX_OFFSET,
//!     LOCAL_CHI2_RISE, OFFSET_COST_RATIO, SyncMode, SyncOptions, SyncReport, SyncSearch, TEMPORAL_OUTLIER_FRACTION,
//!     WARN_FRACTION, bundle_offsets, carry, cleaned, frame_step, settle, settled_at_zero, shifted, stage,
//! };
//! use gcpose::calibrate::observations::SubjectObservations;
//! use gcpose::solve::{RefineOptions, refine};
//! // `cap`, `det`: 40 frames at 30 Hz of a synthetic capture with those offsets, BODY_25B
//! // keypoints, 1 px of noise (hidden lines; see `calibrate`'s example).
//! # use gcpose::layout::Layout;
//! # use gcpose::rigs::spec::RigSpec;
//! # use gcpose::synth::capture::{CaptureOptions, capture};
//! # use gcpose::synth::noise::NoiseOptions;
//! # let cap = capture(&CaptureOptions {
//! #     rig: RigSpec::Ring(4),
//! #     motion: "data/mocap/cmu/01_01_first360.bvh".into(),
//! #     unit: gcpose::motion::CMU_UNIT_METRES,
//! #     layout: Layout::Body25b,
//! #     frames: 40,
//! #     fps: Some(30.0),
//! #     noise: NoiseOptions { sigma_px: 1.0, ..NoiseOptions::ideal() },
//! #     seed: 1,
//! #     k1: None,
//! #     k2: None,
//! #     time_offsets: Some(vec![0.0, 2.0, 0.0, -1.4]),
//! # })?;
//! # let det = cap.subject_detections(Layout::Body25b);
//! assert_eq!(SyncOptions::default().max_offset_frames, DEFAULT_MAX_OFFSET);
//! let sync = SyncOptions { max_offset_frames: 3, frame_rate_hz: 30.0, ..SyncOptions::default() };
//! sync.validate().expect("valid");
//! assert!(SyncOptions { max_offset_frames: 0, ..sync.clone() }.validate().is_err());
//! let mut opts = CalibrateOptions::for_layout(Layout::Body25b, vec![[1920.0, 1080.0]; 4]);
//! opts.sync = sync.clone();
//! let names: Vec<String> = cap.rig.names().iter().map(|n| n.to_string()).collect();
//! let mut report = CalibrationReport { cameras: names.clone(), ..CalibrationReport::default() };
//! // Each cost fits F to about COST_CORRESPONDENCES correspondences with at most
//! // COST_RANSAC_ITERATIONS samples; a whole offset is real when it beats 0 by OFFSET_COST_RATIO.
//! let moved = stage(&det, &opts, &mut report)?.expect("an offset to apply");
//! let found: &SyncReport = report.sync.as_ref().expect("the stage ran");
//! assert_eq!((found.mode, found.search), (SyncMode::Frames, SyncSearch::Local));
//! let integers: Vec<f64> = found.cameras.iter().map(|c: &CameraOffset| c.integer_frames).collect();
//! assert_eq!(integers, [2.0, 0.0, -1.0]);
//! // Camera 3's 0.4 frame left over (above WARN_FRACTION at 0, CONFIRM_FRACTION on the fine
//! // grid) is warned about in `frames` mode.
//! assert!(report.warnings.iter().any(|w| w.contains(&names[3])), "{:?}", report.warnings);
//! assert_eq!(moved, shifted(&det, &[0.0, 2.0, 0.0, -1.0], None, opts.confidence));
//! // Three costs near the noise floor with a clear rise either way: offset 0, stop there.
//! assert!(settled_at_zero(2.0, 1.0, 2.0, 1000) && !settled_at_zero(2.0, 1.0, 2.0, LOCAL_CHI2_RISE as usize - 5));
//!
//! // A wild keypoint (TEMPORAL_OUTLIER_FRACTION of the diagonal from its neighbours) is cleaned.
//! let mut frames = det.cameras[0].frames.clone();
//! frames[10][0].keypoints[4].x += 300.0;
//! let clean = cleaned(&frames, 1920f64.hypot(1080.0), 0.3);
//! assert_eq!((clean[10][0].keypoints[4].confidence, clean[11][0].keypoints[4].confidence), (0.0, frames[11][0].keypoints[4].confidence));
//! // So is one of a camera at half the timeline's rate (every other frame empty): its own
//! // five frames are k - 4, k - 2, ..., k + 4.
//! let mut half: Vec<Vec<gcpose::io::openpose::Person>> = det.cameras[0].frames.iter().enumerate()
//!     .map(|(k, f)| if k % 2 == 0 { f.clone() } else { Vec::new() }).collect();
//! half[10][0].keypoints[4].x += 300.0;
//! assert_eq!(frame_step(&half), 2);
//! let clean = cleaned(&half, 1920f64.hypot(1080.0), 0.3);
//! assert_eq!((clean[10][0].keypoints[4].confidence, clean[12][0].keypoints[4].confidence), (0.0, half[12][0].keypoints[4].confidence));
//!
//! // `subframe`: the fractions go on into the bundle adjustment.
//! opts.sync.mode = SyncMode::Subframe;
//! let mut report = CalibrationReport { cameras: names, ..CalibrationReport::default() };
//! let moved = stage(&det, &opts, &mut report)?.expect("an offset to apply");
//! let offsets = bundle_offsets(&report).expect("subframe mode");
//! let grid = SubjectObservations::gather(&moved, &vec![vec![Some(0); 40]; 4], 0.3).to_refine_input(None);
//! let mut ropts = RefineOptions::default();
//! ropts.problem.time_offsets = Some(offsets);
//! let refined = refine(&cap.rig, &grid, &ropts)?;
//! carry(&mut ropts, &refined);
//! assert_eq!(ropts.problem.time_offsets.as_ref().unwrap().initial_frames, refined.time_offsets);
//! settle(&mut report, &refined);
//! let cam3 = &report.sync.as_ref().unwrap().cameras[2];
//! let ba: &BundleOffset = cam3.bundle_adjustment.as_ref().expect("settled");
//! assert!((cam3.offset_frames + 1.4).abs() < 0.15 && ba.fraction_frames.abs() < 1.0, "{cam3:?}");
//! # Ok::<(), gcpose::Error>(())
//! ```

use crate::geometry::fundamental::sampson_squared_weighted;
use crate::io::openpose::{Detections, Keypoint, Person, most_confident};
use crate::robust::fundamental::estimate_fundamental;
use crate::robust::ransac::RansacOptions;
use crate::{Error, Result};
use nalgebra::Vector2;
use serde::Serialize;

/// How the cameras' time offsets are handled.
///
/// Example: [the module's](crate::calibrate::sync#example).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SyncMode {
    /// The streams are taken as synchronized; the integer search still runs as a check, and a
    /// stream that looks offset by whole frames fails the run (exit 3).
    None,
    /// An integer offset per camera, applied by re-indexing the frames. The default.
    #[default]
    Frames,
    /// A continuous offset per camera: the whole frames applied by re-indexing, the fraction
    /// estimated in the bundle adjustment (module documentation).
    Subframe,
}

/// How the integer offsets `|o| <= N` are searched.
///
/// Example: [the module's](crate::calibrate::sync#example).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SyncSearch {
    /// `C(-1)`, `C(0)`, `C(+1)` first; the other integers only where [`settled_at_zero`]
    /// does not hold. The default: the same offsets as [`SyncSearch::Exhaustive`] on the
    /// webcam offset scene and the Pose2Sim demo (`tests/sync_cli.rs`), 3 fits of `F` per
    /// camera instead of `2 N + 1` on synchronized streams.
    #[default]
    Local,
    /// Every integer `|o| <= N` is scored.
    Exhaustive,
}

impl std::str::FromStr for SyncSearch {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "local" => Ok(Self::Local),
            "exhaustive" => Ok(Self::Exhaustive),
            _ => Err(format!(
                "unknown sync search `{s}` (expected local or exhaustive)"
            )),
        }
    }
}

/// The χ² of the cost (`n C(o) / C(0)`, module documentation) must rise by at least this much
/// from offset 0 to each of ±1 for [`settled_at_zero`]: offset 0 is then better than either
/// neighbour by three of the cost's σ. On the Pose2Sim demo (a slow motion at 60 Hz, where
/// `C(±1)` is only about 5% above `C(0)`) the rise is about 40.
///
/// Example: [the module's](crate::calibrate::sync#example).
pub const LOCAL_CHI2_RISE: f64 = 9.0;

/// Whether the integer search may stop after `C(-1)`, `C(0)`, `C(+1)` with the answer 0 (the
/// rule of [`SyncSearch::Local`]); `n` is the number of correspondences at 0. It holds when
/// the parabola through the three costs is curved upwards, its vertex `v` lies within half a
/// frame of 0 (so 0 is the nearest integer to the minimum), the χ² `n C / C(0)` rises by at
/// least [`LOCAL_CHI2_RISE`] to each of ±1 (a frame either way is clearly worse), and `C(0)`
/// is within [`OFFSET_COST_RATIO`] of the parabola's value at `v`, taken as the pairwise
/// noise floor.
///
/// Its assumption: no offset scores below that noise floor (the cost of a perfectly
/// synchronized pair with the detector's noise). Then no offset beats 0 by
/// [`OFFSET_COST_RATIO`], and the exhaustive search would answer 0 too. It fails only where
/// the cost has a second, deeper valley further out while 0 is a sharp local minimum at what
/// looks like the noise floor; `--sync-search exhaustive` is the check.
///
/// Example: [the module's](crate::calibrate::sync#example).
pub fn settled_at_zero(minus: f64, zero: f64, plus: f64, n: usize) -> bool {
    if ![minus, zero, plus].iter().all(|c| c.is_finite()) || zero <= 0.0 || n == 0 {
        return false;
    }
    // The parabola c0 + c1 x + c2 x² through (-1, minus), (0, zero), (+1, plus).
    let c2 = 0.5 * (minus + plus) - zero;
    if c2 <= 0.0 {
        return false;
    }
    let c1 = 0.5 * (plus - minus);
    let v = -c1 / (2.0 * c2);
    let floor = zero - c2 * v * v;
    let rise = |c: f64| n as f64 * (c - zero) / zero;
    v.abs() <= 0.5
        && rise(minus) >= LOCAL_CHI2_RISE
        && rise(plus) >= LOCAL_CHI2_RISE
        && floor > 0.0
        && zero <= OFFSET_COST_RATIO * floor
}

impl std::str::FromStr for SyncMode {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "none" => Ok(Self::None),
            "frames" => Ok(Self::Frames),
            "subframe" => Ok(Self::Subframe),
            _ => Err(format!(
                "unknown sync mode `{s}` (expected none, frames or subframe)"
            )),
        }
    }
}

/// The default `--max-offset`, frames: half a second at 30 Hz.
///
/// Example: [the module's](crate::calibrate::sync#example).
pub const DEFAULT_MAX_OFFSET: usize = 15;

/// A whole-frame offset is taken as real when the cost at 0 exceeds the cost at the offset by
/// this factor (and the offset is nonzero): at one frame of mismatch on the synthetic webcam
/// scene the cost rose by a factor of two and more, while on the synchronized Pose2Sim demo
/// the least cost was at 0.
///
/// Example: [the module's](crate::calibrate::sync#example).
pub const OFFSET_COST_RATIO: f64 = 1.25;

/// Whether a whole-frame offset of least cost `best` is identified by the search: its cost
/// is below that of every offset two or more frames from it (`rival`, the least of those) by
/// [`OFFSET_COST_RATIO`], as it is where the streams are offset (at one frame of mismatch the
/// synthetic webcam scene's cost doubles), so the least cost lies in the one valley of the
/// profile.
///
/// Where the subject's motion over the take does not tell the instants apart, the cost of
/// every offset is the same up to the noise of its `F` fit: on 20-frame cuts at 120 Hz
/// (0.17 s of a walk, the synchronized scenes of `examples/ttr_few_frames.rs`) the costs of
/// -6 to +6 frames spread from 7.3 to 10.1 px² with no valley (0 the highest), and the offset
/// 1.25 times below the cost at 0 was a draw of that noise; applied, it re-indexed 6 of 20
/// frames away and the rig came out 6.5° off with exit 0. Comparing with the median of the
/// profile instead let one of 120 such draws through (6.48 px² at +4, median 8.22). A short
/// near-uniform motion is like this in principle, not by chance: over a fraction of a second
/// a walking body translates almost rigidly, and a time offset then looks like a moved
/// camera, which the `F` refitted for each offset absorbs.
///
/// ```
/// use gcpose::calibrate::sync::{OFFSET_COST_RATIO, identified};
/// // A valley: 4 px² at the best offset, 9 px² or more two frames from it.
/// assert!(identified(4.0, 9.0));
/// // A flat profile: the least cost a draw of the noise, 7.3 px² against 8.1 px².
/// assert!(!identified(7.3, 8.1) && 8.1 < OFFSET_COST_RATIO * 7.3);
/// ```
pub fn identified(best: f64, rival: f64) -> bool {
    rival > OFFSET_COST_RATIO * best
}

/// A fraction of a frame this large in the integer costs' parabola at 0 is checked on the fine
/// grid of `subframe`.
///
/// Example: [the module's](crate::calibrate::sync#example).
pub const WARN_FRACTION: f64 = 0.3;

/// A fraction this large on the fine grid is warned about (outside `subframe` mode, which
/// applies it): twice the 0.1 frame within which the grid recovered the webcam scene's
/// offsets.
///
/// Example: [the module's](crate::calibrate::sync#example).
pub const CONFIRM_FRACTION: f64 = 0.2;

/// Correspondences per evaluation of the cost, about (every few frames of the reference
/// beyond): the search evaluates it `2 N + 1` times per camera.
///
/// Example: [the module's](crate::calibrate::sync#example).
pub const COST_CORRESPONDENCES: usize = 1000;

/// RANSAC samples per evaluation of the cost, at most (the temporal outliers are already out,
/// so the adaptive count ends far sooner on moving subjects).
///
/// Example: [the module's](crate::calibrate::sync#example).
pub const COST_RANSAC_ITERATIONS: usize = 500;

/// Settings of the time-offset stage.
///
/// Example: [the module's](crate::calibrate::sync#example).
#[derive(Clone, Debug, PartialEq)]
pub struct SyncOptions {
    /// How offsets are handled. Default [`SyncMode::Frames`].
    pub mode: SyncMode,
    /// Largest offset searched, frames. Default [`DEFAULT_MAX_OFFSET`]; at most a third of the
    /// frames are searched whatever it says.
    pub max_offset_frames: usize,
    /// Frame rate, Hz, to state the offsets in ms. Default 60 (the CLI's `--fps`).
    pub frame_rate_hz: f64,
    /// How the integers are searched. Default [`SyncSearch::Local`].
    pub search: SyncSearch,
}

impl Default for SyncOptions {
    fn default() -> Self {
        Self {
            mode: SyncMode::Frames,
            max_offset_frames: DEFAULT_MAX_OFFSET,
            frame_rate_hz: 60.0,
            search: SyncSearch::Local,
        }
    }
}

impl SyncOptions {
    /// Checks every field.
    ///
    /// Example: [the module's](crate::calibrate::sync#example).
    pub fn validate(&self) -> std::result::Result<(), String> {
        if self.max_offset_frames == 0 {
            return Err("sync: the largest offset (--max-offset) must be at least 1 frame".into());
        }
        if !(self.frame_rate_hz.is_finite() && self.frame_rate_hz > 0.0) {
            return Err(format!(
                "sync: frame rate {} Hz is not positive",
                self.frame_rate_hz
            ));
        }
        Ok(())
    }
}

/// One camera's time offset against camera 0.
///
/// Example: [the module's](crate::calibrate::sync#example).
#[derive(Clone, Debug, Serialize)]
pub struct CameraOffset {
    /// Camera name.
    pub camera: String,
    /// The offset applied, frames: this camera's frame `k` was taken as camera 0's frame
    /// `k + offset_frames` (0 with `--sync none`).
    pub offset_frames: f64,
    /// `offset_frames` in ms at the frame rate.
    pub offset_ms: f64,
    /// The estimate, frames: the integer of least cost, or the vertex of the parabola on the
    /// fine grid (in `subframe` mode, and where the integer costs suggest a fraction).
    pub estimate_frames: f64,
    /// σ of the continuous offset from the cost's curvature, frames (a lower bound; module
    /// documentation); `None` where the cost is not curved upwards there.
    pub sigma_frames: Option<f64>,
    /// `sigma_frames` in ms.
    pub sigma_ms: Option<f64>,
    /// The vertex of the parabola through the integer costs at -1, 0, +1, frames: how far
    /// from synchronized the streams look at offset 0.
    pub fraction_at_zero_frames: Option<f64>,
    /// Mean truncated squared Sampson distance at offset 0, px².
    pub cost_at_zero_px2: f64,
    /// The same at the integer of least cost, px².
    pub cost_at_best_px2: f64,
    /// The least cost of the integer offsets scored two or more frames from the one of least
    /// cost, px² (`None` where none was): a whole-frame offset is applied only where its cost
    /// is clearly below it ([`identified`]).
    pub cost_rival_px2: Option<f64>,
    /// The whole-frame offset of least cost, where it beat offset 0 by [`OFFSET_COST_RATIO`]
    /// but the search did not identify it ([`identified`]), so that it was not applied.
    pub unidentified_frames: Option<i64>,
    /// Correspondences at the estimate.
    pub correspondences: usize,
    /// The whole frames applied by re-indexing the detections.
    pub integer_frames: f64,
    /// How many integer offsets were scored (a fit of `F` each): 3 where the local search
    /// stopped at 0 ([`settled_at_zero`]), `2 N + 1` otherwise. With the local search,
    /// `cost_at_best_px2` is the least of those scored.
    pub offsets_scored: usize,
    /// In `subframe` mode, the bundle adjustment's estimate ([`settle`]); `offset_frames`,
    /// `sigma_frames` and their ms are then its figures, `estimate_frames` the epipolar one.
    pub bundle_adjustment: Option<BundleOffset>,
}

/// A camera's time offset as the bundle adjustment estimated it.
///
/// Example: [the module's](crate::calibrate::sync#example).
#[derive(Clone, Debug, Serialize)]
pub struct BundleOffset {
    /// Where it started (the fraction of the epipolar estimate), frames.
    pub start_frames: f64,
    /// The continuous offset `τ` on top of `integer_frames`, frames.
    pub fraction_frames: f64,
    /// The epipolar estimate's σ, frames (a lower bound, module documentation).
    pub epipolar_sigma_frames: Option<f64>,
    /// σ of `τ` from the marginal covariance of the bundle adjustment, frames; `None` where
    /// the reduced system is singular.
    pub sigma_frames: Option<f64>,
}

/// What the time-offset stage found (`report.json` `sync`).
///
/// Example: [the module's](crate::calibrate::sync#example).
#[derive(Clone, Debug, Serialize)]
pub struct SyncReport {
    /// `none`, `frames` or `subframe`.
    pub mode: SyncMode,
    /// Largest offset searched, frames.
    pub max_offset_frames: usize,
    /// `local` or `exhaustive` ([`SyncSearch`]).
    pub search: SyncSearch,
    /// The frame rate of the ms figures, Hz.
    pub frame_rate_hz: f64,
    /// The reference camera (offset 0).
    pub reference: String,
    /// Every other camera, in order; a camera whose pair with the reference has too few
    /// correspondences is left out with a warning.
    pub cameras: Vec<CameraOffset>,
    /// Whether some stream looks offset from the reference (by whole frames, or by at least
    /// [`CONFIRM_FRACTION`] of a frame on the fine grid).
    pub looks_offset: bool,
    /// Wall time, s.
    pub time_s: f64,
    /// Per camera in rig order, the fraction the bundle adjustment starts from (`subframe`).
    #[serde(skip)]
    pub(crate) fractions: Vec<f64>,
}

/// Per camera and frame, the most confident person's keypoints that are above the threshold.
type Track = Vec<Option<Vec<Option<Vector2<f64>>>>>;

fn tracks(cameras: &[Vec<Vec<Person>>], tau: f64) -> Vec<Track> {
    cameras
        .iter()
        .map(|c| {
            c.iter()
                .map(|people| {
                    most_confident(people, tau).map(|p| {
                        people[p]
                            .keypoints
                            .iter()
                            .map(|k| k.is_confident(tau).then(|| k.pixel()))
                            .collect()
                    })
                })
                .collect()
        })
        .collect()
}

/// Catmull-Rom weights of the frames `i0 - 1, i0, i0 + 1, i0 + 2` at `i0 + a` (the cubic
/// Hermite spline whose tangents are the central differences).
fn catmull_rom(a: f64) -> [f64; 4] {
    let (a2, a3) = (a * a, a * a * a);
    [
        0.5 * (-a + 2.0 * a2 - a3),
        0.5 * (2.0 - 5.0 * a2 + 3.0 * a3),
        0.5 * (a + 4.0 * a2 - 3.0 * a3),
        0.5 * (-a2 + a3),
    ]
}

/// The weights of the frames around the fractional index `t` of a stream of `nf` frames, as
/// `(first frame, weights)`: the frame itself at an integer `t`, Catmull-Rom where the four
/// neighbours exist, linear at the ends; `None` outside the stream.
fn weights(t: f64, nf: usize) -> Option<(usize, Vec<f64>)> {
    if nf == 0 || !(0.0..=(nf - 1) as f64).contains(&t) {
        return None;
    }
    let i0 = t.floor() as usize;
    let a = t - i0 as f64;
    if a < 1e-9 {
        return Some((i0, vec![1.0]));
    }
    if i0 >= 1 && i0 + 2 < nf {
        return Some((i0 - 1, catmull_rom(a).to_vec()));
    }
    Some((i0, vec![1.0 - a, a]))
}

/// Where a camera's own frames lie among the frames of its track: every `step`-th from
/// `phase`, `frames` of them. A camera at the timeline's rate has step 1 and phase 0 (every
/// frame); one at half the rate of the timeline (every other frame empty) step 2.
#[derive(Clone, Copy, Debug)]
struct Lattice {
    step: usize,
    phase: usize,
    frames: usize,
}

impl Lattice {
    fn of(track: &Track) -> Self {
        let step = median_gap(track.iter().map(Option::is_some));
        let phase = track.iter().position(Option::is_some).unwrap_or(0) % step;
        let frames = track.len().saturating_sub(phase).div_ceil(step);
        Self {
            step,
            phase,
            frames,
        }
    }
}

/// The keypoint `j` of `track` at the fractional frame index `t` ([`weights`] over the
/// camera's own frames, its [`Lattice`]), with the factor `g = Σ w²` by which the
/// interpolation scales the detector's noise variance; `None` outside the stream or where a
/// frame it needs lacks the keypoint.
fn at(track: &Track, lattice: Lattice, t: f64, j: usize) -> Option<(Vector2<f64>, f64)> {
    let Lattice {
        step,
        phase,
        frames,
    } = lattice;
    let u = if step == 1 {
        t
    } else {
        (t - phase as f64) / step as f64
    };
    let (first, w) = weights(u, frames)?;
    let mut p = Vector2::zeros();
    for (i, wi) in w.iter().enumerate() {
        let k = phase + step * (first + i);
        p += track.get(k)?.as_ref()?.get(j).copied().flatten()? * *wi;
    }
    Some((p, w.iter().map(|w| w * w).sum()))
}

/// The cost `C(o)` of pairing camera 0's frame `k` with camera `c`'s frame `k - o`, and the
/// number of correspondences; `None` with fewer than `min_corr` or no `F`.
fn cost(
    reference: &Track,
    other: &Track,
    o: f64,
    tau_px: f64,
    min_corr: usize,
    seed: u64,
) -> Option<(f64, usize)> {
    let (mut x1, mut x2, mut g) = (Vec::new(), Vec::new(), Vec::new());
    // Every `stride`-th frame of the reference, for about `COST_CORRESPONDENCES` in all.
    let all: usize = reference
        .iter()
        .flatten()
        .map(|f| f.iter().flatten().count())
        .sum();
    let stride = all.div_ceil(COST_CORRESPONDENCES).max(1);
    let lattice = Lattice::of(other);
    for (k, f) in reference.iter().enumerate().step_by(stride) {
        let Some(f) = f else { continue };
        for (j, p) in f.iter().enumerate() {
            if let (Some(p), Some((q, gq))) = (p, at(other, lattice, k as f64 - o, j)) {
                x1.push(*p);
                x2.push(q);
                g.push(gq);
            }
        }
    }
    if x1.len() < min_corr.max(8) {
        return None;
    }
    let opts = RansacOptions {
        threshold: tau_px,
        seed,
        max_iterations: COST_RANSAC_ITERATIONS,
        ..RansacOptions::default()
    };
    let (f, _) = estimate_fundamental(&x1, &x2, &opts).ok()?;
    let tau2 = tau_px * tau_px;
    let sum: f64 = (0..x1.len())
        .map(|i| sampson_squared_weighted(&f, &x1[i], &x2[i], g[i]).min(tau2))
        .sum();
    Some((sum / x1.len() as f64, x1.len()))
}

/// The least-squares parabola `c0 + c1 x + c2 x²` through `(x, y)`, as `(vertex, c2)`;
/// `None` unless curved upwards.
fn parabola(points: &[(f64, f64)]) -> Option<(f64, f64)> {
    if points.len() < 3 {
        return None;
    }
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    let mut v = nalgebra::Vector3::<f64>::zeros();
    for &(x, y) in points {
        let row = nalgebra::Vector3::new(1.0, x, x * x);
        m += row * row.transpose();
        v += row * y;
    }
    let c = m.lu().solve(&v)?;
    (c[2] > 0.0 && c[2].is_finite()).then_some((-c[1] / (2.0 * c[2]), c[2]))
}

/// One camera's estimate against the reference.
fn estimate(
    reference: &Track,
    other: &Track,
    opts: &SyncOptions,
    max: usize,
    tau_px: f64,
    min_corr: usize,
    seed: u64,
) -> Option<(CameraOffset, f64)> {
    use rayon::prelude::*;
    let m = max as i64;
    let score = |os: Vec<i64>| -> Vec<(i64, Option<(f64, usize)>)> {
        os.into_par_iter()
            .map(|o| (o, cost(reference, other, o as f64, tau_px, min_corr, seed)))
            .collect()
    };
    // `cost` is a pure function of the offset, so scoring the integers in two batches gives
    // the exhaustive search's costs exactly.
    let mut costs = score((-1..=1).filter(|o: &i64| o.abs() <= m).collect());
    let settled = opts.search == SyncSearch::Local && {
        let at = |o: i64| costs.iter().find(|c| c.0 == o).and_then(|c| c.1);
        match (at(-1), at(0), at(1)) {
            (Some(a), Some((z, n)), Some(b)) => settled_at_zero(a.0, z, b.0, n),
            _ => false,
        }
    };
    if !settled {
        costs.extend(score((-m..=m).filter(|o| o.abs() > 1).collect()));
        costs.sort_by_key(|c| c.0);
    }
    let offsets_scored = costs.len();
    let of = |o: i64| costs.iter().find(|c| c.0 == o).and_then(|c| c.1);
    let (zero, _) = of(0)?;
    let (best, (best_cost, best_n)) = costs
        .iter()
        .filter_map(|&(o, c)| c.map(|c| (o, c)))
        .min_by(|a, b| a.1.0.total_cmp(&b.1.0).then(a.0.abs().cmp(&b.0.abs())))?;
    let near = |centre: i64| -> Vec<(f64, f64)> {
        (centre - 1..=centre + 1)
            .filter_map(|o| of(o).map(|c| ((o - centre) as f64, c.0)))
            .collect()
    };
    let fraction_at_zero = parabola(&near(0))
        .map(|(x, _)| x)
        .filter(|x| x.abs() <= 1.5);
    // The least cost two or more frames from the best (infinite where none was scored).
    let rival = costs
        .iter()
        .filter(|c| (c.0 - best).abs() >= 2)
        .filter_map(|c| c.1.map(|x| x.0))
        .fold(f64::INFINITY, f64::min);
    // The integer offset is kept only when it beats offset 0 clearly, and the offsets as a
    // whole ([`identified`]).
    let beats_zero = best != 0 && zero > OFFSET_COST_RATIO * best_cost;
    let integer = if beats_zero && identified(best_cost, rival) {
        best
    } else {
        0
    };
    // The fine grid: in `subframe` mode, and to confirm a fraction that the integer costs
    // suggest (their parabola alone warned on the synchronized Pose2Sim demo, 0.30 frames,
    // where the grid finds 0.014).
    let suspicious = integer == 0 && fraction_at_zero.is_some_and(|x| x.abs() >= WARN_FRACTION);
    let (estimate_frames, curvature, n, at_min) = if opts.mode == SyncMode::Subframe || suspicious {
        let grid: Vec<(f64, f64, usize)> = (-10..=10)
            .into_par_iter()
            .filter_map(|d| {
                let o = integer as f64 + d as f64 * 0.1;
                cost(reference, other, o, tau_px, min_corr, seed).map(|(c, n)| (o, c, n))
            })
            .collect();
        let lowest = grid.iter().min_by(|a, b| a.1.total_cmp(&b.1))?;
        let window: Vec<(f64, f64)> = grid
            .iter()
            .filter(|g| (g.0 - lowest.0).abs() <= 0.35)
            .map(|g| (g.0 - lowest.0, g.1))
            .collect();
        match parabola(&window) {
            Some((x, a)) if x.abs() <= 0.35 => (lowest.0 + x, Some(a), lowest.2, lowest.1),
            _ => (lowest.0, None, lowest.2, lowest.1),
        }
    } else {
        let (at_int, n_int) = of(integer).unwrap_or((best_cost, best_n));
        let a = parabola(&near(integer)).map(|(_, a)| a);
        (integer as f64, a, n_int, at_int)
    };
    let sigma = curvature.map(|a| (at_min / (n as f64 * a)).sqrt());
    let ms = 1000.0 / opts.frame_rate_hz;
    let applied = match opts.mode {
        SyncMode::None => 0.0,
        SyncMode::Frames => integer as f64,
        SyncMode::Subframe => estimate_frames,
    };
    // The whole frames re-indexed; in `subframe` mode the fraction goes to the bundle
    // adjustment.
    let integer_frames = match opts.mode {
        SyncMode::None => 0.0,
        SyncMode::Frames => integer as f64,
        SyncMode::Subframe => estimate_frames.round(),
    };
    Some((
        CameraOffset {
            camera: String::new(),
            offset_frames: applied,
            offset_ms: applied * ms,
            estimate_frames,
            sigma_frames: sigma,
            sigma_ms: sigma.map(|s| s * ms),
            fraction_at_zero_frames: fraction_at_zero,
            cost_at_zero_px2: zero,
            cost_at_best_px2: best_cost,
            cost_rival_px2: rival.is_finite().then_some(rival),
            unidentified_frames: (beats_zero && integer == 0).then_some(best),
            correspondences: n,
            integer_frames,
            offsets_scored,
            bundle_adjustment: None,
        },
        integer as f64,
    ))
}

/// The detections with camera `c`'s frames moved by `offsets[c]` onto camera 0's clock:
/// camera `c`'s new frame `k` is its frame `k - o_c`, interpolated for a fractional offset
/// (`weights`: Catmull-Rom, linear at the ends; each person of a frame followed into the
/// neighbouring frames as the nearest person there, a keypoint kept where every frame it
/// needs has it); frames outside its stream have nobody.
///
/// `sources`, when given, are the frames the fractions are interpolated from, per camera
/// (the [`cleaned`] frames); whole offsets always re-index the detections themselves.
///
/// Example: [the module's](crate::calibrate::sync#example).
pub fn shifted(
    det: &Detections,
    offsets: &[f64],
    sources: Option<&[Vec<Vec<Person>>]>,
    tau: f64,
) -> Detections {
    let mut out = det.clone();
    for (c, (cam, &o)) in out.cameras.iter_mut().zip(offsets).enumerate() {
        if o == 0.0 {
            continue;
        }
        let old = &det.cameras[c].frames;
        let src = sources
            .and_then(|s| s.get(c))
            .map_or(old.as_slice(), |s| s.as_slice());
        let nf = old.len();
        let frames = (0..nf)
            .map(|k| {
                let Some((first, w)) = weights(k as f64 - o, nf) else {
                    return Vec::new();
                };
                if w.len() == 1 {
                    return old[first].clone();
                }
                // The frame just before the instant is the anchor (index 1 of four, 0 of two).
                let anchor = if w.len() == 4 { first + 1 } else { first };
                src[anchor]
                    .iter()
                    .map(|p| interpolate(src, first, &w, anchor, p, tau))
                    .collect()
            })
            .collect();
        cam.frames = frames;
    }
    out
}

/// The person of `people` nearest `p` (mean distance over keypoints confident in both).
fn nearest<'a>(p: &Person, people: &'a [Person], tau: f64) -> Option<&'a Person> {
    people
        .iter()
        .filter_map(|q| {
            let (mut s, mut n) = (0.0, 0usize);
            for (a, b) in p.keypoints.iter().zip(&q.keypoints) {
                if a.is_confident(tau) && b.is_confident(tau) {
                    s += (a.pixel() - b.pixel()).norm();
                    n += 1;
                }
            }
            (n > 0).then_some((q, s / n as f64))
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(q, _)| q)
}

/// Person `p` of frame `anchor` followed into frames `first .. first + len` as the nearest
/// person of each frame to its neighbour's, outwards from the anchor.
fn follow<'a>(
    frames: &'a [Vec<Person>],
    first: usize,
    len: usize,
    anchor: usize,
    p: &'a Person,
    tau: f64,
) -> Vec<Option<&'a Person>> {
    let at: Vec<usize> = (first..first + len).collect();
    follow_at(frames, &at, anchor - first, p, tau)
}

/// [`follow`] through the frames `at` (increasing), `p` being in frame `at[anchor]`.
fn follow_at<'a>(
    frames: &'a [Vec<Person>],
    at: &[usize],
    anchor: usize,
    p: &'a Person,
    tau: f64,
) -> Vec<Option<&'a Person>> {
    let mut chain: Vec<Option<&Person>> = vec![None; at.len()];
    chain[anchor] = Some(p);
    for i in anchor + 1..at.len() {
        chain[i] = chain[i - 1].and_then(|q| nearest(q, &frames[at[i]], tau));
    }
    for i in (0..anchor).rev() {
        chain[i] = chain[i + 1].and_then(|q| nearest(q, &frames[at[i]], tau));
    }
    chain
}

/// The step between a camera's own frames on the frames it is given: the median gap between
/// consecutive frames that hold a person (1 for a camera at the timeline's rate, 2 for a
/// 30 Hz camera on a 60 Hz timeline, whose every other frame is empty; 1 with fewer than two
/// such frames).
///
/// Example: [the module's](crate::calibrate::sync#example).
pub fn frame_step(frames: &[Vec<Person>]) -> usize {
    median_gap(frames.iter().map(|f| !f.is_empty()))
}

/// The median gap between the `true`s of `held` (1 with fewer than two).
fn median_gap(held: impl Iterator<Item = bool>) -> usize {
    let held: Vec<usize> = held
        .enumerate()
        .filter_map(|(k, h)| h.then_some(k))
        .collect();
    let mut gaps: Vec<usize> = held.windows(2).map(|w| w[1] - w[0]).collect();
    if gaps.is_empty() {
        return 1;
    }
    gaps.sort_unstable();
    gaps[gaps.len() / 2].max(1)
}

/// A keypoint further than this fraction of the image diagonal from the per-axis median of
/// its five frames `k - 2 ..= k + 2` is taken as an outlier by [`cleaned`] (29 px at
/// 1280 x 720; a walking person's foot moves about that far per frame at 30 Hz, and the median
/// of a monotone motion is its middle frame).
///
/// Example: [the module's](crate::calibrate::sync#example).
pub const TEMPORAL_OUTLIER_FRACTION: f64 = 0.02;

/// The frames of one camera with every keypoint that is far from the median of its five
/// frames ([`TEMPORAL_OUTLIER_FRACTION`] of `diag`) given confidence 0. Interpolation spreads
/// one outlier over the four frames of its spline; without this, a fractional offset would
/// look worse than a whole one by the outliers alone. The five frames are the camera's own:
/// `k - 2g ..= k + 2g` in steps of its [`frame_step`] `g`, so that a camera slower than the
/// timeline it is given (every other frame empty) is cleaned as one at the timeline's rate is.
///
/// Example: [the module's](crate::calibrate::sync#example).
pub fn cleaned(frames: &[Vec<Person>], diag: f64, tau: f64) -> Vec<Vec<Person>> {
    let nf = frames.len();
    let thr = TEMPORAL_OUTLIER_FRACTION * diag;
    let g = frame_step(frames);
    (0..nf)
        .map(|k| {
            let at: Vec<usize> = (-2isize..=2)
                .filter_map(|i| k.checked_add_signed(i * g as isize))
                .filter(|&f| f < nf)
                .collect();
            let anchor = at.iter().position(|&f| f == k).unwrap_or(0);
            frames[k]
                .iter()
                .map(|p| {
                    let chain = follow_at(frames, &at, anchor, p, tau);
                    let mut out = p.clone();
                    for (j, kp) in out.keypoints.iter_mut().enumerate() {
                        if !kp.is_confident(tau) {
                            continue;
                        }
                        let (mut xs, mut ys) = (Vec::new(), Vec::new());
                        for q in chain.iter().flatten() {
                            if let Some(v) = q.keypoints.get(j).filter(|v| v.is_confident(tau)) {
                                xs.push(v.x);
                                ys.push(v.y);
                            }
                        }
                        if xs.len() < 3 {
                            continue;
                        }
                        let med = |v: &mut Vec<f64>| {
                            v.sort_by(f64::total_cmp);
                            v[v.len() / 2]
                        };
                        let (mx, my) = (med(&mut xs), med(&mut ys));
                        if (kp.x - mx).hypot(kp.y - my) > thr {
                            kp.confidence = 0.0;
                        }
                    }
                    out
                })
                .collect()
        })
        .collect()
}

/// Person `p` of frame `anchor` interpolated with weights `w` over the frames from `first`,
/// followed into each neighbouring frame as its nearest person there ([`follow`]).
fn interpolate(
    frames: &[Vec<Person>],
    first: usize,
    w: &[f64],
    anchor: usize,
    p: &Person,
    tau: f64,
) -> Person {
    let chain = follow(frames, first, w.len(), anchor, p, tau);
    let keypoints = p
        .keypoints
        .iter()
        .enumerate()
        .map(|(j, k0)| {
            let mut out = Keypoint {
                x: 0.0,
                y: 0.0,
                confidence: f64::INFINITY,
            };
            for (q, wi) in chain.iter().zip(w) {
                match q
                    .and_then(|q| q.keypoints.get(j))
                    .filter(|k| k.is_confident(tau))
                {
                    Some(k) => {
                        out.x += wi * k.x;
                        out.y += wi * k.y;
                        out.confidence = out.confidence.min(k.confidence);
                    }
                    None => {
                        return Keypoint {
                            confidence: 0.0,
                            ..*k0
                        };
                    }
                }
            }
            out
        })
        .collect();
    Person { keypoints }
}

/// The stage before the eight: estimates each camera's offset against camera 0 (every mode;
/// with [`SyncMode::None`] as a check), writes `report.sync` and its warnings, and returns the
/// re-indexed detections when an offset is applied (`None` when every offset is 0).
///
/// Errors (a diagnosis, exit 3) with [`SyncMode::None`] when a stream looks offset by whole
/// frames: every later stage would fit a rig to mismatched instants.
///
/// Example: [the module's](crate::calibrate::sync#example).
pub fn stage(
    det: &Detections,
    opts: &super::pipeline::CalibrateOptions,
    report: &mut super::pipeline::CalibrationReport,
) -> Result<Option<Detections>> {
    let start = std::time::Instant::now();
    let so = &opts.sync;
    let n = det.num_cameras();
    let nf = det.frames.len();
    let max = so.max_offset_frames.min(nf / 3);
    let names = report.cameras.clone();
    let name = |c: usize| names.get(c).cloned().unwrap_or_default();
    let mut rep = SyncReport {
        mode: so.mode,
        max_offset_frames: max,
        search: so.search,
        frame_rate_hz: so.frame_rate_hz,
        reference: name(0),
        cameras: Vec::new(),
        looks_offset: false,
        time_s: 0.0,
        fractions: vec![0.0; n],
    };
    if max == 0 {
        report.warnings.push(format!(
            "sync: {nf} frames are too few to search time offsets; the streams are taken as \
             synchronized"
        ));
        rep.time_s = start.elapsed().as_secs_f64();
        report.sync = Some(rep);
        return Ok(None);
    }
    let diag: Vec<f64> = opts
        .image_sizes
        .iter()
        .map(|s| (s[0] * s[0] + s[1] * s[1]).sqrt())
        .collect();
    // Temporal outliers out first, in every camera alike, so that no offset gains from them.
    let clean: Vec<Vec<Vec<Person>>> = det
        .cameras
        .iter()
        .zip(&diag)
        .map(|(c, d)| cleaned(&c.frames, *d, opts.confidence))
        .collect();
    let tr = tracks(&clean, opts.confidence);
    let mut offsets = vec![0.0; n];
    let mut whole = Vec::new();
    for c in 1..n {
        let tau_px = opts
            .sampson_threshold_px
            .unwrap_or(0.006 * 0.5 * (diag[0] + diag[c]));
        let Some((mut e, integer)) = estimate(
            &tr[0],
            &tr[c],
            so,
            max,
            tau_px,
            opts.min_correspondences,
            opts.seed,
        ) else {
            report.warnings.push(format!(
                "sync: {} - {}: too few correspondences to estimate a time offset; {} is \
                 taken as synchronized with {}",
                name(0),
                name(c),
                name(c),
                name(0)
            ));
            continue;
        };
        e.camera = name(c);
        let fraction = (integer == 0.0 && e.estimate_frames.abs() >= CONFIRM_FRACTION)
            .then_some(e.estimate_frames);
        if integer != 0.0 {
            rep.looks_offset = true;
            whole.push(format!(
                "{} looks {integer:+} frames off {} (mean truncated squared Sampson distance \
                 {:.1} px² at offset 0, {:.1} px² at {integer:+})",
                e.camera,
                name(0),
                e.cost_at_zero_px2,
                e.cost_at_best_px2
            ));
        } else if let Some(o) = e.unidentified_frames {
            report.warnings.push(format!(
                "sync: {} - {}: the epipolar cost hardly depends on the time offset (least \
                 {:.1} px² at {o:+} frames, and {:.1} px² two or more frames from it, over \
                 ±{max} frames; {:.1} px² at 0): the motion does not tell the instants apart, \
                 and {} is taken as synchronized with {}",
                name(0),
                e.camera,
                e.cost_at_best_px2,
                e.cost_rival_px2.unwrap_or(f64::NAN),
                e.cost_at_zero_px2,
                e.camera,
                name(0)
            ));
        } else if let Some(x) = fraction {
            rep.looks_offset = true;
            if so.mode != SyncMode::Subframe {
                report.warnings.push(format!(
                    "sync: {}'s stream looks {x:+.2} frames off {} (the epipolar cost is \
                     lowest there): run with --sync subframe",
                    e.camera,
                    name(0)
                ));
            }
        }
        offsets[c] = e.integer_frames;
        rep.fractions[c] = e.offset_frames - e.integer_frames;
        rep.cameras.push(e);
    }
    rep.time_s = start.elapsed().as_secs_f64();
    report.sync = Some(rep);
    if !whole.is_empty() {
        if so.mode == SyncMode::None {
            return Err(Error::Degenerate(format!(
                "the streams look offset in time: {}; a rig fitted to mismatched instants is \
                 wrong: run with --sync frames (or subframe), or --max-offset to widen the search",
                whole.join("; ")
            )));
        }
        report
            .warnings
            .push(format!("sync: offsets applied: {}", whole.join("; ")));
    }
    if offsets.iter().all(|o| *o == 0.0) {
        return Ok(None);
    }
    Ok(Some(shifted(
        det,
        &offsets,
        Some(clean.as_slice()),
        opts.confidence,
    )))
}

/// The bundle adjustment's time offsets in `subframe` mode, starting at the fractions the
/// stage left ([`SyncReport`]); `None` in the other modes. The refinement frees them from its
/// final pass on: free (or merely applied) from the first pass, where the rough rig
/// triangulates some joints far off and their velocities with them, they left the
/// synchronized webcam scene's rig at a worst focal error of 10.7% (held at the epipolar
/// fractions) or ran a focal length to 7934 px (free), where the first two passes without
/// them give 2.3%.
///
/// Example: [the module's](crate::calibrate::sync#example).
pub fn bundle_offsets(
    report: &super::pipeline::CalibrationReport,
) -> Option<crate::solve::TimeOffsetOptions> {
    let rep = report
        .sync
        .as_ref()
        .filter(|r| r.mode == SyncMode::Subframe)?;
    let mut t = crate::solve::TimeOffsetOptions::zeros(rep.fractions.len());
    for (o, f) in t.initial_frames.iter_mut().zip(&rep.fractions).skip(1) {
        *o = f.clamp(-t.max_abs_frames, t.max_abs_frames);
    }
    (t.initial_frames.len() >= 2).then_some(t)
}

/// The next pass starts from the offsets `refined` reached.
///
/// Example: [the module's](crate::calibrate::sync#example).
pub fn carry(opts: &mut crate::solve::RefineOptions, refined: &crate::solve::Refinement) {
    if let Some(t) = opts.problem.time_offsets.as_mut() {
        if refined.time_offsets.len() == t.initial_frames.len() {
            t.initial_frames.clone_from(&refined.time_offsets);
        }
    }
}

/// Writes the bundle adjustment's offsets into `report.sync` (`subframe` mode): each
/// camera's `offset_frames` becomes `integer_frames + τ`, its σ the covariance's, in frames
/// and ms; a warning where an offset is not determined.
///
/// Example: [the module's](crate::calibrate::sync#example).
pub fn settle(report: &mut super::pipeline::CalibrationReport, refined: &crate::solve::Refinement) {
    let Some(rep) = report.sync.as_mut() else {
        return;
    };
    if rep.mode != SyncMode::Subframe || refined.time_offsets.len() != report.cameras.len() {
        return;
    }
    let ms = 1000.0 / rep.frame_rate_hz;
    let sigmas = refined.report.uncertainty.as_ref();
    for e in rep.cameras.iter_mut() {
        let Some(c) = report.cameras.iter().position(|n| *n == e.camera) else {
            continue;
        };
        let tau = refined.time_offsets[c];
        let sigma = sigmas
            .and_then(|u| u.cameras.get(c))
            .and_then(|u| u.time_offset_frames);
        e.bundle_adjustment = Some(BundleOffset {
            start_frames: rep.fractions[c],
            fraction_frames: tau,
            epipolar_sigma_frames: e.sigma_frames,
            sigma_frames: sigma,
        });
        e.offset_frames = e.integer_frames + tau;
        e.offset_ms = e.offset_frames * ms;
        e.sigma_frames = sigma;
        e.sigma_ms = sigma.map(|s| s * ms);
        if sigma.is_none() {
            report.warnings.push(format!(
                "sync: {}'s time offset is not determined by the bundle adjustment (the joints \
                 barely move?); {:+.2} frames is its value, without σ",
                e.camera, e.offset_frames
            ));
        }
    }
}
