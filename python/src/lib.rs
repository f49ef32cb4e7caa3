//! The native half of the `gcpose` Python package (`gcpose._gcpose`): thin conversions between
//! numpy arrays and the crate's types, around the crate's own functions. The Python half
//! (`python/gcpose/__init__.py`) holds the `Calibration` class and the documented signatures.
//!
//! Conventions: every array crosses as `float64`; a missing value is NaN. Bad input is a
//! `ValueError` whose message is the crate's; a diagnosis (`Error::Degenerate`) is a
//! `gcpose.CalibrationError` with a `report` attribute (a dict, or `None`). Every solve runs with
//! the GIL released (`Python::detach`, pyo3's name for `allow_threads` since 0.26).

use gcpose::calibrate::pipeline::{CalibrateOptions, MotionPass, Smoothness};
use gcpose::calibrate::temporal::Temporal;
use gcpose::calibrate::world_frame::BodyModel;
use gcpose::camera::{Camera, Distortion, Intrinsics, Pose, Rig};
use gcpose::io::openpose::{self, CameraDetections, Detections, Keypoint, Person};
use gcpose::layout::Layout;
use nalgebra::{Matrix3, Vector2, Vector3};
use numpy::ndarray::{ArrayD, ArrayViewD, IxDyn};
use numpy::{IntoPyArray, PyArrayDyn, PyReadonlyArrayDyn};
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;

create_exception!(
    gcpose,
    CalibrationError,
    PyException,
    "A diagnosis: the data cannot give a calibration (a static subject, too few views, ...). \
     `report` holds the report up to the stage that stopped (a dict), or None."
);

create_exception!(
    gcpose,
    RefineDivergedError,
    CalibrationError,
    "A refinement that is bad by its own figures (as `gcpose refine`'s exit 3): the median \
     reprojection error grew more than 1.5x, a focal length changed more than 2x, a relative \
     rotation jumped more than 10°, or the outlier rounds kept less than half. `problems` lists \
     each failed criterion as a dict (`criterion`, `cameras`, `message` and its figures); \
     `report` holds the solver's report and `check` before and after."
);

/// The Python exception for a crate error: `OSError` for a file that cannot be read or
/// written, a `CalibrationError` (report `None`) for a diagnosis, `ValueError` otherwise.
/// A float64 numpy array.
type F64Array<'py> = Bound<'py, PyArrayDyn<f64>>;
/// What `read_openpose` returns: keypoints, camera names, frame numbers, notes, the frames'
/// rate (Hz, where `fps` was given) and the timeline's report (a dict, where the rates differ).
type ReadResult<'py> = (
    F64Array<'py>,
    Vec<String>,
    Vec<u64>,
    Vec<String>,
    Option<f64>,
    Option<Py<PyAny>>,
);
/// A bool numpy array.
type BoolArray<'py> = Bound<'py, PyArrayDyn<bool>>;

fn py_err(e: gcpose::Error) -> PyErr {
    match e {
        gcpose::Error::Io { .. } => PyOSError::new_err(e.to_string()),
        gcpose::Error::Degenerate(_) => diagnosis(e.to_string(), None),
        _ => PyValueError::new_err(e.to_string()),
    }
}

fn diagnosis(message: String, report: Option<Py<PyAny>>) -> PyErr {
    Python::attach(|py| {
        let err = CalibrationError::new_err(message);
        let report = report.unwrap_or_else(|| py.None());
        match err.value(py).setattr("report", report) {
            Ok(()) => err,
            Err(e) => e,
        }
    })
}

fn bad(message: impl Into<String>) -> PyErr {
    PyValueError::new_err(message.into())
}

/// A JSON value as Python objects (through the standard library's `json`, so NaN-free
/// numbers, lists and dicts, exactly as the CLI's report.json reads in Python).
fn json_to_py<T: serde::Serialize>(py: Python<'_>, value: &T) -> PyResult<Py<PyAny>> {
    let text = serde_json::to_string(value).map_err(|e| bad(e.to_string()))?;
    Ok(py.import("json")?.call_method1("loads", (text,))?.unbind())
}

fn layout_of(name: Option<&str>) -> PyResult<Option<Layout>> {
    name.map(|n| Layout::from_name(n).map_err(py_err))
        .transpose()
}

fn f64_array<'py>(
    py: Python<'py>,
    shape: &[usize],
    data: Vec<f64>,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let a = ArrayD::from_shape_vec(IxDyn(shape), data).map_err(|e| bad(e.to_string()))?;
    Ok(a.into_pyarray(py))
}

fn bool_array<'py>(
    py: Python<'py>,
    shape: &[usize],
    data: Vec<bool>,
) -> PyResult<Bound<'py, PyArrayDyn<bool>>> {
    let a = ArrayD::from_shape_vec(IxDyn(shape), data).map_err(|e| bad(e.to_string()))?;
    Ok(a.into_pyarray(py))
}

// ------------------------------------------------------------------------------------------------
// Keypoints: arrays [C, F, J, 3] (one person per camera and frame) or [C, F, P, J, 3] (up to P).

