//! Detector-like corruption of ideal 2D keypoints: what a 2D pose detector (OpenPose, CPN,
//! HRNet) does to the exact projections of a person's joints in one camera.
//!
//! The model, per person and view, in this order (each step documented on its option in
//! [`NoiseOptions`]):
//! 1. *Visibility.* A joint behind the camera or projecting outside the image is missing.
//! 2. *Self-occlusion* ([`NoiseOptions::occlusion`]). The torso is proxied by a sphere of radius
//!    [`NoiseOptions::torso_radius_m`] centred on the mean of the torso joints; a joint outside
//!    that sphere is occluded, hence missing, when the segment from the camera centre to the
//!    joint passes through the sphere (the torso hides it). Limbs do not occlude each other.
//! 3. *Dropout.* A visible joint is missing with probability [`NoiseOptions::dropout_rate`]
//!    (a detector that fails without a geometric reason).
//! 4. *Outliers.* With probability [`NoiseOptions::outlier_rate`] a detected joint is replaced
//!    by a point uniform in the image, with a confidence uniform in `(0, 1]` that does not
//!    depend on how wrong it is: real detectors are sometimes confidently wrong, so low
//!    confidence is not a guaranteed outlier flag.
//! 5. *Noise.* Other joints get an isotropic 2D error: Gaussian with per-axis standard
//!    deviation [`NoiseOptions::sigma_px`], or a bivariate Student-t with `ν =
//!    student_t_nu` degrees of freedom (`e = s z / sqrt(v / ν)`, `z ~ N(0, I₂)`, `v ~ χ²_ν`),
//!    scaled so that its per-axis standard deviation is `sigma_px` when `ν > 2`
//!    (`s = sigma_px sqrt((ν - 2) / ν)`; for `ν ≤ 2` the variance is infinite and `s =
//!    sigma_px`). A noisy point that leaves the image is missing.
//! 6. *Confidence* of an inlier: `c = clip(exp(-|e|² / (2 s_c²)) + σ_c n, 0.01, 1)` with
//!    `s_c = confidence_scale_px`, `σ_c = confidence_noise`, `n ~ N(0, 1)`: it falls with the
//!    error, with scatter. Missing joints have no keypoint (confidence 0 in OpenPose files).
//! 7. *Left/right swaps.* With probability [`NoiseOptions::swap_rate`] per person and view,
//!    detections are exchanged between mirror joints: all pairs (a whole-body flip, with
//!    probability [`NoiseOptions::whole_body_swap_fraction`]) or one pair drawn uniformly (a
//!    limb). Confidences travel with the detections.
//!
//! Randomness: every decision draws from its own `ChaCha8Rng`, seeded from `(seed, camera,
//! frame, person, joint, purpose)` by a SplitMix64 hash, so results do not depend on the
//! order in which views are processed, and changing one rate leaves the other decisions
//! unchanged (raising `dropout_rate` drops a superset of joints).
//!
//! # Example
//!
//! ```
//! use gcpose::nalgebra::Vector3;
//! use gcpose::rigs::{Lens, ring};
//! use gcpose::synth::noise::{
//!     BodyParts, Fate, Keypoint, MIN_CONFIDENCE, NoiseOptions, PersonDetection, ViewDetections, ViewKey,
//!     detect_sequence, detect_sequence_per_camera, detect_view, hidden_by_sphere, second_person_joints,
//!     second_person_offset,
//! };
//!
//! let rig = ring(3, 5.0, 1.5, &Vector3::new(0.0, 0.0, 1.0), &Lens::default())?;
//! // A stick figure of five joints: head, hips and hands.
//! let person = |dx: f64| -> Vec<Vector3<f64>> {
//!     [[0.0, 0.0, 1.7], [0.1, 0.0, 1.0], [-0.1, 0.0, 1.0], [0.3, 0.0, 1.1], [-0.3, 0.0, 1.1]]
//!         .iter().map(|&[x, y, z]| Vector3::new(x + dx, y, z)).collect()
//! };
//! let frames = vec![person(0.0), person(0.05)];
//! let parts = BodyParts { left_right: &[(1, 2), (3, 4)], torso: &[0, 1, 2] };
//!
//! // Without corruption, every joint is detected at its exact projection.
//! let ideal = NoiseOptions::ideal();
//! ideal.validate()?;
//! let key = ViewKey { seed: 5, camera: 1, frame: 0 };
//! let v: ViewDetections = detect_view(&rig.cameras[1], &frames[0], None, &parts, &ideal, key)?;
//! let s: &PersonDetection = &v.subject;
//! assert!(v.second_person.is_none() && s.fate.iter().all(|f| *f == Fate::Inlier));
//! for (k, x) in s.keypoints.iter().zip(&s.ideal) {
//!     let Keypoint { pixel, confidence } = k.expect("detected");
//!     assert!((pixel - x.expect("in front")).norm() < 1e-9 && confidence == 1.0);
//! }
//! assert_eq!(s.openpose_triplets().len(), 5);
//!
//! // With the default detector, confidences stay in [MIN_CONFIDENCE, 1] and each view is the
//! // one `detect_view` gives for its key, whichever function drew it.
//! let mut opts: NoiseOptions = "sigma_px=2,second_person=true".parse()?;
//! assert!(opts.set("sigma", "1").is_err());
//! opts.set("dropout_rate", "1.5")?;
//! assert!(opts.validate().is_err());
//! opts.set("dropout_rate", "0.1")?;
//! let seq = detect_sequence(&rig, &frames, &parts, &opts, 5)?;
//! assert!(seq.iter().flatten().flat_map(|v| v.subject.keypoints.iter().flatten())
//!     .all(|k| (MIN_CONFIDENCE..=1.0).contains(&k.confidence)));
//! let second = second_person_joints(&frames, 0, &opts, 5);
//! // 30 frames later is the same instant on these 2 frames: the second person plays the
//! // subject's other frame instead.
//! assert_eq!(opts.second_person_time_shift % 2, 0);
//! assert!(((second[0] - frames[1][0]).norm() - opts.second_person_distance_m).abs() < 1e-9);
//! assert_eq!(second_person_offset(&opts, 5).z, 0.0);
//! assert_eq!(seq[0][1], detect_view(&rig.cameras[1], &frames[0], Some(&second), &parts, &opts, key)?);
//! let per_camera = vec![frames.clone(); 3];
//! assert_eq!(detect_sequence_per_camera(&rig, &per_camera, &parts, &opts, 5)?, seq);
//!
//! // The torso proxy hides a point right behind it.
//! let (eye, centre) = (Vector3::new(5.0, 0.0, 1.0), Vector3::new(0.0, 0.0, 1.0));
//! assert!(hidden_by_sphere(&eye, &Vector3::new(-0.5, 0.0, 1.0), &centre, 0.15));
//! assert!(!hidden_by_sphere(&eye, &Vector3::new(0.5, 0.0, 1.0), &centre, 0.15));
//! # Ok::<(), gcpose::Error>(())
//! ```

