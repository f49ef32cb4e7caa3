//! Synthetic multi-view scenes for training and evaluating the learned path (issue 11): real
//! motion capture seen by random rigs through the detector model of [`crate::synth::noise`].
//!
//! A scene is drawn from its index alone (`ChaCha8Rng` seeded by the source's seed, on the
//! index's stream), so a training loop can resume at any step and two runs with one seed see
//! the same data, whatever the thread count.
//!
//! # How a scene is made
//! 1. *Rig.* With probability [`SceneOptions::h36m_fraction`] the Human3.6M rig of a subject of
//!    the split ([`crate::learned::split`]), its distortion dropped (the detections are ideal
//!    pinhole projections, so the rig that made them is exactly the rig to recover). Otherwise
//!    a procedural ring or dome of 2 to 8 cameras (one draw of
//!    [`SceneOptions::cameras`]): camera `i` at azimuth `2π i / n` plus a jitter of up to half
//!    a spacing, a ring at one height (elevation 0° to 25° seen from the target), a dome with
//!    an elevation per camera (-5° to 50°); distance uniform in [`SceneOptions::distance_m`],
//!    looking at a point within 0.15 m of the pelvis, z up, no roll. Each camera has square
//!    pixels, zero skew, an image of 1000 × 1000, 1920 × 1080 or 1280 × 720 px, a focal length
//!    `f = a w` with `a` uniform in [`SceneOptions::focal_over_side`] (`w` the image width) and a
//!    principal point off the centre by up to [`SceneOptions::principal_offset`] of each side.
//!    So that the subject stays framed, a camera's distance is drawn from
//!    `[max(d_min, f s / (h / 2)), d_max]`, `s` the subject's half extent (1.1 m plus how far
//!    the pelvis wanders in the cut), and `a` is drawn again when that interval is empty: the
//!    ranges are kept, long lenses just sit further away, as they do in practice.
//! 2. *Motion.* A clip of the split, mapped to [`SceneOptions::layout`] by
//!    [`crate::motion::mapping::keypoints`]; MB clips (cgspeed's naming) lose their frame 0, a
//!    T-pose the converter adds. A cut of [`SceneOptions::frames`] frames at a rate drawn from
//!    [`SceneOptions::fps`], starting at a uniform time, played at a speed uniform in
//!    [`SceneOptions::speed`] (time warping: the motion is resampled at `speed × source rate`).
//! 3. *Augmentation.* Each bone (of [`Layout::bones`], parents first) is scaled by a factor
//!    uniform in [`SceneOptions::limb_scale`], one per anatomical segment so that left and right
//!    agree; the body turns about the vertical through its mean pelvis by a uniform angle; the
//!    mean pelvis goes horizontally to where the cameras' axes converge, plus a uniform
//!    horizontal translation of up to [`SceneOptions::translation_m`] (on a Human3.6M rig
//!    [`SceneOptions::h36m_translation_m`] where it is set, for the fraction
//!    [`SceneOptions::h36m_off_centre_fraction`] of those scenes: a mixture of centred and
//!    off-centre walks, see there why).
//! 4. *Detections.* [`detect_sequence`] with [`SceneOptions::noise`] (default: the issue's σ =
//!    3 px, 10 % outliers, 5 % swaps, over the other defaults of [`NoiseOptions`]).
//!
//! DAZ clips (one of the three skeleton conventions in `shared/data/mocap/cmu/SOURCES.md`) are
//! not read by the layout mappings yet; a source names every clip it could not map
//! ([`SyntheticScenes::skipped`]) instead of failing, and fails only when no clip is left.
//!
//! # Example
//!
//! A source of scenes of one's own (here the bundled capture, one scene per seed), and the
//! generator itself on the CMU clips of the held-out split when they are at hand:
//!
//! ```
//! use gcpose::learned::scenes::{Provenance, Scene, SceneOptions, SceneSource, Split, SyntheticScenes, default_motion_dir};
//! use gcpose::layout::Layout;
//! use gcpose::rigs::spec::RigSpec;
//! use gcpose::synth::capture::{CaptureOptions, capture};
//! use gcpose::synth::noise::NoiseOptions;
//!
//! struct Bundled;
//! impl SceneSource for Bundled {
//!     fn scene(&self, index: u64) -> gcpose::Result<Scene> {
//!         let cap = capture(&CaptureOptions {
//!             rig: RigSpec::H36m("S9".into()),
//!             motion: "data/mocap/cmu/01_01_first360.bvh".into(),
//!             unit: gcpose::motion::CMU_UNIT_METRES,
//!             layout: Layout::H36m17,
//!             frames: 8,
//!             fps: Some(30.0),
//!             noise: NoiseOptions::default(),
//!             seed: index,
//!             k1: None,
//!             k2: None,
//!             time_offsets: None,
//!         })?;
//!         Ok(Scene {
//!             rig: cap.rig,
//!             joints: cap.truth,
//!             detections: cap.views.iter().map(|v| v.iter().map(|d| d.subject.clone()).collect()).collect(),
//!             fps: cap.fps,
//!             layout: Layout::H36m17,
//!             provenance: Provenance { index, rig: "h36m:S9".into(), motion: "01_01".into(), start_s: 0.0, speed: 1.0, yaw_deg: 0.0 },
//!         })
//!     }
//!     fn describe(&self) -> serde_json::Value {
//!         serde_json::json!({ "source": "the bundled 01_01 cut" })
//!     }
//! }
//! let scene = Bundled.scene(3)?;
//! assert_eq!((scene.num_frames(), scene.provenance.index), (8, 3));
//! // What the models read: [frame][camera][keypoint] = [x, y, confidence].
//! assert_eq!(scene.observations().len(), 8 * 4 * 17);
//! let det = scene.openpose_detections();
//! assert_eq!((det.num_cameras(), det.frames.len()), (4, 8));
//!
//! let opts = SceneOptions { frames: 12, ..SceneOptions::default() };
//! opts.validate()?;
//! assert!(SceneOptions { frames: 0, ..opts.clone() }.validate().is_err());
//! if let Some(dir) = default_motion_dir() {
//!     let held_out = SyntheticScenes::new(Split::HeldOut, &dir, opts, 7)?;
//!     assert!(!held_out.clips().is_empty() && held_out.options().frames == 12);
//!     assert!(held_out.skipped().len() + held_out.clips().len() == 6);
//!     let s = held_out.scene(5)?;
//!     assert_eq!(s, held_out.scene(5)?); // drawn from its index alone
//!     // A Human3.6M rig of a held-out source is a held-out subject's.
//!     assert!(!s.provenance.rig.starts_with("h36m") || ["h36m:S9", "h36m:S11"].contains(&s.provenance.rig.as_str()));
//! }
//! # Ok::<(), gcpose::Error>(())
//! ```

