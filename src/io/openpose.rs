//! OpenPose JSON keypoints: a folder of per-camera subfolders, one JSON file per frame.
//!
//! ```text
//! pose/
//!   cam1_json/cam01.0000.json   {"people": [{"pose_keypoints_2d": [x, y, c, x, y, c, ...]}, ...]}
//!   cam1_json/cam01.0001.json
//!   cam2_json/...
//! ```
//!
//! - The cameras are the subfolders, sorted by name (byte order, as Python's `sorted`); they are
//!   matched to the calibration's tables by position. Hidden folders (`.name`) are skipped.
//! - A camera's frames are its `*.json` files (hidden ones skipped); the frame number is the last run of digits in the
//!   file name (`cam01.0042.json` is frame 42). Other files are ignored.
//! - `0 0 0` is a missing keypoint (confidence 0). A person whose `pose_keypoints_2d` is empty
//!   (`[]`, as Pose2Sim's demo trials have next to real people) is no detection: skipped, and
//!   counted in [`ReadNotes`].
//! - A keypoint with confidence above 0 must be a pixel: finite, and within
//!   [`MAX_PIXEL`] of the origin; anything else is an error naming the file, the person and
//!   the keypoint (it would otherwise sink the whole calibration).
//! - Only the frames that every camera has are kept; the others are counted in
//!   [`Detections::dropped_frames`]. Cameras of different frame rates are read as
//!   [`Streams`] ([`read_streams_with_notes`]) and put on one timeline by
//!   [`crate::io::timeline::on_timeline`] instead.
//!
//! The writer ([`write_camera`], [`write_frame`]) writes OpenPose's own naming,
//! `<camera>_json/<camera>_<12-digit frame>_keypoints.json`, which the reader reads back.
//!
//! # Example
//!
//! ```
//! use gcpose::io::openpose::{
//!     self, CameraDetections, Detections, ImageExtent, IMAGE_MARGIN, Keypoint, MAX_OUTSIDE_FRACTION,
//!     MAX_PIXEL, MIN_EXTENT_FRACTION, MIN_EXTENT_KEYPOINTS, Person, ReadNotes, camera_folder_name,
//!     frame_file_name, frame_number, frame_to_json_string, most_confident, read_folder_with_notes,
//!     read_frame, write_camera, write_frame,
//! };
//!
//! let kp = |x: f64, y: f64, confidence: f64| Keypoint { x, y, confidence };
//! let person = |dx: f64, c: f64| Person { keypoints: vec![kp(100.0 + dx, 200.0, c), kp(0.0, 0.0, 0.0)] };
//! let (sure, unsure) = (person(0.0, 0.9), person(50.0, 0.4));
//! assert!(sure.keypoints[0].is_confident(0.3) && !sure.keypoints[1].is_confident(0.0));
//! assert_eq!(sure.keypoints[0].pixel(), gcpose::nalgebra::Vector2::new(100.0, 200.0));
//! assert!((sure.confidence_score(0.3) - 0.45).abs() < 1e-12 && sure.confident_count(0.3) == 1);
//! assert_eq!(most_confident(&[unsure.clone(), sure.clone()], 0.3), Some(1));
//! assert_eq!(most_confident(&[], 0.3), None);
//!
//! // Two cameras of three frames, written in OpenPose's naming and read back.
//! let dir = std::env::temp_dir().join(format!("gcpose-openpose-doc-{}", std::process::id()));
//! let _ = std::fs::remove_dir_all(&dir);
//! std::fs::create_dir_all(&dir)?;
//! let frames: Vec<(u64, Vec<Person>)> = (0..3).map(|f| (f, vec![unsure.clone(), sure.clone()])).collect();
//! let cam1 = write_camera(&dir, "cam1", &frames)?;
//! write_camera(&dir, "cam2", &frames)?;
//! assert_eq!(cam1, dir.join(camera_folder_name("cam1")));
//! assert_eq!(frame_number(&frame_file_name("cam1", 2)), Some(2));
//! assert_eq!(frame_number("cam01.0042.json"), Some(42));
//! assert_eq!(read_frame(&cam1.join(frame_file_name("cam1", 1)))?, frames[1].1);
//! assert!(frame_to_json_string(&frames[0].1).contains("pose_keypoints_2d"));
//! let (det, notes): (Detections, ReadNotes) = read_folder_with_notes(&dir, None)?;
//! assert!(notes.messages().is_empty() && notes.empty_people == 0);
//! assert!(det.validate().is_ok());
//! assert_eq!((det.num_cameras(), det.camera_names(), det.frames.clone()), (2, vec!["cam1_json", "cam2_json"], vec![0, 1, 2]));
//! let cam: &CameraDetections = &det.cameras[0];
//! assert_eq!(cam.frames[2][1], sure);
//! assert_eq!(openpose::read_folder(&dir, None)?, det);
//! // Each camera's frames as read, before the frames are matched across cameras.
//! let (streams, _) = openpose::read_streams_with_notes(&dir, None)?;
//! assert_eq!(streams.cameras[1].frames.len(), 3);
//! assert_eq!(streams.common_frames()?, det);
//! // Where the confident keypoints lie against declared image sizes.
//! let extents: Vec<ImageExtent> = det.image_extent(&[[1920.0, 1080.0]; 2], 0.3)?;
//! assert_eq!((extents[0].keypoints, extents[0].outside, extents[0].min, extents[0].max), (6, 0, [100.0, 200.0], [150.0, 200.0]));
//! assert!(det.check_image_extent(&[[1920.0, 1080.0]; 2], 0.3).is_ok());
//! // Declared 100 px wide, every keypoint is past the margin: the size is not these keypoints'.
//! assert!(150.0 > 100.0 * (1.0 + IMAGE_MARGIN) && MAX_OUTSIDE_FRACTION < 0.5);
//! assert!(det.check_image_extent_from(&[[100.0, 100.0]; 2], 0.3, "--image-size").is_err());
//! assert!(MIN_EXTENT_KEYPOINTS > 6 && MIN_EXTENT_FRACTION > 0.0); // too few keypoints to judge the extent
//! // A coordinate of a million pixels is corrupt, and the error names the file.
//! write_frame(&dir.join("one.json"), &[sure.clone()])?;
//! assert_eq!(read_frame(&dir.join("one.json"))?, [sure.clone()]);
//! let bad = dir.join("bad.json");
//! std::fs::write(&bad, format!(r#"{{"people": [{{"pose_keypoints_2d": [{}, 0.0, 0.9]}}]}}"#, 2.0 * MAX_PIXEL))?;
//! assert!(read_frame(&bad).unwrap_err().to_string().contains("bad.json"));
//! std::fs::remove_dir_all(&dir)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use crate::layout::Layout;
use crate::{Error, Result};
use nalgebra::Vector2;
use serde::Deserialize;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// One detected keypoint: pixel and detector confidence (0 when missing).
///
/// Example: [the module's](crate::io::openpose#example).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Keypoint {
    /// Column, px (distorted image).
    pub x: f64,
    /// Row, px (distorted image).
    pub y: f64,
    /// Detector confidence in `[0, 1]`; 0 for a missing keypoint.
    pub confidence: f64,
}

