//! Ground-truth (or estimated) 3D keypoints: one JSON file for a whole sequence.
//!
//! ```json
//! {
//!   "format": "gcpose-points3d",
//!   "version": 1,
//!   "layout": "body25b",
//!   "keypoints": ["Nose", "LEye", "..."],
//!   "units": "m",
//!   "fps": 120.0,
//!   "frame_numbers": [0, 1, 2],
//!   "frames": [[[0.1, 1.9, 1.5], null, "..."], "..."]
//! }
//! ```
//!
//! - `layout`: a layout name ([`Layout::from_name`]); `keypoints` must be that layout's names,
//!   in order (so a reader can check it without knowing the layout).
//! - `units` is always `"m"`; world frame of the scene (z up for the synthetic scenes).
//! - `frames[i][k]` is keypoint `k` at frame `frame_numbers[i]` (the numbers of the keypoint
//!   files, strictly increasing): `[x, y, z]`, or `null` where the keypoint is missing.
//!
//! # Examples
//!
//! ```
//! use gcpose::io::points3d::{self, Points3d};
//! use gcpose::layout::Layout;
//! use gcpose::nalgebra::Vector3;
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let frames: Vec<Vec<Vector3<f64>>> =
//!     (0..3).map(|f| (0..17).map(|j| Vector3::new(0.1 * j as f64, f as f64, 1.0)).collect()).collect();
//! let mut points = Points3d::from_positions(Layout::H36m17, 50.0, &frames);
//! points.frames[2][5] = None; // a missing keypoint is written `null`
//! let dir = tempfile::tempdir()?;
//! let path = dir.path().join("points3d.json");
//! points3d::write(&path, &points)?;
//! assert_eq!(points3d::read(&path)?, points);
//! let text = points3d::to_json_string(&points)?;
//! assert!(text.contains(points3d::FORMAT));
//! assert_eq!(points3d::parse(&text, "in memory".as_ref())?, points);
//! assert_eq!(points.frame(2).map(|f| f[5]), Some(None));
//! assert!(points.validate().is_ok() && points.frame(7).is_none());
//! # Ok(()) }
//! ```

use crate::layout::Layout;
use crate::{Error, Result};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The value of the `format` field.
///
/// Example: [the module's](crate::io::points3d#examples).
pub const FORMAT: &str = "gcpose-points3d";

/// A sequence of 3D keypoints of one layout.
///
/// Example: [the module's](crate::io::points3d#examples).
#[derive(Clone, Debug, PartialEq)]
pub struct Points3d {
    /// The keypoint layout.
    pub layout: Layout,
    /// Frames per second.
    pub fps: f64,
    /// The frame number of each frame, strictly increasing.
    pub frame_numbers: Vec<u64>,
    /// `frames[i][k]`: keypoint `k` at frame `frame_numbers[i]`, metres; `None` when missing.
    pub frames: Vec<Vec<Option<Vector3<f64>>>>,
}

impl Points3d {
    /// Frames numbered `0, 1, 2, ...`, every keypoint present.
    ///
    /// Example: [the module's](crate::io::points3d#examples).
    pub fn from_positions(layout: Layout, fps: f64, frames: &[Vec<Vector3<f64>>]) -> Self {
        Self {
            layout,
            fps,
            frame_numbers: (0..frames.len() as u64).collect(),
            frames: frames
                .iter()
                .map(|f| f.iter().map(|p| Some(*p)).collect())
                .collect(),
        }
    }

    /// The frame of number `frame`, if present.
    ///
    /// Example: [the module's](crate::io::points3d#examples).
    pub fn frame(&self, frame: u64) -> Option<&[Option<Vector3<f64>>]> {
        let i = self.frame_numbers.binary_search(&frame).ok()?;
        Some(&self.frames[i])
    }

