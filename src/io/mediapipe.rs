//! MediaPipe pose landmarks (BlazePose's 33 points), as FreeMoCap and caliscope users have
//! them, read into the crate's [`Detections`] in one of its layouts.
//!
//! Two file shapes:
//! - **FreeMoCap's `.npy`** (`mediapipe_2dData_numCams_numFrames_numTrackedPoints_pixelXY.npy`,
//!   `mediapipe_body_2d_xyc.npy`): an array `[cameras, frames, points, 2 | 3]` of pixels, the
//!   first 33 points the body (FreeMoCap appends the hands and the face after them), the third
//!   channel, when present, the landmark's visibility; `NaN` marks a missing landmark.
//!   Cameras are named `cam_0`, `cam_1`, ..., frames numbered from 0.
//! - **A long CSV table** with a header, one row per camera, frame and landmark, as caliscope
//!   writes (`xy_POSE.csv`: `sync_index, port, frame_index, frame_time, point_id, img_loc_x,
//!   img_loc_y, ...`). The columns are found by name: camera `port | camera | cam`, frame
//!   `sync_index | frame | frame_index` (caliscope's `sync_index` first: it is the frame
//!   matched across cameras), landmark `point_id | landmark | keypoint | id`, position
//!   `img_loc_x | x` and `img_loc_y | y`, confidence `visibility | confidence | score`
//!   (optional: 1 without). Plain comma-separated values, no quoting. Cameras are named
//!   `cam_<port>` in ascending port order.
//!
//! Coordinates are pixels, or normalized to `[0, 1]` of the image (MediaPipe's own
//! `NormalizedLandmark`, as scripts that dump `landmark.x, landmark.y` write them):
//! [`Coordinates::Auto`] takes a file whose every finite position lies in `[0, 1]` as
//! normalized, and scales it by each camera's image size.
//!
//! The landmarks map by name onto the crate's layouts ([`MEDIAPIPE33`],
//! [`layout_sources`]): COCO-17 is a subset of MediaPipe's points, so `coco17` loses nothing
//! but the hands' and the feet's extra points. MediaPipe's `foot_index` (the tip of the foot)
//! stands for the big toe of BODY_25/BODY_25B/HALPE_26; points MediaPipe has no landmark for
//! (neck, mid-hip, head top, small toes) are missing (confidence 0) in those layouts.
//!
//! # Example
//!
//! ```
//! use gcpose::io::mediapipe::{Coordinates, MEDIAPIPE33, layout_sources, read};
//! use gcpose::layout::Layout;
//!
//! let coco = Layout::from_name("coco17")?;
//! // COCO-17 is a subset of MediaPipe's 33 landmarks: every keypoint has a source.
//! let sources = layout_sources(coco);
//! assert_eq!(sources.len(), 17);
//! assert!(sources.iter().all(|s| s.is_some_and(|i| i < MEDIAPIPE33.len())));
//! assert_eq!(MEDIAPIPE33[sources[0].unwrap()], coco.keypoint_names()[0]);
//! // caliscope's long CSV: two cameras, one frame, every landmark at (0.5, 0.25) of the image.
//! let mut csv = String::from("sync_index,port,point_id,img_loc_x,img_loc_y\n");
//! for port in 0..2 {
//!     for id in 0..33 {
//!         csv += &format!("0,{port},{id},0.5,0.25\n");
//!     }
//! }
//! let path = std::env::temp_dir().join(format!("gcpose-mediapipe-doc-{}.csv", std::process::id()));
//! std::fs::write(&path, csv)?;
//! let det = read(&path, coco, Coordinates::Auto, Some(&[[640.0, 480.0]]))?;
//! assert_eq!(det.camera_names(), ["cam_0", "cam_1"]);
//! let nose = det.cameras[1].frames[0][0].keypoints[0];
//! assert_eq!((nose.x, nose.y, nose.confidence), (320.0, 120.0, 1.0));
//! // The same file as pixels needs no image size.
//! let px = read(&path, coco, Coordinates::Pixels, None)?;
//! assert_eq!(px.cameras[0].frames[0][0].keypoints[0].x, 0.5);
//! // Normalized coordinates without an image size: an error, not a guess.
//! assert!(read(&path, coco, Coordinates::Normalized, None).is_err());
//! std::fs::remove_file(&path)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use super::openpose::{CameraDetections, Detections, Keypoint, Person};
use crate::layout::Layout;
use crate::{Error, Result};
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// MediaPipe Pose's 33 landmarks, in its order, under the crate's keypoint names where a
/// layout has the same point (`foot_index` is named `BigToe`).
///
/// Example: [the module's](crate::io::mediapipe#example).
pub const MEDIAPIPE33: [&str; 33] = [
    "Nose",
    "LEyeInner",
    "LEye",
    "LEyeOuter",
    "REyeInner",
    "REye",
    "REyeOuter",
    "LEar",
    "REar",
    "MouthLeft",
    "MouthRight",
    "LShoulder",
    "RShoulder",
    "LElbow",
    "RElbow",
    "LWrist",
    "RWrist",
    "LPinky",
    "RPinky",
    "LIndex",
    "RIndex",
    "LThumb",
    "RThumb",
    "LHip",
    "RHip",
    "LKnee",
    "RKnee",
    "LAnkle",
    "RAnkle",
    "LHeel",
    "RHeel",
    "LBigToe",
    "RBigToe",
];