/// Detections from a keypoint array. A keypoint with a NaN among its three values is missing
/// (`0 0 0`, as OpenPose writes it); a person whose every value is NaN is no detection. Other
/// values follow the OpenPose reader's rule: a keypoint with a confidence above 0 is a pixel
/// within `MAX_PIXEL`, and an infinite value is an error naming camera, frame, person and
/// keypoint.
fn detections_from(
    keypoints: &ArrayViewD<'_, f64>,
    names: &[String],
    layout: Option<Layout>,
) -> PyResult<Detections> {
    let shape = keypoints.shape();
    let (c, f, p, j) = match shape {
        [c, f, j, 3] => (*c, *f, 1, *j),
        [c, f, p, j, 3] => (*c, *f, *p, *j),
        _ => {
            return Err(bad(format!(
                "keypoints: shape {shape:?}; expected [cameras, frames, keypoints, 3] or \
                 [cameras, frames, people, keypoints, 3] (x, y, confidence)"
            )));
        }
    };
    if names.len() != c {
        return Err(bad(format!(
            "names: {} camera names for {c} cameras in keypoints",
            names.len()
        )));
    }
    if let Some(l) = layout {
        if l.num_keypoints() != j {
            return Err(bad(format!(
                "keypoints: {j} keypoints per person, but layout {} has {}",
                l.name(),
                l.num_keypoints()
            )));
        }
    }
    let flat: Vec<f64> = keypoints.iter().copied().collect();
    let at = |ci: usize, fi: usize, pi: usize, ji: usize| {
        let base = (((ci * f + fi) * p + pi) * j + ji) * 3;
        [flat[base], flat[base + 1], flat[base + 2]]
    };
    let mut cameras = Vec::with_capacity(c);
    for (ci, name) in names.iter().enumerate() {
        let mut frames = Vec::with_capacity(f);
        for fi in 0..f {
            let mut people = Vec::new();
            for pi in 0..p {
                if (0..j).all(|ji| at(ci, fi, pi, ji).iter().all(|v| v.is_nan())) {
                    continue;
                }
                let mut kps = Vec::with_capacity(j);
                for ji in 0..j {
                    let [x, y, confidence] = at(ci, fi, pi, ji);
                    if x.is_nan() || y.is_nan() || confidence.is_nan() {
                        kps.push(Keypoint {
                            x: 0.0,
                            y: 0.0,
                            confidence: 0.0,
                        });
                        continue;
                    }
                    let pixel = |v: f64| v.is_finite() && v.abs() <= openpose::MAX_PIXEL;
                    if !confidence.is_finite() || (confidence > 0.0 && !(pixel(x) && pixel(y))) {
                        return Err(bad(format!(
                            "keypoints[{ci}, {fi}, {}{ji}] (camera {name}, frame {fi}): ({x:e}, \
                             {y:e}) with confidence {confidence} is not a detection (a keypoint \
                             with a confidence above 0 needs finite |x| and |y| of at most {:e} px)",
                            if p > 1 || shape.len() == 5 {
                                format!("{pi}, ")
                            } else {
                                String::new()
                            },
                            openpose::MAX_PIXEL
                        )));
                    }
                    kps.push(Keypoint { x, y, confidence });
                }
                people.push(Person { keypoints: kps });
            }
            frames.push(people);
        }
        cameras.push(CameraDetections {
            name: name.clone(),
            folder: PathBuf::from(name),
            frames,
        });
    }
    Ok(Detections {
        folder: PathBuf::from("<array>"),
        layout,
        num_keypoints: j,
        frames: (0..f as u64).collect(),
        dropped_frames: Vec::new(),
        cameras,
    })
}

/// Reads an OpenPose keypoint folder. `people`: `"best"` gives `[C, F, J, 3]`, per camera and
/// frame the most confident person (`openpose::most_confident` at threshold 0; NaN where
/// nobody); `"all"` gives `[C, F, P, J, 3]`, every person in file order, NaN-padded to the most
/// people of any file. `fps`: `None`, one rate for all cameras, or one per camera
/// (`Timeline::for_cameras`, as `gcpose calibrate --fps`): at one rate the frames every camera
/// has, at several every camera on their common timeline (`timeline::on_timeline`), NaN where
/// a camera has no frame. Returns (array, camera names less `_json`, frame numbers, notes, the
/// frames' rate in Hz or `None`, the timeline's report with its `warnings` or `None`).
#[pyfunction]
#[pyo3(signature = (dir, layout=None, people="best", fps=None))]
fn read_openpose<'py>(
    py: Python<'py>,
    dir: PathBuf,
    layout: Option<&str>,
    people: &str,
    fps: Option<Vec<f64>>,
) -> PyResult<ReadResult<'py>> {
    use gcpose::io::timeline::{Timeline, on_timeline};
    let layout = layout_of(layout)?;
    let all = match people {
        "best" => false,
        "all" => true,
        other => {
            return Err(bad(format!(
                "people: `{other}`; expected \"best\" or \"all\""
            )));
        }
    };
    let (streams, notes) = py
        .detach(|| openpose::read_streams_with_notes(&dir, layout))
        .map_err(py_err)?;
    // The errors of the rates name `fps`, as the CLI's name `--fps`.
    let fps_err = |e: gcpose::Error| bad(format!("fps: {e}"));
    let (det, rate, report) = match &fps {
        None => (streams.common_frames().map_err(py_err)?, None, None),
        Some(given) => {
            let timeline = {
                let names: Vec<&str> = streams.cameras.iter().map(|c| c.name.as_str()).collect();
                Timeline::for_cameras(given, &names).map_err(fps_err)?
            };
            if timeline.is_single_rate() {
                let det = streams.common_frames().map_err(py_err)?;
                (det, Some(timeline.rate_hz), None)
            } else {
                let (det, report) = on_timeline(streams, &timeline).map_err(fps_err)?;
                (det, Some(timeline.rate_hz), Some(report))
            }
        }
    };
    let timeline = match &report {
        None => None,
        Some(r) => {
            let d = json_to_py(py, r)?;
            d.bind(py).set_item("warnings", r.warnings())?;
            Some(d)
        }
    };
    let (c, f, j) = (det.num_cameras(), det.frames.len(), det.num_keypoints);
    let p = if all {
        det.cameras
            .iter()
            .flat_map(|cam| cam.frames.iter().map(Vec::len))
            .max()
            .unwrap_or(0)
            .max(1)
    } else {
        1
    };
    let mut data = vec![f64::NAN; c * f * p * j * 3];
    for (ci, cam) in det.cameras.iter().enumerate() {
        for (fi, frame) in cam.frames.iter().enumerate() {
            let chosen: Vec<&Person> = if all {
                frame.iter().collect()
            } else {
                openpose::most_confident(frame, 0.0)
                    .map(|i| &frame[i])
                    .into_iter()
                    .collect()
            };
            for (pi, person) in chosen.into_iter().enumerate() {
                for (ji, k) in person.keypoints.iter().enumerate().take(j) {
                    let base = (((ci * f + fi) * p + pi) * j + ji) * 3;
                    data[base..base + 3].copy_from_slice(&[k.x, k.y, k.confidence]);
                }
            }
        }
    }
    let shape: Vec<usize> = if all {
        vec![c, f, p, j, 3]
    } else {
        vec![c, f, j, 3]
    };
    let names = det
        .cameras
        .iter()
        .map(|cam| {
            cam.name
                .strip_suffix("_json")
                .unwrap_or(&cam.name)
                .to_string()
        })
        .collect();
    Ok((
        f64_array(py, &shape, data)?,
        names,
        det.frames.clone(),
        notes.messages(),
        rate,
        timeline,
    ))
}

