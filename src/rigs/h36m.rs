//! The Human3.6M rig: four calibrated cameras, one set of extrinsics per subject, from
//! `data/rigs/h36m_cameras.json` (the numbers published with the dataset; see that file's
//! `source` field for their provenance).
//!
//! Conventions of the file, kept here: world z up, metres, `x_cam = R_world_to_cam X +
//! t_world_to_cam_m`; intrinsics `f = [fx, fy]`, `c = [cx, cy]`; distortion in the Human3.6M
//! model ([`DistortionModel::H36m`]) with radial `k = [k1, k2, k3]` and tangential
//! `p = [p_a, p_b]`, stored as `p1 = p_a`, `p2 = p_b` exactly as listed. Camera names are the
//! camera ids (`54138969`, ...), which is how the dataset names its videos
//! (`Directions.54138969.mp4`).
//!
//! # Example
//!
//! ```
//! use gcpose::nalgebra::Vector3;
//! use gcpose::rigs::h36m::{BUNDLED_JSON, BUNDLED_PATH, CENTER_TOL_M, DEFAULT_SUBJECT, H36mCameras, h36m_rig};
//! use std::path::Path;
//!
//! let all = H36mCameras::bundled()?;
//! assert_eq!(all.camera_order.len(), 4);
//! assert_eq!(H36mCameras::read(Path::new(BUNDLED_PATH))?, all);
//! let rig = h36m_rig(DEFAULT_SUBJECT)?;
//! assert_eq!(rig, all.rig("S1")?);
//! assert!(all.rig("S42").unwrap_err().to_string().contains("S42"));
//! // The centres `-Rᵀ t` agree with the file's `center_world_m`.
//! let v: serde_json::Value = serde_json::from_str(BUNDLED_JSON).expect("valid JSON");
//! assert_eq!(H36mCameras::from_value(&v, Path::new(BUNDLED_PATH))?, all);
//! let c: Vec<f64> = serde_json::from_value(v["subjects"]["S1"][0]["center_world_m"].clone()).expect("3 numbers");
//! assert!((rig.cameras[0].center() - Vector3::new(c[0], c[1], c[2])).norm() < CENTER_TOL_M);
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::fields::{At, read_json};
use crate::camera::{Camera, Distortion, DistortionModel, Intrinsics, Pose, Rig};
use crate::{Error, Result};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::Path;

/// The subject whose extrinsics [`h36m_rig`] uses by default: S1, the first training subject
/// (the extrinsics differ slightly from subject to subject because the cameras were
/// recalibrated). The usual test protocol evaluates on S9 and S11: pick those to imitate it.
///
/// Example: [the module's](crate::rigs::h36m#example).
pub const DEFAULT_SUBJECT: &str = "S1";

/// The bundled `data/rigs/h36m_cameras.json`, compiled in so that the rig is available without
/// the source tree.
///
/// Example: [the module's](crate::rigs::h36m#example).
pub const BUNDLED_JSON: &str = include_str!("../../data/rigs/h36m_cameras.json");

/// The path [`H36mCameras::bundled`] reports in error messages.
///
/// Example: [the module's](crate::rigs::h36m#example).
pub const BUNDLED_PATH: &str = "data/rigs/h36m_cameras.json";

/// Largest disagreement, in metres, accepted between a camera's `center_world_m` and the centre
/// `-Rᵀ t` implied by its extrinsics (the published numbers agree to 1e-15 m).
///
/// Example: [the module's](crate::rigs::h36m#example).
pub const CENTER_TOL_M: f64 = 1e-6;

/// Every subject's rig from a Human3.6M camera file.
///
/// Example: [the module's](crate::rigs::h36m#example).
#[derive(Clone, Debug, PartialEq)]
pub struct H36mCameras {
    /// The file's `source` field: where the numbers come from.
    pub source: String,
    /// The file's `camera_order`: the camera ids in dataset order.
    pub camera_order: Vec<String>,
    /// One rig per subject (`S1` ... `S11`), cameras in the file's order.
    pub subjects: BTreeMap<String, Rig>,
}

impl H36mCameras {
    /// Reads a camera file in the format of `data/rigs/h36m_cameras.json`.
    ///
    /// Example: [the module's](crate::rigs::h36m#example).
    pub fn read(path: &Path) -> Result<Self> {
        Self::from_value(&read_json(path)?, path)
    }

