//! The Pose2Sim/Anipose calibration TOML: one table per camera, in rig order, and a
//! `[metadata]` table.
//!
//! ```toml
//! [cam_01]
//! name = "cam_01"
//! size = [1088.0, 1920.0]                      # width, height, px
//! matrix = [[fx, s, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]]
//! distortions = [k1, k2, p1, p2]               # OpenCV order; a fifth value k3 is accepted
//! rotation = [rx, ry, rz]                      # Rodrigues vector of R, world to camera
//! translation = [tx, ty, tz]                   # t in metres: x_cam = R X + t
//! fisheye = false
//!
//! [metadata]
//! adjusted = false
//! error = 0.0
//! ```
//!
//! The cameras keep the order of the file's tables (the order of the keypoint folders).
//! `[metadata]` is skipped when reading and written as Pose2Sim writes it.
//!
//! # Examples
//!
//! A round trip through a file, and a broken field named in the error:
//!
//! ```
//! use gcpose::io::calibration;
//! use gcpose::nalgebra::Vector3;
//! use gcpose::rigs::{Lens, ring};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let lens = Lens { image_size: [1088.0, 1920.0], focal_px: 1400.0 };
//! let rig = ring(3, 4.0, 1.5, &Vector3::new(0.0, 0.0, 1.0), &lens)?;
//! let dir = tempfile::tempdir()?;
//! let path = dir.path().join("calibration.toml");
//! calibration::write(&path, &rig)?; // atomic: a temporary file, then a rename
//! let back = calibration::read(&path)?;
//! assert_eq!(back.len(), 3);
//! for (a, b) in rig.cameras.iter().zip(&back.cameras) {
//!     let (pa, pb) = (a.projection_matrix(), b.projection_matrix());
//!     assert!(a.name == b.name && (pa - pb).norm() < 1e-9 * pa.norm());
//! }
//! let toml = calibration::to_toml_string(&rig)?;
//! assert_eq!(calibration::parse(&toml, "in memory".as_ref())?.names(), rig.names());
//! calibration::write_atomic(&path, toml.as_bytes())?; // what `write` does with the text
//! assert_eq!(std::fs::read_to_string(&path)?, toml);
//! let text = std::fs::read_to_string(&path)?.replacen("matrix", "matrx", 1);
//! let e = calibration::parse(&text, "broken.toml".as_ref()).expect_err("no matrix");
//! assert!(e.to_string().contains("broken.toml") && e.to_string().contains("matrix"), "{e}");
//! # Ok(()) }
//! ```

use crate::camera::{Camera, Distortion, Intrinsics, Pose, Rig};
use crate::{Error, Result};
use nalgebra::{Matrix3, Vector3};
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// The name of the table that holds no camera.
const METADATA: &str = "metadata";

/// Reads a calibration file into a [`Rig`], cameras in the order of the file's tables.
/// Every error names the file, the camera table and the field.
///
/// Example: [the module's](crate::io::calibration#examples).
pub fn read(path: &Path) -> Result<Rig> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    parse(&text, path)
}

/// Parses calibration TOML text; `path` is only used in error messages.
///
/// Example: [the module's](crate::io::calibration#examples).
pub fn parse(text: &str, path: &Path) -> Result<Rig> {
    let table: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| Error::parse(path, format!("invalid TOML: {e}")))?;
    let mut cameras: Vec<Camera> = Vec::new();
    for (section, value) in &table {
        if section == METADATA {
            continue;
        }
        let toml::Value::Table(t) = value else {
            return Err(Error::parse(
                path,
                format!("{section}: expected a [{section}] camera table"),
            ));
        };
        let camera = parse_camera(section, t).map_err(|m| Error::parse(path, m))?;
        if let Some(other) = cameras.iter().find(|c| c.name == camera.name) {
            return Err(Error::parse(
                path,
                format!(
                    "[{section}] name: camera name '{}' is used twice",
                    other.name
                ),
            ));
        }
        cameras.push(camera);
    }
    if cameras.is_empty() {
        return Err(Error::parse(
            path,
            "no camera table (only [metadata] or nothing)",
        ));
    }
    Ok(Rig::new(cameras))
}

