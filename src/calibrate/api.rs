//! The library face of [`super::pipeline::calibrate`]: options with the command line's
//! defaults for a keypoint layout, and the diagnosis of a failed run as a
//! [`std::error::Error`], so that `?` carries it.

use super::pipeline::{CalibrateOptions, CalibrationFailure};
use super::world_frame::BodyModel;
use crate::layout::Layout;

impl CalibrateOptions {
    /// The defaults of `gcpose calibrate` for detections in `layout` from cameras of the given
    /// image sizes: [`CalibrateOptions::without_body`] with the layout's body model
    /// ([`BodyModel::for_layout`], a default adult's stature), so that the run sets the world
    /// frame (metric scale, z up, floor) and the motion pass refines the joints under
    /// bone-length constancy, as the command line does. `without_body` leaves
    /// [`CalibrateOptions::body`] empty and those steps out. A layout that
    /// [`BodyModel::for_layout`] has no model for (one without shoulders) gives
    /// `without_body`'s options.
    ///
    /// ```
    /// use gcpose::calibrate::pipeline::CalibrateOptions;
    /// use gcpose::layout::Layout;
    /// let opts = CalibrateOptions::for_layout(Layout::Body25b, vec![[1088.0, 1920.0]; 4]);
    /// assert!(opts.body.is_some());
    /// assert!(opts.validate(4).is_ok());
    /// ```
    pub fn for_layout(layout: Layout, image_sizes: Vec<[f64; 2]>) -> Self {
        Self {
            body: BodyModel::for_layout(layout, None),
            ..Self::without_body(image_sizes)
        }
    }
}

impl std::fmt::Display for CalibrationFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "calibration failed: {}", self.error)
    }
}

impl std::error::Error for CalibrationFailure {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&self.error)
    }
}

impl From<Box<CalibrationFailure>> for crate::Error {
    /// The diagnosis alone (the report is dropped): for callers that collect every failure
    /// as [`crate::Error`].
    fn from(f: Box<CalibrationFailure>) -> Self {
        f.error
    }
}