/// Writes keypoints `[C, F, J, 3]` or `[C, F, P, J, 3]` as OpenPose JSON folders under `dir`,
/// one `<name>_json` folder per camera, frames numbered from 0 (NaN keypoints written as
/// `0 0 0`, all-NaN people left out). Each file is written atomically.
#[pyfunction]
fn write_openpose(
    py: Python<'_>,
    dir: PathBuf,
    keypoints: PyReadonlyArrayDyn<'_, f64>,
    names: Vec<String>,
) -> PyResult<Vec<PathBuf>> {
    let det = detections_from(&keypoints.as_array(), &names, None)?;
    py.detach(|| {
        det.cameras
            .iter()
            .map(|cam| {
                let frames: Vec<(u64, Vec<Person>)> = det
                    .frames
                    .iter()
                    .copied()
                    .zip(cam.frames.iter().cloned())
                    .collect();
                openpose::write_camera(&dir, &cam.name, &frames)
            })
            .collect::<gcpose::Result<Vec<_>>>()
    })
    .map_err(py_err)
}

// ------------------------------------------------------------------------------------------------
// Rigs: names, image sizes [C, 2], K [C, 3, 3], dist [C, 4 or 5], R [C, 3, 3], t [C, 3].

/// A rig from its arrays. R must be a rotation within 1e-6 (it is then projected onto SO(3)).
fn rig_from(
    names: &[String],
    sizes: &ArrayViewD<'_, f64>,
    k: &ArrayViewD<'_, f64>,
    dist: &ArrayViewD<'_, f64>,
    r: &ArrayViewD<'_, f64>,
    t: &ArrayViewD<'_, f64>,
) -> PyResult<Rig> {
    let c = names.len();
    let want = |what: &str, a: &ArrayViewD<'_, f64>, tail: &[usize]| -> PyResult<Vec<f64>> {
        let ok = a.ndim() == tail.len() + 1 && a.shape()[0] == c && &a.shape()[1..] == tail;
        if !ok {
            return Err(bad(format!(
                "{what}: shape {:?}; expected [{c}, {}] for {c} cameras",
                a.shape(),
                tail.iter()
                    .map(usize::to_string)
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
        let v: Vec<f64> = a.iter().copied().collect();
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            let per = v.len() / c.max(1);
            return Err(bad(format!(
                "{what}: camera {} ({}) has a non-finite value",
                i / per.max(1),
                names[i / per.max(1)]
            )));
        }
        Ok(v)
    };
    let nd = match dist.shape() {
        [_, 4] => 4,
        _ => 5,
    };
    let sizes = want("image_sizes", sizes, &[2])?;
    let k = want("K", k, &[3, 3])?;
    let dist = want("dist", dist, &[nd])?;
    let r = want("R", r, &[3, 3])?;
    let t = want("t", t, &[3])?;
    let mut cameras = Vec::with_capacity(c);
    for (i, name) in names.iter().enumerate() {
        let km = Matrix3::from_row_slice(&k[9 * i..9 * i + 9]);
        let intrinsics = Intrinsics::from_matrix(&km).ok_or_else(|| {
            bad(format!(
                "K: camera {i} ({name}): not an intrinsic matrix (upper triangular, last row \
                 0 0 1, positive focal lengths)"
            ))
        })?;
        let rm = Matrix3::from_row_slice(&r[9 * i..9 * i + 9]);
        let orth = (rm.transpose() * rm - Matrix3::identity()).abs().max();
        if orth > 1e-6 || rm.determinant() <= 0.0 {
            return Err(bad(format!(
                "R: camera {i} ({name}): not a rotation (|R^T R - I| = {orth:.1e}, det = {:.6})",
                rm.determinant()
            )));
        }
        let mut d = [0.0; 5];
        d[..nd].copy_from_slice(&dist[nd * i..nd * i + nd]);
        let size = [sizes[2 * i], sizes[2 * i + 1]];
        if !(size[0] > 0.0 && size[1] > 0.0) {
            return Err(bad(format!(
                "image_sizes: camera {i} ({name}): {}x{} is not an image size",
                size[0], size[1]
            )));
        }
        cameras.push(Camera {
            name: name.clone(),
            intrinsics,
            distortion: Distortion::from_array(&d),
            pose: Pose::new(rm, Vector3::new(t[3 * i], t[3 * i + 1], t[3 * i + 2])),
            image_size: size,
        });
    }
    Ok(Rig::new(cameras))
}

fn owned_names(rig: &Rig) -> Vec<String> {
    rig.cameras.iter().map(|c| c.name.clone()).collect()
}

/// The rig as a dict of arrays (`names`, `image_sizes`, `K`, `dist` [C, 5], `R`, `t`).
fn rig_to_py<'py>(py: Python<'py>, rig: &Rig) -> PyResult<Bound<'py, PyDict>> {
    let c = rig.len();
    let mut sizes = Vec::with_capacity(2 * c);
    let mut k = Vec::with_capacity(9 * c);
    let mut dist = Vec::with_capacity(5 * c);
    let mut r = Vec::with_capacity(9 * c);
    let mut t = Vec::with_capacity(3 * c);
    for cam in &rig.cameras {
        sizes.extend_from_slice(&cam.image_size);
        let km = cam.intrinsics.matrix();
        for row in 0..3 {
            for col in 0..3 {
                k.push(km[(row, col)]);
                r.push(cam.pose.r[(row, col)]);
            }
        }
        dist.extend_from_slice(&cam.distortion.to_array());
        t.extend_from_slice(cam.pose.t.as_slice());
    }
    let d = PyDict::new(py);
    d.set_item("names", rig.names())?;
    d.set_item("image_sizes", f64_array(py, &[c, 2], sizes)?)?;
    d.set_item("K", f64_array(py, &[c, 3, 3], k)?)?;
    d.set_item("dist", f64_array(py, &[c, 5], dist)?)?;
    d.set_item("R", f64_array(py, &[c, 3, 3], r)?)?;
    d.set_item("t", f64_array(py, &[c, 3], t)?)?;
    Ok(d)
}