use crate::camera::{Camera, Distortion, Intrinsics, Pose, Rig};
use crate::layout::{Layout, Segment};
use crate::learned::split;
use crate::motion::resample::resample_linear;
use crate::motion::{Bvh, CMU_UNIT_METRES, Motion, mapping};
use crate::rigs::h36m_rig;
use crate::rigs::spec::axes_convergence;
use crate::synth::noise::{BodyParts, NoiseOptions, PersonDetection, detect_sequence};
use crate::{Error, Result};
use nalgebra::{Rotation3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;
use std::path::{Path, PathBuf};

/// Which side of the data split a source draws from.
///
/// Example: [the module's](crate::learned::scenes#example).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Split {
    /// Training: the training subjects' rigs, procedural rigs, the training clips.
    Train,
    /// Held out: the S9 and S11 rigs and the held-out clips, for every reported figure.
    HeldOut,
}

/// Options of the scene generator (see the module documentation for how each is used).
///
/// Example: [the module's](crate::learned::scenes#example).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SceneOptions {
    /// Keypoint layout of the detections. Default Human3.6M-17.
    pub layout: Layout,
    /// Frames per scene. Default 20.
    pub frames: usize,
    /// Frame rates to draw from, Hz. Default `[10, 120]` (the issue's two regimes).
    pub fps: Vec<f64>,
    /// Probability of a Human3.6M rig rather than a procedural one. Default 0.3 for
    /// training; a held-out source always uses the held-out Human3.6M rigs.
    pub h36m_fraction: f64,
    /// Camera count of a procedural rig, inclusive. Default `(2, 8)`.
    pub cameras: (usize, usize),
    /// Camera distance to the subject, m. Default `(2.5, 8.0)`.
    pub distance_m: (f64, f64),
    /// Focal length over image width. Default `(0.5, 2.5)`.
    pub focal_over_side: (f64, f64),
    /// Largest principal-point offset from the image centre, as a fraction of each side.
    /// Default 0.03.
    pub principal_offset: f64,
    /// Playback speed (time warping). Default `(0.8, 1.25)`.
    pub speed: (f64, f64),
    /// Bone-length factor per segment. Default `(0.9, 1.1)`.
    pub limb_scale: (f64, f64),
    /// Largest horizontal translation of the subject from the rig's centre, m. Default 0.5.
    pub translation_m: f64,
    /// The same on a Human3.6M rig (from where its optical axes meet), where the subject
    /// walks about a room that the cameras see whole; `None`: [`SceneOptions::translation_m`].
    /// Default `None`. The repro's benchmark moves only the whole clip's mean there, so a
    /// walking subject is up to 2.2 m off it (`probe_benchmark_gap` in `learned::train`).
    pub h36m_translation_m: Option<f64>,
    /// Of the scenes on a Human3.6M rig, the fraction whose subject is placed within
    /// [`SceneOptions::h36m_translation_m`]; the others keep [`SceneOptions::translation_m`].
    /// Below 1 the training scenes mix centred and off-centre walks (one extra draw per
    /// Human3.6M scene, made only then, so at 1 the scenes are exactly those without it).
    /// Default 1. Why a mixture: the shipped TTR, trained with every Human3.6M scene within
    /// 0.5 m, fails on the repro's subject 1.4 to 2.2 m off the centre, and trained with
    /// every one within 2.5 m it fails the centred held-out set; a mixture keeps both.
    pub h36m_off_centre_fraction: f64,
    /// Detector model. Default σ = 3 px, 10 % outliers, 5 % swaps.
    #[serde(serialize_with = "serialize_noise")]
    pub noise: NoiseOptions,
}