    /// The bundled camera file.
    ///
    /// Example: [the module's](crate::rigs::h36m#example).
    pub fn bundled() -> Result<Self> {
        let path = Path::new(BUNDLED_PATH);
        let v: Value = serde_json::from_str(BUNDLED_JSON)
            .map_err(|e| Error::parse(path, format!("not valid JSON: {e}")))?;
        Self::from_value(&v, path)
    }

    /// Parses an already-read file; `path` is only used in error messages.
    ///
    /// Example: [the module's](crate::rigs::h36m#example).
    pub fn from_value(v: &Value, path: &Path) -> Result<Self> {
        let top = At::new(path, "");
        let source = top.str(v, "source")?.to_string();
        let camera_order = top
            .array(v, "camera_order")?
            .iter()
            .map(|c| c.as_str().map(str::to_string))
            .collect::<Option<Vec<_>>>()
            .ok_or_else(|| top.err("camera_order", "expected an array of strings"))?;
        let Value::Object(subjects) = top.get(v, "subjects")? else {
            return Err(top.err("subjects", "expected an object {subject: [cameras]}"));
        };
        let mut out = BTreeMap::new();
        for (subject, cams) in subjects {
            let list = cams.as_array().ok_or_else(|| {
                Error::parse(
                    path,
                    format!("subjects.{subject}: expected an array of cameras"),
                )
            })?;
            let cameras = list
                .iter()
                .enumerate()
                .map(|(i, c)| camera(c, &At::new(path, format!("subjects.{subject}[{i}]"))))
                .collect::<Result<Vec<_>>>()?;
            out.insert(subject.clone(), Rig::new(cameras));
        }
        Ok(Self {
            source,
            camera_order,
            subjects: out,
        })
    }

    /// The rig of one subject (`"S1"` ... `"S11"`).
    ///
    /// Example: [the module's](crate::rigs::h36m#example).
    pub fn rig(&self, subject: &str) -> Result<Rig> {
        self.subjects.get(subject).cloned().ok_or_else(|| {
            Error::Invalid(format!(
                "Human3.6M subject `{subject}` not in the camera file (subjects: {})",
                self.subjects.keys().cloned().collect::<Vec<_>>().join(", ")
            ))
        })
    }
}

/// The Human3.6M rig of `subject` from the bundled camera file.
///
/// Example: [the module's](crate::rigs::h36m#example).
pub fn h36m_rig(subject: &str) -> Result<Rig> {
    H36mCameras::bundled()?.rig(subject)
}