/// One camera table; the error is the message without the path.
fn parse_camera(section: &str, t: &toml::Table) -> std::result::Result<Camera, String> {
    let field_err = |field: &str, what: &str| format!("[{section}] {field}: {what}");
    let numbers = |field: &str, counts: &[usize]| -> std::result::Result<Vec<f64>, String> {
        let expected = counts
            .iter()
            .map(|n| n.to_string())
            .collect::<Vec<_>>()
            .join(" or ");
        let what = format!("expected {expected} numbers");
        let value = t
            .get(field)
            .ok_or_else(|| field_err(field, &format!("missing ({what})")))?;
        let array = value.as_array().ok_or_else(|| field_err(field, &what))?;
        let out: Option<Vec<f64>> = array.iter().map(as_number).collect();
        match out {
            Some(v) if counts.contains(&v.len()) && v.iter().all(|x| x.is_finite()) => Ok(v),
            _ => Err(field_err(field, &what)),
        }
    };

    let name = match t.get("name") {
        None => section.to_string(),
        Some(toml::Value::String(s)) if !s.is_empty() => s.clone(),
        Some(_) => return Err(field_err("name", "expected a non-empty string")),
    };
    match t.get("fisheye") {
        None | Some(toml::Value::Boolean(false)) => {}
        Some(toml::Value::Boolean(true)) => {
            return Err(field_err(
                "fisheye",
                "fisheye cameras are not supported (only the OpenCV pinhole model)",
            ));
        }
        Some(_) => return Err(field_err("fisheye", "expected true or false")),
    }

    let size = numbers("size", &[2])?;
    if size.iter().any(|&s| s <= 0.0) {
        return Err(field_err("size", "expected a positive [width, height]"));
    }

    let matrix_what = "expected 3x3 numbers";
    let rows = t
        .get("matrix")
        .ok_or_else(|| field_err("matrix", &format!("missing ({matrix_what})")))?
        .as_array()
        .filter(|r| r.len() == 3)
        .ok_or_else(|| field_err("matrix", matrix_what))?;
    let mut k = Matrix3::zeros();
    for (i, row) in rows.iter().enumerate() {
        let row = row
            .as_array()
            .filter(|r| r.len() == 3)
            .ok_or_else(|| field_err("matrix", matrix_what))?;
        for (j, v) in row.iter().enumerate() {
            k[(i, j)] = as_number(v)
                .filter(|x| x.is_finite())
                .ok_or_else(|| field_err("matrix", matrix_what))?;
        }
    }
    let intrinsics = Intrinsics::from_matrix(&k).ok_or_else(|| {
        field_err(
            "matrix",
            "not a camera matrix (expected upper triangular with positive focal lengths)",
        )
    })?;

    let d = numbers("distortions", &[4, 5])?;
    // The file holds OpenCV coefficients: `from_array` builds them in the OpenCV model.
    let distortion =
        Distortion::from_array(&[d[0], d[1], d[2], d[3], d.get(4).copied().unwrap_or(0.0)]);
    let r = numbers("rotation", &[3])?;
    let tr = numbers("translation", &[3])?;
    let pose = Pose::from_rodrigues(
        &Vector3::new(r[0], r[1], r[2]),
        Vector3::new(tr[0], tr[1], tr[2]),
    );
    Ok(Camera {
        name,
        intrinsics,
        distortion,
        pose,
        image_size: [size[0], size[1]],
    })
}

fn as_number(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(x) => Some(*x),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

/// The TOML text of a rig, in Pose2Sim's layout (one table per camera named after the camera,
/// then `[metadata]` with `adjusted = false`, `error = 0.0`). Numbers are written in the
/// shortest form that reads back to the same `f64`. `distortions` has 4 values, or 5 when
/// `k3 != 0`. Errors on non-finite values, empty or repeated names, and a camera named
/// `metadata`.
///
/// Example: [the module's](crate::io::calibration#examples).
pub fn to_toml_string(rig: &Rig) -> Result<String> {
    let mut out = String::new();
    for (i, cam) in rig.cameras.iter().enumerate() {
        let what = |m: &str| Error::Invalid(format!("camera {i} ('{}'): {m}", cam.name));
        if cam.name.is_empty() || cam.name == METADATA {
            return Err(what(
                "a camera cannot be named '' or 'metadata' in a calibration file",
            ));
        }
        if rig.cameras[..i].iter().any(|c| c.name == cam.name) {
            return Err(what("the name is used twice"));
        }
        let k = cam.intrinsics.matrix();
        let d = cam.distortion;
        if d.model != crate::camera::DistortionModel::OpenCv {
            return Err(what(
                "its distortion model is not OpenCV's, which is the only one the Pose2Sim/Anipose schema holds",
            ));
        }
        let mut dist = vec![d.k1, d.k2, d.p1, d.p2];
        if d.k3 != 0.0 {
            dist.push(d.k3);
        }
        let r = cam.pose.rodrigues();
        let all = k
            .iter()
            .chain(&dist)
            .chain(r.iter())
            .chain(cam.pose.t.iter())
            .chain(&cam.image_size);
        if !all.into_iter().all(|v| v.is_finite()) {
            return Err(what("a parameter is not finite"));
        }
        let key = toml_key(&cam.name);
        let row = |i: usize| list(&[k[(i, 0)], k[(i, 1)], k[(i, 2)]]);
        // `write!` to a String cannot fail.
        let _ = writeln!(out, "[{key}]");
        let _ = writeln!(out, "name = {}", toml::Value::String(cam.name.clone()));
        let _ = writeln!(out, "size = {}", list(&cam.image_size));
        let _ = writeln!(out, "matrix = [{}, {}, {}]", row(0), row(1), row(2));
        let _ = writeln!(out, "distortions = {}", list(&dist));
        let _ = writeln!(out, "rotation = {}", list(r.as_slice()));
        let _ = writeln!(out, "translation = {}", list(cam.pose.t.as_slice()));
        let _ = writeln!(out, "fisheye = false\n");
    }
    out.push_str("[metadata]\nadjusted = false\nerror = 0.0\n");
    Ok(out)
}

/// Writes a rig to `path` atomically (see [`write_atomic`]).
///
/// Example: [the module's](crate::io::calibration#examples).
pub fn write(path: &Path, rig: &Rig) -> Result<()> {
    write_atomic(path, to_toml_string(rig)?.as_bytes())
}

/// Writes `bytes` to `path` atomically: to a temporary file in the same directory, flushed to
/// disk, then renamed over `path`. A failure leaves `path` as it was and no temporary file.
///
/// Example: [the module's](crate::io::calibration#examples).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let file_name = path
        .file_name()
        .ok_or_else(|| Error::Invalid(format!("{}: not a file path", path.display())))?;
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(file_name);
    tmp_name.push(format!(".tmp{}", std::process::id()));
    let tmp = dir.join(tmp_name);
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    result.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io(path, e)
    })
}