impl Keypoint {
    /// The pixel `(x, y)`.
    ///
    /// Example: [the module's](crate::io::openpose#example).
    pub fn pixel(&self) -> Vector2<f64> {
        Vector2::new(self.x, self.y)
    }

    /// Whether the keypoint is used at confidence threshold `threshold`: `confidence >
    /// threshold` (strictly, so a missing keypoint is never used at a threshold >= 0).
    ///
    /// Example: [the module's](crate::io::openpose#example).
    pub fn is_confident(&self, threshold: f64) -> bool {
        self.confidence > threshold
    }
}

/// One detected person: a keypoint per layout index.
///
/// Example: [the module's](crate::io::openpose#example).
#[derive(Clone, Debug, PartialEq)]
pub struct Person {
    /// The keypoints, in layout order.
    pub keypoints: Vec<Keypoint>,
}

impl Person {
    /// The person's confidence at threshold `threshold`: the mean over all keypoints of
    /// `c · [c > threshold]`, i.e. the sum of the confidences above the threshold divided by
    /// the number of keypoints (so that a detection with more confident keypoints scores
    /// higher). 0 for a person without keypoints.
    ///
    /// Example: [the module's](crate::io::openpose#example).
    pub fn confidence_score(&self, threshold: f64) -> f64 {
        if self.keypoints.is_empty() {
            return 0.0;
        }
        let sum: f64 = self
            .keypoints
            .iter()
            .filter(|k| k.is_confident(threshold))
            .map(|k| k.confidence)
            .sum();
        sum / self.keypoints.len() as f64
    }

    /// The number of keypoints with confidence above `threshold`.
    ///
    /// Example: [the module's](crate::io::openpose#example).
    pub fn confident_count(&self, threshold: f64) -> usize {
        self.keypoints
            .iter()
            .filter(|k| k.is_confident(threshold))
            .count()
    }
}

/// The index of the most confident person by [`Person::confidence_score`] (the first on ties),
/// `None` when there is nobody or nobody has a keypoint above the threshold. This is the
/// person-selection rule when no calibration is available.
///
/// Example: [the module's](crate::io::openpose#example).
pub fn most_confident(people: &[Person], threshold: f64) -> Option<usize> {
    let mut best: Option<(usize, f64)> = None;
    for (i, p) in people.iter().enumerate() {
        let s = p.confidence_score(threshold);
        if s > 0.0 && best.is_none_or(|(_, b)| s > b) {
            best = Some((i, s));
        }
    }
    best.map(|(i, _)| i)
}

/// The detections of one camera.
///
/// Example: [the module's](crate::io::openpose#example).
#[derive(Clone, Debug, PartialEq)]
pub struct CameraDetections {
    /// The subfolder's name (for example `cam1_json`).
    pub name: String,
    /// The subfolder.
    pub folder: PathBuf,
    /// The people of each kept frame: `frames[i]` is frame [`Detections::frames`]`[i]`.
    pub frames: Vec<Vec<Person>>,
}

/// The detections of all cameras over the frames they all have.
///
/// Example: [the module's](crate::io::openpose#example).
#[derive(Clone, Debug, PartialEq)]
pub struct Detections {
    /// The folder that was read.
    pub folder: PathBuf,
    /// The layout the keypoint counts were checked against, if one was given.
    pub layout: Option<Layout>,
    /// Keypoints per person.
    pub num_keypoints: usize,
    /// The frame numbers that every camera has, ascending.
    pub frames: Vec<u64>,
    /// The frame numbers that some camera has but not all, ascending (left out).
    pub dropped_frames: Vec<u64>,
    /// The cameras, in folder-name order.
    pub cameras: Vec<CameraDetections>,
}

impl Detections {
    /// Number of cameras.
    ///
    /// Example: [the module's](crate::io::openpose#example).
    pub fn num_cameras(&self) -> usize {
        self.cameras.len()
    }

    /// The camera folder names, in order.
    ///
    /// Example: [the module's](crate::io::openpose#example).
    pub fn camera_names(&self) -> Vec<&str> {
        self.cameras.iter().map(|c| c.name.as_str()).collect()
    }

    /// Checks the shapes that every index of the library relies on, for detections built in
    /// code (those of [`read_folder`] always pass): every camera has one entry per frame of
    /// [`Detections::frames`], every person has [`Detections::num_keypoints`] keypoints (the
    /// layout's count when a layout is given), and every keypoint's confidence is finite and,
    /// when above 0, its pixel is finite. The error names the camera folder,
    /// frame, person and keypoint.
    ///
    /// ```
    /// use gcpose::io::openpose::{CameraDetections, Detections, Keypoint, Person};
    /// let person = |n| Person { keypoints: vec![Keypoint { x: 1.0, y: 2.0, confidence: 0.9 }; n] };
    /// let camera = |name: &str, n| CameraDetections {
    ///     name: name.into(),
    ///     folder: name.into(),
    ///     frames: vec![vec![person(n)]],
    /// };
    /// let mut det = Detections {
    ///     folder: "in-memory".into(),
    ///     layout: None,
    ///     num_keypoints: 17,
    ///     frames: vec![0],
    ///     dropped_frames: vec![],
    ///     cameras: vec![camera("cam1", 17), camera("cam2", 17)],
    /// };
    /// assert!(det.validate().is_ok());
    /// det.cameras[1] = camera("cam2", 12);
    /// let e = det.validate().unwrap_err().to_string();
    /// assert!(e.contains("cam2") && e.contains("12 keypoints"), "{e}");
    /// ```
    pub fn validate(&self) -> Result<()> {
        if let Some(l) = self.layout {
            if l.num_keypoints() != self.num_keypoints {
                return Err(Error::Invalid(format!(
                    "{}: the detections have {} keypoints per person, but their layout {} has {}",
                    self.folder.display(),
                    self.num_keypoints,
                    l.name(),
                    l.num_keypoints()
                )));
            }
        }
        let n_frames = self.frames.len();
        for cam in &self.cameras {
            if cam.frames.len() != n_frames {
                return Err(Error::Invalid(format!(
                    "camera folder {}: {} frames, but the detections list {n_frames}",
                    cam.name,
                    cam.frames.len()
                )));
            }
            for (fi, people) in cam.frames.iter().enumerate() {
                for (i, p) in people.iter().enumerate() {
                    if p.keypoints.len() != self.num_keypoints {
                        return Err(Error::Invalid(format!(
                            "camera folder {}, frame {}: person {i} has {} keypoints, expected {}",
                            cam.name,
                            self.frames[fi],
                            p.keypoints.len(),
                            self.num_keypoints
                        )));
                    }
                    let bad = p.keypoints.iter().position(|k| {
                        !k.confidence.is_finite()
                            || (k.confidence > 0.0 && !(k.x.is_finite() && k.y.is_finite()))
                    });
                    if let Some(j) = bad {
                        let k = p.keypoints[j];
                        let name = self
                            .layout
                            .and_then(|l| l.keypoint_names().get(j).copied())
                            .map_or_else(String::new, |n| format!(" ({n})"));
                        return Err(Error::Invalid(format!(
                            "camera folder {}, frame {}, person {i}, keypoint {j}{name}: pixel ({}, {}) with confidence {} (a confidence must be finite, and a keypoint with a confidence above 0 a finite pixel)",
                            cam.name, self.frames[fi], k.x, k.y, k.confidence
                        )));
                    }
                }
            }
        }
        Ok(())
    }

