//! Camera rigs to synthesize and evaluate with: the Human3.6M rig, CMU Panoptic calibration
//! files, and procedural rigs (ring, dome, random placements, the webcam rig of issue 15).

pub(crate) mod fields;
pub mod h36m;
pub mod panoptic;
pub mod procedural;
#[cfg(test)]
pub(crate) mod testing;
pub mod webcam;

pub use h36m::{DEFAULT_SUBJECT as H36M_DEFAULT_SUBJECT, H36mCameras, h36m_rig};
pub use panoptic::{PanopticCalibration, PanopticSensor, read_panoptic_rig};
pub use procedural::{DomeOptions, Lens, RandomPlacement, SubjectBox, dome, random, ring};
pub use webcam::webcam_rig;
pub mod spec;
