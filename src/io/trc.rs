//! OpenSim / Pose2Sim TRC marker files (`PathFileType 4 (X/Y/Z)`), tab separated, written
//! atomically (temporary file in the same folder, then rename).
//!
//! Layout, as Pose2Sim's `make_trc` writes it: a `PathFileType` line, the names line
//! `DataRate CameraRate NumFrames NumMarkers Units OrigDataRate OrigDataStartFrame
//! OrigNumFrames` and its values, the `Frame# Time name1 _ _ name2 ...` line, the
//! `X1 Y1 Z1 X2 ...` line, then one line per frame: the 1-based frame number `k`, the time
//! `k / rate` in seconds and `x y z` per marker. A marker missing in a frame has empty fields (what pandas
//! writes for NaN in Pose2Sim).
//!
//! # Examples
//!
//! ```
//! use gcpose::io::trc::{Axes, TrcHeader, format_trc, write_trc};
//! use gcpose::nalgebra::Vector3;
//! let header = TrcHeader {
//!     markers: vec!["Hip".into(), "Nose".into()],
//!     rate_hz: 50.0,
//!     start_frame: 0,
//!     axes: Axes::AsIs,
//! };
//! let frames = vec![vec![Some(Vector3::new(0.0, 0.0, 1.0)), None]; 2];
//! let text = format_trc("walk.trc", &header, &frames)?;
//! let lines: Vec<&str> = text.lines().collect();
//! assert!(lines[0].starts_with("PathFileType\t4\t(X/Y/Z)\twalk.trc"));
//! assert_eq!(lines.len(), 5 + 2); // five header lines, one line per frame
//! assert!(lines[5].starts_with("1\t0.02")); // frame 1 at 1/50 s
//! // OpenSim's y up: (0, 0, 1) is written as (0, 1, 0).
//! let y_up = TrcHeader { axes: Axes::ZUpToYUp, ..header.clone() };
//! assert_ne!(format_trc("walk.trc", &y_up, &frames)?, text);
//! // `write_trc` writes the same text, named after the file, atomically.
//! let path = std::env::temp_dir().join(format!("gcpose-trc-doc-{}.trc", std::process::id()));
//! write_trc(&path, &header, &frames)?;
//! let name = path.file_name().and_then(|n| n.to_str()).unwrap();
//! assert_eq!(std::fs::read_to_string(&path).unwrap(), format_trc(name, &header, &frames)?);
//! std::fs::remove_file(&path).unwrap();
//! # Ok::<(), gcpose::Error>(())
//! ```
//!
//! [`write_trc`] writes the same text atomically; `gcpose calibrate` writes its joints so, as
//! `points3d.trc` (`tests/calibrate_cli.rs`).

use crate::{Error, Result};
use nalgebra::Vector3;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::Path;

/// Axis convention of the written coordinates.
///
/// Example: [the module's](crate::io::trc#examples).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Axes {
    /// As computed (gcpose worlds are z up).
    #[default]
    AsIs,
    /// OpenSim's y up, as Pose2Sim's `zup2yup`: `(x, y, z) -> (y, z, x)`.
    ZUpToYUp,
}

/// What a TRC file holds besides the markers.
///
/// Example: [the module's](crate::io::trc#examples).
#[derive(Clone, Debug, PartialEq)]
pub struct TrcHeader {
    /// Marker names, in column order.
    pub markers: Vec<String>,
    /// Frame rate, Hz (`DataRate`, `CameraRate`, `OrigDataRate`).
    pub rate_hz: f64,
    /// Index of the first frame in the original recording (`OrigDataStartFrame`), 0-based as
    /// in Pose2Sim's frame range.
    pub start_frame: usize,
    /// Axis convention.
    pub axes: Axes,
}