use crate::camera::{Camera, Rig};
use crate::{Error, Result};
use nalgebra::{Vector2, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;
use std::str::FromStr;

/// Smallest confidence given to a detected keypoint: 0 is reserved for "missing".
///
/// Example: [the module's](crate::synth::noise#example).
pub const MIN_CONFIDENCE: f64 = 0.01;

/// Options of the detector model (see the module documentation for the model itself).
/// Every field parses from a string (`f64`, `bool`, `usize`; `student_t_nu` also from
/// `none`), and the whole struct from `key=value` pairs, see [`NoiseOptions::from_str`].
///
/// Example: [the module's](crate::synth::noise#example).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NoiseOptions {
    /// Per-axis standard deviation of the keypoint error, px. Default 3 (a good detector on
    /// 1000 px images).
    pub sigma_px: f64,
    /// Degrees of freedom of the Student-t error; `None` for Gaussian. Must be > 0.
    /// Default `Some(5)`.
    pub student_t_nu: Option<f64>,
    /// Probability that a detected joint is an outlier uniform in the image. Default 0.02.
    pub outlier_rate: f64,
    /// Probability per person and view of a left/right swap. Default 0.02.
    pub swap_rate: f64,
    /// Fraction of swaps that flip the whole body rather than one pair. Default 0.25.
    pub whole_body_swap_fraction: f64,
    /// Probability that a visible joint is missed. Default 0.02.
    pub dropout_rate: f64,
    /// Whether joints hidden behind the torso proxy are missing. Default true.
    pub occlusion: bool,
    /// Radius of the torso's proxy sphere, m. Default 0.15 (half a shoulder width: on CMU walking seen by the default dome, 7 % of keypoints are hidden, mostly elbows, wrists and hips).
    pub torso_radius_m: f64,
    /// Error at which an inlier's confidence falls to `exp(-1/2) ≈ 0.61` before scatter, px.
    /// Default 10.
    pub confidence_scale_px: f64,
    /// Standard deviation of the scatter added to the confidence. Default 0.08.
    pub confidence_noise: f64,
    /// Whether to add a second person (a displaced, time-shifted copy of the subject).
    /// Default false.
    pub second_person: bool,
    /// Horizontal distance of the second person from the subject, m (z-up worlds). Default 2.
    pub second_person_distance_m: f64,
    /// The second person replays the subject's motion this many frames later, modulo the
    /// sequence length; where that is 0 (a sequence of 30, 15, 10 ... frames at the default),
    /// half the sequence later instead, so that the second person is never the subject at the
    /// same instant on a sequence of two frames or more ([`second_person_joints`]). At the same
    /// instant it is the subject moved rigidly, which the views' epipolar geometry cannot tell
    /// from a moved camera ([`crate::calibrate::subject::consistent_tracks`]). Must be > 0 with
    /// `second_person`. Default 30.
    pub second_person_time_shift: usize,
}

impl Default for NoiseOptions {
    fn default() -> Self {
        Self {
            sigma_px: 3.0,
            student_t_nu: Some(5.0),
            outlier_rate: 0.02,
            swap_rate: 0.02,
            whole_body_swap_fraction: 0.25,
            dropout_rate: 0.02,
            occlusion: true,
            torso_radius_m: 0.15,
            confidence_scale_px: 10.0,
            confidence_noise: 0.08,
            second_person: false,
            second_person_distance_m: 2.0,
            second_person_time_shift: 30,
        }
    }
}

impl NoiseOptions {
    /// No corruption at all: exact projections with confidence 1, missing only outside the
    /// image or behind the camera.
    ///
    /// Example: [the module's](crate::synth::noise#example).
    pub fn ideal() -> Self {
        Self {
            sigma_px: 0.0,
            student_t_nu: None,
            outlier_rate: 0.0,
            swap_rate: 0.0,
            dropout_rate: 0.0,
            occlusion: false,
            confidence_noise: 0.0,
            ..Self::default()
        }
    }