/// The noise options as a JSON object of their fields (for manifests).
fn serialize_noise<S: serde::Serializer>(
    o: &NoiseOptions,
    s: S,
) -> std::result::Result<S::Ok, S::Error> {
    use serde::Serialize;
    serde_json::json!({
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
    })
    .serialize(s)
}

impl Default for SceneOptions {
    fn default() -> Self {
        Self {
            layout: Layout::H36m17,
            frames: 20,
            fps: vec![10.0, 120.0],
            h36m_fraction: 0.3,
            cameras: (2, 8),
            distance_m: (2.5, 8.0),
            focal_over_side: (0.5, 2.5),
            principal_offset: 0.03,
            speed: (0.8, 1.25),
            limb_scale: (0.9, 1.1),
            translation_m: 0.5,
            h36m_translation_m: None,
            h36m_off_centre_fraction: 1.0,
            noise: NoiseOptions {
                sigma_px: 3.0,
                outlier_rate: 0.1,
                swap_rate: 0.05,
                ..NoiseOptions::default()
            },
        }
    }
}

impl SceneOptions {
    /// Positive frame count and rates, ordered positive ranges, at least two cameras,
    /// fractions in `[0, 1]`, valid noise options. Errors name the field.
    ///
    /// Example: [the module's](crate::learned::scenes#example).
    pub fn validate(&self) -> Result<()> {
        let bad = |what: String| Err(Error::Invalid(format!("scene options: {what}")));
        if self.frames == 0 {
            return bad("frames must be at least 1".into());
        }
        if self.fps.is_empty() || self.fps.iter().any(|f| !(f.is_finite() && *f > 0.0)) {
            return bad(format!("fps {:?} must be positive rates", self.fps));
        }
        if self.cameras.0 < 2 || self.cameras.1 < self.cameras.0 {
            return bad(format!("cameras {:?}: need 2 <= min <= max", self.cameras));
        }
        for (name, (lo, hi)) in [
            ("distance_m", self.distance_m),
            ("focal_over_side", self.focal_over_side),
            ("speed", self.speed),
            ("limb_scale", self.limb_scale),
        ] {
            if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi) {
                return bad(format!("{name} ({lo}, {hi}) must be 0 < min <= max"));
            }
        }
        for (name, v) in [
            ("h36m_fraction", self.h36m_fraction),
            ("principal_offset", self.principal_offset),
            ("h36m_off_centre_fraction", self.h36m_off_centre_fraction),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return bad(format!("{name} = {v} must lie in [0, 1]"));
            }
        }
        if !(self.translation_m.is_finite() && self.translation_m >= 0.0) {
            return bad(format!(
                "translation_m = {} must be >= 0",
                self.translation_m
            ));
        }
        if let Some(t) = self.h36m_translation_m
            && !(t.is_finite() && t >= 0.0)
        {
            return bad(format!("h36m_translation_m = {t} must be >= 0"));
        }
        self.noise.validate()
    }
}

/// How a scene was drawn, for manifests and failure messages.
///
/// Example: [the module's](crate::learned::scenes#example).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Provenance {
    /// The scene's index in its source.
    pub index: u64,
    /// The rig: `h36m:S1` or `ring:5`, `dome:7`.
    pub rig: String,
    /// The clip's stem (`131_01`).
    pub motion: String,
    /// Start of the cut in the clip, s.
    pub start_s: f64,
    /// Playback speed.
    pub speed: f64,
    /// Rotation about the vertical, degrees.
    pub yaw_deg: f64,
}

/// One scene: the rig, the true 3D keypoints and what the detector saw.
///
/// Example: [the module's](crate::learned::scenes#example).
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// The true rig (pinhole, no distortion).
    pub rig: Rig,
    /// True keypoints, `[frame][keypoint]`, world (m, z up).
    pub joints: Vec<Vec<Vector3<f64>>>,
    /// Detections, `[frame][camera]`.
    pub detections: Vec<Vec<PersonDetection>>,
    /// Frame rate, Hz.
    pub fps: f64,
    /// The layout of `joints` and `detections`.
    pub layout: Layout,
    /// How the scene was drawn.
    pub provenance: Provenance,
}

impl Scene {
    /// The detections as the OpenPose reader returns them (one person per view), the form
    /// `calibrate` reads ([`crate::synth::capture::subject_detections`]).
    ///
    /// Example: [the module's](crate::learned::scenes#example).
    pub fn openpose_detections(&self) -> crate::io::openpose::Detections {
        let frames: Vec<Vec<&PersonDetection>> =
            self.detections.iter().map(|v| v.iter().collect()).collect();
        crate::synth::capture::subject_detections(&self.rig, self.layout, &frames)
    }

    /// The observations as `[frame][camera][keypoint] = [x, y, confidence]` flattened in that
    /// order, `[0, 0, 0]` for a missing keypoint (OpenPose's convention): the layout the
    /// models read.
    ///
    /// Example: [the module's](crate::learned::scenes#example).
    pub fn observations(&self) -> Vec<[f64; 3]> {
        self.detections
            .iter()
            .flat_map(|frame| frame.iter().flat_map(|d| d.openpose_triplets()))
            .collect()
    }

    /// Number of frames.
    ///
    /// Example: [the module's](crate::learned::scenes#example).
    pub fn num_frames(&self) -> usize {
        self.joints.len()
    }
}