    /// Per camera, where its confident keypoints (every person, confidence above
    /// `confidence`) lie against its declared image `sizes[c] = [width, height]` px: how many
    /// fall outside the image widened by [`IMAGE_MARGIN`] of its larger side on every edge,
    /// and their extent. Errors when `sizes` does not have one entry per camera.
    ///
    /// Example: [the module's](crate::io::openpose#example).
    pub fn image_extent(&self, sizes: &[[f64; 2]], confidence: f64) -> Result<Vec<ImageExtent>> {
        if sizes.len() != self.cameras.len() {
            return Err(Error::Invalid(format!(
                "{} image size(s) for {} cameras in {}",
                sizes.len(),
                self.cameras.len(),
                self.folder.display()
            )));
        }
        Ok(self
            .cameras
            .iter()
            .zip(sizes)
            .map(|(cam, &[w, h])| {
                let m = IMAGE_MARGIN * w.max(h);
                let mut e = ImageExtent {
                    camera: cam.name.clone(),
                    size: [w, h],
                    keypoints: 0,
                    outside: 0,
                    non_finite: 0,
                    min: [f64::INFINITY; 2],
                    max: [f64::NEG_INFINITY; 2],
                };
                for k in cam
                    .frames
                    .iter()
                    .flatten()
                    .flat_map(|p| &p.keypoints)
                    .filter(|k| k.is_confident(confidence))
                {
                    e.keypoints += 1;
                    if !(k.x.is_finite() && k.y.is_finite()) {
                        e.non_finite += 1;
                        e.outside += 1;
                        continue;
                    }
                    e.min = [e.min[0].min(k.x), e.min[1].min(k.y)];
                    e.max = [e.max[0].max(k.x), e.max[1].max(k.y)];
                    if k.x < -m || k.x > w + m || k.y < -m || k.y > h + m {
                        e.outside += 1;
                    }
                }
                e
            })
            .collect())
    }

    /// [`Detections::image_extent`], refused when a camera has more than
    /// [`MAX_OUTSIDE_FRACTION`] of its confident keypoints outside its declared image: the
    /// image size is wrong (width and height exchanged, another resolution) or the keypoints
    /// are not pixels of that image. The error names the camera, the declared size, the share
    /// outside and the keypoints' extent, and says to check `--image-size`
    /// ([`crate::calibrate::pipeline::CalibrateOptions::image_sizes`]). Returns the extents otherwise.
    ///
    /// Also refused: a camera whose confident keypoints span less than
    /// [`MIN_EXTENT_FRACTION`] of its declared image's larger side (a size far too large makes
    /// a moving subject look static).
    ///
    /// Example: [the module's](crate::io::openpose#example).
    pub fn check_image_extent(
        &self,
        sizes: &[[f64; 2]],
        confidence: f64,
    ) -> Result<Vec<ImageExtent>> {
        self.check_image_extent_from(
            sizes,
            confidence,
            "--image-size (given per camera as WxH, in the order of the camera folders)",
        )
    }

    /// [`Detections::check_image_extent`] for sizes that come from `source` (named in the
    /// error: `--image-size`, or the calibration's `size` entries for `check` and `refine`).
    ///
    /// Example: [the module's](crate::io::openpose#example).
    pub fn check_image_extent_from(
        &self,
        sizes: &[[f64; 2]],
        confidence: f64,
        source: &str,
    ) -> Result<Vec<ImageExtent>> {
        let extents = self.image_extent(sizes, confidence)?;
        for (c, e) in extents.iter().enumerate() {
            let span = (e.max[0] - e.min[0]).max(e.max[1] - e.min[1]);
            let side = e.size[0].max(e.size[1]);
            if e.keypoints >= MIN_EXTENT_KEYPOINTS
                && span.is_finite()
                && span < MIN_EXTENT_FRACTION * side
            {
                return Err(Error::Invalid(format!(
                    "camera {} ({}): its {} confident keypoints span {span:.0} px (x {:.0} to \
                     {:.0}, y {:.0} to {:.0}), less than {:.0}% of the declared {}x{} image: \
                     check {source}",
                    c + 1,
                    self.cameras[c].folder.display(),
                    e.keypoints,
                    e.min[0],
                    e.max[0],
                    e.min[1],
                    e.max[1],
                    100.0 * MIN_EXTENT_FRACTION,
                    e.size[0],
                    e.size[1],
                )));
            }
            if e.outside as f64 > MAX_OUTSIDE_FRACTION * e.keypoints as f64 {
                let extent = if e.min[0] <= e.max[0] {
                    format!(
                        "x {:.0} to {:.0}, y {:.0} to {:.0} px",
                        e.min[0], e.max[0], e.min[1], e.max[1]
                    )
                } else {
                    "none finite".to_string()
                };
                return Err(Error::Invalid(format!(
                    "camera {} ({}): {} of its {} confident keypoints ({:.1}%) lie outside the declared {}x{} image{}; their extent is {extent}: check {source}",
                    c + 1,
                    self.cameras[c].folder.display(),
                    e.outside,
                    e.keypoints,
                    100.0 * e.outside as f64 / e.keypoints.max(1) as f64,
                    e.size[0],
                    e.size[1],
                    if e.non_finite > 0 {
                        format!(" ({} not finite)", e.non_finite)
                    } else {
                        String::new()
                    },
                )));
            }
        }
        Ok(extents)
    }
}

/// Keypoints may lie this fraction of the larger image side outside the image before they
/// count as outside it: detectors extrapolate a limb that leaves the frame a little.
///
/// Example: [the module's](crate::io::openpose#example).
pub const IMAGE_MARGIN: f64 = 0.05;

/// More than this fraction of a camera's confident keypoints outside its declared image
/// (with [`IMAGE_MARGIN`]) means the declared size does not belong to the keypoints. On the
/// Pose2Sim demo with width and height exchanged, 1054 of its 12 469 confident keypoints
/// (8.5%) are outside (18% with no margin); with the right size, none.
///
/// Example: [the module's](crate::io::openpose#example).
pub const MAX_OUTSIDE_FRACTION: f64 = 0.02;

/// A camera's confident keypoints spanning less than this fraction of its declared image's
/// larger side (over the whole sequence, every person) means the declared size is far too
/// large: a person 1% of a 4K frame tall is 38 px, too small for any detector to place joints.
/// The Pose2Sim demo's confident keypoints (above 0.3, every person) span 44-54% of their
/// 1920 px side, per camera.
///
/// Example: [the module's](crate::io::openpose#example).
pub const MIN_EXTENT_FRACTION: f64 = 0.01;

/// The extent test of [`MIN_EXTENT_FRACTION`] needs this many confident keypoints in the camera
/// (a camera that glimpses a few joints once says nothing about the image size).
///
/// Example: [the module's](crate::io::openpose#example).
pub const MIN_EXTENT_KEYPOINTS: usize = 100;