/// Joints `[frame][joint]` as `[F, J, 3]`, NaN where `None`.
fn points_to_py<'py>(
    py: Python<'py>,
    points: &[Vec<Option<Vector3<f64>>>],
    joints: usize,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let mut data = vec![f64::NAN; points.len() * joints * 3];
    for (f, frame) in points.iter().enumerate() {
        for (j, p) in frame.iter().enumerate().take(joints) {
            if let Some(p) = p {
                let base = (f * joints + j) * 3;
                data[base..base + 3].copy_from_slice(p.as_slice());
            }
        }
    }
    f64_array(py, &[points.len(), joints, 3], data)
}

/// The rig arrays of a Python `Calibration` (or any object with `names`, `image_sizes`, `K`,
/// `dist`, `R`, `t`).
fn rig_of(calibration: &Bound<'_, PyAny>) -> PyResult<Rig> {
    let names: Vec<String> = calibration.getattr("names")?.extract()?;
    let get = |name: &str| -> PyResult<PyReadonlyArrayDyn<'_, f64>> {
        calibration.getattr(name)?.extract().map_err(|_| {
            bad(format!(
                "calibration.{name}: expected a float64 numpy array"
            ))
        })
    };
    let (sizes, k, dist, r, t) = (
        get("image_sizes")?,
        get("K")?,
        get("dist")?,
        get("R")?,
        get("t")?,
    );
    rig_from(
        &names,
        &sizes.as_array(),
        &k.as_array(),
        &dist.as_array(),
        &r.as_array(),
        &t.as_array(),
    )
}

/// Writes a calibration's rig as Pose2Sim/Anipose TOML, atomically.
#[pyfunction]
fn write_calibration(calibration: &Bound<'_, PyAny>, path: PathBuf) -> PyResult<()> {
    let rig = rig_of(calibration)?;
    gcpose::io::calibration::write(&path, &rig).map_err(py_err)
}

/// Reads a Pose2Sim/Anipose calibration TOML into the dict of [`rig_to_py`].
#[pyfunction]
fn read_calibration(py: Python<'_>, path: PathBuf) -> PyResult<Bound<'_, PyDict>> {
    let rig = gcpose::io::calibration::read(&path).map_err(py_err)?;
    rig_to_py(py, &rig)
}

/// Projects points `[..., 3]` into every camera: `[C, ..., 2]` distorted pixels (NaN behind
/// the camera or where the point is NaN).
#[pyfunction]
fn project<'py>(
    py: Python<'py>,
    calibration: &Bound<'py, PyAny>,
    points: PyReadonlyArrayDyn<'py, f64>,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let rig = rig_of(calibration)?;
    let a = points.as_array();
    if a.shape().last() != Some(&3) {
        return Err(bad(format!(
            "points: shape {:?}; expected [..., 3]",
            a.shape()
        )));
    }
    let xs: Vec<f64> = a.iter().copied().collect();
    let n = xs.len() / 3;
    let mut out = Vec::with_capacity(rig.len() * n * 2);
    for cam in &rig.cameras {
        for x in xs.chunks_exact(3) {
            let p = Vector3::new(x[0], x[1], x[2]);
            if p.iter().all(|v| v.is_finite()) && cam.depth(&p) > 0.0 {
                out.extend_from_slice(cam.project(&p).as_slice());
            } else {
                out.extend_from_slice(&[f64::NAN, f64::NAN]);
            }
        }
    }
    let mut shape = vec![rig.len()];
    shape.extend_from_slice(&a.shape()[..a.ndim() - 1]);
    shape.push(2);
    f64_array(py, &shape, out)
}

