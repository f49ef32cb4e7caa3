//! How well a calibration explains a set of 2D detections: the library side of `gcpose check`.
//!
//! For a rig and the detections of its cameras (matched by position), with a confidence
//! threshold `τ` (default 0.3; a keypoint is used when its confidence is `> τ`):
//!
//! - **Subject selection** ([`select_subjects`]): one person per camera and frame, the one most
//!   consistent with the other views (rule below).
//! - **Per pair** `(c, d)`, `c < d`: the median Sampson distance (Hartley & Zisserman eq. 11.9,
//!   [`fundamental::sampson`]) in px of every joint confident in both views, over all frames,
//!   on pixels undistorted with each camera's distortion ([`Camera::undistort_pixel`]), with
//!   `F = K_d^-T [t]x R K_c^-1` from the calibration ([`fundamental::from_calibrated`]).
//! - **Per camera**: each joint of each frame is DLT-triangulated ([`dlt::triangulate_dlt`],
//!   unweighted) from the undistorted pixels of every view where it is confident, when there
//!   are at least two; it is reprojected into each of those views with [`Camera::project`]
//!   (distortion included) and the Euclidean distance to the raw detection is one observation.
//!   The camera's figure is the median over its observations.
//! - The GB-2, GB-3 and GB-4 means (paper eqs. 16-25) over all pairs, triples and quadruples:
//!   see [`CheckReport::gb2_mean`].
//!
//! Medians are those of numpy: the middle value, or the mean of the two middle values.
//!
//! ## The subject-selection rule
//!
//! In each frame, for each camera `d`, the *anchor* is the most confident person of `d`
//! ([`openpose::most_confident`]: largest mean over keypoints of `c·[c > τ]`, first on ties;
//! none when nobody has a confident keypoint). Then for each camera `c`:
//! - no person: no subject; one person: that person;
//! - several people: each candidate `p` is scored by the median Sampson distance, over every
//!   other camera `d ≠ c` that has an anchor `a_d` and every joint confident in both `p` and
//!   `a_d`, between `p`'s and `a_d`'s undistorted pixels (with `F` of the pair). A candidate
//!   with fewer than [`MIN_SELECTION_CORRESPONDENCES`] such joints scores `+∞`. The subject is
//!   the candidate with the smallest score (the first on ties); when every score is `+∞` it is
//!   the anchor of `c`.
//!
//! The rule is not iterative: it compares with the other cameras' anchors, not with their
//! selected subjects, so the result does not depend on the camera order.
//! `scripts/reference_check.py` implements the same rule.
//!
//! # Example
//!
//! A synthetic capture with a second person in view: the exact rig explains the subject's
//! detections to about the noise, and the subject is picked out in every view.
//!
//! ```
//! use gcpose::check::{
//!     CameraCheck, CheckOptions, CheckReport, CheckSettings, MIN_SELECTION_CORRESPONDENCES, PairCheck, check,
//!     median, select_subjects, select_subjects_from, subject_grid,
//! };
//! use gcpose::io::openpose::{CameraDetections, Detections};
//! use gcpose::layout::Layout;
//! use gcpose::rigs::spec::RigSpec;
//! use gcpose::synth::capture::{CaptureOptions, capture, openpose_person};
//! use gcpose::synth::noise::NoiseOptions;
//!
//! let noise = NoiseOptions { sigma_px: 1.0, second_person: true, ..NoiseOptions::ideal() };
//! let cap = capture(&CaptureOptions {
//!     rig: RigSpec::Ring(4),
//!     motion: "data/mocap/cmu/01_01_first360.bvh".into(),
//!     unit: gcpose::motion::CMU_UNIT_METRES,
//!     layout: Layout::Coco17,
//!     frames: 6,
//!     fps: Some(10.0),
//!     noise,
//!     seed: 3,
//!     k1: None,
//!     k2: None,
//!     time_offsets: None,
//! })?;
//! // Every view holds the second person (less confident) first, then the subject.
//! let mut det: Detections = cap.subject_detections(Layout::Coco17);
//! for (c, cam) in det.cameras.iter_mut().enumerate() {
//!     let cam: &mut CameraDetections = cam;
//!     for (f, people) in cam.frames.iter_mut().enumerate() {
//!         let mut second = openpose_person(cap.views[f][c].second_person.as_ref().expect("a second person"));
//!         second.keypoints.iter_mut().for_each(|k| k.confidence *= 0.5);
//!         people.insert(0, second);
//!     }
//! }
//! let opts = CheckOptions::default();
//! opts.validate()?;
//! assert!(CheckOptions { confidence: 1.0 }.validate().is_err());
//! let subjects = select_subjects(&cap.rig, &det, opts.confidence)?;
//! assert!(subjects.iter().flatten().all(|s| *s == Some(1)));
//! assert_eq!(select_subjects_from(&cap.rig, &det, opts.confidence, &subjects)?, subjects);
//! let grid = subject_grid(&det, &subjects);
//! assert_eq!((grid.len(), grid[0].len(), grid[0][0].len()), (4, 6, 17));
//!
//! let report: CheckReport = check(&cap.rig, &det, &opts)?;
//! let settings: &CheckSettings = &report.settings;
//! assert_eq!(settings.min_selection_correspondences, MIN_SELECTION_CORRESPONDENCES);
//! let cam: &CameraCheck = &report.cameras[0];
//! assert_eq!((cam.frames_with_subject, cam.frames_with_several_people), (6, 6));
//! let pair: &PairCheck = &report.pairs[0];
//! assert_eq!((report.pairs.len(), pair.indices), (6, [0, 1]));
//! assert!(report.median_reprojection_px.unwrap() < 2.0 && report.median_sampson_px.unwrap() < 2.0);
//! assert!(report.gb4_mean.is_some() && report.frames_used == 6);
//! // numpy's median: the mean of the two middle values.
//! assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), Some(2.5));
//! assert_eq!(median(&mut []), None);
//! # Ok::<(), gcpose::Error>(())
//! ```