    /// Rates in `[0, 1]`, non-negative finite scales, `ν > 0`, positive torso radius and
    /// confidence scale.
    ///
    /// Example: [the module's](crate::synth::noise#example).
    pub fn validate(&self) -> Result<()> {
        let bad = |what: &str, v: f64| Err(Error::Invalid(format!("noise option {what} = {v}")));
        for (name, v) in [
            ("outlier_rate", self.outlier_rate),
            ("swap_rate", self.swap_rate),
            ("whole_body_swap_fraction", self.whole_body_swap_fraction),
            ("dropout_rate", self.dropout_rate),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return bad(&format!("{name} must lie in [0, 1]:"), v);
            }
        }
        for (name, v) in [
            ("sigma_px", self.sigma_px),
            ("confidence_noise", self.confidence_noise),
            ("second_person_distance_m", self.second_person_distance_m),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(&format!("{name} must be finite and >= 0:"), v);
            }
        }
        for (name, v) in [
            ("torso_radius_m", self.torso_radius_m),
            ("confidence_scale_px", self.confidence_scale_px),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(&format!("{name} must be finite and > 0:"), v);
            }
        }
        if let Some(nu) = self.student_t_nu {
            if !(nu.is_finite() && nu > 0.0) {
                return bad("student_t_nu must be finite and > 0:", nu);
            }
        }
        if self.second_person && self.second_person_time_shift == 0 {
            return Err(Error::Invalid(
                "noise option second_person_time_shift must be > 0 with second_person: a second person at the subject's instant is the subject moved rigidly".into(),
            ));
        }
        Ok(())
    }

    /// Sets one field from text, by its name (`sigma_px`, `student_t_nu` (a number or
    /// `none`), `outlier_rate`, `swap_rate`, `whole_body_swap_fraction`, `dropout_rate`,
    /// `occlusion`, `torso_radius_m`, `confidence_scale_px`, `confidence_noise`,
    /// `second_person`, `second_person_distance_m`, `second_person_time_shift`).
    ///
    /// Example: [the module's](crate::synth::noise#example).
    pub fn set(&mut self, key: &str, value: &str) -> Result<()> {
        fn p<T: FromStr>(key: &str, value: &str) -> Result<T> {
            value
                .trim()
                .parse()
                .map_err(|_| Error::Invalid(format!("noise option {key}: cannot parse `{value}`")))
        }
        let v = value;
        match key.trim() {
            "sigma_px" => self.sigma_px = p(key, v)?,
            "student_t_nu" => {
                self.student_t_nu = if v.trim().eq_ignore_ascii_case("none") {
                    None
                } else {
                    Some(p(key, v)?)
                }
            }
            "outlier_rate" => self.outlier_rate = p(key, v)?,
            "swap_rate" => self.swap_rate = p(key, v)?,
            "whole_body_swap_fraction" => self.whole_body_swap_fraction = p(key, v)?,
            "dropout_rate" => self.dropout_rate = p(key, v)?,
            "occlusion" => self.occlusion = p(key, v)?,
            "torso_radius_m" => self.torso_radius_m = p(key, v)?,
            "confidence_scale_px" => self.confidence_scale_px = p(key, v)?,
            "confidence_noise" => self.confidence_noise = p(key, v)?,
            "second_person" => self.second_person = p(key, v)?,
            "second_person_distance_m" => self.second_person_distance_m = p(key, v)?,
            "second_person_time_shift" => self.second_person_time_shift = p(key, v)?,
            other => {
                return Err(Error::Invalid(format!("unknown noise option `{other}`")));
            }
        }
        Ok(())
    }
}

impl FromStr for NoiseOptions {
    type Err = Error;

    /// Parses `key=value` pairs separated by commas over the defaults, then validates:
    /// `"sigma_px=2,student_t_nu=none,occlusion=false"`. `ideal` starts from
    /// [`NoiseOptions::ideal`] instead (`"ideal,sigma_px=1"`); an empty string gives the
    /// defaults.
    fn from_str(s: &str) -> Result<Self> {
        let mut o = Self::default();
        for item in s.split(',').map(str::trim).filter(|i| !i.is_empty()) {
            if item == "ideal" {
                o = Self::ideal();
                continue;
            }
            let (k, v) = item.split_once('=').ok_or_else(|| {
                Error::Invalid(format!("noise option `{item}`: expected key=value"))
            })?;
            o.set(k, v)?;
        }
        o.validate()?;
        Ok(o)
    }
}

/// The joints the model needs to know about, as indices into the joint list (take them from
/// the keypoint layout).
///
/// Example: [the module's](crate::synth::noise#example).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BodyParts<'a> {
    /// Mirror pairs `(left, right)`, swapped by [`NoiseOptions::swap_rate`].
    pub left_right: &'a [(usize, usize)],
    /// Joints whose mean is the centre of the torso proxy (hips and shoulders, say).
    pub torso: &'a [usize],
}

impl BodyParts<'_> {
    fn validate(&self, joints: usize, opts: &NoiseOptions) -> Result<()> {
        let bad = self
            .left_right
            .iter()
            .flat_map(|&(l, r)| [l, r])
            .chain(self.torso.iter().copied())
            .find(|&i| i >= joints);
        if let Some(i) = bad {
            return Err(Error::Invalid(format!(
                "body parts name joint {i}, but there are {joints} joints"
            )));
        }
        if opts.occlusion && self.torso.is_empty() {
            return Err(Error::Invalid(
                "noise: occlusion needs the torso joints (BodyParts::torso is empty)".into(),
            ));
        }
        if opts.swap_rate > 0.0 && self.left_right.is_empty() {
            return Err(Error::Invalid(
                "noise: swap_rate > 0 needs left/right pairs (BodyParts::left_right is empty)"
                    .into(),
            ));
        }
        Ok(())
    }
}

/// One detected keypoint.
///
/// Example: [the module's](crate::synth::noise#example).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Keypoint {
    /// Pixel, inside the image.
    pub pixel: Vector2<f64>,
    /// Confidence in `[MIN_CONFIDENCE, 1]`.
    pub confidence: f64,
}

/// What happened to one joint's detection.
///
/// Example: [the module's](crate::synth::noise#example).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fate {
    /// Detected with noise.
    Inlier,
    /// Replaced by a uniform point in the image.
    Outlier,
    /// Behind the camera: missing.
    BehindCamera,
    /// Outside the image (ideal or noisy): missing.
    OutsideImage,
    /// Hidden by the torso proxy: missing.
    Occluded,
    /// Dropped at random: missing.
    Dropped,
}

/// The detections of one person in one view, with the truth beside them.
///
/// Example: [the module's](crate::synth::noise#example).
#[derive(Clone, Debug, PartialEq)]
pub struct PersonDetection {
    /// Keypoint `j` as the detector reports it (`None`: missing). After a swap, entry `j`
    /// holds the detection of `j`'s mirror joint.
    pub keypoints: Vec<Option<Keypoint>>,
    /// The exact projection of joint `j` (`None` behind the camera).
    pub ideal: Vec<Option<Vector2<f64>>>,
    /// The fate of the detection now in entry `j` (it moves with the detection in a swap).
    pub fate: Vec<Fate>,
    /// Whether entry `j` was swapped with its mirror.
    pub swapped: Vec<bool>,
}

