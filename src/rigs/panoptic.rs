//! A rig from a CMU Panoptic Studio calibration file, `calibration_<sequence>.json`.
//!
//! The file lists every sensor of the dome: `{"calibDataSource": ..., "cameras": [{"name":
//! "00_00", "type": "hd", "resolution": [1920, 1080], "panel": 0, "node": 0, "K": 3×3,
//! "distCoef": [k1, k2, p1, p2, k3], "R": 3×3, "t": [[x], [y], [z]]}, ...]}`, with
//! `x_cam = R X + t` (world-to-camera, as this crate), OpenCV distortion and `t` in
//! centimetres, converted here to metres. The Panoptic world frame is kept as it is: its
//! y axis points down (the floor is roughly the plane y = 0 and people stand at negative y),
//! unlike this crate's procedural rigs and Human3.6M, which are z up.
//!
//! # Example
//!
//! The test fixture holds two HD cameras (translations in centimetres):
//!
//! ```
//! use gcpose::rigs::panoptic::{PANOPTIC_CM, PanopticCalibration, PanopticSensor, read_panoptic_rig};
//! use std::path::Path;
//!
//! let path = Path::new("tests/fixtures/datasets/panoptic/calibration_fixture.json");
//! let cal = PanopticCalibration::read(path)?;
//! let hd: Vec<&PanopticSensor> = cal.sensors.iter().filter(|s| s.kind == "hd").collect();
//! let rig = read_panoptic_rig(path, None)?;
//! assert_eq!(rig.len(), hd.len());
//! assert_eq!(rig, cal.rig("hd", None)?);
//! let one = cal.rig("hd", Some(&[hd[0].name.as_str()]))?;
//! assert_eq!(one.names(), [hd[0].name.as_str()]);
//! assert!(cal.rig("hd", Some(&["99_99"])).is_err());
//! // `t` is read in centimetres and stored in metres.
//! let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).expect("fixture")).expect("JSON");
//! let t_cm = v["cameras"][0]["t"][2][0].as_f64().expect("a number");
//! assert!((rig.cameras[0].pose.t.z - t_cm * PANOPTIC_CM).abs() < 1e-12);
//! assert_eq!(PanopticCalibration::from_value(&v, path)?, cal);
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::fields::{At, read_json};
use crate::camera::{Camera, Distortion, Intrinsics, Pose, Rig};
use crate::{Error, Result};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// Centimetres (Panoptic's unit) to metres.
///
/// Example: [the module's](crate::rigs::panoptic#example).
pub const PANOPTIC_CM: f64 = 0.01;

/// One entry of a Panoptic calibration file, before selection.
///
/// Example: [the module's](crate::rigs::panoptic#example).
#[derive(Clone, Debug, PartialEq)]
pub struct PanopticSensor {
    /// `name`, such as `00_03` (panel 0, node 3).
    pub name: String,
    /// `type`: `hd` (31 cameras, 1920×1080), `vga` (480 cameras, 640×480) or `kinect-color`.
    pub kind: String,
    /// `panel`.
    pub panel: i64,
    /// `node`.
    pub node: i64,
}

/// A Panoptic calibration file: every sensor's identity, and the parsed cameras of the type
/// that was asked for.
///
/// Example: [the module's](crate::rigs::panoptic#example).
#[derive(Clone, Debug, PartialEq)]
pub struct PanopticCalibration {
    /// The file it came from.
    pub path: PathBuf,
    /// `calibDataSource`, when present.
    pub source: Option<String>,
    /// Every entry of `cameras`, in file order.
    pub sensors: Vec<PanopticSensor>,
    /// The entries as read, parsed into cameras on selection.
    entries: Vec<Value>,
}

impl PanopticCalibration {
    /// Reads the list of sensors; cameras are parsed (strictly) when selected with
    /// [`PanopticCalibration::rig`], so that a malformed VGA entry does not block the HD rig.
    ///
    /// Example: [the module's](crate::rigs::panoptic#example).
    pub fn read(path: &Path) -> Result<Self> {
        Self::from_value(&read_json(path)?, path)
    }

    /// The sensor list of an already-read file; `path` is used in error messages.
    ///
    /// Example: [the module's](crate::rigs::panoptic#example).
    pub fn from_value(v: &Value, path: &Path) -> Result<Self> {
        let top = At::new(path, "");
        let source = v
            .get("calibDataSource")
            .and_then(Value::as_str)
            .map(str::to_string);
        let entries = top.array(v, "cameras")?.clone();
        let sensors = entries
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let at = At::new(path, format!("cameras[{i}]"));
                Ok(PanopticSensor {
                    name: at.str(c, "name")?.to_string(),
                    kind: at.str(c, "type")?.to_string(),
                    panel: c.get("panel").and_then(Value::as_i64).unwrap_or(-1),
                    node: c.get("node").and_then(Value::as_i64).unwrap_or(-1),
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            path: path.to_path_buf(),
            source,
            sensors,
            entries,
        })
    }