use crate::camera::{Camera, Rig};
use crate::gc;
use crate::geometry::fundamental;
use crate::io::openpose::{self, Detections};
use crate::triangulation::dlt;
use crate::{Error, Result};
use nalgebra::{Matrix3, Vector2};
use serde::Serialize;

/// A candidate needs at least this many joints shared with the other views' anchors for its
/// consistency score to count (with one or two, a wrong person can match by chance).
///
/// Example: [the module's](crate::check#example).
pub const MIN_SELECTION_CORRESPONDENCES: usize = 3;

/// Options of [`check`].
///
/// Example: [the module's](crate::check#example).
#[derive(Clone, Debug, PartialEq)]
pub struct CheckOptions {
    /// A keypoint is used when its confidence is strictly above this. Default 0.3.
    pub confidence: f64,
}

impl Default for CheckOptions {
    fn default() -> Self {
        Self { confidence: 0.3 }
    }
}

impl CheckOptions {
    /// The threshold must be finite and in `[0, 1)`.
    ///
    /// Example: [the module's](crate::check#example).
    pub fn validate(&self) -> Result<()> {
        if self.confidence.is_finite() && (0.0..1.0).contains(&self.confidence) {
            Ok(())
        } else {
            Err(Error::Invalid(format!(
                "confidence threshold {} must be in [0, 1)",
                self.confidence
            )))
        }
    }
}

/// The settings a report was computed with (so that a fixture can be compared like for like).
///
/// Example: [the module's](crate::check#example).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CheckSettings {
    /// Keypoints are used when their confidence is above this.
    pub confidence_threshold: f64,
    /// The keypoint layout given, if any.
    pub layout: Option<String>,
    /// Keypoints per person.
    pub num_keypoints: usize,
    /// The subject-selection rule (see the module documentation).
    pub person_selection: String,
    /// [`MIN_SELECTION_CORRESPONDENCES`].
    pub min_selection_correspondences: usize,
    /// How joints were triangulated.
    pub triangulation: String,
}

/// Figures of one camera.
///
/// Example: [the module's](crate::check#example).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CameraCheck {
    /// The calibration's camera name.
    pub name: String,
    /// The keypoint folder matched to it.
    pub keypoint_folder: String,
    /// Frames in which the camera has a subject.
    pub frames_with_subject: usize,
    /// Frames in which the camera holds more than one person.
    pub frames_with_several_people: usize,
    /// Subject keypoints with confidence above the threshold.
    pub observations: usize,
    /// Of those, the ones in a triangulated joint (reprojection observations).
    pub reprojected: usize,
    /// Median reprojection error of the triangulated joints, px (`None` without observation).
    pub median_reprojection_px: Option<f64>,
}

/// Figures of one camera pair.
///
/// Example: [the module's](crate::check#example).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PairCheck {
    /// The two cameras' names, first the lower index.
    pub cameras: [String; 2],
    /// Their indices in the rig.
    pub indices: [usize; 2],
    /// Joints confident in both views, over all frames.
    pub correspondences: usize,
    /// Median Sampson distance, px (`None` without correspondence).
    pub median_sampson_px: Option<f64>,
}