impl PersonDetection {
    /// The keypoints as OpenPose writes them: `[x, y, confidence]` per joint, `[0, 0, 0]` for a
    /// missing one.
    ///
    /// Example: [the module's](crate::synth::noise#example).
    pub fn openpose_triplets(&self) -> Vec<[f64; 3]> {
        self.keypoints
            .iter()
            .map(|k| k.map_or([0.0; 3], |k| [k.pixel.x, k.pixel.y, k.confidence]))
            .collect()
    }
}

/// The detections of one view (camera and frame).
///
/// Example: [the module's](crate::synth::noise#example).
#[derive(Clone, Debug, PartialEq)]
pub struct ViewDetections {
    /// The subject.
    pub subject: PersonDetection,
    /// The second person, when asked for.
    pub second_person: Option<PersonDetection>,
}

/// Which view a detection belongs to: with the seed, it determines every random draw.
///
/// Example: [the module's](crate::synth::noise#example).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ViewKey {
    /// The user's seed.
    pub seed: u64,
    /// Camera index in the rig.
    pub camera: usize,
    /// Frame index.
    pub frame: usize,
}

const SUBJECT: u64 = 0;
const SECOND: u64 = 1;
// Purposes of a random stream.
const P_DROP: u64 = 1;
const P_OUTLIER: u64 = 2;
const P_NOISE: u64 = 3;
const P_CONFIDENCE: u64 = 4;
const P_SWAP: u64 = 5;
const P_SECOND_PLACE: u64 = 6;
// The joint index used for per-view (not per-joint) streams.
const WHOLE_VIEW: u64 = u64::MAX;

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

fn stream(parts: &[u64]) -> ChaCha8Rng {
    let h = parts
        .iter()
        .fold(0x2545_f491_4f6c_dd1d, |h, &p| splitmix(h ^ splitmix(p)));
    ChaCha8Rng::seed_from_u64(h)
}

/// A uniform draw in `(0, 1]`, safe for `ln`.
fn open_unit(rng: &mut ChaCha8Rng) -> f64 {
    1.0 - rng.random::<f64>()
}

/// Two independent standard normals (Box-Muller).
fn normal2(rng: &mut ChaCha8Rng) -> Vector2<f64> {
    let r = (-2.0 * open_unit(rng).ln()).sqrt();
    let a = 2.0 * PI * rng.random::<f64>();
    Vector2::new(r * a.cos(), r * a.sin())
}

/// A Gamma(shape, 1) draw (Marsaglia & Tsang, ACM TOMS 26(3), 2000; shape < 1 by
/// `Gamma(a) = Gamma(a + 1) U^(1/a)`).
fn gamma(rng: &mut ChaCha8Rng, shape: f64) -> f64 {
    if shape < 1.0 {
        return gamma(rng, shape + 1.0) * open_unit(rng).powf(1.0 / shape);
    }
    let d = shape - 1.0 / 3.0;
    let c = 1.0 / (9.0 * d).sqrt();
    loop {
        let x = normal2(rng).x;
        let v = (1.0 + c * x).powi(3);
        if v <= 0.0 {
            continue;
        }
        let u = open_unit(rng);
        if u.ln() < 0.5 * x * x + d - d * v + d * v.ln() {
            return d * v;
        }
    }
}

/// The 2D error of an inlier (step 5 of the model).
fn keypoint_error(rng: &mut ChaCha8Rng, opts: &NoiseOptions) -> Vector2<f64> {
    let z = normal2(rng);
    match opts.student_t_nu {
        None => z * opts.sigma_px,
        Some(nu) => {
            let s = if nu > 2.0 {
                opts.sigma_px * ((nu - 2.0) / nu).sqrt()
            } else {
                opts.sigma_px
            };
            let v = 2.0 * gamma(rng, nu / 2.0);
            z * (s / (v / nu).sqrt())
        }
    }
}

/// Whether the torso proxy (sphere of radius `rho` at `centre`) hides `x` from `eye`: `x` is
/// outside the sphere and the segment eye → x passes through it.
///
/// Example: [the module's](crate::synth::noise#example).
pub fn hidden_by_sphere(
    eye: &Vector3<f64>,
    x: &Vector3<f64>,
    centre: &Vector3<f64>,
    rho: f64,
) -> bool {
    if (x - centre).norm() <= rho {
        return false;
    }
    let d = x - eye;
    let t = ((centre - eye).dot(&d) / d.norm_squared()).clamp(0.0, 1.0);
    t < 1.0 && (eye + t * d - centre).norm() < rho
}

/// Whether `x` lies beyond the radius where `camera`'s radial distortion folds back
/// ([`crate::camera::Distortion::radially_monotonic`]): outside what the lens images.
fn beyond_fold(camera: &Camera, x: &Vector3<f64>) -> bool {
    let xc = camera.pose.transform(x);
    let r2 = (xc.x * xc.x + xc.y * xc.y) / (xc.z * xc.z);
    !camera.distortion.radially_monotonic(r2)
}