    /// The cameras of type `kind` (`"hd"` for the usual rig) in file order, or only those named
    /// in `names` (in the order of `names`). Errors name the file, the camera and the field; a
    /// name that is not a camera of that type is an error too.
    ///
    /// Example: [the module's](crate::rigs::panoptic#example).
    pub fn rig(&self, kind: &str, names: Option<&[&str]>) -> Result<Rig> {
        let of_kind: Vec<usize> = (0..self.sensors.len())
            .filter(|&i| self.sensors[i].kind == kind)
            .collect();
        let chosen: Vec<usize> = match names {
            None => of_kind,
            Some(names) => names
                .iter()
                .map(|n| {
                    of_kind
                        .iter()
                        .copied()
                        .find(|&i| self.sensors[i].name == *n)
                        .ok_or_else(|| {
                            Error::Invalid(format!(
                                "{}: no camera of type `{kind}` named `{n}`",
                                self.path.display()
                            ))
                        })
                })
                .collect::<Result<_>>()?,
        };
        if chosen.is_empty() {
            return Err(Error::Invalid(format!(
                "{}: no camera of type `{kind}`",
                self.path.display()
            )));
        }
        let cameras = chosen
            .into_iter()
            .map(|i| {
                let at = At::new(
                    &self.path,
                    format!("cameras[{i}] ({})", self.sensors[i].name),
                );
                camera(&self.entries[i], &self.sensors[i].name, &at)
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Rig::new(cameras))
    }
}

/// The HD rig (type `hd`, 31 cameras in a full file) of a Panoptic calibration file, or the
/// HD cameras named in `names`.
///
/// Example: [the module's](crate::rigs::panoptic#example).
pub fn read_panoptic_rig(path: &Path, names: Option<&[&str]>) -> Result<Rig> {
    PanopticCalibration::read(path)?.rig("hd", names)
}

fn camera(c: &Value, name: &str, at: &At) -> Result<Camera> {
    let [w, h] = at.numbers::<2>(c, "resolution")?;
    if w <= 0.0 || h <= 0.0 {
        return Err(at.err("resolution", format!("{w} x {h} is not positive")));
    }
    let k = at.matrix3(c, "K")?;
    let intrinsics = Intrinsics::from_matrix(&k)
        .ok_or_else(|| at.err("K", "not upper triangular with positive focal lengths"))?;
    let distortion = Distortion::from_array(&at.numbers::<5>(c, "distCoef")?);
    let r = at.rotation(c, "R")?;
    let t = at.vector3(c, "t")? * PANOPTIC_CM;
    Ok(Camera {
        name: name.to_string(),
        intrinsics,
        distortion,
        pose: Pose::new(r, t),
        image_size: [w, h],
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn file() -> Value {
        json!({"calibDataSource": "test", "cameras": [
            {"name": "00_00", "type": "hd", "resolution": [1920, 1080], "panel": 0, "node": 0,
             "K": [[1400.0, 0, 960], [0, 1401.0, 540], [0, 0, 1]],
             "distCoef": [-0.2, 0.1, 0.001, -0.002, 0.01],
             "R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "t": [[10.0], [-20.0], [300.0]]},
            {"name": "01_01", "type": "vga", "resolution": [640, 480]},
            {"name": "00_01", "type": "hd", "resolution": [1920, 1080],
             "K": [[1400.0, 0, 960], [0, 1401.0, 540], [0, 0, 1]],
             "distCoef": [0, 0, 0, 0, 0],
             "R": [[0, -1, 0], [1, 0, 0], [0, 0, 1]], "t": [[0], [0], [250]]}
        ]})
    }

    #[test]
    fn selects_hd_cameras_and_converts_centimetres() {
        let v = file();
        let cal = PanopticCalibration::from_value(&v, Path::new("calibration_x.json")).unwrap();
        assert_eq!(cal.sensors.len(), 3);
        let rig = cal.rig("hd", None).unwrap();
        assert_eq!(rig.names(), ["00_00", "00_01"]);
        let c = &rig.cameras[0];
        assert_eq!(c.pose.t, nalgebra::Vector3::new(0.1, -0.2, 3.0));
        assert_eq!(c.intrinsics.fy, 1401.0);
        assert_eq!(c.distortion.p2, -0.002);
        let sub = cal.rig("hd", Some(&["00_01"])).unwrap();
        assert_eq!(sub.names(), ["00_01"]);
        let e = cal.rig("hd", Some(&["01_01"])).unwrap_err().to_string();
        assert!(
            e.contains("calibration_x.json") && e.contains("01_01"),
            "{e}"
        );
        // The VGA entry has no K: selecting it fails and names the field and the camera.
        let e = cal.rig("vga", None).unwrap_err().to_string();
        assert!(
            e.contains("cameras[1] (01_01)") && e.contains("`K`: missing"),
            "{e}"
        );
    }

    #[test]
    fn a_non_rotation_is_refused_naming_the_camera() {
        let mut v = file();
        v["cameras"][2]["R"][0][1] = json!(-1.00001);
        let cal = PanopticCalibration::from_value(&v, Path::new("c.json")).unwrap();
        let e = cal.rig("hd", None).unwrap_err().to_string();
        assert!(
            e.contains("cameras[2] (00_01)") && e.contains("`R`") && e.contains("not a rotation"),
            "{e}"
        );
        let mut v = file();
        v["cameras"][0]["t"] = json!([[1.0], [2.0]]);
        let cal = PanopticCalibration::from_value(&v, Path::new("c.json")).unwrap();
        let e = cal.rig("hd", None).unwrap_err().to_string();
        assert!(e.contains("cameras[0] (00_00)") && e.contains("`t`"), "{e}");
    }
}