/// The result of [`check`].
///
/// Example: [the module's](crate::check#example).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CheckReport {
    /// The settings used.
    pub settings: CheckSettings,
    /// Per camera, in rig order.
    pub cameras: Vec<CameraCheck>,
    /// Per pair `(c, d)`, `c < d`, in lexicographic order.
    pub pairs: Vec<PairCheck>,
    /// Median reprojection error over every observation of every camera, px.
    pub median_reprojection_px: Option<f64>,
    /// Median Sampson distance over every correspondence of every pair, px.
    pub median_sampson_px: Option<f64>,
    /// Mean per-joint GB-2 loss `(m2^T F m1)² / ||F||²` (paper eq. 16, without the determinant
    /// term, which vanishes for cameras) over all camera pairs and the subject's confident
    /// joints, in the normalized image coordinates of [`crate::gc::view`]; `None` when no joint
    /// is seen by a pair.
    pub gb2_mean: Option<f64>,
    /// Mean per-joint GB-3 loss `||M3 m||² / ||M3||_F²` (paper eq. 20) over all camera triples
    /// and the joints seen by all three, normalized coordinates; `None` with fewer than three
    /// cameras.
    pub gb3_mean: Option<f64>,
    /// Mean per-joint GB-4 loss `||M4 m||² / ||M4||_F²` (paper eq. 24) over all camera
    /// quadruples and the joints seen by all four, normalized coordinates; `None` with fewer
    /// than four cameras.
    pub gb4_mean: Option<f64>,
    /// Frames that every camera has (the frames used).
    pub frames_used: usize,
    /// Frames that some camera lacks (left out).
    pub frames_dropped: usize,
    /// Subject keypoints with confidence above the threshold, all cameras.
    pub observations: usize,
    /// Joints triangulated (frames × joints seen confidently by at least two cameras, for which
    /// DLT gave a finite point).
    pub triangulated_joints: usize,
    /// Human-readable notes and warnings (dropped frames, empty pairs, failures).
    pub notes: Vec<String>,
}

/// Per camera, frame, person and keypoint: the undistorted pixel when the keypoint is
/// confident and its distortion can be inverted.
type Undistorted = Vec<Vec<Vec<Vec<Option<Vector2<f64>>>>>>;

fn undistort_all(rig: &Rig, detections: &Detections, threshold: f64) -> Undistorted {
    rig.cameras
        .iter()
        .zip(&detections.cameras)
        .map(|(cam, det)| {
            det.frames
                .iter()
                .map(|people| {
                    people
                        .iter()
                        .map(|p| {
                            p.keypoints
                                .iter()
                                .map(|k| {
                                    k.is_confident(threshold)
                                        .then(|| cam.undistort_pixel(&k.pixel()))
                                        .flatten()
                                })
                                .collect()
                        })
                        .collect()
                })
                .collect()
        })
        .collect()
}

/// `F[c][d]` with `x_d^T F x_c = 0` for every ordered pair (`c == d` left zero).
fn fundamentals(rig: &Rig) -> Vec<Vec<Matrix3<f64>>> {
    let cams = &rig.cameras;
    cams.iter()
        .enumerate()
        .map(|(c, a)| {
            cams.iter()
                .enumerate()
                .map(|(d, b)| {
                    if c == d {
                        Matrix3::zeros()
                    } else {
                        fundamental::from_calibrated(&a.intrinsics, &b.intrinsics, &a.pose, &b.pose)
                    }
                })
                .collect()
        })
        .collect()
}

/// numpy's median: the middle value or the mean of the two middle ones; `None` when empty.
/// Sorts `values` in place. The one median of the crate's reports.
///
/// Example: [the module's](crate::check#example).
pub fn median(values: &mut [f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    Some(if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    })
}

/// The rig and the detections fit together: as many cameras as folders, as many frames per
/// camera as frame numbers, `num_keypoints` keypoints per person.
fn check_shapes(rig: &Rig, detections: &Detections) -> Result<()> {
    if rig.len() != detections.num_cameras() {
        return Err(Error::Invalid(format!(
            "the calibration has {} cameras ({}) but the keypoints have {} camera folders ({}); \
             they are matched in order, so the counts must agree",
            rig.len(),
            rig.names().join(", "),
            detections.num_cameras(),
            detections.camera_names().join(", ")
        )));
    }
    // Detections built by hand (not by `read_folder`) may be inconsistent; every index below
    // relies on these shapes.
    detections.validate()
}