// ------------------------------------------------------------------------------------------------
// calibrate

fn positive(name: &str, v: f64) -> PyResult<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(bad(format!("{name}: {v} must be a positive number")))
    }
}

fn freedom(name: &str, s: &str) -> PyResult<gcpose::solve::Freedom> {
    use gcpose::solve::Freedom;
    match s {
        "fixed" => Ok(Freedom::Fixed),
        "shared" => Ok(Freedom::Shared),
        "per-camera" => Ok(Freedom::PerCamera),
        other => Err(bad(format!(
            "{name}: `{other}`; expected \"fixed\", \"shared\" or \"per-camera\""
        ))),
    }
}

/// `calibrate`'s keyword options, as the CLI's flags of the same names (README
/// "gcpose calibrate"); the Python wrapper documents them.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
struct Options {
    confidence: f64,
    focal_px: Option<f64>,
    height: Option<f64>,
    loss: String,
    outliers: Vec<f64>,
    gc: Option<Vec<usize>>,
    bone_lengths: bool,
    principal_points: Option<Vec<[f64; 2]>>,
    focal: String,
    principal_point: String,
    final_pass: bool,
    free_k1: bool,
    distortion: String,
    sync: String,
    max_offset: i64,
    fps: f64,
    smooth: Option<f64>,
    motion_pass: bool,
    temporal: Option<String>,
    seed: u64,
}

fn calibrate_options(
    o: &Options,
    layout: Layout,
    sizes: Vec<[f64; 2]>,
    n: usize,
) -> PyResult<CalibrateOptions> {
    let mut opts = CalibrateOptions::without_body(sizes);
    opts.confidence = o.confidence;
    opts.focal_px = o.focal_px;
    opts.loss = o
        .loss
        .parse()
        .map_err(|e: String| bad(format!("loss: {e}")))?;
    opts.outlier_thresholds_px = o
        .outliers
        .iter()
        .map(|&v| positive("outliers", v))
        .collect::<PyResult<_>>()?;
    opts.gc = match &o.gc {
        None => None,
        Some(orders) => {
            if orders.is_empty() || orders.iter().any(|k| !(2..=4).contains(k)) {
                return Err(bad(format!(
                    "gc: {orders:?}; expected a list of 2, 3 and 4"
                )));
            }
            let mut g = gcpose::solve::GcOptions {
                orders: orders.clone(),
                family: gcpose::solve::FamilyOptions {
                    weight: 1.0,
                    ..Default::default()
                },
            };
            // As the CLI: the Gröbner-basis residuals take the reprojection's robust loss.
            g.family.loss = opts.loss;
            Some(g)
        }
    };
    opts.bone_length = o.bone_lengths;
    opts.principal_points = o.principal_points.clone();
    opts.focal = freedom("focal", &o.focal)?;
    if opts.focal == gcpose::solve::Freedom::Fixed {
        return Err(bad(
            "focal: \"fixed\": give the focal length with focal_px instead",
        ));
    }
    opts.principal_point = freedom("principal_point", &o.principal_point)?;
    opts.free_k1 = o.free_k1;
    // The CLI's --distortion and --sync, parsed by the library as clap parses them.
    opts.distortion = o
        .distortion
        .parse()
        .map_err(|e: String| bad(format!("distortion: {e}")))?;
    if o.free_k1 && opts.distortion != gcpose::calibrate::distortion::DistortionMode::None {
        // As the CLI, where --free-k1 conflicts with --distortion.
        return Err(bad(
            "free_k1 and distortion: give one (free_k1=True is distortion=\"k1\")",
        ));
    }
    opts.sync.mode = o
        .sync
        .parse()
        .map_err(|e: String| bad(format!("sync: {e}")))?;
    opts.sync.max_offset_frames = usize::try_from(o.max_offset)
        .ok()
        .filter(|&m| m >= 1)
        .ok_or_else(|| {
            bad(format!(
                "max_offset: {} must be a whole number of frames, at least 1",
                o.max_offset
            ))
        })?;
    if !o.final_pass {
        opts.final_pass = None;
    }
    let fps = positive("fps", o.fps)?;
    // The ms of report.json `sync` (issue 15).
    opts.sync.frame_rate_hz = fps;
    if o.motion_pass {
        let mut pass = MotionPass::default();
        if let Some(a) = o.smooth {
            pass.smoothness = Some(Smoothness {
                frame_rate_hz: fps,
                acceleration_m_s2: a,
            });
        }
        pass.temporal = match o.temporal.as_deref() {
            None => None,
            Some("butterworth") => Some(Temporal::Butterworth {
                cutoff_hz: gcpose::motion::butterworth::POSE2SIM_CUTOFF_HZ,
                frame_rate_hz: fps,
            }),
            Some(other) => {
                return Err(bad(format!(
                    "temporal: `{other}`; expected \"butterworth\" (the TER needs the CLI built \
                     with the feature `learned`)"
                )));
            }
        };
        opts.motion = Some(pass);
    } else if o.smooth.is_some() || o.temporal.is_some() {
        return Err(bad(
            "smooth and temporal act in the motion pass: not with motion_pass=False",
        ));
    } else {
        opts.motion = None;
    }
    if let Some(h) = o.height {
        if !(h > 0.5 && h < 2.8) {
            return Err(bad(format!("height: {h} m is not a human height")));
        }
    }
    opts.body = BodyModel::for_layout(layout, o.height);
    opts.seed = o.seed;
    opts.validate(n).map_err(py_err)?;
    Ok(opts)
}