/// For each keypoint of `layout`, the MediaPipe landmark that is the same point, by name
/// (`None` where MediaPipe has none).
///
/// Example: [the module's](crate::io::mediapipe#example).
pub fn layout_sources(layout: Layout) -> Vec<Option<usize>> {
    layout
        .keypoint_names()
        .iter()
        .map(|k| MEDIAPIPE33.iter().position(|m| m == k))
        .collect()
}

/// How the file's positions are to be read.
///
/// Example: [the module's](crate::io::mediapipe#example).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Coordinates {
    /// Normalized when every finite position lies in `[0, 1]`, else pixels.
    #[default]
    Auto,
    /// Pixels.
    Pixels,
    /// Fractions of the image width and height.
    Normalized,
}

/// One landmark as read: position and confidence (`NaN` position when missing).
#[derive(Clone, Copy, Debug)]
struct Landmark {
    x: f64,
    y: f64,
    c: f64,
}

/// What [`read`] found, before the layout mapping: `[camera][frame] -> 33 landmarks`.
struct Table {
    cameras: Vec<String>,
    /// Per camera, frame number to landmarks.
    frames: Vec<BTreeMap<u64, Vec<Landmark>>>,
}

/// Reads MediaPipe landmarks from `path` (`.npy` or `.csv`, see the module documentation)
/// into detections in `layout` (one person per frame and camera, landmarks below zero
/// confidence or missing given confidence 0). `image_sizes` (`[width, height]` per camera, px,
/// or one for every camera) scales normalized coordinates; they are needed only then. Only the frames every camera has
/// are kept. Errors name the file, and the row, camera or landmark at fault.
///
/// Example: [the module's](crate::io::mediapipe#example).
pub fn read(
    path: &Path,
    layout: Layout,
    coordinates: Coordinates,
    image_sizes: Option<&[[f64; 2]]>,
) -> Result<Detections> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    let table = match ext.as_deref() {
        Some("npy") => read_npy(path)?,
        Some("csv") => read_csv(path)?,
        _ => {
            return Err(Error::parse(
                path,
                "MediaPipe landmarks must be a FreeMoCap .npy array or a caliscope-style .csv table",
            ));
        }
    };
    let normalized = match coordinates {
        Coordinates::Pixels => false,
        Coordinates::Normalized => true,
        Coordinates::Auto => table
            .frames
            .iter()
            .flat_map(|f| f.values().flatten())
            .all(|l| {
                !(l.x.is_finite() && l.y.is_finite())
                    || ((0.0..=1.0).contains(&l.x) && (0.0..=1.0).contains(&l.y))
            }),
    };
    let n = table.cameras.len();
    let scale: Vec<[f64; 2]> = if normalized {
        match image_sizes {
            Some(s) if s.len() == n => s.to_vec(),
            Some([s]) => vec![*s; n],
            Some(s) => {
                return Err(Error::parse(
                    path,
                    format!(
                        "normalized landmarks of {n} cameras, {} image sizes",
                        s.len()
                    ),
                ));
            }
            None => {
                return Err(Error::parse(
                    path,
                    "the landmarks are normalized to [0, 1]: the image sizes are needed to turn them into pixels",
                ));
            }
        }
    } else {
        vec![[1.0, 1.0]; n]
    };
    let common: BTreeSet<u64> = table
        .frames
        .iter()
        .map(|f| f.keys().copied().collect::<BTreeSet<u64>>())
        .reduce(|a, b| a.intersection(&b).copied().collect())
        .unwrap_or_default();
    let all: BTreeSet<u64> = table
        .frames
        .iter()
        .flat_map(|f| f.keys().copied())
        .collect();
    if common.is_empty() {
        return Err(Error::parse(path, "no frame is present for every camera"));
    }
    let sources = layout_sources(layout);
    let cameras = table
        .cameras
        .iter()
        .zip(&table.frames)
        .zip(&scale)
        .map(|((name, frames), s)| CameraDetections {
            name: name.clone(),
            folder: path.to_path_buf(),
            frames: common
                .iter()
                .map(|f| {
                    let lm = &frames[f];
                    vec![Person {
                        keypoints: sources
                            .iter()
                            .map(|src| match src.map(|i| lm[i]) {
                                Some(l) if l.x.is_finite() && l.y.is_finite() && l.c > 0.0 => {
                                    Keypoint {
                                        x: l.x * s[0],
                                        y: l.y * s[1],
                                        confidence: l.c.min(1.0),
                                    }
                                }
                                _ => Keypoint {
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
    Ok(Detections {
        folder: path.to_path_buf(),
        layout: Some(layout),
        num_keypoints: layout.num_keypoints(),
        frames: common.iter().copied().collect(),
        dropped_frames: all.difference(&common).copied().collect(),
        cameras,
    })
}

fn read_npy(path: &Path) -> Result<Table> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let a = crate::datasets::npy::parse_npy(&bytes).map_err(|m| Error::parse(path, m))?;
    let [cams, frames, points, channels] = a.shape[..] else {
        return Err(Error::parse(
            path,
            format!(
                "shape {:?}: expected [cameras, frames, points, 2 or 3] (FreeMoCap's 2D data)",
                a.shape
            ),
        ));
    };
    if points < MEDIAPIPE33.len() || !(2..=3).contains(&channels) || cams == 0 {
        return Err(Error::parse(
            path,
            format!(
                "shape {:?}: expected at least one camera, at least 33 points (the body first) and 2 or 3 channels (x, y, visibility)",
                a.shape
            ),
        ));
    }
    let v = a
        .to_f64()
        .ok_or_else(|| Error::parse(path, format!("dtype {}: expected floats", a.dtype())))?;
    let at =
        |c: usize, f: usize, p: usize, k: usize| v[((c * frames + f) * points + p) * channels + k];
    let table = Table {
        cameras: (0..cams).map(|c| format!("cam_{c}")).collect(),
        frames: (0..cams)
            .map(|c| {
                (0..frames)
                    .map(|f| {
                        let lm = (0..MEDIAPIPE33.len())
                            .map(|p| Landmark {
                                x: at(c, f, p, 0),
                                y: at(c, f, p, 1),
                                c: if channels == 3 { at(c, f, p, 2) } else { 1.0 },
                            })
                            .collect();
                        (f as u64, lm)
                    })
                    .collect()
            })
            .collect(),
    };
    Ok(table)
}

fn read_csv(path: &Path) -> Result<Table> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let Some((_, header)) = lines.next() else {
        return Err(Error::parse(path, "empty file: expected a header row"));
    };
    let names: Vec<String> = header
        .split(',')
        .map(|h| h.trim().to_ascii_lowercase())
        .collect();
    let column = |aliases: &[&str], required: bool| -> Result<Option<usize>> {
        let found = aliases
            .iter()
            .find_map(|a| names.iter().position(|n| n == a));
        if found.is_none() && required {
            return Err(Error::parse(
                path,
                format!(
                    "no column named {} in the header `{header}`",
                    aliases.join(" or ")
                ),
            ));
        }
        Ok(found)
    };
    let req = |aliases: &[&str]| column(aliases, true).map(|c| c.unwrap_or(0));
    let cam = req(&["port", "camera", "cam"])?;
    let frame = req(&["sync_index", "frame", "frame_index"])?;
    let point = req(&["point_id", "landmark", "keypoint", "id"])?;
    let x = req(&["img_loc_x", "x"])?;
    let y = req(&["img_loc_y", "y"])?;
    let conf = column(&["visibility", "confidence", "score"], false)?;
    let mut rows: BTreeMap<u64, BTreeMap<u64, Vec<Landmark>>> = BTreeMap::new();
    let missing = Landmark {
        x: f64::NAN,
        y: f64::NAN,
        c: 0.0,
    };
    for (i, line) in lines {
        let row = i + 1;
        if line.contains('"') {
            return Err(Error::parse(
                path,
                format!("row {row}: quoted fields are not supported"),
            ));
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let get = |c: usize, what: &str| -> Result<&str> {
            fields.get(c).copied().ok_or_else(|| {
                Error::parse(
                    path,
                    format!("row {row}: no `{what}` field ({} fields)", fields.len()),
                )
            })
        };
        let int = |c: usize, what: &str| -> Result<u64> {
            let s = get(c, what)?;
            s.parse::<u64>()
                .or_else(|_| {
                    s.parse::<f64>()
                        .ok()
                        .filter(|v| v.fract() == 0.0 && *v >= 0.0)
                        .map(|v| v as u64)
                        .ok_or(())
                })
                .map_err(|()| {
                    Error::parse(
                        path,
                        format!("row {row}: {what} `{s}` is not a non-negative integer"),
                    )
                })
        };
        let num = |c: usize, what: &str| -> Result<f64> {
            let s = get(c, what)?;
            if s.is_empty() || s.eq_ignore_ascii_case("nan") {
                return Ok(f64::NAN);
            }
            s.parse::<f64>()
                .map_err(|_| Error::parse(path, format!("row {row}: {what} `{s}` is not a number")))
        };
        let p = int(point, "landmark")?;
        if p as usize >= MEDIAPIPE33.len() {
            // caliscope's other trackers and FreeMoCap's hands and face come after the body.
            continue;
        }
        let l = Landmark {
            x: num(x, "x")?,
            y: num(y, "y")?,
            c: match conf {
                Some(c) => num(c, "visibility")?,
                None => 1.0,
            },
        };
        if l.c.is_finite() && !(0.0..=1.0 + 1e-9).contains(&l.c) {
            return Err(Error::parse(
                path,
                format!("row {row}: visibility {} is not in [0, 1]", l.c),
            ));
        }
        let lm = rows
            .entry(int(cam, "camera")?)
            .or_default()
            .entry(int(frame, "frame")?)
            .or_insert_with(|| vec![missing; MEDIAPIPE33.len()]);
        lm[p as usize] = l;
    }
    if rows.is_empty() {
        return Err(Error::parse(path, "no landmark row of the 33 body points"));
    }
    Ok(Table {
        cameras: rows.keys().map(|p| format!("cam_{p}")).collect(),
        frames: rows.into_values().collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coco17_is_a_subset_of_mediapipe_and_body25_lacks_only_what_mediapipe_has_not() {
        let coco = layout_sources(Layout::Coco17);
        assert!(coco.iter().all(Option::is_some), "{coco:?}");
        // MediaPipe: 0 nose, 2 left eye, 5 right eye, 11/12 shoulders, 27/28 ankles.
        assert_eq!(&coco[..3], &[Some(0), Some(2), Some(5)]);
        assert_eq!(&coco[15..], &[Some(27), Some(28)]);
        let b25 = layout_sources(Layout::Body25);
        let absent: Vec<&str> = Layout::Body25
            .keypoint_names()
            .iter()
            .zip(&b25)
            .filter(|(_, s)| s.is_none())
            .map(|(n, _)| *n)
            .collect();
        assert_eq!(absent, ["Neck", "MidHip", "LSmallToe", "RSmallToe"]);
    }

    fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn a_caliscope_table_reads_into_coco17_with_missing_frames_dropped() {
        let dir = tempfile::tempdir().unwrap();
        let mut text =
            String::from("sync_index,port,frame_index,frame_time,point_id,img_loc_x,img_loc_y\n");
        for port in [2, 0] {
            for sync in 0..3 {
                if port == 2 && sync == 1 {
                    continue;
                }
                for p in [0, 11, 40] {
                    text.push_str(&format!(
                        "{sync},{port},{},0.1,{p},{}.5,{}\n",
                        sync + 7,
                        100 + p + port,
                        200 + sync
                    ));
                }
            }
        }
        let path = write(dir.path(), "xy_POSE.csv", &text);
        let d = read(&path, Layout::Coco17, Coordinates::Auto, None).unwrap();
        assert_eq!(d.camera_names(), ["cam_0", "cam_2"]);
        assert_eq!(d.frames, [0, 2]);
        assert_eq!(d.dropped_frames, [1]);
        let k = &d.cameras[1].frames[1][0].keypoints;
        assert_eq!(k.len(), 17);
        assert_eq!((k[0].x, k[0].y, k[0].confidence), (102.5, 202.0, 1.0));
        // LShoulder is MediaPipe 11; LEye (2) has no row: missing.
        assert_eq!(k[5].x, 113.5);
        assert_eq!(k[1].confidence, 0.0);
    }

    #[test]
    fn normalized_landmarks_are_scaled_by_the_image_size_and_need_it() {
        let dir = tempfile::tempdir().unwrap();
        let text = "camera,frame,landmark,x,y,visibility\n0,0,0,0.5,0.25,0.9\n1,0,0,0.1,1.0,0.2\n";
        let path = write(dir.path(), "lm.csv", text);
        let e = read(&path, Layout::Coco17, Coordinates::Auto, None).unwrap_err();
        assert!(e.to_string().contains("image sizes"), "{e}");
        let sizes = [[1280.0, 720.0], [640.0, 480.0]];
        let d = read(&path, Layout::Coco17, Coordinates::Auto, Some(&sizes)).unwrap();
        let k = d.cameras[0].frames[0][0].keypoints[0];
        assert_eq!((k.x, k.y, k.confidence), (640.0, 180.0, 0.9));
        let k = d.cameras[1].frames[0][0].keypoints[0];
        assert_eq!((k.x, k.y, k.confidence), (64.0, 480.0, 0.2));
        // Forced to pixels, the same numbers stay as they are.
        let d = read(&path, Layout::Coco17, Coordinates::Pixels, None).unwrap();
        assert_eq!(d.cameras[0].frames[0][0].keypoints[0].x, 0.5);
    }

    #[test]
    fn bad_rows_are_named() {
        let dir = tempfile::tempdir().unwrap();
        for (text, needle) in [
            ("camera,frame,x,y\n0,0,1,2\n", "landmark"),
            ("camera,frame,landmark,x,y\n0,0,0,abc,2\n", "row 2: x `abc`"),
            ("camera,frame,landmark,x,y\n0,-1,0,1,2\n", "row 2: frame"),
            (
                "camera,frame,landmark,x,y,visibility\n0,0,0,1,2,7\n",
                "visibility 7",
            ),
            ("camera,frame,landmark,x,y\n0,0,0,1\n", "row 2: no `y`"),
        ] {
            let path = write(dir.path(), "bad.csv", text);
            let e = read(&path, Layout::Coco17, Coordinates::Auto, None)
                .unwrap_err()
                .to_string();
            assert!(e.contains(needle) && e.contains("bad.csv"), "{needle}: {e}");
        }
    }

    #[test]
    fn a_freemocap_array_reads_with_visibility_and_nan_as_missing() {
        // [2 cameras, 1 frame, 35 points, 3]: float64, C order, NumPy format 1.0.
        let (cams, frames, points, ch) = (2usize, 1usize, 35usize, 3usize);
        let mut data = vec![0.0f64; cams * frames * points * ch];
        for c in 0..cams {
            for p in 0..points {
                let i = (c * points + p) * ch;
                data[i] = 10.0 * p as f64 + c as f64;
                data[i + 1] = 300.0;
                data[i + 2] = 0.75;
            }
        }
        data[(points + 11) * ch] = f64::NAN; // camera 1's left shoulder
        let header = format!(
            "{{'descr': '<f8', 'fortran_order': False, 'shape': ({cams}, {frames}, {points}, {ch}), }}"
        );
        let mut h = header.into_bytes();
        while (10 + h.len() + 1) % 64 != 0 {
            h.push(b' ');
        }
        h.push(b'\n');
        let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
        bytes.extend_from_slice(&(h.len() as u16).to_le_bytes());
        bytes.extend_from_slice(&h);
        for v in &data {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("mediapipe_body_2d_xyc.npy");
        std::fs::write(&path, bytes).unwrap();
        let d = read(&path, Layout::Coco17, Coordinates::Auto, None).unwrap();
        assert_eq!(d.camera_names(), ["cam_0", "cam_1"]);
        let k0 = &d.cameras[0].frames[0][0].keypoints;
        assert_eq!((k0[5].x, k0[5].y, k0[5].confidence), (110.0, 300.0, 0.75));
        assert_eq!(d.cameras[1].frames[0][0].keypoints[5].confidence, 0.0);
        assert_eq!(d.cameras[1].frames[0][0].keypoints[6].x, 121.0);
    }
}