fn camera(c: &Value, at: &At) -> Result<Camera> {
    // Name the camera in later messages once its id is known.
    let id = at.str(c, "id")?.to_string();
    let at = At::new(at.path, format!("{} (camera {id})", at.at));
    let width = at.f64(c, "width")?;
    let height = at.f64(c, "height")?;
    if width <= 0.0 || height <= 0.0 {
        return Err(at.err(
            "width",
            format!("image size {width} x {height} is not positive"),
        ));
    }
    let [fx, fy] = at.numbers::<2>(c, "f")?;
    let [cx, cy] = at.numbers::<2>(c, "c")?;
    if fx <= 0.0 || fy <= 0.0 {
        return Err(at.err("f", "focal lengths must be positive"));
    }
    let intrinsics = Intrinsics {
        fx,
        fy,
        cx,
        cy,
        skew: 0.0,
    };
    if c.get("K").is_some() {
        let k = at.matrix3(c, "K")?;
        if (k - intrinsics.matrix()).amax() > 1e-9 * fx.max(fy) {
            return Err(at.err("K", "disagrees with `f` and `c`"));
        }
    }
    let [k1, k2, k3] = at.numbers::<3>(c, "k")?;
    let [p_a, p_b] = at.numbers::<2>(c, "p")?;
    let distortion = Distortion {
        k1,
        k2,
        p1: p_a,
        p2: p_b,
        k3,
        model: DistortionModel::H36m,
    };
    let r = at.rotation(c, "R_world_to_cam")?;
    let t = at.vector3(c, "t_world_to_cam_m")?;
    let pose = Pose::new(r, t);
    if c.get("center_world_m").is_some() {
        let center = at.vector3(c, "center_world_m")?;
        let gap = (pose.center() - center).norm();
        if gap > CENTER_TOL_M {
            return Err(at.err(
                "center_world_m",
                format!("is {gap:.3e} m from -Rᵀ t of `R_world_to_cam`, `t_world_to_cam_m`"),
            ));
        }
    }
    Ok(Camera {
        name: id,
        intrinsics,
        distortion,
        pose,
        image_size: [width, height],
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn bundled_file_has_eleven_subjects_of_four_cameras() {
        let cams = H36mCameras::bundled().unwrap();
        assert_eq!(cams.subjects.len(), 11);
        assert_eq!(
            cams.camera_order,
            ["54138969", "55011271", "58860488", "60457274"]
        );
        for (s, rig) in &cams.subjects {
            assert_eq!(rig.names(), cams.camera_order, "{s}");
        }
        assert!(cams.source.contains("cameras.pkl"));
        assert!(h36m_rig("S12").unwrap_err().to_string().contains("S11"));
    }

    #[test]
    fn values_match_the_json_numbers() {
        let rig = h36m_rig(DEFAULT_SUBJECT).unwrap();
        let c = &rig.cameras[0];
        assert_eq!(c.name, "54138969");
        assert_eq!(c.image_size, [1000.0, 1002.0]);
        assert_eq!(c.intrinsics.fx, 1145.04940458804);
        assert_eq!(c.intrinsics.cy, 515.4514869776);
        assert_eq!(c.distortion.model, DistortionModel::H36m);
        assert_eq!(c.distortion.k3, -0.00307515035078854);
        assert_eq!(c.distortion.p1, -0.00142447157470321);
        assert_eq!(c.distortion.p2, -0.000975698859470499);
        assert!((c.pose.r[(1, 2)] - -0.9822464900705729).abs() < 1e-12);
        assert!(
            (c.pose.t - Vector3::new(-0.34605078140028045, 0.5469807793144001, 5.474481087434062))
                .norm()
                < 1e-15
        );
    }

    #[test]
    fn centres_agree_with_minus_rt_t_for_every_subject() {
        let v: Value = serde_json::from_str(BUNDLED_JSON).unwrap();
        let cams = H36mCameras::bundled().unwrap();
        let mut checked = 0;
        for (s, rig) in &cams.subjects {
            for (i, cam) in rig.cameras.iter().enumerate() {
                let c = &v["subjects"][s][i]["center_world_m"];
                let c = Vector3::new(
                    c[0].as_f64().unwrap(),
                    c[1].as_f64().unwrap(),
                    c[2].as_f64().unwrap(),
                );
                assert!((cam.center() - c).norm() < 1e-9, "{s} {}", cam.name);
                // The cameras stand 1-2 m above the floor and look at the capture area.
                assert!(c.z > 0.5 && c.z < 2.5, "{s} {}: {c}", cam.name);
                let x = Vector3::new(0.0, 0.0, 1.0);
                assert!(cam.depth(&x) > 2.0, "{s} {}", cam.name);
                assert!(cam.in_image(&cam.project(&x)), "{s} {}", cam.name);
                checked += 1;
            }
        }
        assert_eq!(checked, 44);
    }

    #[test]
    fn bad_files_name_the_subject_camera_and_field() {
        let path = Path::new("cams.json");
        let base: Value = serde_json::from_str(BUNDLED_JSON).unwrap();
        let mut v = base.clone();
        v["subjects"]["S5"][2]["center_world_m"][0] = 9.0.into();
        let e = H36mCameras::from_value(&v, path).unwrap_err().to_string();
        assert!(
            e.contains("cams.json")
                && e.contains("subjects.S5[2]")
                && e.contains("58860488")
                && e.contains("center_world_m"),
            "{e}"
        );
        let mut v = base.clone();
        v["subjects"]["S1"][1]["R_world_to_cam"][0][0] = 0.5.into();
        let e = H36mCameras::from_value(&v, path).unwrap_err().to_string();
        assert!(
            e.contains("subjects.S1[1]")
                && e.contains("R_world_to_cam")
                && e.contains("not a rotation"),
            "{e}"
        );
        let mut v = base.clone();
        v["subjects"]["S1"][0].as_object_mut().unwrap().remove("p");
        let e = H36mCameras::from_value(&v, path).unwrap_err().to_string();
        assert!(e.contains("`p`: missing"), "{e}");
        let mut v = base.clone();
        v["subjects"]["S11"][0]["K"][0][0] = 1000.0.into();
        let e = H36mCameras::from_value(&v, path).unwrap_err().to_string();
        assert!(
            e.contains("subjects.S11[0]") && e.contains("`K`: disagrees"),
            "{e}"
        );
        let mut v = base;
        v["subjects"]["S1"][3]["k"] = serde_json::json!([0.1, 0.2]);
        let e = H36mCameras::from_value(&v, path).unwrap_err().to_string();
        assert!(e.contains("`k`") && e.contains("found 2"), "{e}");
    }
}