/// Calibrates from keypoints (see the Python wrapper). Returns the rig dict with `points3d`
/// and `report` (a dict) added; a diagnosis raises `CalibrationError` with the report.
#[pyfunction]
fn calibrate<'py>(
    py: Python<'py>,
    keypoints: PyReadonlyArrayDyn<'py, f64>,
    layout: &str,
    image_sizes: Vec<[f64; 2]>,
    names: Vec<String>,
    options: Options,
) -> PyResult<Bound<'py, PyDict>> {
    let layout = Layout::from_name(layout).map_err(py_err)?;
    let det = detections_from(&keypoints.as_array(), &names, Some(layout))?;
    let n = det.num_cameras();
    let sizes = match image_sizes.len() {
        1 => vec![image_sizes[0]; n],
        k if k == n => image_sizes,
        k => {
            return Err(bad(format!(
                "image_sizes: {k} sizes for {n} cameras (give one for all, or one per camera)"
            )));
        }
    };
    for (c, s) in sizes.iter().enumerate() {
        if !(s[0].is_finite() && s[1].is_finite() && s[0] > 0.0 && s[1] > 0.0) {
            return Err(bad(format!(
                "image_sizes: camera {c} ({}): {}x{} is not an image size",
                names[c], s[0], s[1]
            )));
        }
    }
    det.check_image_extent(&sizes, options.confidence)
        .map_err(py_err)?;
    let opts = calibrate_options(&options, layout, sizes, n)?;
    let result = py.detach(|| gcpose::calibrate::pipeline::calibrate(&det, &opts));
    match result {
        Ok(cal) => {
            let d = rig_to_py(py, &cal.rig)?;
            d.set_item(
                "points3d",
                points_to_py(py, &cal.points, layout.num_keypoints())?,
            )?;
            d.set_item("report", json_to_py(py, &cal.report)?)?;
            Ok(d)
        }
        Err(failure) => {
            let report = json_to_py(py, &failure.report)?;
            match failure.error {
                gcpose::Error::Degenerate(_) => {
                    Err(diagnosis(failure.error.to_string(), Some(report)))
                }
                e => Err(py_err(e)),
            }
        }
    }
}

// ------------------------------------------------------------------------------------------------
// check, refine

/// `gcpose check` on arrays: the report as a dict.
#[pyfunction]
fn check<'py>(
    py: Python<'py>,
    calibration: &Bound<'py, PyAny>,
    keypoints: PyReadonlyArrayDyn<'py, f64>,
    confidence: f64,
) -> PyResult<Py<PyAny>> {
    let rig = rig_of(calibration)?;
    let det = detections_from(&keypoints.as_array(), &owned_names(&rig), None)?;
    let options = gcpose::check::CheckOptions { confidence };
    let sizes: Vec<[f64; 2]> = rig.cameras.iter().map(|c| c.image_size).collect();
    det.check_image_extent_from(&sizes, confidence, "the calibration's image_sizes")
        .map_err(py_err)?;
    let report = py
        .detach(|| gcpose::check::check(&rig, &det, &options))
        .map_err(py_err)?;
    json_to_py(py, &report)
}

/// `gcpose refine` on arrays: the subject of each camera and frame chosen as the CLI does, then
/// the bundle adjustment of the rig and the joints. Returns the rig dict with `points3d` and
/// `report` (the solver's report).
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn refine<'py>(
    py: Python<'py>,
    calibration: &Bound<'py, PyAny>,
    keypoints: PyReadonlyArrayDyn<'py, f64>,
    layout: Option<&str>,
    confidence: f64,
    outliers: Vec<f64>,
    loss: &str,
    hold_rig: bool,
    bone_lengths: bool,
    free: Vec<String>,
    shared: Vec<String>,
    gc: Vec<usize>,
    gc_weight: f64,
    smooth: Option<f64>,
    fps: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let rig = rig_of(calibration)?;
    let layout = layout_of(layout)?;
    let det = detections_from(&keypoints.as_array(), &owned_names(&rig), layout)?;
    let loss: gcpose::robust::loss::Loss = loss
        .parse()
        .map_err(|e: String| bad(format!("loss: {e}")))?;
    let bone_lengths = match (bone_lengths, layout) {
        (false, _) => None,
        (true, Some(l)) => Some(l),
        (true, None) => return Err(bad("bone_lengths: needs a layout with bones")),
    };
    let settings = gcpose::eval::divergence::RefineSettings {
        free,
        shared,
        loss,
        gc,
        gc_weight,
        outliers_px: outliers,
        confidence,
        fps,
        hold_rig,
        bone_lengths,
        smooth,
    };
    let (options, check_options) = settings.options().map_err(py_err)?;
    let sizes: Vec<[f64; 2]> = rig.cameras.iter().map(|c| c.image_size).collect();
    det.check_image_extent_from(&sizes, confidence, "the calibration's image_sizes")
        .map_err(py_err)?;
    let joints = det.num_keypoints;
    let checked = py
        .detach(|| gcpose::eval::divergence::refine_checked(&rig, &det, &options, &check_options))
        .map_err(py_err)?;
    if !checked.divergence.is_empty() {
        return Err(diverged(py, &checked));
    }
    let refined = &checked.refinement;
    let d = rig_to_py(py, &refined.rig)?;
    d.set_item("points3d", points_to_py(py, &refined.points, joints)?)?;
    d.set_item("report", json_to_py(py, &refined.report)?)?;
    Ok(d)
}