/// Where one camera's confident keypoints lie against its declared image
/// ([`Detections::image_extent`]).
///
/// Example: [the module's](crate::io::openpose#example).
#[derive(Clone, Debug, PartialEq)]
pub struct ImageExtent {
    /// The camera's folder name.
    pub camera: String,
    /// The declared image size `[width, height]`, px.
    pub size: [f64; 2],
    /// Confident keypoints counted.
    pub keypoints: usize,
    /// Of those, outside the image widened by [`IMAGE_MARGIN`] (non-finite ones included).
    pub outside: usize,
    /// Of those, with a non-finite coordinate.
    pub non_finite: usize,
    /// Smallest finite `[x, y]`, px (`+inf` when there is none).
    pub min: [f64; 2],
    /// Largest finite `[x, y]`, px (`-inf` when there is none).
    pub max: [f64; 2],
}

/// The largest |x| or |y| of a detected keypoint, px: no camera has a million pixels across,
/// so a coordinate beyond is a corrupt value, not a detection far outside the image.
///
/// Example: [the module's](crate::io::openpose#example).
pub const MAX_PIXEL: f64 = 1e6;

/// What [`read_folder_with_notes`] skipped without failing.
///
/// Example: [the module's](crate::io::openpose#example).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReadNotes {
    /// People with an empty `pose_keypoints_2d` (no detection), skipped.
    pub empty_people: usize,
    /// The first file that holds one.
    pub first_empty: Option<PathBuf>,
}

impl ReadNotes {
    /// One line per note, for the user (empty when there is nothing to say).
    ///
    /// Example: [the module's](crate::io::openpose#example).
    pub fn messages(&self) -> Vec<String> {
        match &self.first_empty {
            Some(first) if self.empty_people > 0 => vec![format!(
                "skipped {} people with an empty pose_keypoints_2d (no detection; the first in {})",
                self.empty_people,
                first.display()
            )],
            _ => Vec::new(),
        }
    }
}

#[derive(Deserialize)]
struct FrameJson {
    people: Vec<PersonJson>,
}

#[derive(Deserialize)]
struct PersonJson {
    pose_keypoints_2d: Vec<f64>,
}

/// The frame number of a file name: the last run of ASCII digits before the extension
/// (`cam01.0042.json` -> 42). `None` when there is no digit or the number overflows.
///
/// Example: [the module's](crate::io::openpose#example).
pub fn frame_number(file_name: &str) -> Option<u64> {
    parse_frame_number(file_name).ok()
}

/// [`frame_number`], with the reason when there is none.
fn parse_frame_number(file_name: &str) -> std::result::Result<u64, String> {
    let stem = file_name
        .rsplit_once('.')
        .map_or(file_name, |(stem, _)| stem);
    let bytes = stem.as_bytes();
    let end = bytes
        .iter()
        .rposition(u8::is_ascii_digit)
        .ok_or("no frame number in the file name (expected e.g. cam01.0042.json)")?
        + 1;
    let start = bytes[..end]
        .iter()
        .rposition(|b| !b.is_ascii_digit())
        .map_or(0, |i| i + 1);
    let digits = &stem[start..end];
    digits.parse().map_err(|_| {
        format!(
            "the frame number {digits} in the file name is too large (at most {})",
            u64::MAX
        )
    })
}

/// Reads one OpenPose JSON file: the people and their `pose_keypoints_2d`. Each person must
/// have a multiple of 3 values, and each keypoint with a confidence above 0 must be a pixel
/// (finite, within [`MAX_PIXEL`]); a person with no value at all is skipped (no detection).
/// Errors name the file, the person and the keypoint.
///
/// Example: [the module's](crate::io::openpose#example).
pub fn read_frame(path: &Path) -> Result<Vec<Person>> {
    read_frame_counted(path).map(|(people, _)| people)
}

/// [`read_frame`], and the number of people skipped for an empty `pose_keypoints_2d`.
fn read_frame_counted(path: &Path) -> Result<(Vec<Person>, usize)> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let frame: FrameJson = serde_json::from_str(&text)
        .map_err(|e| Error::parse(path, format!("malformed OpenPose JSON: {e}")))?;
    let mut people = Vec::with_capacity(frame.people.len());
    let mut empty = 0;
    for (i, p) in frame.people.into_iter().enumerate() {
        let v = p.pose_keypoints_2d;
        if v.is_empty() {
            empty += 1;
            continue;
        }
        if v.len() % 3 != 0 {
            return Err(Error::parse(
                path,
                format!(
                    "people[{i}].pose_keypoints_2d: {} values, not a multiple of 3 (x y c triples)",
                    v.len()
                ),
            ));
        }
        let keypoints: Vec<Keypoint> = v
            .chunks_exact(3)
            .map(|t| Keypoint {
                x: t[0],
                y: t[1],
                confidence: t[2],
            })
            .collect();
        for (k, kp) in keypoints.iter().enumerate() {
            let pixel = |v: f64| v.is_finite() && v.abs() <= MAX_PIXEL;
            if !kp.confidence.is_finite() || (kp.confidence > 0.0 && !(pixel(kp.x) && pixel(kp.y)))
            {
                return Err(Error::parse(
                    path,
                    format!(
                        "people[{i}].pose_keypoints_2d keypoint {k}: ({:e}, {:e}) with confidence \
                         {} is not a detection (a keypoint with a confidence above 0 needs \
                         |x| and |y| at most {MAX_PIXEL:e} px)",
                        kp.x, kp.y, kp.confidence
                    ),
                ));
            }
        }
        people.push(Person { keypoints });
    }
    Ok((people, empty))
}

/// Reads a keypoint folder (see the module documentation). With a `layout`, every person must
/// have `layout.num_keypoints()` keypoints; without, every person of every file must have as
/// many as the first person read.
///
/// Errors, each naming the file or folder: the folder cannot be read or holds no camera
/// subfolder; a camera subfolder holds no `.json` file; a file name without a frame number; two
/// files with the same frame number; malformed JSON or a missing `people` field; a keypoint
/// count that is not a multiple of 3 or disagrees with the layout or with the other files; no
/// frame that every camera has. People with an empty `pose_keypoints_2d` are skipped:
/// [`read_folder_with_notes`] counts them.
///
/// # Examples
///
/// Keypoints written with [`write_camera`] (as OpenPose names them) and read back; the
/// bundled demo is read the same way in `examples/readme_library.rs`:
///
/// ```
/// use gcpose::io::openpose::{Keypoint, Person, read_folder, write_camera};
/// use gcpose::layout::Layout;
/// # fn main() -> Result<(), Box<dyn std::error::Error>> {
/// let dir = tempfile::tempdir()?;
/// let person = |f: u64| Person {
///     keypoints: (0..17).map(|j| Keypoint { x: 10.0 * j as f64, y: f as f64, confidence: 0.9 }).collect(),
/// };
/// for cam in ["cam_01", "cam_02"] {
///     write_camera(dir.path(), cam, &[(0, vec![person(0)]), (1, vec![person(1)])])?;
/// }
/// let det = read_folder(dir.path(), Some(Layout::H36m17))?;
/// assert_eq!((det.num_cameras(), det.frames.len(), det.num_keypoints), (2, 2, 17));
/// assert_eq!(det.cameras[1].frames[1][0].keypoints[3].x, 30.0);
/// // A layout of another keypoint count: an error naming the file.
/// assert!(read_folder(dir.path(), Some(Layout::Body25b)).is_err());
/// # Ok(()) }
/// ```
pub fn read_folder(dir: &Path, layout: Option<Layout>) -> Result<Detections> {
    read_folder_with_notes(dir, layout).map(|(d, _)| d)
}