/// A TOML key: bare when it only holds `A-Za-z0-9_-`, quoted otherwise.
fn toml_key(name: &str) -> String {
    let bare = name
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    if bare {
        name.to_string()
    } else {
        toml::Value::String(name.to_string()).to_string()
    }
}

/// `[a, b, c]` with each float in its shortest round-trip form (`{:?}` always writes a `.` or
/// an exponent, so TOML reads a float back).
fn list(v: &[f64]) -> String {
    let items: Vec<String> = v.iter().map(|x| format!("{x:?}")).collect();
    format!("[{}]", items.join(", "))
}

#[cfg(test)]
mod tests {
    use super::*;

    const DEMO: &str = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/data/pose2sim-demo/calibration/Calib_qualisys.toml"
    );

    fn demo() -> Rig {
        read(Path::new(DEMO)).expect("the bundled demo calibration reads")
    }

    #[test]
    fn reads_the_demo_calibration() {
        let rig = demo();
        assert_eq!(rig.names(), ["cam_01", "cam_02", "cam_03", "cam_04"]);
        let c = &rig.cameras[1];
        assert_eq!(c.image_size, [1088.0, 1920.0]);
        assert_eq!(c.intrinsics.fx, 1673.729614265625);
        assert_eq!(c.intrinsics.cy, 963.225891109375);
        assert_eq!(c.distortion.k1, -0.000747609375);
        assert_eq!(c.distortion.p2, 4.546875e-06);
        assert_eq!(c.distortion.k3, 0.0);
        assert_eq!(
            c.pose.t,
            Vector3::new(-0.11152829000000017, 0.7766184800000001, 3.0675519599999994)
        );
        let rvec = Vector3::new(1.34975875, 1.5963809099999993, -1.1983285799999999);
        assert!((c.pose.rodrigues() - rvec).norm() < 1e-12);
    }

    #[test]
    fn write_then_read_round_trips() {
        let mut rig = demo();
        rig.cameras[2].distortion.k3 = -1.5e-3;
        rig.cameras[3].intrinsics.skew = 0.25;
        rig.cameras[0].name = "front cam".into();
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("out.toml");
        write(&path, &rig).expect("writes");
        let back = read(&path).expect("reads back");
        assert_eq!(back.names(), rig.names());
        for (a, b) in rig.cameras.iter().zip(&back.cameras) {
            assert_eq!(a.intrinsics, b.intrinsics);
            assert_eq!(a.distortion, b.distortion);
            assert_eq!(a.image_size, b.image_size);
            assert_eq!(a.pose.t, b.pose.t);
            assert!((a.pose.r - b.pose.r).amax() < 1e-14, "{}", a.name);
        }
        let text = std::fs::read_to_string(&path).expect("text");
        assert!(text.contains("[metadata]\nadjusted = false\nerror = 0.0"));
        assert!(text.contains("[\"front cam\"]"));
        // No temporary file is left behind.
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .expect("list")
            .map(|e| e.expect("entry").file_name())
            .collect();
        assert_eq!(names, ["out.toml"]);
    }

    #[test]
    fn keeps_the_order_of_the_file() {
        let cam = |n: &str| {
            format!(
                "[{n}]\nsize = [10, 10]\nmatrix = [[5, 0, 5], [0, 5, 5], [0, 0, 1]]\n\
                 distortions = [0, 0, 0, 0]\nrotation = [0, 0, 0]\ntranslation = [0, 0, 1]\n"
            )
        };
        let text = format!(
            "[metadata]\nerror = 0.0\n{}{}{}",
            cam("zeta"),
            cam("alpha"),
            cam("mid")
        );
        let rig = parse(&text, Path::new("x.toml")).expect("valid");
        assert_eq!(rig.names(), ["zeta", "alpha", "mid"]);
    }

    #[test]
    fn errors_name_file_section_and_field() {
        let good = std::fs::read_to_string(DEMO).expect("demo text");
        let cases: [(&str, &str, &str); 9] = [
            (
                "matrix = [ [ 1673.729614265625, 0.0, 534.494567875], [ 0.0, 1673.79724121875, 963.225891109375], [ 0.0, 0.0, 1.0]]",
                "matrix = [[1.0, 2.0], [3.0, 4.0]]",
                "[cam_02] matrix: expected 3x3 numbers",
            ),
            (
                "distortions = [ -0.000747609375, 0.00213728125, 1.51875e-05, 4.546875e-06]",
                "distortions = [1.0, 2.0, 3.0]",
                "[cam_02] distortions: expected 4 or 5 numbers",
            ),
            (
                "rotation = [ 1.34975875, 1.5963809099999993, -1.1983285799999999]",
                "rotation = [1.0, \"a\", 2.0]",
                "[cam_02] rotation: expected 3 numbers",
            ),
            (
                "translation = [ -0.11152829000000017, 0.7766184800000001, 3.0675519599999994]",
                "",
                "[cam_02] translation: missing",
            ),
            (
                "size = [ 1088.0, 1920.0]\nmatrix = [ [ 1673",
                "size = [ 1088.0]\nmatrix = [ [ 1673",
                "[cam_02] size: expected 2 numbers",
            ),
            (
                "fisheye = false\n\n[cam_03]",
                "fisheye = true\n\n[cam_03]",
                "[cam_02] fisheye: fisheye cameras are not supported",
            ),
            (
                "name = \"cam_02\"",
                "name = \"cam_01\"",
                "[cam_02] name: camera name 'cam_01' is used twice",
            ),
            (
                "[ 0.0, 1673.79724121875, 963.225891109375]",
                "[ 5.0, 1673.79724121875, 963.225891109375]",
                "[cam_02] matrix: not a camera matrix",
            ),
            ("[cam_02]\nname", "[cam_02\nname", "invalid TOML"),
        ];
        for (from, to, expected) in cases {
            assert!(good.contains(from), "bad test case: {from}");
            let text = good.replacen(from, to, 1);
            let err = parse(&text, Path::new("dir/calibration.toml"))
                .expect_err(expected)
                .to_string();
            assert!(
                err.starts_with("dir/calibration.toml: ") && err.contains(expected),
                "{err}\nexpected: {expected}"
            );
        }
        let err = read(Path::new("no/such/calib.toml"))
            .expect_err("missing file")
            .to_string();
        assert!(err.contains("no/such/calib.toml"), "{err}");
        let err = parse("[metadata]\nerror = 0.0\n", Path::new("m.toml")).expect_err("empty");
        assert!(err.to_string().contains("no camera table"), "{err}");
    }

    #[test]
    fn refuses_to_write_what_cannot_be_read_back() {
        let mut rig = demo();
        rig.cameras[1].pose.t.x = f64::NAN;
        assert!(to_toml_string(&rig).is_err());
        let mut rig = demo();
        rig.cameras[1].name = "cam_01".into();
        assert!(to_toml_string(&rig).is_err());
        let mut rig = demo();
        rig.cameras[0].name = "metadata".into();
        assert!(to_toml_string(&rig).is_err());
        let mut rig = demo();
        rig.cameras[2].distortion.model = crate::camera::DistortionModel::H36m;
        let e = to_toml_string(&rig)
            .expect_err("not representable")
            .to_string();
        assert!(e.contains("OpenCV"), "{e}");
    }

    #[test]
    fn failed_write_leaves_the_old_file() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("calib.toml");
        std::fs::write(&path, "old").expect("seed");
        let mut rig = demo();
        rig.cameras[0].intrinsics.fx = f64::INFINITY;
        assert!(write(&path, &rig).is_err());
        assert_eq!(std::fs::read_to_string(&path).expect("still there"), "old");
        // A write into a missing directory fails and names the path.
        let bad = dir.path().join("missing").join("c.toml");
        let err = write(&bad, &demo())
            .expect_err("no such directory")
            .to_string();
        assert!(err.contains("missing"), "{err}");
    }
}