/// A source of scenes that a training loop consumes: the same index always gives the same
/// scene.
///
/// Example: [the module's](crate::learned::scenes#example).
pub trait SceneSource {
    /// The scene of `index`.
    fn scene(&self, index: u64) -> Result<Scene>;
    /// What the source draws from, for a manifest (split, clips, rigs, options).
    fn describe(&self) -> serde_json::Value;
}

/// One clip, mapped to the layout at its source rate.
#[derive(Clone, Debug)]
struct Clip {
    name: String,
    fps: f64,
    keypoints: Vec<Vec<Vector3<f64>>>,
}

/// The generator of the module documentation over the clips of one split.
///
/// Example: [the module's](crate::learned::scenes#example).
#[derive(Clone, Debug)]
pub struct SyntheticScenes {
    split: Split,
    seed: u64,
    opts: SceneOptions,
    clips: Vec<Clip>,
    h36m: Vec<(String, Rig)>,
    skipped: Vec<String>,
    bones: Vec<(usize, usize, Segment)>,
    hips: Vec<usize>,
    pairs: Vec<(usize, usize)>,
    torso: Vec<usize>,
}

/// The folder of the CMU clips: `$GCPOSE_MOCAP_DIR` if set, else the first
/// `shared/data/mocap/cmu` found beside the crate or one of its ancestors (the workplace puts
/// `shared/` beside the repository or above its worktrees).
///
/// Example: [the module's](crate::learned::scenes#example).
pub fn default_motion_dir() -> Option<PathBuf> {
    if let Some(d) = std::env::var_os("GCPOSE_MOCAP_DIR") {
        return Some(PathBuf::from(d));
    }
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .ancestors()
        .map(|a| a.join("shared/data/mocap/cmu"))
        .find(|d| d.is_dir())
}

/// The clips folder for tests: [`default_motion_dir`], and a panic instead of `None` under
/// `CI=true`, where the learned tests must run, not skip.
#[cfg(test)]
pub(crate) fn motion_dir_for_tests() -> Option<PathBuf> {
    let d = default_motion_dir();
    assert!(
        d.is_some() || std::env::var("CI").as_deref() != Ok("true"),
        "CI=true but no shared/data/mocap/cmu folder was found (set GCPOSE_MOCAP_DIR)"
    );
    d
}

/// The BVH frame rate `1 / frame_time`, rounded to an integer when within 0.01 Hz of it (BVH
/// prints 0.008333 for 120 Hz; the same rule as `gcpose synth`).
fn bvh_rate(frame_time: f64) -> f64 {
    let rate = 1.0 / frame_time;
    if (rate - rate.round()).abs() < 0.01 {
        rate.round()
    } else {
        rate
    }
}

fn uniform(rng: &mut ChaCha8Rng, (lo, hi): (f64, f64)) -> f64 {
    if hi > lo {
        rng.random_range(lo..hi)
    } else {
        lo
    }
}

const IMAGE_SIZES: [[f64; 2]; 3] = [[1000.0, 1000.0], [1920.0, 1080.0], [1280.0, 720.0]];
/// Half the extent of a standing subject with a margin, m.
const SUBJECT_HALF_EXTENT_M: f64 = 1.1;

impl SyntheticScenes {
    /// Reads the clips of `split` from `motion_dir` (see [`default_motion_dir`]) and the
    /// Human3.6M rigs of its subjects. Errors name the file that cannot be read, or say that
    /// no clip of the split could be mapped to the layout.
    ///
    /// Example: [the module's](crate::learned::scenes#example).
    pub fn new(split: Split, motion_dir: &Path, opts: SceneOptions, seed: u64) -> Result<Self> {
        opts.validate()?;
        let (motions, subjects): (&[&str], &[&str]) = match split {
            Split::Train => (&split::TRAIN_MOTIONS, &split::TRAIN_H36M_SUBJECTS),
            Split::HeldOut => (&split::HELD_OUT_MOTIONS, &split::HELD_OUT_H36M_SUBJECTS),
        };
        let layout = opts.layout;
        let mut clips = Vec::new();
        let mut skipped = Vec::new();
        for name in motions {
            let path = motion_dir.join(format!("{name}.bvh"));
            let bvh = Bvh::read(&path)?;
            let motion = Motion::from_bvh(&bvh, CMU_UNIT_METRES);
            match mapping::keypoints(&motion, layout) {
                Ok(mut keypoints) => {
                    // MB files (cgspeed's naming) open with a T-pose the converter added.
                    if motion.joint("LeftUpLeg").is_some() && keypoints.len() > 1 {
                        keypoints.remove(0);
                    }
                    clips.push(Clip {
                        name: name.to_string(),
                        fps: bvh_rate(bvh.frame_time),
                        keypoints,
                    });
                }
                Err(e) => skipped.push(format!("{name}: {e}")),
            }
        }
        if clips.is_empty() {
            return Err(Error::Invalid(format!(
                "scenes: no clip of the {split:?} split in {} maps to layout {layout}: {}",
                motion_dir.display(),
                skipped.join("; ")
            )));
        }
        let h36m = subjects
            .iter()
            .map(|s| {
                let mut rig = h36m_rig(s)?;
                for c in &mut rig.cameras {
                    c.distortion = Distortion::none();
                }
                Ok((s.to_string(), rig))
            })
            .collect::<Result<Vec<_>>>()?;
        let bones = layout
            .bones()
            .iter()
            .map(|b| (b.parent, b.child, b.segment))
            .collect();
        let idx = |names: &[&str]| -> Vec<usize> {
            names.iter().filter_map(|k| layout.index_of(k)).collect()
        };
        Ok(Self {
            split,
            seed,
            clips,
            h36m,
            skipped,
            bones: order_bones(bones),
            hips: idx(&["LHip", "RHip"]),
            pairs: layout
                .left_right_pairs()
                .iter()
                .map(|&[l, r]| (l, r))
                .collect(),
            torso: idx(&["LHip", "RHip", "LShoulder", "RShoulder"]),
            opts,
        })
    }