/// [`read_folder`], and what it skipped without failing.
///
/// Example: [the module's](crate::io::openpose#example).
pub fn read_folder_with_notes(
    dir: &Path,
    layout: Option<Layout>,
) -> Result<(Detections, ReadNotes)> {
    let (streams, notes) = read_streams_with_notes(dir, layout)?;
    Ok((streams.common_frames()?, notes))
}

/// One camera's frames as read, by frame number, before the cameras are matched.
///
/// Example: [a module's](crate::io::timeline#example).
#[derive(Clone, Debug, PartialEq)]
pub struct CameraStream {
    /// The subfolder's name (for example `cam1_json`).
    pub name: String,
    /// The subfolder.
    pub folder: PathBuf,
    /// The people of each frame the camera has, by frame number.
    pub frames: BTreeMap<u64, Vec<Person>>,
}

/// Every camera's frames as read ([`read_streams_with_notes`]), each camera with its own
/// frame numbers: [`Streams::common_frames`] keeps the frames that every camera has (what
/// [`read_folder`] returns); [`crate::io::timeline::on_timeline`] puts cameras of different
/// frame rates on one timeline.
///
/// Example: [a module's](crate::io::timeline#example).
#[derive(Clone, Debug, PartialEq)]
pub struct Streams {
    /// The folder that was read.
    pub folder: PathBuf,
    /// The layout the keypoint counts were checked against, if one was given.
    pub layout: Option<Layout>,
    /// Keypoints per person.
    pub num_keypoints: usize,
    /// The cameras, in folder-name order.
    pub cameras: Vec<CameraStream>,
}

impl Streams {
    /// The detections of the frame numbers that every camera has; the others go to
    /// [`Detections::dropped_frames`]. An error names the folder when no frame number is in
    /// every camera.
    ///
    /// Example: [a module's](crate::io::timeline#example).
    pub fn common_frames(self) -> Result<Detections> {
        let mut all: BTreeSet<u64> = BTreeSet::new();
        for c in &self.cameras {
            all.extend(c.frames.keys());
        }
        let (common, dropped): (Vec<u64>, Vec<u64>) = all
            .into_iter()
            .partition(|f| self.cameras.iter().all(|c| c.frames.contains_key(f)));
        if common.is_empty() {
            return Err(Error::parse(
                &self.folder,
                "no frame number is present in every camera folder",
            ));
        }
        let cameras = self
            .cameras
            .into_iter()
            .map(|mut c| CameraDetections {
                name: c.name,
                folder: c.folder,
                frames: common
                    .iter()
                    .map(|f| c.frames.remove(f).unwrap_or_default())
                    .collect(),
            })
            .collect();
        Ok(Detections {
            folder: self.folder,
            layout: self.layout,
            num_keypoints: self.num_keypoints,
            frames: common,
            dropped_frames: dropped,
            cameras,
        })
    }
}

/// The keypoint folder's cameras, each with every frame it has (the module documentation's
/// rules, less the matching of frames across cameras), and what was skipped. The errors are
/// [`read_folder`]'s but the last.
///
/// Example: [a module's](self#example).
pub fn read_streams_with_notes(dir: &Path, layout: Option<Layout>) -> Result<(Streams, ReadNotes)> {
    let mut notes = ReadNotes::default();
    let mut folders: Vec<(String, PathBuf)> = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))? {
        let entry = entry.map_err(|e| Error::io(dir, e))?;
        let path = entry.path();
        let name = entry.file_name().to_string_lossy().into_owned();
        if path.is_dir() && !name.starts_with('.') {
            folders.push((name, path));
        }
    }
    folders.sort();
    if folders.is_empty() {
        return Err(Error::parse(
            dir,
            "no camera subfolder (expected one folder of OpenPose JSON files per camera)",
        ));
    }

    // Without a layout: the keypoint count of the first person read, and its file.
    let mut expected: Option<(usize, PathBuf)> = None;
    let mut per_camera: Vec<BTreeMap<u64, Vec<Person>>> = Vec::new();
    for (_, folder) in &folders {
        let mut files: Vec<(String, PathBuf)> = Vec::new();
        for entry in std::fs::read_dir(folder).map_err(|e| Error::io(folder, e))? {
            let entry = entry.map_err(|e| Error::io(folder, e))?;
            let name = entry.file_name().to_string_lossy().into_owned();
            let hidden = name.starts_with('.');
            if !hidden && name.to_ascii_lowercase().ends_with(".json") && entry.path().is_file() {
                files.push((name, entry.path()));
            }
        }
        files.sort();
        if files.is_empty() {
            return Err(Error::parse(folder, "camera folder holds no .json file"));
        }
        let mut frames: BTreeMap<u64, Vec<Person>> = BTreeMap::new();
        let mut sources: BTreeMap<u64, PathBuf> = BTreeMap::new();
        for (name, path) in files {
            let number = parse_frame_number(&name).map_err(|m| Error::parse(&path, m))?;
            if let Some(other) = sources.get(&number) {
                return Err(Error::parse(
                    &path,
                    format!("frame {number} is also in {}", other.display()),
                ));
            }
            let (people, empty) = read_frame_counted(&path)?;
            if empty > 0 {
                notes.empty_people += empty;
                notes.first_empty.get_or_insert_with(|| path.clone());
            }
            for (i, person) in people.iter().enumerate() {
                let n = person.keypoints.len();
                let what = |m: String| {
                    Error::parse(
                        &path,
                        format!("people[{i}].pose_keypoints_2d: {n} keypoints, but {m}"),
                    )
                };
                match (layout, &expected) {
                    (Some(l), _) if n != l.num_keypoints() => {
                        return Err(what(format!("layout {l} has {}", l.num_keypoints())));
                    }
                    (None, Some((m, source))) if n != *m => {
                        return Err(what(format!("{} has {m}", source.display())));
                    }
                    (None, None) => expected = Some((n, path.clone())),
                    _ => {}
                }
            }
            sources.insert(number, path);
            frames.insert(number, people);
        }
        per_camera.push(frames);
    }

    let num_keypoints = layout.map_or_else(
        || expected.as_ref().map_or(0, |(n, _)| *n),
        |l| l.num_keypoints(),
    );
    let cameras = folders
        .into_iter()
        .zip(per_camera)
        .map(|((name, folder), frames)| CameraStream {
            name,
            folder,
            frames,
        })
        .collect();
    Ok((
        Streams {
            folder: dir.to_path_buf(),
            layout,
            num_keypoints,
            cameras,
        },
        notes,
    ))
}