fn select_with(
    detections: &Detections,
    und: &Undistorted,
    f: &[Vec<Matrix3<f64>>],
    threshold: f64,
    current: Option<&[Vec<Option<usize>>]>,
) -> Vec<Vec<Option<usize>>> {
    let n_cams = detections.num_cameras();
    let mut out = vec![vec![None; detections.frames.len()]; n_cams];
    let mut errors: Vec<f64> = Vec::new();
    for fi in 0..detections.frames.len() {
        let anchors: Vec<Option<usize>> = detections
            .cameras
            .iter()
            .enumerate()
            .map(|(c, cam)| {
                current
                    .and_then(|s| s.get(c)?.get(fi).copied().flatten())
                    .filter(|&p| p < cam.frames[fi].len())
                    .or_else(|| openpose::most_confident(&cam.frames[fi], threshold))
            })
            .collect();
        for c in 0..n_cams {
            let people = &detections.cameras[c].frames[fi];
            out[c][fi] = match people.len() {
                0 => None,
                1 => Some(0),
                _ => {
                    let mut best: Option<(usize, f64)> = None;
                    for p in 0..people.len() {
                        errors.clear();
                        for (d, anchor) in anchors.iter().enumerate() {
                            let Some(a) = *anchor else { continue };
                            if d == c {
                                continue;
                            }
                            for (xc, xd) in und[c][fi][p].iter().zip(&und[d][fi][a]) {
                                if let (Some(xc), Some(xd)) = (xc, xd) {
                                    errors.push(fundamental::sampson(&f[c][d], xc, xd));
                                }
                            }
                        }
                        if errors.len() < MIN_SELECTION_CORRESPONDENCES {
                            continue;
                        }
                        let score = median(&mut errors).unwrap_or(f64::INFINITY);
                        if best.is_none_or(|(_, b)| score < b) {
                            best = Some((p, score));
                        }
                    }
                    best.map(|(p, _)| p).or(anchors[c])
                }
            };
        }
    }
    out
}

/// The subject of every camera and frame: `out[camera][frame]` indexes
/// `detections.cameras[camera].frames[frame]`, `None` when the camera sees nobody usable. The
/// rule is in the module documentation. Errors when the rig and the detections have different
/// numbers of cameras, or the detections are inconsistent (frame or keypoint counts).
///
/// Example: [the module's](crate::check#example).
pub fn select_subjects(
    rig: &Rig,
    detections: &Detections,
    threshold: f64,
) -> Result<Vec<Vec<Option<usize>>>> {
    select_in(rig, detections, threshold, None)
}

/// The chosen subjects' keypoints as the solver's input grid `[camera][frame][joint]`: the
/// keypoints of `subjects[camera][frame]` with a positive confidence, `None` elsewhere (no
/// subject, no such keypoint, or confidence 0). `subjects` as [`select_subjects`] returns it.
///
/// Example: [the module's](crate::check#example).
pub fn subject_grid(
    detections: &Detections,
    subjects: &[Vec<Option<usize>>],
) -> crate::solve::DetectionGrid {
    let joints = detections.num_keypoints;
    detections
        .cameras
        .iter()
        .zip(subjects)
        .map(|(cam, chosen)| {
            cam.frames
                .iter()
                .zip(chosen)
                .map(|(people, p)| {
                    let mut out = vec![None; joints];
                    if let Some(person) = p.and_then(|p| people.get(p)) {
                        for (o, k) in out.iter_mut().zip(&person.keypoints) {
                            if k.confidence > 0.0 {
                                *o = Some((Vector2::new(k.x, k.y), k.confidence));
                            }
                        }
                    }
                    out
                })
                .collect()
        })
        .collect()
}

/// [`select_subjects`], with each frame's candidates scored against the subjects `current`
/// holds in the other cameras instead of their most confident people (which, with two people
/// in view, can be the other person). A camera with no current subject in a frame falls back
/// to its most confident person there.
///
/// Example: [the module's](crate::check#example).
pub fn select_subjects_from(
    rig: &Rig,
    detections: &Detections,
    threshold: f64,
    current: &[Vec<Option<usize>>],
) -> Result<Vec<Vec<Option<usize>>>> {
    select_in(rig, detections, threshold, Some(current))
}