    /// The clips that could not be mapped to the layout, each with the reason.
    ///
    /// Example: [the module's](crate::learned::scenes#example).
    pub fn skipped(&self) -> &[String] {
        &self.skipped
    }

    /// The clips in use (stems).
    ///
    /// Example: [the module's](crate::learned::scenes#example).
    pub fn clips(&self) -> Vec<&str> {
        self.clips.iter().map(|c| c.name.as_str()).collect()
    }

    /// The options.
    ///
    /// Example: [the module's](crate::learned::scenes#example).
    pub fn options(&self) -> &SceneOptions {
        &self.opts
    }

    fn pelvis(&self, frame: &[Vector3<f64>]) -> Vector3<f64> {
        self.hips.iter().map(|&j| frame[j]).sum::<Vector3<f64>>() / self.hips.len().max(1) as f64
    }

    /// A cut of `clip`: `frames` frames at `fps`, played at `speed`, from a uniform start.
    fn cut(
        &self,
        rng: &mut ChaCha8Rng,
        clip: &Clip,
        fps: f64,
        speed: f64,
    ) -> Result<(f64, Vec<Vec<Vector3<f64>>>)> {
        let n = self.opts.frames;
        // Source frames the cut spans, at the warped rate.
        let span = (n - 1) as f64 * speed * clip.fps / fps;
        let last_start = clip.keypoints.len() as f64 - 1.0 - span.ceil();
        if last_start < 0.0 {
            return Err(Error::Invalid(format!(
                "scenes: clip {} has {} frames, a cut of {n} frames at {fps} Hz and speed \
                 {speed:.2} needs {}",
                clip.name,
                clip.keypoints.len(),
                span.ceil() + 1.0
            )));
        }
        let start = rng.random_range(0..=last_start as usize);
        let frames = resample_linear(&clip.keypoints[start..], speed * clip.fps, fps, n)?;
        Ok((start as f64 / clip.fps, frames))
    }

    /// Scales each bone by its segment's factor, parents first, the pelvis keypoint fixed.
    fn scale_limbs(&self, rng: &mut ChaCha8Rng, frames: &mut [Vec<Vector3<f64>>]) {
        let mut factors: Vec<(Segment, f64)> = Vec::new();
        for &(_, _, s) in &self.bones {
            if !factors.iter().any(|(t, _)| *t == s) {
                factors.push((s, uniform(rng, self.opts.limb_scale)));
            }
        }
        let factor = |s: Segment| factors.iter().find(|(t, _)| *t == s).map_or(1.0, |f| f.1);
        for f in frames.iter_mut() {
            let old = f.clone();
            for &(p, c, s) in &self.bones {
                f[c] = f[p] + factor(s) * (old[c] - old[p]);
            }
        }
    }

    fn procedural_rig(
        &self,
        rng: &mut ChaCha8Rng,
        target: &Vector3<f64>,
        half_extent: f64,
    ) -> Result<(String, Rig)> {
        let o = &self.opts;
        let n = rng.random_range(o.cameras.0..=o.cameras.1);
        let dome = rng.random::<bool>();
        let ring_elevation = rng.random_range(0.0..25.0f64).to_radians();
        let spacing = 2.0 * PI / n as f64;
        let phase = rng.random_range(0.0..2.0 * PI);
        let mut cameras = Vec::with_capacity(n);
        for i in 0..n {
            let size = IMAGE_SIZES[rng.random_range(0..IMAGE_SIZES.len())];
            let [w, h] = size;
            // A focal length whose framing distance fits in the distance range.
            let (f, d) = (0..100)
                .find_map(|_| {
                    let f = uniform(rng, o.focal_over_side) * w;
                    let d_min = o.distance_m.0.max(f * half_extent / (h.min(w) / 2.0));
                    (d_min <= o.distance_m.1).then(|| (f, uniform(rng, (d_min, o.distance_m.1))))
                })
                .ok_or_else(|| {
                    Error::Invalid(format!(
                        "scenes: no focal length in {:?} x width frames the subject from {:?} m",
                        o.focal_over_side, o.distance_m
                    ))
                })?;
            let azimuth = phase + spacing * (i as f64 + rng.random_range(-0.5..0.5));
            let elevation = if dome {
                rng.random_range(-5.0..50.0f64).to_radians()
            } else {
                ring_elevation
            };
            let dir = Vector3::new(
                elevation.cos() * azimuth.cos(),
                elevation.cos() * azimuth.sin(),
                elevation.sin(),
            );
            let aim = target
                + Vector3::new(
                    rng.random_range(-0.15..0.15),
                    rng.random_range(-0.15..0.15),
                    rng.random_range(-0.15..0.15),
                );
            let eye = target + d * dir;
            let pose = Pose::look_at(&eye, &aim, &Vector3::z()).ok_or_else(|| {
                Error::Degenerate(format!("scenes: camera {i} cannot look at the subject"))
            })?;
            let po = o.principal_offset;
            let k = Intrinsics::new(
                f,
                w / 2.0 + rng.random_range(-1.0..=1.0) * po * w,
                h / 2.0 + rng.random_range(-1.0..=1.0) * po * h,
            );
            cameras.push(Camera::new(format!("cam_{i:02}"), k, pose, size));
        }
        let kind = if dome { "dome" } else { "ring" };
        Ok((format!("{kind}:{n}"), Rig::new(cameras)))
    }
}