/// The folder of a camera's OpenPose files: `<camera>_json`.
///
/// Example: [the module's](crate::io::openpose#example).
pub fn camera_folder_name(camera: &str) -> String {
    format!("{camera}_json")
}

/// The OpenPose file name of a frame: `<camera>_<12-digit frame>_keypoints.json` (as OpenPose
/// writes them; [`frame_number`] reads the frame back).
///
/// Example: [the module's](crate::io::openpose#example).
pub fn frame_file_name(camera: &str, frame: u64) -> String {
    format!("{camera}_{frame:012}_keypoints.json")
}

#[derive(serde::Serialize)]
struct PersonOut<'a> {
    person_id: [i64; 1],
    pose_keypoints_2d: Vec<f64>,
    face_keypoints_2d: &'a [f64],
    hand_left_keypoints_2d: &'a [f64],
    hand_right_keypoints_2d: &'a [f64],
    pose_keypoints_3d: &'a [f64],
    face_keypoints_3d: &'a [f64],
    hand_left_keypoints_3d: &'a [f64],
    hand_right_keypoints_3d: &'a [f64],
}

#[derive(serde::Serialize)]
struct FrameOut<'a> {
    version: f64,
    people: Vec<PersonOut<'a>>,
}

/// The OpenPose JSON text of one frame: `{"version":1.3,"people":[{"person_id":[-1],
/// "pose_keypoints_2d":[x,y,c,...], ...}]}` with the face, hand and 3D arrays empty. A
/// keypoint with confidence `<= 0` or a non-finite value is written `0 0 0` (missing), as
/// OpenPose does.
///
/// Example: [the module's](crate::io::openpose#example).
pub fn frame_to_json_string(people: &[Person]) -> String {
    let people = people
        .iter()
        .map(|p| PersonOut {
            person_id: [-1],
            pose_keypoints_2d: p
                .keypoints
                .iter()
                .flat_map(|k| {
                    let present = k.confidence > 0.0
                        && k.x.is_finite()
                        && k.y.is_finite()
                        && k.confidence.is_finite();
                    if present {
                        [k.x, k.y, k.confidence]
                    } else {
                        [0.0; 3]
                    }
                })
                .collect(),
            face_keypoints_2d: &[],
            hand_left_keypoints_2d: &[],
            hand_right_keypoints_2d: &[],
            pose_keypoints_3d: &[],
            face_keypoints_3d: &[],
            hand_left_keypoints_3d: &[],
            hand_right_keypoints_3d: &[],
        })
        .collect();
    // Serializing plain numbers and arrays cannot fail.
    serde_json::to_string(&FrameOut {
        version: 1.3,
        people,
    })
    .unwrap_or_default()
}

/// Writes one frame's people to `path` atomically ([`crate::io::calibration::write_atomic`]).
///
/// Example: [the module's](crate::io::openpose#example).
pub fn write_frame(path: &Path, people: &[Person]) -> Result<()> {
    crate::io::calibration::write_atomic(path, frame_to_json_string(people).as_bytes())
}

/// Writes a camera's frames as `dir/<camera>_json/<camera>_<frame>_keypoints.json` (creating
/// the folder), one atomic write per file, and returns the camera folder. `frames` holds
/// `(frame number, people)`; [`read_folder`] on `dir` reads them back. That reader matches
/// camera folders to a calibration's cameras in the sorted order of the folder names, so name
/// the cameras so that their sorted order is the rig's (`cam_01`, `cam_02`, ...). Errors on an
/// empty or path-like camera name and on a repeated frame number, before anything is written.
///
/// Example: [the module's](crate::io::openpose#example).
pub fn write_camera(dir: &Path, camera: &str, frames: &[(u64, Vec<Person>)]) -> Result<PathBuf> {
    if camera.is_empty() || camera.contains(['/', '\\']) || camera.starts_with('.') {
        return Err(Error::Invalid(format!(
            "camera name '{camera}' cannot name a keypoint folder (empty, hidden or a path)"
        )));
    }
    let mut seen = BTreeSet::new();
    if let Some((f, _)) = frames.iter().find(|(f, _)| !seen.insert(*f)) {
        return Err(Error::Invalid(format!(
            "camera {camera}: frame {f} is given twice"
        )));
    }
    let folder = dir.join(camera_folder_name(camera));
    std::fs::create_dir_all(&folder).map_err(|e| Error::io(&folder, e))?;
    for (f, people) in frames {
        write_frame(&folder.join(frame_file_name(camera, *f)), people)?;
    }
    Ok(folder)
}

#[cfg(test)]
mod tests {
    use super::*;

    const DEMO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/data/pose2sim-demo/pose");

    fn person(values: &[f64]) -> String {
        let v: Vec<String> = values.iter().map(|x| x.to_string()).collect();
        format!(
            "{{\"person_id\":[-1],\"pose_keypoints_2d\":[{}]}}",
            v.join(",")
        )
    }

    fn write(dir: &Path, rel: &str, text: &str) {
        let path = dir.join(rel);
        std::fs::create_dir_all(path.parent().expect("parent")).expect("mkdir");
        std::fs::write(path, text).expect("write");
    }

    #[test]
    fn frame_numbers_are_the_last_number() {
        assert_eq!(frame_number("cam01.0042.json"), Some(42));
        assert_eq!(frame_number("cam2_000123_keypoints.json"), Some(123));
        assert_eq!(frame_number("7.json"), Some(7));
        assert_eq!(frame_number("frame.json"), None);
        assert_eq!(frame_number("99999999999999999999999.json"), None);
    }

    #[test]
    fn the_demo_lies_in_its_images_and_exchanged_sizes_are_refused() {
        let d = read_folder(Path::new(DEMO), Some(Layout::Body25b)).expect("demo reads");
        let right = vec![[1088.0, 1920.0]; 4];
        let extents = d
            .check_image_extent(&right, 0.3)
            .expect("the demo's own size");
        assert!(
            extents
                .iter()
                .all(|e| e.keypoints > 1000 && e.non_finite == 0)
        );
        let within: usize = extents.iter().map(|e| e.outside).sum();
        let total: usize = extents.iter().map(|e| e.keypoints).sum();
        assert!((within as f64) < 0.005 * total as f64, "{extents:?}");
        // Width and height exchanged: the portrait keypoints run below the landscape image.
        let swapped = vec![[1920.0, 1088.0]; 4];
        let e = d.check_image_extent(&swapped, 0.3).unwrap_err().to_string();
        assert!(e.contains("--image-size") && e.contains("1920x1088"), "{e}");
        assert!(e.contains("cam1_json"), "names the camera's folder: {e}");
        let outside: usize = d
            .image_extent(&swapped, 0.3)
            .expect("sizes per camera")
            .iter()
            .map(|e| e.outside)
            .sum();
        assert!(outside as f64 > 0.05 * total as f64, "{outside} of {total}");
        assert!(d.image_extent(&right[..3], 0.3).is_err());
    }