    /// Checks the invariants the file format promises; the message names the field.
    ///
    /// Example: [the module's](crate::io::points3d#examples).
    pub fn validate(&self) -> std::result::Result<(), String> {
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return Err(format!("fps: {} is not a positive number", self.fps));
        }
        if self.frame_numbers.len() != self.frames.len() {
            return Err(format!(
                "frame_numbers: {} numbers for {} frames",
                self.frame_numbers.len(),
                self.frames.len()
            ));
        }
        if let Some(w) = self.frame_numbers.windows(2).find(|w| w[0] >= w[1]) {
            return Err(format!(
                "frame_numbers: not strictly increasing ({} then {})",
                w[0], w[1]
            ));
        }
        let n = self.layout.num_keypoints();
        for (i, f) in self.frames.iter().enumerate() {
            if f.len() != n {
                return Err(format!(
                    "frames[{i}]: {} keypoints, but layout {} has {n}",
                    f.len(),
                    self.layout
                ));
            }
            if let Some(k) = f
                .iter()
                .position(|p| p.is_some_and(|p| !p.iter().all(|x| x.is_finite())))
            {
                return Err(format!("frames[{i}][{k}]: not a finite point"));
            }
        }
        Ok(())
    }
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileJson {
    format: String,
    version: u32,
    layout: String,
    keypoints: Vec<String>,
    units: String,
    fps: f64,
    frame_numbers: Vec<u64>,
    frames: Vec<Vec<Option<[f64; 3]>>>,
}

/// The JSON text of a sequence. Errors when [`Points3d::validate`] fails.
///
/// Example: [the module's](crate::io::points3d#examples).
pub fn to_json_string(points: &Points3d) -> Result<String> {
    points.validate().map_err(Error::Invalid)?;
    let file = FileJson {
        format: FORMAT.into(),
        version: 1,
        layout: points.layout.name().into(),
        keypoints: points
            .layout
            .keypoint_names()
            .iter()
            .map(|s| s.to_string())
            .collect(),
        units: "m".into(),
        fps: points.fps,
        frame_numbers: points.frame_numbers.clone(),
        frames: points
            .frames
            .iter()
            .map(|f| f.iter().map(|p| p.map(|p| [p.x, p.y, p.z])).collect())
            .collect(),
    };
    serde_json::to_string(&file).map_err(|e| Error::Invalid(format!("points3d: {e}")))
}

/// Writes a sequence to `path` atomically.
///
/// Example: [the module's](crate::io::points3d#examples).
pub fn write(path: &Path, points: &Points3d) -> Result<()> {
    crate::io::calibration::write_atomic(path, to_json_string(points)?.as_bytes())
}

/// Parses points3d JSON text; `path` is only used in messages, which name the field.
///
/// Example: [the module's](crate::io::points3d#examples).
pub fn parse(text: &str, path: &Path) -> Result<Points3d> {
    let file: FileJson = serde_json::from_str(text)
        .map_err(|e| Error::parse(path, format!("malformed points3d JSON: {e}")))?;
    let bad = |m: String| Error::parse(path, m);
    if file.format != FORMAT {
        return Err(bad(format!(
            "format: '{}', expected '{FORMAT}'",
            file.format
        )));
    }
    if file.version != 1 {
        return Err(bad(format!(
            "version: {} is not supported (1)",
            file.version
        )));
    }
    if file.units != "m" {
        return Err(bad(format!("units: '{}', expected 'm'", file.units)));
    }
    let layout = Layout::from_name(&file.layout).map_err(|e| bad(format!("layout: {e}")))?;
    if file
        .keypoints
        .iter()
        .map(String::as_str)
        .ne(layout.keypoint_names().iter().copied())
    {
        return Err(bad(format!(
            "keypoints: not the names of layout {layout} in order ({})",
            layout.keypoint_names().join(", ")
        )));
    }
    let points = Points3d {
        layout,
        fps: file.fps,
        frame_numbers: file.frame_numbers,
        frames: file
            .frames
            .into_iter()
            .map(|f| f.into_iter().map(|p| p.map(Vector3::from)).collect())
            .collect(),
    };
    points.validate().map_err(bad)?;
    Ok(points)
}

