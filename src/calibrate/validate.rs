//! The input check at the entry of [`super::pipeline::calibrate`]: detections and options built
//! in code may disagree in ways that files read by [`crate::io::openpose::read_folder`] never
//! do (a camera with fewer frames, a person with fewer keypoints than the layout, a body model
//! of another layout). Every stage indexes by these shapes, so they are checked once here and
//! refused with an error naming the camera, frame, person, keypoint or field.
//!
//! # Example
//!
//! ```
//! use gcpose::calibrate::pipeline::CalibrateOptions;
//! use gcpose::calibrate::validate::validate_input;
//! // `cap`, `det`: 10 frames of a synthetic capture of the Human3.6M rig, BODY_25B keypoints
//! // (hidden lines; see `calibrate`'s example).
//! # use gcpose::layout::Layout;
//! # use gcpose::rigs::spec::RigSpec;
//! # use gcpose::synth::capture::{CaptureOptions, capture};
//! # use gcpose::synth::noise::NoiseOptions;
//! # let cap = capture(&CaptureOptions {
//! #     rig: RigSpec::H36m("S1".into()),
//! #     motion: "data/mocap/cmu/01_01_first360.bvh".into(),
//! #     unit: gcpose::motion::CMU_UNIT_METRES,
//! #     layout: Layout::Body25b,
//! #     frames: 10,
//! #     fps: Some(30.0),
//! #     noise: NoiseOptions { sigma_px: 1.0, ..NoiseOptions::ideal() },
//! #     seed: 1,
//! #     k1: None,
//! #     k2: None,
//! #     time_offsets: None,
//! # })?;
//! # let det = cap.subject_detections(Layout::Body25b);
//! let opts = CalibrateOptions::for_layout(Layout::Body25b, vec![[1000.0, 1002.0]; 4]);
//! validate_input(&det, &opts)?;
//! // A COCO-17 body model on BODY_25B detections: every index fits, the layouts do not.
//! let coco = CalibrateOptions::for_layout(Layout::Coco17, vec![[1000.0, 1002.0]; 4]);
//! let e = validate_input(&det, &coco).unwrap_err().to_string();
//! assert!(e.contains("layout coco17") && e.contains("layout body25b"), "{e}");
//! // Detections of 17 keypoints against the BODY_25B body model: the field at fault is named.
//! let mut short = det.clone();
//! (short.num_keypoints, short.layout) = (17, None);
//! short.cameras.iter_mut().flat_map(|c| c.frames.iter_mut().flatten()).for_each(|p| p.keypoints.truncate(17));
//! let e = validate_input(&short, &opts).unwrap_err().to_string();
//! assert!(e.contains("body model field"), "{e}");
//! // A camera with one frame fewer than the others.
//! let mut ragged = det.clone();
//! ragged.cameras[2].frames.pop();
//! assert!(validate_input(&ragged, &opts).is_err());
//! // A candidate initial rig of three cameras for four folders.
//! let three = gcpose::camera::Rig::new(cap.rig.cameras[..3].to_vec());
//! let candidate = CalibrateOptions { initial_candidate: Some(("ttr".into(), three)), ..opts };
//! assert!(validate_input(&det, &candidate).unwrap_err().to_string().contains("initial candidate rig `ttr`"));
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::pipeline::CalibrateOptions;
use super::world_frame::BodyModel;
use crate::io::openpose::Detections;
use crate::{Error, Result};

/// Errors unless `det` and `opts` fit together: the detections' own shapes
/// ([`Detections::validate`]), the options ([`CalibrateOptions::validate`]), a body model of
/// the detections' layout ([`BodyModel::layout`] against [`Detections::layout`], or against
/// their keypoint count when the detections name no layout) whose every keypoint index lies
/// inside the detections' keypoints, an initial candidate rig with one camera per camera
/// folder, and a temporal filter made for that many keypoints.
///
/// [`super::pipeline::calibrate`] calls it first; `tests/api_no_panic.rs` drives it with
/// ragged, empty, non-finite and mismatched inputs, and with body models of other layouts
/// (`validate_input_refuses_a_body_model_of_another_layout_naming_both`).
///
/// Example: [the module's](crate::calibrate::validate#example).
pub fn validate_input(det: &Detections, opts: &CalibrateOptions) -> Result<()> {
    let n = det.num_cameras();
    det.validate()?;
    opts.validate(n)?;
    if let Some(body) = &opts.body {
        validate_body(body, det)?;
    }
    if let Some((name, rig)) = &opts.initial_candidate {
        if rig.len() != n {
            return Err(Error::Invalid(format!(
                "initial candidate rig `{name}`: {} cameras, but the detections have {n} camera folders",
                rig.len()
            )));
        }
    }
    if let Some(t) = opts.motion.as_ref().and_then(|m| m.temporal.as_ref()) {
        super::temporal::validate_keypoints(t, det.num_keypoints)?;
    }
    Ok(())
}

/// Errors unless `body` is of the detections' layout and every keypoint index of it is below
/// their keypoint count, naming both layouts or the field.
fn validate_body(body: &BodyModel, det: &Detections) -> Result<()> {
    let num_keypoints = det.num_keypoints;
    // A COCO-17 model's indices all lie inside BODY_25B's 25 keypoints but mean other joints
    // there: only the layouts tell them apart.
    if let (Some(model), Some(detections)) = (body.layout, det.layout) {
        if model != detections {
            return Err(Error::Invalid(format!(
                "body model of layout {model}, but the detections are in layout {detections} (build it with BodyModel::for_layout(Layout::{detections:?}, ..))"
            )));
        }
    }
    let fields: [(&str, Vec<usize>); 9] = [
        (
            "bones",
            body.bones.iter().flat_map(|&(a, b, _)| [a, b]).collect(),
        ),
        ("lower", body.lower.clone()),
        ("upper", body.upper.clone()),
        ("feet", body.feet.clone()),
        ("shoulders", vec![body.shoulders.0, body.shoulders.1]),
        ("nose", body.nose.into_iter().collect()),
        (
            "left_right",
            body.left_right.iter().flatten().copied().collect(),
        ),
        ("top", body.top.clone()),
        ("base", body.base.clone()),
    ];
    for (field, indices) in fields {
        if let Some(k) = indices.iter().find(|&&k| k >= num_keypoints) {
            return Err(Error::Invalid(format!(
                "body model field `{field}`: keypoint {k}, but the detections have {num_keypoints} keypoints per person (a body model of another layout? build it with BodyModel::for_layout of the detections' layout)"
            )));
        }
    }
    if let Some(model) = body.layout.filter(|l| l.num_keypoints() != num_keypoints) {
        return Err(Error::Invalid(format!(
            "body model of layout {model} ({} keypoints), but the detections have {num_keypoints} keypoints per person (build it with BodyModel::for_layout of the detections' layout)",
            model.num_keypoints()
        )));
    }
    if body.lower.is_empty() || body.upper.is_empty() {
        return Err(Error::Invalid(
            "body model: `lower` and `upper` need at least one keypoint each (the vertical)".into(),
        ));
    }
    Ok(())
}