    #[test]
    fn a_declared_image_far_larger_than_the_keypoints_is_refused() {
        let d = read_folder(Path::new(DEMO), Some(Layout::Body25b)).expect("demo reads");
        let spans: Vec<f64> = d
            .image_extent(&[[1088.0, 1920.0]; 4], 0.3)
            .expect("extents")
            .iter()
            .map(|e| (e.max[0] - e.min[0]).max(e.max[1] - e.min[1]) / 1920.0)
            .collect();
        // The demo's subject spans a large part of every image: far from the bound.
        assert!(
            spans.iter().all(|&s| s > 20.0 * MIN_EXTENT_FRACTION),
            "{spans:?}"
        );
        let huge = [[1088e3, 1920e3]; 4];
        let e = d
            .check_image_extent_from(&huge, 0.3, "the `size` of cal.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("camera 1")
                && e.contains("cam1_json")
                && e.contains("less than 1% of the declared 1088000x1920000 image")
                && e.contains("check the `size` of cal.toml"),
            "{e}"
        );
        // Ten times the true size is still a plausible image: not refused.
        assert!(d.check_image_extent(&[[10880.0, 19200.0]; 4], 0.3).is_ok());
    }

    #[test]
    fn non_finite_keypoints_count_as_outside_the_image() {
        let tmp = tempfile::tempdir().expect("tmp");
        // The reader refuses coordinates beyond MAX_PIXEL; detections built in code may hold
        // any, and the check counts them the same way.
        let mut vals = [100.0, 100.0, 0.9].repeat(23);
        vals.extend([300.0, 200.0, 0.9]);
        vals.extend([MAX_PIXEL, -MAX_PIXEL, 0.9]);
        let text = format!("{{\"people\":[{}]}}", person(&vals));
        for f in 0..3 {
            write(tmp.path(), &format!("cam1_json/c.{f}.json"), &text);
        }
        let d = read_folder(tmp.path(), None).expect("reads");
        let e = &d.image_extent(&[[640.0, 480.0]], 0.3).expect("one size")[0];
        assert_eq!((e.keypoints, e.outside), (75, 3));
        assert_eq!(e.max, [MAX_PIXEL, 200.0]);
        let msg = d
            .check_image_extent(&[[640.0, 480.0]], 0.3)
            .unwrap_err()
            .to_string();
        assert!(msg.contains("camera 1") && msg.contains("4.0%"), "{msg}");
    }

    #[test]
    fn reads_the_demo_folder() {
        let d = read_folder(Path::new(DEMO), Some(Layout::Body25b)).expect("demo reads");
        assert_eq!(
            d.camera_names(),
            ["cam1_json", "cam2_json", "cam3_json", "cam4_json"]
        );
        assert_eq!(d.num_keypoints, 25);
        assert_eq!(d.frames, (0..100).collect::<Vec<u64>>());
        assert!(d.dropped_frames.is_empty());
        // Counted with Python over the JSON files: cam1 holds 2 people in 99 frames and 3 in
        // one, cam2 2 in every frame, cam3 and cam4 one.
        let counts =
            |c: usize, n: usize| d.cameras[c].frames.iter().filter(|p| p.len() == n).count();
        assert_eq!((counts(0, 2), counts(0, 3)), (99, 1));
        assert_eq!(counts(1, 2), 100);
        assert_eq!((counts(2, 1), counts(3, 1)), (100, 100));
        let nose = d.cameras[0].frames[0][0].keypoints[0];
        assert_eq!(
            (nose.x, nose.y, nose.confidence),
            (505.232, 431.63, 0.664216)
        );
    }

    #[test]
    fn frames_not_in_every_camera_are_dropped() {
        let dir = tempfile::tempdir().expect("tmp");
        let p = format!(
            "{{\"people\":[{}]}}",
            person(&[1.0, 2.0, 0.9, 3.0, 4.0, 0.8])
        );
        for f in [0, 1, 2, 3] {
            write(dir.path(), &format!("a/a.{f:04}.json"), &p);
        }
        for f in [1, 2, 3, 5] {
            write(dir.path(), &format!("b/b.{f:04}.json"), &p);
        }
        write(dir.path(), "b/notes.txt", "ignored");
        write(dir.path(), "b/._b.0004.json", "not JSON: a hidden file");
        let d = read_folder(dir.path(), None).expect("reads");
        assert_eq!(d.frames, [1, 2, 3]);
        assert_eq!(d.dropped_frames, [0, 5]);
        assert_eq!(d.num_keypoints, 2);
        assert_eq!(d.cameras[1].frames.len(), 3);
    }

    #[test]
    fn errors_name_the_file() {
        let ok = format!(
            "{{\"people\":[{}]}}",
            person(&[1.0, 2.0, 0.9, 3.0, 4.0, 0.8])
        );
        let cases: [(&str, &str, &str); 5] = [
            ("{\"people\": [", "b/b.0001.json", "malformed OpenPose JSON"),
            (
                "{\"persons\": []}",
                "b/b.0001.json",
                "missing field `people`",
            ),
            (
                "{\"people\":[{\"pose_keypoints_2d\":[1,2,3,4]}]}",
                "b/b.0001.json",
                "4 values, not a multiple of 3",
            ),
            (
                "{\"people\":[{\"pose_keypoints_2d\":[1,2,0.5]}]}",
                "b/b.0001.json",
                "1 keypoints, but",
            ),
            (
                "{\"people\":[]}",
                "b/frame.json",
                "no frame number in the file name",
            ),
        ];
        for (text, rel, expected) in cases {
            let dir = tempfile::tempdir().expect("tmp");
            write(dir.path(), "a/a.0001.json", &ok);
            write(dir.path(), "b/b.0000.json", &ok);
            write(dir.path(), rel, text);
            let err = read_folder(dir.path(), None)
                .expect_err(expected)
                .to_string();
            let file = dir.path().join(rel);
            assert!(
                err.contains(&file.display().to_string()) && err.contains(expected),
                "{err}\nexpected {expected} in {}",
                file.display()
            );
        }
        // An empty camera folder, a folder without camera folders, a missing folder.
        let dir = tempfile::tempdir().expect("tmp");
        write(dir.path(), "a/a.0001.json", &ok);
        std::fs::create_dir(dir.path().join("b")).expect("mkdir");
        let err = read_folder(dir.path(), None)
            .expect_err("empty")
            .to_string();
        assert!(
            err.contains("holds no .json file") && err.contains("/b"),
            "{err}"
        );
        let empty = tempfile::tempdir().expect("tmp");
        let err = read_folder(empty.path(), None)
            .expect_err("no camera")
            .to_string();
        assert!(err.contains("no camera subfolder"), "{err}");
        let err = read_folder(&empty.path().join("nope"), None)
            .expect_err("missing")
            .to_string();
        assert!(err.contains("nope"), "{err}");
        // A layout disagreement names the layout.
        let dir = tempfile::tempdir().expect("tmp");
        write(dir.path(), "a/a.0001.json", &ok);
        let err = read_folder(dir.path(), Some(Layout::Coco17))
            .expect_err("2 != 17")
            .to_string();
        assert!(
            err.contains("2 keypoints, but layout coco17 has 17"),
            "{err}"
        );
    }