fn select_in(
    rig: &Rig,
    detections: &Detections,
    threshold: f64,
    current: Option<&[Vec<Option<usize>>]>,
) -> Result<Vec<Vec<Option<usize>>>> {
    check_shapes(rig, detections)?;
    let und = undistort_all(rig, detections, threshold);
    Ok(select_with(
        detections,
        &und,
        &fundamentals(rig),
        threshold,
        current,
    ))
}

/// Computes the [`CheckReport`] of a rig on detections (cameras matched by position; see the
/// module documentation for every figure). Errors on invalid options, camera counts that
/// disagree (calibration cameras and keypoint folders are matched by position, so fewer and
/// more are both errors) or inconsistent detections; missing data is reported as `None` figures and notes, not as an error.
///
/// # Examples
///
/// `examples/readme_library.rs` (run by `tests/readme_library.rs`) calibrates the Pose2Sim
/// demo and checks the rig on its detections:
///
/// ```no_run
/// use gcpose::prelude::*;
/// # fn main() -> Result<(), Box<dyn std::error::Error>> {
/// let det = read_folder("data/pose2sim-demo/pose".as_ref(), Some(Layout::Body25b))?;
/// let rig = gcpose::io::calibration::read("calibration.toml".as_ref())?;
/// let report = check(&rig, &det, &CheckOptions::default())?;
/// println!("median reprojection {:?} px", report.median_reprojection_px);
/// # Ok(()) }
/// ```
pub fn check(rig: &Rig, detections: &Detections, options: &CheckOptions) -> Result<CheckReport> {
    options.validate()?;
    check_shapes(rig, detections)?;
    rig.check_baselines()?;
    let tau = options.confidence;
    let n_cams = rig.len();
    let n_frames = detections.frames.len();
    let und = undistort_all(rig, detections, tau);
    let f = fundamentals(rig);
    let subjects = select_with(detections, &und, &f, tau, None);
    let mut notes = Vec::new();

    if !detections.dropped_frames.is_empty() {
        let shown: Vec<String> = detections
            .dropped_frames
            .iter()
            .take(10)
            .map(u64::to_string)
            .collect();
        let more = if detections.dropped_frames.len() > 10 {
            ", ..."
        } else {
            ""
        };
        notes.push(format!(
            "{} frames left out because not every camera has them (frames {}{more})",
            detections.dropped_frames.len(),
            shown.join(", ")
        ));
    }

    // Per pair Sampson distances.
    let mut pairs = Vec::new();
    let mut all_sampson = Vec::new();
    for c in 0..n_cams {
        for d in c + 1..n_cams {
            let mut errors = Vec::new();
            for fi in 0..n_frames {
                let (Some(sc), Some(sd)) = (subjects[c][fi], subjects[d][fi]) else {
                    continue;
                };
                for (xc, xd) in und[c][fi][sc].iter().zip(&und[d][fi][sd]) {
                    if let (Some(xc), Some(xd)) = (xc, xd) {
                        errors.push(fundamental::sampson(&f[c][d], xc, xd));
                    }
                }
            }
            all_sampson.extend_from_slice(&errors);
            let names = [rig.cameras[c].name.clone(), rig.cameras[d].name.clone()];
            if errors.is_empty() {
                notes.push(format!(
                    "warning: cameras {} and {} share no confident joint",
                    names[0], names[1]
                ));
            }
            pairs.push(PairCheck {
                cameras: names,
                indices: [c, d],
                correspondences: errors.len(),
                median_sampson_px: median(&mut errors),
            });
        }
    }

    // Triangulation and reprojection.
    let projections = rig.projection_matrices();
    let mut per_camera: Vec<Vec<f64>> = vec![Vec::new(); n_cams];
    let mut triangulated = 0;
    let mut failed = 0;
    let mut behind = 0;
    let (mut ps, mut xs, mut views) = (Vec::new(), Vec::new(), Vec::new());
    // Joint j is gathered across cameras (`und[c][fi][s][j]`), so an index loop is clearest.
    #[allow(clippy::needless_range_loop)]
    for fi in 0..n_frames {
        for j in 0..detections.num_keypoints {
            ps.clear();
            xs.clear();
            views.clear();
            for c in 0..n_cams {
                let Some(s) = subjects[c][fi] else { continue };
                if let Some(x) = und[c][fi][s][j] {
                    ps.push(projections[c]);
                    xs.push(x);
                    views.push((c, s));
                }
            }
            if views.len() < 2 {
                continue;
            }
            let Ok(point) = dlt::triangulate_dlt(&ps, &xs, None) else {
                failed += 1;
                continue;
            };
            triangulated += 1;
            if views
                .iter()
                .any(|&(c, _)| rig.cameras[c].depth(&point) <= 0.0)
            {
                behind += 1;
            }
            for &(c, s) in &views {
                let raw = detections.cameras[c].frames[fi][s].keypoints[j].pixel();
                let cam: &Camera = &rig.cameras[c];
                per_camera[c].push((cam.project(&point) - raw).norm());
            }
        }
    }
    if failed > 0 {
        notes.push(format!(
            "warning: {failed} joints seen by two or more cameras could not be triangulated (degenerate rays)"
        ));
    }
    if behind > 0 {
        notes.push(format!(
            "warning: {behind} triangulated joints lie behind at least one of their cameras (their errors are included)"
        ));
    }

    let mut cameras = Vec::with_capacity(n_cams);
    let mut observations = 0;
    for c in 0..n_cams {
        let det = &detections.cameras[c];
        let mut obs = 0;
        let mut with_subject = 0;
        for (fi, s) in subjects[c].iter().enumerate() {
            if let Some(s) = *s {
                with_subject += 1;
                obs += det.frames[fi][s].confident_count(tau);
            }
        }
        observations += obs;
        let several = det.frames.iter().filter(|p| p.len() > 1).count();
        if several > 0 {
            notes.push(format!(
                "{} ({}): {several} of {n_frames} frames hold several people; the subject is the one most consistent with the other views",
                rig.cameras[c].name, det.name
            ));
        }
        let reprojected = per_camera[c].len();
        if reprojected == 0 {
            notes.push(format!(
                "warning: camera {} has no triangulated observation",
                rig.cameras[c].name
            ));
        }
        cameras.push(CameraCheck {
            name: rig.cameras[c].name.clone(),
            keypoint_folder: det.name.clone(),
            frames_with_subject: with_subject,
            frames_with_several_people: several,
            observations: obs,
            reprojected,
            median_reprojection_px: median(&mut per_camera[c]),
        });
    }
    let mut all_reprojection: Vec<f64> = per_camera.concat();

    // GB-2 / GB-3 / GB-4: every (frame, keypoint) of the subject is one joint, seen by the
    // cameras where it is confident (undistorted pixels).
    let gb_pixels: Vec<Vec<Option<Vector2<f64>>>> = (0..n_cams)
        .map(|c| {
            (0..n_frames)
                .flat_map(|fi| (0..detections.num_keypoints).map(move |j| (fi, j)))
                .map(|(fi, j)| subjects[c][fi].and_then(|s| und[c][fi][s][j]))
                .collect()
        })
        .collect();
    let sizes: Vec<[f64; 2]> = rig.cameras.iter().map(|c| c.image_size).collect();
    let gb = gc::corrector::mean_gb_losses(&projections, &sizes, &gb_pixels)?;
    for (name, fam) in ["pairs", "triples", "quadruples"].iter().zip(&gb.families) {
        if fam.degenerate > 0 {
            notes.push(format!(
                "warning: {} camera {name} were degenerate for the GB residuals and left out",
                fam.degenerate
            ));
        }
    }

    Ok(CheckReport {
        settings: CheckSettings {
            confidence_threshold: tau,
            layout: detections.layout.map(|l| l.name().to_string()),
            num_keypoints: detections.num_keypoints,
            person_selection: "most consistent with the other views' most confident person \
                               (median Sampson distance); most confident when undetermined"
                .to_string(),
            min_selection_correspondences: MIN_SELECTION_CORRESPONDENCES,
            triangulation: "unweighted DLT on undistorted pixels, views with confidence above the threshold, at least 2"
                .to_string(),
        },
        cameras,
        pairs,
        median_reprojection_px: median(&mut all_reprojection),
        median_sampson_px: median(&mut all_sampson),
        gb2_mean: gb.gb2,
        gb3_mean: gb.gb3,
        gb4_mean: gb.gb4,
        frames_used: n_frames,
        frames_dropped: detections.dropped_frames.len(),
        observations,
        triangulated_joints: triangulated,
        notes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Distortion, Intrinsics, Pose};
    use crate::io::openpose::{CameraDetections, Keypoint, Person};
    use nalgebra::Vector3;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Four distorted cameras 50 degrees apart on a 4 m ring, looking at (0, 0, 1).
    fn rig() -> Rig {
        let cams = (0..4)
            .map(|i| {
                let a = 0.87 * i as f64;
                let eye = Vector3::new(4.0 * a.cos(), 4.0 * a.sin(), 1.5);
                let pose = Pose::look_at(&eye, &Vector3::new(0.0, 0.0, 1.0), &Vector3::z())
                    .expect("not parallel");
                let mut c = Camera::new(
                    format!("cam_{i}"),
                    Intrinsics::new(1600.0, 540.0, 960.0),
                    pose,
                    [1080.0, 1920.0],
                );
                c.distortion = Distortion::from_array(&[-0.05, 0.02, 1e-4, -2e-4, 0.0]);
                c
            })
            .collect();
        Rig::new(cams)
    }

    fn observe(cam: &Camera, points: &[Vector3<f64>], confidence: f64) -> Person {
        Person {
            keypoints: points
                .iter()
                .map(|x| {
                    let px = cam.project(x);
                    Keypoint {
                        x: px.x,
                        y: px.y,
                        confidence,
                    }
                })
                .collect(),
        }
    }

    /// `frames` random bodies of `joints` points near (0, 0, 1) seen by every camera.
    fn scene(rig: &Rig, rng: &mut ChaCha8Rng, frames: usize, joints: usize) -> Detections {
        let bodies: Vec<Vec<Vector3<f64>>> = (0..frames)
            .map(|_| {
                (0..joints)
                    .map(|_| {
                        Vector3::new(
                            rng.random_range(-0.4..0.4),
                            rng.random_range(-0.4..0.4),
                            rng.random_range(0.1..1.9),
                        )
                    })
                    .collect()
            })
            .collect();
        Detections {
            folder: "synthetic".into(),
            layout: None,
            num_keypoints: joints,
            frames: (0..frames as u64).collect(),
            dropped_frames: Vec::new(),
            cameras: rig
                .cameras
                .iter()
                .enumerate()
                .map(|(i, cam)| CameraDetections {
                    name: format!("cam{i}_json"),
                    folder: format!("synthetic/cam{i}_json").into(),
                    frames: bodies.iter().map(|b| vec![observe(cam, b, 0.8)]).collect(),
                })
                .collect(),
        }
    }

    #[test]
    fn exact_detections_give_zero_errors_and_full_counts() {
        let mut rng = ChaCha8Rng::seed_from_u64(0xc4ec_0001);
        let rig = rig();
        let det = scene(&rig, &mut rng, 5, 25);
        let r = check(&rig, &det, &CheckOptions::default()).expect("valid");
        assert_eq!(r.pairs.len(), 6);
        for p in &r.pairs {
            assert_eq!(p.correspondences, 125);
            assert!(p.median_sampson_px.expect("data") < 1e-6, "{p:?}");
        }
        for c in &r.cameras {
            assert_eq!(
                (c.observations, c.reprojected, c.frames_with_subject),
                (125, 125, 5)
            );
            assert!(c.median_reprojection_px.expect("data") < 1e-6, "{c:?}");
        }
        assert_eq!(
            (r.observations, r.triangulated_joints, r.frames_used),
            (500, 125, 5)
        );
        assert!(r.notes.is_empty(), "{:?}", r.notes);
        // Exact (distorted, then undistorted) detections: every GB family vanishes.
        for gb in [r.gb2_mean, r.gb3_mean, r.gb4_mean] {
            assert!(gb.expect("four cameras") < 1e-16, "{gb:?}");
        }
    }

    #[test]
    fn a_wrong_calibration_shows_in_every_figure() {
        let mut rng = ChaCha8Rng::seed_from_u64(0xc4ec_0002);
        let good = rig();
        let det = scene(&good, &mut rng, 5, 25);
        let mut bad = good.clone();
        // Tilt camera 2 by 1 degree about its x axis (a ~28 px vertical shift, across the
        // nearly horizontal epipolar lines of this ring; a pan would slide along them): its
        // pairs and its reprojection error grow, the pairs of untouched cameras stay exact.
        bad.cameras[2].pose = bad.cameras[2].pose.plus(
            &Vector3::new(1f64.to_radians(), 0.0, 0.0),
            &Vector3::zeros(),
        );
        let r = check(&bad, &det, &CheckOptions::default()).expect("valid");
        for p in &r.pairs {
            let e = p.median_sampson_px.expect("data");
            if p.indices.contains(&2) {
                assert!(e > 1.0, "{p:?}");
            } else {
                assert!(e < 1e-6, "{p:?}");
            }
        }
        assert!(r.cameras[2].median_reprojection_px.expect("data") > 1.0);
        // Three of the four triples and the one quadruple contain camera 2: every mean grows.
        let exact = check(&good, &det, &CheckOptions::default()).expect("valid");
        for (bad_gb, good_gb) in [
            (r.gb2_mean, exact.gb2_mean),
            (r.gb3_mean, exact.gb3_mean),
            (r.gb4_mean, exact.gb4_mean),
        ] {
            let (b, g) = (bad_gb.expect("data"), good_gb.expect("data"));
            assert!(b > 1e6 * g.max(1e-30) && b > 1e-12, "{b} vs {g}");
        }
    }

    #[test]
    fn consistent_person_beats_a_more_confident_bystander() {
        let mut rng = ChaCha8Rng::seed_from_u64(0xc4ec_0003);
        let rig = rig();
        let mut det = scene(&rig, &mut rng, 4, 25);
        // A bystander, more confident than the subject, listed first in camera 1 and second in
        // camera 3 (where it is less confident).
        let other: Vec<Vector3<f64>> = (0..25)
            .map(|_| {
                Vector3::new(
                    rng.random_range(0.6..1.2),
                    rng.random_range(-1.5..-0.9),
                    rng.random_range(0.1..1.9),
                )
            })
            .collect();
        for fi in 0..4 {
            let b = observe(&rig.cameras[1], &other, 0.95);
            det.cameras[1].frames[fi].insert(0, b);
            let b = observe(&rig.cameras[3], &other, 0.5);
            det.cameras[3].frames[fi].push(b);
        }
        let s = select_subjects(&rig, &det, 0.3).expect("valid");
        assert_eq!(s[1], [Some(1); 4]);
        assert_eq!(s[3], [Some(0); 4]);
        assert_eq!(s[0], [Some(0); 4]);
        // Without a calibration the most confident person would be the bystander.
        assert_eq!(
            openpose::most_confident(&det.cameras[1].frames[0], 0.3),
            Some(0)
        );
        let r = check(&rig, &det, &CheckOptions::default()).expect("valid");
        assert!(r.median_reprojection_px.expect("data") < 1e-6);
        assert_eq!(r.cameras[1].frames_with_several_people, 4);
        assert!(
            r.notes
                .iter()
                .any(|n| n.contains("4 of 4 frames hold several people"))
        );
    }

    #[test]
    fn dropped_frames_and_low_confidence_are_reported() {
        let mut rng = ChaCha8Rng::seed_from_u64(0xc4ec_0004);
        let rig = rig();
        let mut det = scene(&rig, &mut rng, 3, 10);
        det.dropped_frames = vec![7, 9];
        // Camera 0 sees joint 0 with confidence 0.3: not above the threshold, so not used.
        for people in &mut det.cameras[0].frames {
            people[0].keypoints[0].confidence = 0.3;
        }
        let r = check(&rig, &det, &CheckOptions::default()).expect("valid");
        assert_eq!(r.frames_dropped, 2);
        assert!(
            r.notes
                .iter()
                .any(|n| n.starts_with("2 frames left out") && n.contains("7, 9")),
            "{:?}",
            r.notes
        );
        assert_eq!(r.cameras[0].observations, 27);
        assert_eq!(r.pairs[0].correspondences, 27);
        assert_eq!(r.pairs[5].correspondences, 30);
    }

    #[test]
    fn mismatched_inputs_are_errors() {
        let mut rng = ChaCha8Rng::seed_from_u64(0xc4ec_0005);
        let rig = rig();
        let mut det = scene(&rig, &mut rng, 2, 5);
        let bad = CheckOptions { confidence: 1.5 };
        assert!(check(&rig, &det, &bad).is_err());
        let mut short = det.clone();
        short.cameras[2].frames[1][0].keypoints.pop();
        let err = check(&rig, &short, &CheckOptions::default())
            .expect_err("4 keypoints")
            .to_string();
        assert!(
            err.contains("cam2_json, frame 1: person 0 has 4 keypoints"),
            "{err}"
        );
        let mut short = det.clone();
        short.cameras[3].frames.pop();
        assert!(select_subjects(&rig, &short, 0.3).is_err());
        det.cameras.pop();
        let err = check(&rig, &det, &CheckOptions::default())
            .expect_err("4 cameras, 3 folders")
            .to_string();
        assert!(
            err.contains("4 cameras") && err.contains("3 camera folders"),
            "{err}"
        );
    }

    #[test]
    fn median_is_numpys() {
        assert_eq!(median(&mut []), None);
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), Some(2.5));
    }
}