fn detect_person(
    camera: &Camera,
    joints: &[Vector3<f64>],
    parts: &BodyParts,
    opts: &NoiseOptions,
    key: &ViewKey,
    person: u64,
) -> PersonDetection {
    let n = joints.len();
    let ids = |j: u64, purpose: u64| {
        stream(&[
            key.seed,
            key.camera as u64,
            key.frame as u64,
            person,
            j,
            purpose,
        ])
    };
    let eye = camera.center();
    let torso_centre = (!parts.torso.is_empty()).then(|| {
        parts.torso.iter().map(|&i| joints[i]).sum::<Vector3<f64>>() / parts.torso.len() as f64
    });
    let [w, h] = camera.image_size;
    let mut keypoints = Vec::with_capacity(n);
    let mut ideal = Vec::with_capacity(n);
    let mut fate = Vec::with_capacity(n);
    for (j, x) in joints.iter().enumerate() {
        let jj = j as u64;
        let in_front = camera.depth(x) > 0.0;
        let px = in_front.then(|| camera.project(x));
        ideal.push(px);
        let (kp, f) = match px {
            None => (None, Fate::BehindCamera),
            Some(p) if !camera.in_image(&p) || beyond_fold(camera, x) => (None, Fate::OutsideImage),
            Some(p) => {
                let occluded = opts.occlusion
                    && torso_centre
                        .is_some_and(|c| hidden_by_sphere(&eye, x, &c, opts.torso_radius_m));
                if occluded {
                    (None, Fate::Occluded)
                } else if ids(jj, P_DROP).random::<f64>() < opts.dropout_rate {
                    (None, Fate::Dropped)
                } else {
                    let mut r = ids(jj, P_OUTLIER);
                    if r.random::<f64>() < opts.outlier_rate {
                        let pixel = Vector2::new(r.random::<f64>() * w, r.random::<f64>() * h);
                        let confidence = open_unit(&mut r).max(MIN_CONFIDENCE);
                        (Some(Keypoint { pixel, confidence }), Fate::Outlier)
                    } else {
                        let e = keypoint_error(&mut ids(jj, P_NOISE), opts);
                        let pixel = p + e;
                        if camera.in_image(&pixel) {
                            let s = opts.confidence_scale_px;
                            let scatter =
                                opts.confidence_noise * normal2(&mut ids(jj, P_CONFIDENCE)).x;
                            let confidence = ((-e.norm_squared() / (2.0 * s * s)).exp() + scatter)
                                .clamp(MIN_CONFIDENCE, 1.0);
                            (Some(Keypoint { pixel, confidence }), Fate::Inlier)
                        } else {
                            (None, Fate::OutsideImage)
                        }
                    }
                }
            }
        };
        keypoints.push(kp);
        fate.push(f);
    }
    let mut swapped = vec![false; n];
    let mut r = ids(WHOLE_VIEW, P_SWAP);
    if !parts.left_right.is_empty() && r.random::<f64>() < opts.swap_rate {
        let pairs: Vec<(usize, usize)> = if r.random::<f64>() < opts.whole_body_swap_fraction {
            parts.left_right.to_vec()
        } else {
            vec![parts.left_right[r.random_range(0..parts.left_right.len())]]
        };
        for (l, rr) in pairs {
            keypoints.swap(l, rr);
            fate.swap(l, rr);
            swapped[l] = true;
            swapped[rr] = true;
        }
    }
    PersonDetection {
        keypoints,
        ideal,
        fate,
        swapped,
    }
}

/// Detections of one view: the subject's `joints` (one frame, world coordinates) seen by
/// `camera`, and, when given, a second person's joints. `parts` indexes into the joint list.
///
/// Example: [the module's](crate::synth::noise#example).
pub fn detect_view(
    camera: &Camera,
    joints: &[Vector3<f64>],
    second: Option<&[Vector3<f64>]>,
    parts: &BodyParts,
    opts: &NoiseOptions,
    key: ViewKey,
) -> Result<ViewDetections> {
    opts.validate()?;
    parts.validate(joints.len(), opts)?;
    if let Some(s) = second {
        if s.len() != joints.len() {
            return Err(Error::Invalid(format!(
                "second person has {} joints, the subject {}",
                s.len(),
                joints.len()
            )));
        }
    }
    Ok(ViewDetections {
        subject: detect_person(camera, joints, parts, opts, &key, SUBJECT),
        second_person: second.map(|s| detect_person(camera, s, parts, opts, &key, SECOND)),
    })
}

/// The horizontal displacement of the second person for a given seed: length
/// `opts.second_person_distance_m`, direction uniform in the z = 0 plane.
///
/// Example: [the module's](crate::synth::noise#example).
pub fn second_person_offset(opts: &NoiseOptions, seed: u64) -> Vector3<f64> {
    let a = 2.0
        * PI
        * stream(&[
            seed,
            WHOLE_VIEW,
            WHOLE_VIEW,
            SECOND,
            WHOLE_VIEW,
            P_SECOND_PLACE,
        ])
        .random::<f64>();
    opts.second_person_distance_m * Vector3::new(a.cos(), a.sin(), 0.0)
}

/// The second person's joints at `frame`: the subject's joints at `frame + s` (modulo the
/// sequence length `n`) moved by [`second_person_offset`], where `s =
/// second_person_time_shift mod n`, or `n / 2` where that is 0: on a sequence of two frames or
/// more the second person is never the subject at the same instant (on one frame it is).
/// Sequences longer than the shift keep it as it is.
///
/// Example: [the module's](crate::synth::noise#example).
pub fn second_person_joints(
    frames: &[Vec<Vector3<f64>>],
    frame: usize,
    opts: &NoiseOptions,
    seed: u64,
) -> Vec<Vector3<f64>> {
    if frames.is_empty() {
        return Vec::new();
    }
    let offset = second_person_offset(opts, seed);
    let n = frames.len();
    let shift = match opts.second_person_time_shift % n {
        0 => n / 2,
        s => s,
    };
    frames[(frame + shift) % n]
        .iter()
        .map(|x| x + offset)
        .collect()
}

/// Detections of a whole sequence in a whole rig, indexed `[frame][camera]`: `frames[f][j]` is
/// joint `j` at frame `f` (world coordinates). Every view equals what [`detect_view`] gives
/// with `ViewKey { seed, camera, frame }`, and with [`second_person_joints`] when
/// `opts.second_person`.
///
/// Example: [the module's](crate::synth::noise#example).
pub fn detect_sequence(
    rig: &Rig,
    frames: &[Vec<Vector3<f64>>],
    parts: &BodyParts,
    opts: &NoiseOptions,
    seed: u64,
) -> Result<Vec<Vec<ViewDetections>>> {
    detect_sequences(rig, &|_| frames, frames.len(), parts, opts, seed)
}

