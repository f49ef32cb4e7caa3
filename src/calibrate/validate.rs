//! The input check at the entry of [`super::pipeline::calibrate`]: detections and options built
//! in code may disagree in ways that files read by [`crate::io::openpose::read_folder`] never
//! do (a camera with fewer frames, a person with fewer keypoints than the layout, a body model
//! of another layout). Every stage indexes by these shapes, so they are checked once here and
//! refused with an error naming the camera, frame, person, keypoint or field.

use super::pipeline::CalibrateOptions;
use super::world_frame::BodyModel;
use crate::io::openpose::Detections;
use crate::{Error, Result};

/// Errors unless `det` and `opts` fit together: the detections' own shapes
/// ([`Detections::validate`]), the options ([`CalibrateOptions::validate`]), every keypoint
/// index of the body model inside the detections' keypoints, an initial candidate rig with
/// one camera per camera folder, and a temporal filter made for that many keypoints.
///
/// [`super::pipeline::calibrate`] calls it first; `tests/api_no_panic.rs` drives it with
/// ragged, empty, non-finite and mismatched inputs.
pub fn validate_input(det: &Detections, opts: &CalibrateOptions) -> Result<()> {
    let n = det.num_cameras();
    det.validate()?;
    opts.validate(n)?;
    if let Some(body) = &opts.body {
        validate_body(body, det.num_keypoints)?;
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

/// Errors unless every keypoint index of `body` is below `num_keypoints`, naming the field.
fn validate_body(body: &BodyModel, num_keypoints: usize) -> Result<()> {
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
    if body.lower.is_empty() || body.upper.is_empty() {
        return Err(Error::Invalid(
            "body model: `lower` and `upper` need at least one keypoint each (the vertical)".into(),
        ));
    }
    Ok(())
}