/// Bones reordered so that every bone comes after the one that reaches its parent (a
/// breadth-first walk of the layout's tree from its root), so that scaling bone by bone moves
/// each child with its parent.
fn order_bones(bones: Vec<(usize, usize, Segment)>) -> Vec<(usize, usize, Segment)> {
    let Some(root) = bones
        .iter()
        .map(|b| b.0)
        .find(|p| !bones.iter().any(|b| b.1 == *p))
    else {
        return bones;
    };
    let mut reached = vec![root];
    let mut out = Vec::with_capacity(bones.len());
    let mut k = 0;
    while k < reached.len() {
        let p = reached[k];
        for b in bones.iter().filter(|b| b.0 == p) {
            out.push(*b);
            reached.push(b.1);
        }
        k += 1;
    }
    out
}

impl SceneSource for SyntheticScenes {
    fn scene(&self, index: u64) -> Result<Scene> {
        let o = &self.opts;
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(index);
        let fps = o.fps[rng.random_range(0..o.fps.len())];
        // The clips long enough for the cut at the slowest speed; the speed is then capped
        // at the fastest that fits the clip.
        let span = |c: &Clip| (o.frames - 1) as f64 * c.fps / fps;
        let fits: Vec<&Clip> = self
            .clips
            .iter()
            .filter(|c| (c.keypoints.len() - 1) as f64 >= span(c) * o.speed.0 + 1.0)
            .collect();
        if fits.is_empty() {
            return Err(Error::Invalid(format!(
                "scenes: no clip of {:?} is long enough for {} frames at {fps} Hz",
                self.clips(),
                o.frames
            )));
        }
        let clip = fits[rng.random_range(0..fits.len())];
        let fastest = ((clip.keypoints.len() - 1) as f64 - 1.0) / span(clip).max(1e-9);
        let speed = uniform(&mut rng, o.speed).min(fastest);
        let (start_s, mut joints) = self.cut(&mut rng, clip, fps, speed)?;
        self.scale_limbs(&mut rng, &mut joints);

        // Turn about the vertical through the mean pelvis, then put the pelvis at the origin.
        let yaw = rng.random_range(-PI..PI);
        let centre =
            joints.iter().map(|f| self.pelvis(f)).sum::<Vector3<f64>>() / joints.len() as f64;
        let centre = Vector3::new(centre.x, centre.y, 0.0);
        let turn = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw);
        for f in joints.iter_mut() {
            for x in f.iter_mut() {
                *x = turn * (*x - centre);
            }
        }
        let wander = joints
            .iter()
            .map(|f| self.pelvis(f).xy().norm())
            .fold(0.0, f64::max);
        let pelvis_height =
            joints.iter().map(|f| self.pelvis(f).z).sum::<f64>() / joints.len() as f64;