/// [`detect_sequence`] where each camera sees its own sequence, `frames[c][f][j]`: the
/// cameras of an unsynchronized rig expose frame `f` at different times (issue 15's time
/// offsets), so each samples the motion at its own instants. Every sequence must have the
/// same number of frames; the noise of view `(c, f)` is the same as [`detect_sequence`]'s.
///
/// Example: [the module's](crate::synth::noise#example).
pub fn detect_sequence_per_camera(
    rig: &Rig,
    frames: &[Vec<Vec<Vector3<f64>>>],
    parts: &BodyParts,
    opts: &NoiseOptions,
    seed: u64,
) -> Result<Vec<Vec<ViewDetections>>> {
    if frames.len() != rig.len() {
        return Err(Error::Invalid(format!(
            "{} per-camera sequences for {} cameras",
            frames.len(),
            rig.len()
        )));
    }
    let n = frames.first().map_or(0, Vec::len);
    if let Some(c) = frames.iter().position(|f| f.len() != n) {
        return Err(Error::Invalid(format!(
            "camera {c}'s sequence has {} frames, camera 0's {n}",
            frames[c].len()
        )));
    }
    detect_sequences(rig, &|c| &frames[c], n, parts, opts, seed)
}

fn detect_sequences<'a>(
    rig: &Rig,
    frames_of: &(dyn Fn(usize) -> &'a [Vec<Vector3<f64>>] + Sync),
    num_frames: usize,
    parts: &BodyParts,
    opts: &NoiseOptions,
    seed: u64,
) -> Result<Vec<Vec<ViewDetections>>> {
    use rayon::prelude::*;
    opts.validate()?;
    let joints0 = (0..rig.len())
        .find_map(|c| frames_of(c).first())
        .map_or(0, Vec::len);
    for c in 0..rig.len() {
        if let Some((f, fr)) = frames_of(c)
            .iter()
            .enumerate()
            .find(|(_, fr)| fr.len() != joints0)
        {
            return Err(Error::Invalid(format!(
                "camera {c}, frame {f} has {} joints, frame 0 has {joints0}",
                fr.len()
            )));
        }
    }
    (0..num_frames)
        .into_par_iter()
        .map(|f| {
            rig.cameras
                .iter()
                .enumerate()
                .map(|(c, cam)| {
                    let frames = frames_of(c);
                    let second = opts
                        .second_person
                        .then(|| second_person_joints(frames, f, opts, seed));
                    let key = ViewKey {
                        seed,
                        camera: c,
                        frame: f,
                    };
                    detect_view(cam, &frames[f], second.as_deref(), parts, opts, key)
                })
                .collect::<Result<Vec<_>>>()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Intrinsics, Pose};

    /// A camera 4 m from the origin on -y, looking along +y, 1000 × 1000 px, f = 1000 px.
    fn camera() -> Camera {
        let eye = Vector3::new(0.0, -4.0, 1.0);
        let pose = Pose::look_at(&eye, &Vector3::new(0.0, 0.0, 1.0), &Vector3::z()).unwrap();
        Camera::new(
            "c",
            Intrinsics::new(1000.0, 500.0, 500.0),
            pose,
            [1000.0, 1000.0],
        )
    }

    /// 17 joints spread over a 1 m × 1 m × 1.8 m box around the origin, in view.
    fn joints(rng: &mut ChaCha8Rng) -> Vec<Vector3<f64>> {
        (0..17)
            .map(|_| {
                Vector3::new(
                    rng.random_range(-0.5..0.5),
                    rng.random_range(-0.5..0.5),
                    rng.random_range(0.1..1.9),
                )
            })
            .collect()
    }

    const PAIRS: [(usize, usize); 3] = [(1, 2), (3, 4), (5, 6)];
    const TORSO: [usize; 4] = [7, 8, 9, 10];

    fn parts() -> BodyParts<'static> {
        BodyParts {
            left_right: &PAIRS,
            torso: &TORSO,
        }
    }

    /// Runs `views` independent views and gathers every person detection.
    fn many(opts: &NoiseOptions, views: usize, seed: u64) -> Vec<PersonDetection> {
        let cam = camera();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..views)
            .map(|f| {
                let key = ViewKey {
                    seed,
                    camera: 0,
                    frame: f,
                };
                detect_view(&cam, &joints(&mut rng), None, &parts(), opts, key)
                    .unwrap()
                    .subject
            })
            .collect()
    }

    fn errors(ds: &[PersonDetection]) -> Vec<(Vector2<f64>, f64)> {
        ds.iter()
            .flat_map(|d| {
                (0..d.keypoints.len()).filter_map(move |j| {
                    let k = d.keypoints[j]?;
                    (d.fate[j] == Fate::Inlier && !d.swapped[j])
                        .then(|| (k.pixel - d.ideal[j].unwrap(), k.confidence))
                })
            })
            .collect()
    }

    fn noise_only(nu: Option<f64>) -> NoiseOptions {
        NoiseOptions {
            sigma_px: 2.0,
            student_t_nu: nu,
            confidence_noise: 0.08,
            ..NoiseOptions::ideal()
        }
    }

    #[test]
    fn gaussian_noise_has_the_asked_sigma() {
        let e = errors(&many(&noise_only(None), 2000, 11));
        assert!(e.len() > 30000);
        for axis in 0..2 {
            let m = e.iter().map(|(v, _)| v[axis]).sum::<f64>() / e.len() as f64;
            let var = e.iter().map(|(v, _)| (v[axis] - m).powi(2)).sum::<f64>() / e.len() as f64;
            assert!(m.abs() < 0.05, "mean {m}");
            assert!((var.sqrt() - 2.0).abs() < 0.04, "sigma {}", var.sqrt());
        }
    }

    #[test]
    fn student_t_has_heavier_tails_and_the_same_sigma() {
        let frac = |e: &[(Vector2<f64>, f64)], k: f64| {
            e.iter().filter(|(v, _)| v.x.abs() > k * 2.0).count() as f64 / e.len() as f64
        };
        let g = errors(&many(&noise_only(None), 2000, 12));
        let t = errors(&many(&noise_only(Some(5.0)), 2000, 12));
        // Beyond 4 sigma per axis: 6e-5 for a Gaussian, 3.6e-3 for t5 at unit variance.
        assert!(frac(&g, 4.0) < 5e-4, "{}", frac(&g, 4.0));
        assert!(frac(&t, 4.0) > 2e-3, "{}", frac(&t, 4.0));
        // t with nu = 30 has finite kurtosis: its sample sigma converges.
        let t30 = errors(&many(&noise_only(Some(30.0)), 2000, 13));
        let s = (t30.iter().map(|(v, _)| v.x * v.x).sum::<f64>() / t30.len() as f64).sqrt();
        assert!((s - 2.0).abs() < 0.06, "{s}");
    }

    #[test]
    fn confidence_falls_with_the_error() {
        let opts = NoiseOptions {
            sigma_px: 6.0,
            ..noise_only(None)
        };
        let e = errors(&many(&opts, 1000, 14));
        let xs: Vec<f64> = e.iter().map(|(v, _)| v.norm()).collect();
        let ys: Vec<f64> = e.iter().map(|(_, c)| *c).collect();
        let n = xs.len() as f64;
        let (mx, my) = (xs.iter().sum::<f64>() / n, ys.iter().sum::<f64>() / n);
        let cov: f64 = xs
            .iter()
            .zip(&ys)
            .map(|(x, y)| (x - mx) * (y - my))
            .sum::<f64>();
        let vx: f64 = xs.iter().map(|x| (x - mx).powi(2)).sum();
        let vy: f64 = ys.iter().map(|y| (y - my).powi(2)).sum();
        let r = cov / (vx * vy).sqrt();
        assert!(r < -0.5, "correlation {r}");
        assert!(ys.iter().all(|&c| (MIN_CONFIDENCE..=1.0).contains(&c)));
    }

    #[test]
    fn outliers_and_dropouts_come_at_their_rates() {
        let opts = NoiseOptions {
            outlier_rate: 0.1,
            dropout_rate: 0.05,
            ..noise_only(None)
        };
        let ds = many(&opts, 2000, 15);
        let count = |f: Fate| ds.iter().flat_map(|d| &d.fate).filter(|&&x| x == f).count() as f64;
        let total = (ds.len() * 17) as f64;
        let dropped = count(Fate::Dropped) / total;
        // Outliers are drawn among the joints that were not dropped.
        let outliers = count(Fate::Outlier) / (total - count(Fate::Dropped));
        assert!((dropped - 0.05).abs() < 0.005, "{dropped}");
        assert!((outliers - 0.1).abs() < 0.007, "{outliers}");
        // Outliers lie in the image, mostly far from the truth, and some are confident.
        let mut far = 0;
        let mut confident = 0;
        for d in &ds {
            for j in 0..17 {
                if d.fate[j] == Fate::Outlier {
                    let k = d.keypoints[j].unwrap();
                    assert!(camera().in_image(&k.pixel));
                    far += ((k.pixel - d.ideal[j].unwrap()).norm() > 50.0) as usize;
                    confident += (k.confidence > 0.8) as usize;
                }
            }
        }
        let n = count(Fate::Outlier);
        assert!(far as f64 > 0.8 * n && confident as f64 > 0.1 * n);
        // Raising the dropout rate drops a superset of joints (per-decision streams).
        let more = many(
            &NoiseOptions {
                dropout_rate: 0.2,
                ..opts
            },
            2000,
            15,
        );
        for (a, b) in ds.iter().zip(&more) {
            for j in 0..17 {
                if a.fate[j] == Fate::Dropped {
                    assert_eq!(b.fate[j], Fate::Dropped);
                }
            }
        }
    }

    #[test]
    fn swaps_exchange_mirror_joints() {
        let whole = NoiseOptions {
            swap_rate: 1.0,
            whole_body_swap_fraction: 1.0,
            ..NoiseOptions::ideal()
        };
        for d in many(&whole, 20, 16) {
            for &(l, r) in &PAIRS {
                assert_eq!(d.keypoints[l].unwrap().pixel, d.ideal[r].unwrap());
                assert_eq!(d.keypoints[r].unwrap().pixel, d.ideal[l].unwrap());
                assert!(d.swapped[l] && d.swapped[r]);
            }
            assert_eq!(d.keypoints[0].unwrap().pixel, d.ideal[0].unwrap());
        }
        let limb = NoiseOptions {
            whole_body_swap_fraction: 0.0,
            ..whole
        };
        for d in many(&limb, 50, 17) {
            assert_eq!(d.swapped.iter().filter(|&&s| s).count(), 2);
        }
        let some = NoiseOptions {
            swap_rate: 0.3,
            ..limb
        };
        let ds = many(&some, 2000, 18);
        let rate = ds.iter().filter(|d| d.swapped.iter().any(|&s| s)).count() as f64 / 2000.0;
        assert!((rate - 0.3).abs() < 0.035, "{rate}");
    }

    #[test]
    fn the_torso_hides_what_is_behind_it() {
        let cam = camera(); // at y = -4 looking along +y
        let torso: Vec<Vector3<f64>> = [(-0.15, 1.4), (0.15, 1.4), (-0.1, 0.95), (0.1, 0.95)]
            .iter()
            .map(|&(x, z)| Vector3::new(x, 0.0, z))
            .collect();
        let mut js = torso.clone();
        js.push(Vector3::new(0.0, 0.35, 1.2)); // behind the chest
        js.push(Vector3::new(0.0, -0.35, 1.2)); // in front of the chest
        js.push(Vector3::new(0.0, 0.05, 1.2)); // inside the proxy
        js.push(Vector3::new(0.6, 0.35, 1.2)); // behind, but beside the torso
        let t = [0, 1, 2, 3];
        let parts = BodyParts {
            left_right: &[],
            torso: &t,
        };
        let opts = NoiseOptions {
            occlusion: true,
            ..NoiseOptions::ideal()
        };
        let key = ViewKey {
            seed: 19,
            camera: 0,
            frame: 0,
        };
        let d = detect_view(&cam, &js, None, &parts, &opts, key)
            .unwrap()
            .subject;
        assert_eq!(
            &d.fate[4..],
            &[Fate::Occluded, Fate::Inlier, Fate::Inlier, Fate::Inlier]
        );
        assert!(d.keypoints[4].is_none() && d.keypoints[5].is_some());
        let off = NoiseOptions {
            occlusion: false,
            ..opts
        };
        let d = detect_view(&cam, &js, None, &parts, &off, key)
            .unwrap()
            .subject;
        assert!(d.fate.iter().all(|&f| f == Fate::Inlier));
    }

    #[test]
    fn joints_outside_the_view_are_missing() {
        let cam = camera();
        let js = vec![
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::new(5.0, 0.0, 1.0),  // outside the image
            Vector3::new(0.0, -6.0, 1.0), // behind the camera
        ];
        let parts = BodyParts::default();
        let key = ViewKey {
            seed: 20,
            camera: 0,
            frame: 0,
        };
        let d = detect_view(&cam, &js, None, &parts, &NoiseOptions::ideal(), key)
            .unwrap()
            .subject;
        assert_eq!(
            d.fate,
            [Fate::Inlier, Fate::OutsideImage, Fate::BehindCamera]
        );
        assert_eq!(d.keypoints[0].unwrap().confidence, 1.0);
        assert_eq!(d.keypoints[0].unwrap().pixel, cam.project(&js[0]));
        assert!(d.ideal[2].is_none() && d.keypoints[1].is_none());
        let t = d.openpose_triplets();
        assert_eq!(t[0], [d.ideal[0].unwrap().x, d.ideal[0].unwrap().y, 1.0]);
        assert_eq!(t[1..], [[0.0; 3], [0.0; 3]]);
    }

    #[test]
    fn results_depend_on_the_seed_only_not_on_order() {
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        let frames: Vec<Vec<Vector3<f64>>> = (0..40).map(|_| joints(&mut rng)).collect();
        let rig = Rig::new(vec![camera(), {
            let mut c = camera();
            c.pose = Pose::look_at(
                &Vector3::new(4.0, 0.0, 1.2),
                &Vector3::new(0.0, 0.0, 1.0),
                &Vector3::z(),
            )
            .unwrap();
            c
        }]);
        let opts = NoiseOptions {
            second_person: true,
            ..NoiseOptions::default()
        };
        let a = detect_sequence(&rig, &frames, &parts(), &opts, 5).unwrap();
        let b = detect_sequence(&rig, &frames, &parts(), &opts, 5).unwrap();
        let c = detect_sequence(&rig, &frames, &parts(), &opts, 6).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        let second = second_person_joints(&frames, 7, &opts, 5);
        let key = ViewKey {
            seed: 5,
            camera: 1,
            frame: 7,
        };
        let one = detect_view(
            &rig.cameras[1],
            &frames[7],
            Some(&second),
            &parts(),
            &opts,
            key,
        );
        assert_eq!(one.unwrap(), a[7][1]);
        // The second person is the subject 30 frames later, 2 m away horizontally.
        let shift = second[0] - frames[37][0];
        assert!((shift.norm() - 2.0).abs() < 1e-12 && shift.z == 0.0);
        let s = a[7][1].second_person.as_ref().unwrap();
        assert_eq!(s.ideal[3], Some(rig.cameras[1].project(&second[3])));
    }

    /// A shift of 30 frames is the subject's own instant on a sequence of 30 frames: the second
    /// person plays the subject half the sequence later instead, never at the subject's frame;
    /// on 40 frames, longer than the shift, it keeps its 30 frames; a shift of 0 is refused.
    #[test]
    fn the_second_person_never_shares_the_subjects_instant() {
        let mut rng = ChaCha8Rng::seed_from_u64(24);
        let mut sequence = |n: usize| -> Vec<Vec<Vector3<f64>>> {
            (0..n)
                .map(|_| {
                    (0..5)
                        .map(|_| Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0)))
                        .collect()
                })
                .collect()
        };
        let opts = NoiseOptions {
            second_person: true,
            ..NoiseOptions::default()
        };
        let offset = second_person_offset(&opts, 5);
        for (n, shift) in [(30, 15), (40, 30)] {
            let frames = sequence(n);
            for f in 0..n {
                let played: Vec<Vector3<f64>> = second_person_joints(&frames, f, &opts, 5)
                    .iter()
                    .map(|x| x - offset)
                    .collect();
                let same = |g: usize| {
                    played
                        .iter()
                        .zip(&frames[g])
                        .all(|(a, b)| (a - b).norm() < 1e-12)
                };
                assert!(!same(f), "{n} frames: frame {f} is the subject's instant");
                assert!(same((f + shift) % n), "{n} frames, frame {f}");
            }
        }
        let zero = NoiseOptions {
            second_person_time_shift: 0,
            ..opts
        };
        let e = zero.validate().unwrap_err().to_string();
        assert!(e.contains("second_person_time_shift"), "{e}");
        assert!(
            NoiseOptions {
                second_person: false,
                ..zero
            }
            .validate()
            .is_ok()
        );
    }

    #[test]
    fn options_parse_validate_and_name_the_field() {
        let o: NoiseOptions = "sigma_px=1.5, student_t_nu=none,occlusion=false,second_person=true"
            .parse()
            .unwrap();
        assert_eq!(o.sigma_px, 1.5);
        assert_eq!(o.student_t_nu, None);
        assert!(!o.occlusion && o.second_person);
        assert_eq!("".parse::<NoiseOptions>().unwrap(), NoiseOptions::default());
        assert_eq!(
            "ideal".parse::<NoiseOptions>().unwrap(),
            NoiseOptions::ideal()
        );
        let e = "outlier_rate=1.5"
            .parse::<NoiseOptions>()
            .unwrap_err()
            .to_string();
        assert!(e.contains("outlier_rate"), "{e}");
        let e = "sigma=1".parse::<NoiseOptions>().unwrap_err().to_string();
        assert!(e.contains("unknown noise option `sigma`"), "{e}");
        let e = "swap_rate=x"
            .parse::<NoiseOptions>()
            .unwrap_err()
            .to_string();
        assert!(e.contains("swap_rate") && e.contains("`x`"), "{e}");
        assert!("student_t_nu=0".parse::<NoiseOptions>().is_err());
        // Occlusion without torso joints is refused rather than silently skipped.
        let key = ViewKey {
            seed: 0,
            camera: 0,
            frame: 0,
        };
        let js = vec![Vector3::new(0.0, 0.0, 1.0)];
        let e = detect_view(
            &camera(),
            &js,
            None,
            &BodyParts::default(),
            &NoiseOptions::default(),
            key,
        );
        assert!(e.unwrap_err().to_string().contains("torso"));
    }
}