/// The `RefineDivergedError` of a refinement that fails the divergence check: its message names
/// every failed criterion (and camera) as `gcpose refine` prints them.
fn diverged(py: Python<'_>, checked: &gcpose::eval::divergence::CheckedRefinement) -> PyErr {
    #[derive(serde::Serialize)]
    struct Problem<'a> {
        #[serde(flatten)]
        divergence: &'a gcpose::eval::divergence::Divergence,
        cameras: Vec<&'a str>,
        message: String,
    }
    #[derive(serde::Serialize)]
    struct Report<'a> {
        solve: &'a gcpose::solve::RefineReport,
        before: &'a gcpose::check::CheckReport,
        after: &'a gcpose::check::CheckReport,
    }
    let problems: Vec<Problem> = checked
        .divergence
        .iter()
        .map(|d| Problem {
            divergence: d,
            cameras: d.cameras(),
            message: d.to_string(),
        })
        .collect();
    let message = format!(
        "the refinement diverged, nothing was returned: {}; try a more robust loss (e.g. \
         soft_l1:5, cauchy:5) with outliers, or hold the rig",
        problems
            .iter()
            .map(|p| p.message.as_str())
            .collect::<Vec<_>>()
            .join("; ")
    );
    let report = Report {
        solve: &checked.refinement.report,
        before: &checked.before,
        after: &checked.after,
    };
    let attrs = json_to_py(py, &problems).and_then(|p| Ok((p, json_to_py(py, &report)?)));
    match attrs {
        Ok((problems, report)) => {
            let err = RefineDivergedError::new_err(message);
            match err
                .value(py)
                .setattr("problems", problems)
                .and_then(|()| err.value(py).setattr("report", report))
            {
                Ok(()) => err,
                Err(e) => e,
            }
        }
        Err(e) => e,
    }
}

// ------------------------------------------------------------------------------------------------
// triangulate, estimate_fundamental

/// Robust triangulation of every point of `pixels [C, N, 2]` (NaN: not seen by that camera).
/// Returns (points [N, 3], NaN where no pair of views agrees; inliers [N, C]; errors_px [N, C],
/// NaN for views not given).
#[pyfunction]
fn triangulate<'py>(
    py: Python<'py>,
    calibration: &Bound<'py, PyAny>,
    pixels: PyReadonlyArrayDyn<'py, f64>,
    threshold_px: f64,
    refine: bool,
) -> PyResult<(F64Array<'py>, BoolArray<'py>, F64Array<'py>)> {
    let rig = rig_of(calibration)?;
    let a = pixels.as_array();
    let c = rig.len();
    let [ac, n, 2] = a.shape() else {
        return Err(bad(format!(
            "pixels: shape {:?}; expected [{c}, points, 2]",
            a.shape()
        )));
    };
    if *ac != c {
        return Err(bad(format!(
            "pixels: {ac} cameras, the calibration has {c}"
        )));
    }
    let n = *n;
    let opts = gcpose::triangulation::robust::RobustOptions {
        threshold_px: positive("threshold_px", threshold_px)?,
        refine,
    };
    let px: Vec<f64> = a.iter().copied().collect();
    if let Some(i) = px.iter().position(|v| v.is_infinite()) {
        return Err(bad(format!(
            "pixels[{}, {}]: infinite (a view not seen is NaN)",
            i / (2 * n),
            (i / 2) % n
        )));
    }
    let (points, inliers, errors) = py.detach(|| {
        let mut points = vec![f64::NAN; 3 * n];
        let mut inliers = vec![false; n * c];
        let mut errors = vec![f64::NAN; n * c];
        for i in 0..n {
            let seen: Vec<usize> = (0..c)
                .filter(|&k| px[2 * (k * n + i)].is_finite() && px[2 * (k * n + i) + 1].is_finite())
                .collect();
            let cams: Vec<&Camera> = seen.iter().map(|&k| &rig.cameras[k]).collect();
            let obs: Vec<Vector2<f64>> = seen
                .iter()
                .map(|&k| Vector2::new(px[2 * (k * n + i)], px[2 * (k * n + i) + 1]))
                .collect();
            if let Ok(p) = gcpose::triangulation::robust::triangulate_robust(&cams, &obs, &opts) {
                points[3 * i..3 * i + 3].copy_from_slice(p.point.as_slice());
                for (s, &k) in seen.iter().enumerate() {
                    inliers[i * c + k] = p.inliers[s];
                    errors[i * c + k] = p.errors_px[s];
                }
            }
        }
        (points, inliers, errors)
    });
    Ok((
        f64_array(py, &[n, 3], points)?,
        bool_array(py, &[n, c], inliers)?,
        f64_array(py, &[n, c], errors)?,
    ))
}

/// Robust `F` (`x2^T F x1 = 0`, unit norm) from pixel matches `x1, x2 [N, 2]` by LO-RANSAC
/// (Sampson threshold px). Returns (F [3, 3], inlier mask [N], report dict).
#[pyfunction]
fn estimate_fundamental<'py>(
    py: Python<'py>,
    x1: PyReadonlyArrayDyn<'py, f64>,
    x2: PyReadonlyArrayDyn<'py, f64>,
    threshold: f64,
    seed: u64,
    max_iterations: usize,
) -> PyResult<(F64Array<'py>, BoolArray<'py>, Bound<'py, PyDict>)> {
    let points = |name: &str, a: &ArrayViewD<'_, f64>| -> PyResult<Vec<Vector2<f64>>> {
        match a.shape() {
            [_, 2] => Ok(a
                .rows()
                .into_iter()
                .map(|r| Vector2::new(r[0], r[1]))
                .collect()),
            s => Err(bad(format!("{name}: shape {s:?}; expected [points, 2]"))),
        }
    };
    let (p1, p2) = (points("x1", &x1.as_array())?, points("x2", &x2.as_array())?);
    let opts = gcpose::robust::ransac::RansacOptions {
        threshold,
        seed,
        max_iterations,
        ..Default::default()
    };
    let (f, report) = py
        .detach(|| gcpose::robust::fundamental::estimate_fundamental(&p1, &p2, &opts))
        .map_err(py_err)?;
    let mut fv = Vec::with_capacity(9);
    for row in 0..3 {
        for col in 0..3 {
            fv.push(f[(row, col)]);
        }
    }
    let d = PyDict::new(py);
    d.set_item("num_inliers", report.num_inliers)?;
    d.set_item("score", report.score)?;
    d.set_item("iterations", report.iterations)?;
    d.set_item("lo_runs", report.lo_runs)?;
    d.set_item("termination", format!("{:?}", report.termination))?;
    let n = report.inlier_mask.len();
    Ok((
        f64_array(py, &[3, 3], fv)?,
        bool_array(py, &[n], report.inlier_mask)?,
        d,
    ))
}