        let use_h36m = self.split == Split::HeldOut || rng.random::<f64>() < o.h36m_fraction;
        let (rig_name, rig, target) = if use_h36m {
            let (s, rig) = &self.h36m[rng.random_range(0..self.h36m.len())];
            let t = axes_convergence(&rig.cameras).unwrap_or_else(Vector3::zeros);
            (
                format!("h36m:{s}"),
                rig.clone(),
                Vector3::new(t.x, t.y, 0.0),
            )
        } else {
            let target = Vector3::new(0.0, 0.0, pelvis_height);
            let (name, rig) =
                self.procedural_rig(&mut rng, &target, SUBJECT_HALF_EXTENT_M + wander)?;
            (name, rig, Vector3::zeros())
        };
        let a = rng.random_range(0.0..2.0 * PI);
        let reach = match o.h36m_translation_m {
            Some(t)
                if use_h36m
                    && (o.h36m_off_centre_fraction >= 1.0
                        || rng.random::<f64>() < o.h36m_off_centre_fraction) =>
            {
                t
            }
            _ => o.translation_m,
        };
        let r = reach * rng.random::<f64>().sqrt();
        let shift = Vector3::new(target.x + r * a.cos(), target.y + r * a.sin(), 0.0);
        for f in joints.iter_mut() {
            for x in f.iter_mut() {
                *x += shift;
            }
        }
        let parts = BodyParts {
            left_right: &self.pairs,
            torso: &self.torso,
        };
        let noise_seed = rng.random::<u64>();
        let detections = detect_sequence(&rig, &joints, &parts, &o.noise, noise_seed)?
            .into_iter()
            .map(|frame| frame.into_iter().map(|v| v.subject).collect())
            .collect();
        Ok(Scene {
            rig,
            joints,
            detections,
            fps,
            layout: o.layout,
            provenance: Provenance {
                index,
                rig: rig_name,
                motion: clip.name.clone(),
                start_s,
                speed,
                yaw_deg: yaw.to_degrees(),
            },
        })
    }

    fn describe(&self) -> serde_json::Value {
        serde_json::json!({
            "generator": "gcpose::learned::scenes::SyntheticScenes",
            "split": self.split,
            "seed": self.seed,
            "clips": self.clips(),
            "skipped_clips": self.skipped,
            "h36m_subjects": self.h36m.iter().map(|(s, _)| s).collect::<Vec<_>>(),
            "options": self.opts,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// How far (horizontally, m) the subject's mean pelvis lies from where the rig's optical
    /// axes meet.
    fn subject_offset(src: &SyntheticScenes, sc: &Scene) -> f64 {
        let n = sc.joints.len() as f64;
        let m = sc
            .joints
            .iter()
            .map(|f| src.pelvis(f))
            .sum::<Vector3<f64>>()
            / n;
        let t = axes_convergence(&sc.rig.cameras).unwrap();
        (m - t).xy().norm()
    }

    fn source(split: Split, seed: u64) -> Option<SyntheticScenes> {
        let dir = motion_dir_for_tests()?;
        Some(SyntheticScenes::new(split, &dir, SceneOptions::default(), seed).unwrap())
    }

    #[test]
    fn a_scene_is_a_function_of_seed_and_index() {
        let Some(s) = source(Split::Train, 3) else {
            return;
        };
        let a = s.scene(17).unwrap();
        assert_eq!(a, s.scene(17).unwrap());
        assert_ne!(a.observations(), s.scene(18).unwrap().observations());
        let other = source(Split::Train, 4).unwrap();
        assert_ne!(a.observations(), other.scene(17).unwrap().observations());
        assert_eq!(a.num_frames(), 20);
        assert_eq!(a.observations().len(), 20 * a.rig.len() * 17);
    }

    #[test]
    fn training_scenes_stay_in_the_split_and_the_ranges() {
        let Some(s) = source(Split::Train, 5) else {
            return;
        };
        // MB and MAX clips map; the DAZ clips are named as skipped.
        assert!(s.clips().len() >= 8, "{:?}", s.clips());
        for c in s.clips() {
            assert!(split::is_training_motion(c), "{c}");
        }
        let mut h36m = 0;
        let mut procedural = 0;
        let mut detected = 0usize;
        let mut total = 0usize;
        for i in 0..60 {
            let sc = s.scene(i).unwrap();
            assert!(split::is_training_motion(&sc.provenance.motion));
            if let Some(sub) = sc.provenance.rig.strip_prefix("h36m:") {
                assert!(split::TRAIN_H36M_SUBJECTS.contains(&sub), "{sub}");
                h36m += 1;
                continue;
            }
            procedural += 1;
            assert!((2..=8).contains(&sc.rig.len()));
            let pelvis = sc.joints[0][0];
            for cam in &sc.rig.cameras {
                let [w, h] = cam.image_size;
                let k = &cam.intrinsics;
                assert!((0.5 * w..=2.5 * w).contains(&k.fx) && k.fx == k.fy);
                assert!((k.cx - w / 2.0).abs() <= 0.03 * w + 1e-9);
                assert!((k.cy - h / 2.0).abs() <= 0.03 * h + 1e-9);
                let d = (cam.center() - pelvis).norm();
                // Distance to the target, within the pelvis's wander and the aim jitter.
                assert!((1.5..9.5).contains(&d), "{d}");
            }
            for frame in &sc.detections {
                for v in frame {
                    detected += v.keypoints.iter().filter(|k| k.is_some()).count();
                    total += v.keypoints.len();
                }
            }
        }
        assert!(h36m > 5 && procedural > 30, "{h36m} {procedural}");
        // The subject is framed: most keypoints are detected (outliers, occlusion and
        // dropout take some).
        let rate = detected as f64 / total as f64;
        assert!(rate > 0.8, "detected {rate}");
    }

    #[test]
    fn held_out_scenes_use_only_held_out_rigs_and_motions() {
        let Some(s) = source(Split::HeldOut, 6) else {
            return;
        };
        for c in s.clips() {
            assert!(split::is_held_out_motion(c), "{c}");
        }
        for i in 0..20 {
            let sc = s.scene(i).unwrap();
            let sub = sc.provenance.rig.strip_prefix("h36m:").unwrap();
            assert!(split::HELD_OUT_H36M_SUBJECTS.contains(&sub));
            assert!(split::is_held_out_motion(&sc.provenance.motion));
        }
    }

    #[test]
    fn detections_carry_the_issues_outlier_rate() {
        let Some(s) = source(Split::Train, 7) else {
            return;
        };
        let mut outliers = 0usize;
        let mut seen = 0usize;
        for i in 0..30 {
            let sc = s.scene(i).unwrap();
            for frame in &sc.detections {
                for d in frame {
                    for j in 0..17 {
                        use crate::synth::noise::Fate;
                        if d.keypoints[j].is_some() {
                            seen += 1;
                            outliers += (d.fate[j] == Fate::Outlier) as usize;
                        }
                    }
                }
            }
        }
        let rate = outliers as f64 / seen as f64;
        assert!((rate - 0.1).abs() < 0.02, "outliers {rate}");
    }

    #[test]
    fn limb_scaling_scales_a_bone_by_its_segment_factor() {
        let Some(dir) = motion_dir_for_tests() else {
            return;
        };
        let make = |k: f64| {
            let o = SceneOptions {
                limb_scale: (k, k),
                ..SceneOptions::default()
            };
            SyntheticScenes::new(Split::Train, &dir, o, 8).unwrap()
        };
        let (plain, long) = (make(1.0), make(1.2));
        // Parents come before children.
        for (i, &(p, _, _)) in plain.bones.iter().enumerate() {
            assert!(p == plain.bones[0].0 || plain.bones[..i].iter().any(|b| b.1 == p));
        }
        for i in 0..5 {
            let (a, b) = (plain.scene(i).unwrap(), long.scene(i).unwrap());
            for &(p, c, _) in &plain.bones {
                let la = (a.joints[3][c] - a.joints[3][p]).norm();
                let lb = (b.joints[3][c] - b.joints[3][p]).norm();
                assert!((lb / la - 1.2).abs() < 1e-9, "bone {p}-{c}: {la} {lb}");
            }
        }
    }

    #[test]
    fn bad_options_name_the_field() {
        let o = SceneOptions {
            cameras: (1, 4),
            ..SceneOptions::default()
        };
        assert!(o.validate().unwrap_err().to_string().contains("cameras"));
        let o = SceneOptions {
            speed: (1.2, 0.8),
            ..SceneOptions::default()
        };
        assert!(o.validate().unwrap_err().to_string().contains("speed"));
        let o = SceneOptions {
            h36m_translation_m: Some(-1.0),
            ..SceneOptions::default()
        };
        let e = o.validate().unwrap_err().to_string();
        assert!(e.contains("h36m_translation_m"), "{e}");
        let o = SceneOptions {
            h36m_off_centre_fraction: 1.5,
            ..SceneOptions::default()
        };
        let e = o.validate().unwrap_err().to_string();
        assert!(e.contains("h36m_off_centre_fraction"), "{e}");
    }

    /// `h36m_off_centre_fraction` mixes the two placements: at 0.5 with a 3 m reach some
    /// held-out scenes have the subject beyond 1 m and some within 0.5 m, and the rigs and
    /// motions are drawn as before the mixture's draw.
    #[test]
    fn the_off_centre_fraction_mixes_centred_and_far_scenes() {
        let Some(dir) = motion_dir_for_tests() else {
            return;
        };
        let with = |fraction: f64| {
            let o = SceneOptions {
                h36m_translation_m: Some(3.0),
                h36m_off_centre_fraction: fraction,
                ..SceneOptions::default()
            };
            SyntheticScenes::new(Split::HeldOut, &dir, o, 4).unwrap()
        };
        let (mixed, far) = (with(0.5), with(1.0));
        let (mut near, mut beyond) = (0, 0);
        for i in 0..24 {
            let m = mixed.scene(i).unwrap();
            let f = far.scene(i).unwrap();
            assert_eq!(m.rig, f.rig);
            assert_eq!(m.provenance, f.provenance);
            let d = subject_offset(&mixed, &m);
            assert!(d <= 3.0 + 1e-9, "{d}");
            near += (d <= 0.5 + 1e-9) as usize;
            beyond += (d > 1.0) as usize;
        }
        assert!(near > 0 && beyond > 0, "near {near}, beyond {beyond}");
    }

    /// `h36m_translation_m` sets how far the subject's mean pelvis lies from where a
    /// Human3.6M rig's axes meet, and changes nothing else: at 0 it is there, at the default
    /// (`None`, i.e. `translation_m`) within 0.5 m and the scenes are those of `Some(0.5)`,
    /// at 3 m some held-out scene has it beyond 1 m.
    #[test]
    fn the_h36m_reach_moves_only_the_subject() {
        let Some(dir) = motion_dir_for_tests() else {
            return;
        };
        let with = |t: Option<f64>| {
            let o = SceneOptions {
                h36m_translation_m: t,
                ..SceneOptions::default()
            };
            SyntheticScenes::new(Split::HeldOut, &dir, o, 4).unwrap()
        };
        let (none, half, zero, far) = (
            with(None),
            with(Some(0.5)),
            with(Some(0.0)),
            with(Some(3.0)),
        );
        let mut beyond = 0;
        for i in 0..12 {
            let a = none.scene(i).unwrap();
            assert_eq!(a, half.scene(i).unwrap());
            assert!(subject_offset(&none, &a) <= 0.5 + 1e-9);
            let z = zero.scene(i).unwrap();
            assert!(
                subject_offset(&zero, &z) < 1e-9,
                "{}",
                subject_offset(&zero, &z)
            );
            assert_eq!(z.rig, a.rig);
            let f = far.scene(i).unwrap();
            assert!(subject_offset(&far, &f) <= 3.0 + 1e-9);
            beyond += (subject_offset(&far, &f) > 1.0) as usize;
        }
        assert!(beyond > 0);
    }
}