/// Reads a points3d file.
///
/// Example: [the module's](crate::io::points3d#examples).
pub fn read(path: &Path) -> Result<Points3d> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    parse(&text, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Points3d {
        let mut p = Points3d::from_positions(
            Layout::Coco17,
            120.0,
            &[
                (0..17)
                    .map(|k| Vector3::new(k as f64 * 0.1, -1.0 / 3.0, 1.7))
                    .collect(),
                (0..17)
                    .map(|k| Vector3::new(1e-9, k as f64, -2.5))
                    .collect(),
            ],
        );
        p.frames[1][4] = None;
        p.frame_numbers = vec![3, 10];
        p
    }

    #[test]
    fn write_then_read_round_trips_exactly() {
        let dir = tempfile::tempdir().expect("tmp");
        let path = dir.path().join("gt.json");
        let p = sample();
        write(&path, &p).expect("writes");
        let back = read(&path).expect("reads");
        assert_eq!(back, p);
        assert_eq!(back.frame(10).expect("frame 10")[4], None);
        assert!(back.frame(4).is_none());
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path).expect("text")).expect("JSON");
        assert_eq!(v["units"], "m");
        assert_eq!(v["keypoints"][5], "LShoulder");
        let names: Vec<_> = std::fs::read_dir(dir.path()).expect("ls").collect();
        assert_eq!(names.len(), 1, "no temporary file left");
    }

    #[test]
    fn errors_name_the_file_and_the_field() {
        let good = to_json_string(&sample()).expect("valid");
        let cases = [
            ("\"units\":\"m\"", "\"units\":\"mm\"", "units"),
            (
                "\"layout\":\"coco17\"",
                "\"layout\":\"coco18\"",
                "unknown keypoint layout",
            ),
            ("\"LShoulder\"", "\"Shoulder\"", "keypoints: not the names"),
            ("\"fps\":120.0", "\"fps\":-1.0", "fps"),
            ("[3,10]", "[10,3]", "frame_numbers: not strictly increasing"),
            ("[3,10]", "[3]", "frame_numbers: 1 numbers for 2 frames"),
            ("null", "[1.0,2.0]", "malformed points3d JSON"),
            ("\"version\":1", "\"version\":2", "version"),
            ("\"fps\":120.0,", "", "missing field `fps`"),
        ];
        for (from, to, expected) in cases {
            assert!(good.contains(from), "bad case {from}");
            let err = parse(&good.replacen(from, to, 1), Path::new("d/gt.json"))
                .expect_err(expected)
                .to_string();
            assert!(
                err.starts_with("d/gt.json: ") && err.contains(expected),
                "{err}"
            );
        }
        let mut short = sample();
        short.frames[0].pop();
        assert!(
            to_json_string(&short)
                .expect_err("16 of 17")
                .to_string()
                .contains("frames[0]")
        );
        let err = read(Path::new("no/gt.json"))
            .expect_err("missing")
            .to_string();
        assert!(err.contains("no/gt.json"), "{err}");
    }

    proptest::proptest! {
        /// Any finite coordinates, any missing pattern, any increasing frame numbers: the text
        /// reads back to the same sequence, bit for bit.
        #[test]
        fn any_sequence_round_trips(
            coords in proptest::collection::vec(
                proptest::option::of(proptest::array::uniform3(-1e6f64..1e6)),
                0..(19 * 4),
            ),
            start in 0u64..1_000_000,
            fps in 1e-3f64..1e4,
        ) {
            let layout = Layout::Coco19;
            let frames: Vec<Vec<Option<Vector3<f64>>>> = coords
                .chunks_exact(19)
                .map(|f| f.iter().map(|p| p.map(Vector3::from)).collect())
                .collect();
            let p = Points3d {
                layout,
                fps,
                frame_numbers: (0..frames.len() as u64).map(|i| start + 3 * i).collect(),
                frames,
            };
            let text = to_json_string(&p).expect("valid");
            proptest::prop_assert_eq!(parse(&text, Path::new("p.json")).expect("reads"), p);
        }
    }
}