// ------------------------------------------------------------------------------------------------
// synth

/// A synthetic capture (`gcpose synth` in memory): returns (keypoints `[C, F, J, 3]`, or
/// `[C, F, 2, J, 3]` with a second person; the true rig dict with `points3d` the true joints
/// `[F, J, 3]`; the frame rate).
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn synth<'py>(
    py: Python<'py>,
    rig: &str,
    motion: PathBuf,
    layout: &str,
    frames: usize,
    fps: Option<f64>,
    seed: u64,
    unit: f64,
    noise: Option<&str>,
    second_person: bool,
    k1: Option<Vec<f64>>,
    k2: Option<Vec<f64>>,
    time_offsets: Option<Vec<f64>>,
) -> PyResult<(Bound<'py, PyArrayDyn<f64>>, Bound<'py, PyDict>, f64)> {
    use gcpose::synth::capture::{CaptureOptions, capture};
    use gcpose::synth::noise::NoiseOptions;
    let layout = Layout::from_name(layout).map_err(py_err)?;
    let spec: gcpose::rigs::spec::RigSpec = rig
        .parse()
        .map_err(|e: gcpose::Error| bad(format!("rig: {e}")))?;
    let mut noise: NoiseOptions = match noise {
        None => NoiseOptions::default(),
        Some(s) => s
            .parse()
            .map_err(|e: gcpose::Error| bad(format!("noise: {e}")))?,
    };
    noise.second_person |= second_person;
    let n_cams = spec.rig().map_err(py_err)?.len();
    for (name, list) in [("k1", &k1), ("k2", &k2), ("time_offsets", &time_offsets)] {
        if let Some(l) = list.as_ref().filter(|l| l.len() != n_cams) {
            return Err(bad(format!(
                "{name}: {} values for the {n_cams} cameras of rig {rig}",
                l.len()
            )));
        }
    }
    let opts = CaptureOptions {
        rig: spec,
        motion,
        unit,
        layout,
        frames,
        fps,
        noise,
        seed,
        k1,
        k2,
        time_offsets,
    };
    let cap = py.detach(|| capture(&opts)).map_err(py_err)?;
    let (c, f, j) = (cap.rig.len(), cap.views.len(), layout.num_keypoints());
    let p = if noise.second_person { 2 } else { 1 };
    let mut data = vec![f64::NAN; c * f * p * j * 3];
    for (fi, frame) in cap.views.iter().enumerate() {
        for (ci, v) in frame.iter().enumerate() {
            let people = std::iter::once(&v.subject).chain(v.second_person.as_ref());
            for (pi, person) in people.enumerate().take(p) {
                for (ji, t) in person.openpose_triplets().iter().enumerate().take(j) {
                    let base = (((ci * f + fi) * p + pi) * j + ji) * 3;
                    data[base..base + 3].copy_from_slice(t);
                }
            }
        }
    }
    let shape: Vec<usize> = if p == 2 {
        vec![c, f, 2, j, 3]
    } else {
        vec![c, f, j, 3]
    };
    let truth = rig_to_py(py, &cap.rig)?;
    let points: Vec<Vec<Option<Vector3<f64>>>> = cap
        .truth
        .iter()
        .map(|fr| fr.iter().copied().map(Some).collect())
        .collect();
    truth.set_item("points3d", points_to_py(py, &points, j)?)?;
    Ok((f64_array(py, &shape, data)?, truth, cap.fps))
}

/// The crate's version.
#[pyfunction]
fn version() -> &'static str {
    env!("CARGO_PKG_VERSION")
}

#[pymodule]
fn _gcpose(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("CalibrationError", m.py().get_type::<CalibrationError>())?;
    m.add(
        "RefineDivergedError",
        m.py().get_type::<RefineDivergedError>(),
    )?;
    m.add_function(wrap_pyfunction!(read_openpose, m)?)?;
    m.add_function(wrap_pyfunction!(write_openpose, m)?)?;
    m.add_function(wrap_pyfunction!(read_calibration, m)?)?;
    m.add_function(wrap_pyfunction!(write_calibration, m)?)?;
    m.add_function(wrap_pyfunction!(project, m)?)?;
    m.add_function(wrap_pyfunction!(calibrate, m)?)?;
    m.add_function(wrap_pyfunction!(check, m)?)?;
    m.add_function(wrap_pyfunction!(refine, m)?)?;
    m.add_function(wrap_pyfunction!(triangulate, m)?)?;
    m.add_function(wrap_pyfunction!(estimate_fundamental, m)?)?;
    m.add_function(wrap_pyfunction!(synth, m)?)?;
    m.add_function(wrap_pyfunction!(version, m)?)?;
    Ok(())
}