/// The TRC text of `frames[frame][marker]` (metres; `None` for a missing marker). `file_name`
/// goes on the `PathFileType` line.
///
/// Example: [the module's](crate::io::trc#examples).
pub fn format_trc(
    file_name: &str,
    header: &TrcHeader,
    frames: &[Vec<Option<Vector3<f64>>>],
) -> Result<String> {
    let m = header.markers.len();
    if !(header.rate_hz.is_finite() && header.rate_hz > 0.0) {
        return Err(Error::Invalid(format!(
            "{file_name}: TRC rate must be positive, got {}",
            header.rate_hz
        )));
    }
    if let Some((f, fr)) = frames.iter().enumerate().find(|(_, fr)| fr.len() != m) {
        return Err(Error::Invalid(format!(
            "{file_name}: TRC frame {f} has {} markers, the header names {m}",
            fr.len()
        )));
    }
    if let Some(name) = header
        .markers
        .iter()
        .find(|n| n.contains(['\t', '\n', '\r']))
    {
        return Err(Error::Invalid(format!(
            "{file_name}: TRC marker name {name:?} contains a tab or newline"
        )));
    }
    let n = frames.len();
    let end_frame = header.start_frame.checked_add(n).ok_or_else(|| {
        Error::Invalid(format!(
            "{file_name}: OrigDataStartFrame {} + {n} frames overflows",
            header.start_frame
        ))
    })?;
    let rate = header.rate_hz;
    let mut s = String::new();
    // Writing to a String cannot fail.
    let _ = writeln!(s, "PathFileType\t4\t(X/Y/Z)\t{file_name}");
    let _ = writeln!(
        s,
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames"
    );
    let _ = writeln!(
        s,
        "{rate}\t{rate}\t{n}\t{m}\tm\t{rate}\t{}\t{}",
        header.start_frame, end_frame
    );
    let _ = writeln!(s, "Frame#\tTime\t{}\t\t\t", header.markers.join("\t\t\t"));
    let xyz: Vec<String> = (1..=m).map(|i| format!("X{i}\tY{i}\tZ{i}")).collect();
    let _ = writeln!(s, "\t\t{}", xyz.join("\t"));
    for (f, frame) in frames.iter().enumerate() {
        // Pose2Sim: `Q.index = range(n) + 1; t = Q.index / frame_rate`.
        let _ = write!(s, "{}\t{}", f + 1, (f + 1) as f64 / rate);
        for p in frame {
            match p.filter(|p| p.iter().all(|v| v.is_finite())) {
                Some(p) => {
                    let q = match header.axes {
                        Axes::AsIs => p,
                        Axes::ZUpToYUp => Vector3::new(p.y, p.z, p.x),
                    };
                    let _ = write!(s, "\t{}\t{}\t{}", q.x, q.y, q.z);
                }
                None => s.push_str("\t\t\t"),
            }
        }
        s.push('\n');
    }
    Ok(s)
}

/// Writes a TRC file atomically: the text goes to a temporary file in the same folder, which
/// is then renamed over `path`; on failure nothing is left at `path`.
///
/// Example: [the module's](crate::io::trc#examples).
pub fn write_trc(
    path: &Path,
    header: &TrcHeader,
    frames: &[Vec<Option<Vector3<f64>>>],
) -> Result<()> {
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .ok_or_else(|| Error::Invalid(format!("{}: not a file name", path.display())))?;
    let text = format_trc(name, header, frames)?;
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let result = (|| -> std::io::Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(text.as_bytes())?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    result.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io(path, e)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> TrcHeader {
        TrcHeader {
            markers: vec!["Hip".into(), "Knee".into()],
            rate_hz: 50.0,
            start_frame: 0,
            axes: Axes::AsIs,
        }
    }

    #[test]
    fn layout_matches_pose2sim() {
        let frames = vec![
            vec![Some(Vector3::new(0.1, 0.2, 0.9)), None],
            vec![
                Some(Vector3::new(0.5, -0.25, 1.0)),
                Some(Vector3::new(0.0, 0.0, 0.5)),
            ],
        ];
        let t = format_trc("out.trc", &header(), &frames).expect("valid");
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(lines[0], "PathFileType\t4\t(X/Y/Z)\tout.trc");
        assert_eq!(
            lines[1],
            "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames"
        );
        assert_eq!(lines[2], "50\t50\t2\t2\tm\t50\t0\t2");
        assert_eq!(lines[3], "Frame#\tTime\tHip\t\t\tKnee\t\t\t");
        assert_eq!(lines[4], "\t\tX1\tY1\tZ1\tX2\tY2\tZ2");
        assert_eq!(lines[5], "1\t0.02\t0.1\t0.2\t0.9\t\t\t");
        assert_eq!(lines[6], "2\t0.04\t0.5\t-0.25\t1\t0\t0\t0.5");
        // Every data line has 2 + 3 markers' fields.
        for l in &lines[5..] {
            assert_eq!(l.split('\t').count(), 2 + 3 * 2);
        }
        let y = format_trc(
            "o.trc",
            &TrcHeader {
                axes: Axes::ZUpToYUp,
                ..header()
            },
            &frames,
        )
        .expect("valid");
        assert!(
            y.lines()
                .nth(5)
                .expect("frame")
                .starts_with("1\t0.02\t0.2\t0.9\t0.1")
        );
    }

    #[test]
    fn bad_shapes_are_errors_and_writes_are_atomic() {
        let frames = vec![vec![Some(Vector3::new(0.1, 0.2, 0.9))]];
        assert!(
            format_trc("x", &header(), &frames)
                .unwrap_err()
                .to_string()
                .contains("frame 0")
        );
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("pose.trc");
        let good = vec![vec![Some(Vector3::new(0.1, 0.2, 0.9)), None]];
        write_trc(&path, &header(), &good).expect("written");
        let text = std::fs::read_to_string(&path).expect("readable");
        assert!(text.starts_with("PathFileType\t4\t(X/Y/Z)\tpose.trc\n"));
        // A failed write leaves the old file and no temporary behind.
        assert!(write_trc(&path, &header(), &frames).is_err());
        assert_eq!(std::fs::read_to_string(&path).expect("readable"), text);
        assert_eq!(std::fs::read_dir(dir.path()).expect("listable").count(), 1);
        let missing = dir.path().join("no/such/dir/pose.trc");
        assert!(
            write_trc(&missing, &header(), &good)
                .unwrap_err()
                .to_string()
                .contains("pose.trc")
        );
    }
}