    #[test]
    fn empty_people_are_skipped_and_counted() {
        let dir = tempfile::tempdir().expect("tmp");
        let one = person(&[1.0, 2.0, 0.9, 3.0, 4.0, 0.8]);
        let empty = "{\"person_id\":[-1],\"pose_keypoints_2d\":[]}";
        write(
            dir.path(),
            "a/a.0001.json",
            &format!("{{\"people\":[{one}]}}"),
        );
        write(
            dir.path(),
            "b/b.0001.json",
            &format!("{{\"people\":[{empty},{one},{empty}]}}"),
        );
        let (d, notes) =
            read_folder_with_notes(dir.path(), None).expect("an empty person is no detection");
        assert_eq!(d.cameras[1].frames[0].len(), 1);
        assert_eq!(d.num_keypoints, 2);
        assert_eq!(notes.empty_people, 2);
        assert_eq!(
            notes.first_empty.as_deref(),
            Some(dir.path().join("b/b.0001.json").as_path())
        );
        let m = notes.messages().join("\n");
        assert!(
            m.contains("skipped 2 people") && m.contains("b.0001.json"),
            "{m}"
        );
        // With a layout too: an empty person is not a person of 0 keypoints.
        let err = read_folder(dir.path(), Some(Layout::Coco17))
            .expect_err("2 != 17")
            .to_string();
        assert!(err.contains("a.0001.json"), "{err}");
    }

    #[test]
    fn absurd_coordinates_and_overflowing_frame_numbers_are_named() {
        let ok = format!(
            "{{\"people\":[{}]}}",
            person(&[1.0, 2.0, 0.9, 3.0, 4.0, 0.8])
        );
        for (rel, text, needle) in [
            (
                "b/b.0001.json",
                "{\"people\":[{\"pose_keypoints_2d\":[1,2,0.9,1e300,-1e300,0.8]}]}",
                "people[0].pose_keypoints_2d keypoint 1: (1e300, -1e300)",
            ),
            (
                "b/b.0001.json",
                "{\"people\":[{\"pose_keypoints_2d\":[1,2,0.9,1e12,3,0.8]}]}",
                "keypoint 1: (1e12, 3e0)",
            ),
            (
                "b/b.99999999999999999999999.json",
                &ok,
                "frame number 99999999999999999999999 in the file name is too large",
            ),
        ] {
            let dir = tempfile::tempdir().expect("tmp");
            write(dir.path(), "a/a.0001.json", &ok);
            write(dir.path(), rel, text);
            let err = read_folder(dir.path(), None).expect_err(needle).to_string();
            let file = dir.path().join(rel).display().to_string();
            assert!(err.contains(&file) && err.contains(needle), "{err}");
        }
        // A far-off coordinate of a missing keypoint (confidence 0) is never used: read.
        let dir = tempfile::tempdir().expect("tmp");
        write(dir.path(), "a/a.0001.json", &ok);
        write(
            dir.path(),
            "b/b.0001.json",
            "{\"people\":[{\"pose_keypoints_2d\":[1,2,0.9,1e300,3,0]}]}",
        );
        assert!(read_folder(dir.path(), None).is_ok());
    }

    #[test]
    fn most_confident_counts_keypoints_above_threshold() {
        let p = |c: &[f64]| Person {
            keypoints: c
                .iter()
                .map(|&c| Keypoint {
                    x: 1.0,
                    y: 1.0,
                    confidence: c,
                })
                .collect(),
        };
        // Mean of c·[c > 0.3]: a = 0.9 / 3 = 0.3, b = (0.5 + 0.5) / 3 = 0.333, c = 0.
        let people = [
            p(&[0.9, 0.0, 0.0]),
            p(&[0.5, 0.5, 0.2]),
            p(&[0.3, 0.3, 0.3]),
        ];
        assert!((people[1].confidence_score(0.3) - 1.0 / 3.0).abs() < 1e-15);
        assert_eq!(people[2].confidence_score(0.3), 0.0);
        assert_eq!(most_confident(&people, 0.3), Some(1));
        assert_eq!(most_confident(&people[2..], 0.3), None);
        assert_eq!(most_confident(&[], 0.3), None);
        // Ties go to the first.
        assert_eq!(most_confident(&[p(&[0.5]), p(&[0.5])], 0.3), Some(0));
    }

    #[test]
    fn written_frames_read_back() {
        let dir = tempfile::tempdir().expect("tmp");
        let kp = |x: f64, y: f64, c: f64| Keypoint {
            x,
            y,
            confidence: c,
        };
        let person = |s: f64| Person {
            keypoints: vec![
                kp(10.5 * s, 20.25, 0.9),
                kp(f64::NAN, 3.0, 0.7),
                kp(5.0, 6.0, 0.0),
                kp(0.1 + 0.2, 1e-7, 1.0),
            ],
        };
        let frames_a = vec![(0, vec![person(1.0)]), (7, vec![person(2.0), person(3.0)])];
        let frames_b = vec![(0, vec![person(4.0)]), (7, vec![])];
        let a = write_camera(dir.path(), "cam_a", &frames_a).expect("writes");
        write_camera(dir.path(), "cam_b", &frames_b).expect("writes");
        assert!(a.join("cam_a_000000000007_keypoints.json").is_file());
        let d = read_folder(dir.path(), None).expect("reads back");
        assert_eq!(d.camera_names(), ["cam_a_json", "cam_b_json"]);
        assert_eq!(d.frames, [0, 7]);
        assert_eq!(d.num_keypoints, 4);
        let back = &d.cameras[0].frames[1];
        assert_eq!(back.len(), 2);
        let k = &back[1].keypoints;
        // Exact numbers; missing (NaN or confidence 0) keypoints come back as 0 0 0.
        assert_eq!((k[0].x, k[0].y, k[0].confidence), (31.5, 20.25, 0.9));
        assert_eq!((k[1].x, k[1].y, k[1].confidence), (0.0, 0.0, 0.0));
        assert_eq!((k[2].x, k[2].y, k[2].confidence), (0.0, 0.0, 0.0));
        assert_eq!((k[3].x, k[3].y), (0.1 + 0.2, 1e-7));
        assert!(d.cameras[1].frames[1].is_empty());
        // The schema OpenPose writes.
        let text = std::fs::read_to_string(a.join(frame_file_name("cam_a", 0))).expect("text");
        let v: serde_json::Value = serde_json::from_str(&text).expect("JSON");
        assert_eq!(v["version"], 1.3);
        assert_eq!(v["people"][0]["person_id"], serde_json::json!([-1]));
        for key in [
            "face_keypoints_2d",
            "hand_left_keypoints_3d",
            "pose_keypoints_3d",
        ] {
            assert_eq!(v["people"][0][key], serde_json::json!([]), "{key}");
        }
        assert!(write_camera(dir.path(), "../x", &frames_a).is_err());
        let twice = vec![(3, vec![]), (3, vec![])];
        let e = write_camera(dir.path(), "c", &twice)
            .expect_err("repeated")
            .to_string();
        assert!(e.contains("frame 3"), "{e}");
        assert!(
            !dir.path().join("c_json").exists(),
            "nothing written on error"
        );
    }
}
