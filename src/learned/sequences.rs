//! The TER's data: sequences of per-frame triangulated joints of synthetic scenes
//! ([`crate::learned::scenes`]) beside the true joints. Each frame's joints are triangulated
//! from the noisy detections on the scene's true rig by the crate's robust triangulation
//! ([`crate::triangulation::robust`]), as the calibration's structure stage does, so the TER
//! learns to correct what that triangulation gets wrong (noise, outliers it kept, swaps,
//! joints seen by too few cameras). Needs no torch: benchmarks of the classical filters read
//! the same sequences.
//!
//! # Example
//!
//! ```
//! use gcpose::eval::mpjpe;
//! use gcpose::learned::scenes::{Provenance, Scene, SceneSource};
//! use gcpose::learned::sequences::{Sequence, TriangulationOptions, fill_gaps, sequences, triangulate_scene};
//! use gcpose::nalgebra::Vector3;
//! // `cap`: 10 frames of a synthetic capture of the Human3.6M rig, Human3.6M-17 keypoints,
//! // 2 px of noise (hidden lines; see `calibrate`'s example), as a scene.
//! # use gcpose::layout::Layout;
//! # use gcpose::rigs::spec::RigSpec;
//! # use gcpose::synth::capture::{CaptureOptions, capture};
//! # use gcpose::synth::noise::NoiseOptions;
//! # let cap = capture(&CaptureOptions {
//! #     rig: RigSpec::H36m("S1".into()),
//! #     motion: "data/mocap/cmu/01_01_first360.bvh".into(),
//! #     unit: gcpose::motion::CMU_UNIT_METRES,
//! #     layout: Layout::H36m17,
//! #     frames: 10,
//! #     fps: Some(30.0),
//! #     noise: NoiseOptions { sigma_px: 2.0, ..NoiseOptions::ideal() },
//! #     seed: 1,
//! #     k1: None,
//! #     k2: None,
//! #     time_offsets: None,
//! # })?;
//! # let det = cap.subject_detections(Layout::H36m17);
//! let scene = Scene {
//!     rig: cap.rig.clone(),
//!     joints: cap.truth.clone(),
//!     detections: cap.views.iter().map(|v| v.iter().map(|d| d.subject.clone()).collect()).collect(),
//!     fps: cap.fps,
//!     layout: Layout::H36m17,
//!     provenance: Provenance { index: 0, rig: "h36m:S1".into(), motion: "01_01".into(), start_s: 0.0, speed: 1.0, yaw_deg: 0.0 },
//! };
//! let opts = TriangulationOptions::default();
//! let seq: Sequence = triangulate_scene(&scene, &opts);
//! let error = mpjpe(&seq.triangulated, &seq.truth_options()).expect("joints");
//! assert!(error < 0.02, "{error} m");
//!
//! // Many scenes at once, from any source.
//! struct Same(Scene);
//! impl SceneSource for Same {
//!     fn scene(&self, index: u64) -> gcpose::Result<Scene> {
//!         Ok(Scene { provenance: Provenance { index, ..self.0.provenance.clone() }, ..self.0.clone() })
//!     }
//!     fn describe(&self) -> serde_json::Value {
//!         serde_json::Value::Null
//!     }
//! }
//! let all = sequences(&Same(scene), 0..3, &opts)?;
//! assert_eq!((all.len(), all[2].index), (3, 2));
//! assert_eq!(all[1].triangulated, seq.triangulated);
//!
//! // Gaps filled by interpolation in time; a joint never seen is an error.
//! let mut gappy = seq.triangulated.clone();
//! gappy[4][0] = None;
//! let filled = fill_gaps(&gappy)?;
//! let (a, b) = (seq.triangulated[3][0].unwrap(), seq.triangulated[5][0].unwrap());
//! assert!((filled[4][0] - (a + b) / 2.0).norm() < 1e-12);
//! let never: Vec<Vec<Option<Vector3<f64>>>> = vec![vec![None]; 3];
//! assert!(fill_gaps(&never).is_err());
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::scenes::{Scene, SceneSource};
use crate::camera::Camera;
use crate::triangulation::robust::{RobustOptions, triangulate_robust};
use crate::{Error, Result};
use nalgebra::{Vector2, Vector3};
use rayon::prelude::*;

/// How a scene's detections are triangulated.
///
/// Example: [the module's](crate::learned::sequences#example).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct TriangulationOptions {
    /// A keypoint is used when its confidence is above this. Default 0.3 (as `calibrate`).
    pub confidence: f64,
    /// A view is an inlier of its joint within this reprojection error, px. Default 15.
    pub threshold_px: f64,
}

impl Default for TriangulationOptions {
    fn default() -> Self {
        Self {
            confidence: 0.3,
            threshold_px: 15.0,
        }
    }
}

/// One sequence: the per-frame triangulation and the truth.
///
/// Example: [the module's](crate::learned::sequences#example).
#[derive(Clone, Debug, PartialEq)]
pub struct Sequence {
    /// Triangulated joints `[frame][joint]`, `None` where fewer than two views agree.
    pub triangulated: Vec<Vec<Option<Vector3<f64>>>>,
    /// True joints `[frame][joint]`.
    pub truth: Vec<Vec<Vector3<f64>>>,
    /// Frame rate, Hz.
    pub fps: f64,
    /// The scene's index in its source.
    pub index: u64,
}

impl Sequence {
    /// The truth as `[frame][joint]` options, for [`crate::eval::pose::mpjpe`].
    ///
    /// Example: [the module's](crate::learned::sequences#example).
    pub fn truth_options(&self) -> Vec<Vec<Option<Vector3<f64>>>> {
        self.truth
            .iter()
            .map(|f| f.iter().map(|x| Some(*x)).collect())
            .collect()
    }
}

/// Every joint of every frame of `scene`, triangulated robustly from the confident keypoints
/// on the scene's true rig.
///
/// Example: [the module's](crate::learned::sequences#example).
pub fn triangulate_scene(scene: &Scene, opts: &TriangulationOptions) -> Sequence {
    let robust = RobustOptions {
        threshold_px: opts.threshold_px,
        refine: true,
    };
    let nj = scene.layout.num_keypoints();
    let triangulated = scene
        .detections
        .iter()
        .map(|views| {
            (0..nj)
                .map(|j| {
                    let (cams, px): (Vec<&Camera>, Vec<Vector2<f64>>) = views
                        .iter()
                        .zip(&scene.rig.cameras)
                        .filter_map(|(d, cam)| {
                            let k = d.keypoints.get(j).copied().flatten()?;
                            (k.confidence > opts.confidence).then_some((cam, k.pixel))
                        })
                        .unzip();
                    let r = triangulate_robust(&cams, &px, &robust).ok()?;
                    (r.inliers.iter().filter(|&&b| b).count() >= 2).then_some(r.point)
                })
                .collect()
        })
        .collect();
    Sequence {
        triangulated,
        truth: scene.joints.clone(),
        fps: scene.fps,
        index: scene.provenance.index,
    }
}

/// The sequences of scenes `indices` of `source`, triangulated (scenes in parallel; the
/// result does not depend on the thread count).
///
/// Example: [the module's](crate::learned::sequences#example).
pub fn sequences(
    source: &(impl SceneSource + Sync),
    indices: std::ops::Range<u64>,
    opts: &TriangulationOptions,
) -> Result<Vec<Sequence>> {
    indices
        .into_par_iter()
        .map(|i| source.scene(i).map(|s| triangulate_scene(&s, opts)))
        .collect()
}

/// Fills the joints missing from `points[frame][joint]` for a model that needs every joint
/// in every frame: linear interpolation in time between the nearest known frames, the
/// nearest known frame before the first or after the last. Errors (naming the joint) when a
/// joint is missing from every frame.
///
/// Example: [the module's](crate::learned::sequences#example).
pub fn fill_gaps(points: &[Vec<Option<Vector3<f64>>>]) -> Result<Vec<Vec<Vector3<f64>>>> {
    let nf = points.len();
    let nj = points.first().map_or(0, Vec::len);
    let mut out = vec![vec![Vector3::zeros(); nj]; nf];
    for j in 0..nj {
        let known: Vec<usize> = (0..nf)
            .filter(|&f| points[f].get(j).is_some_and(Option::is_some))
            .collect();
        let (Some(&first), Some(&last)) = (known.first(), known.last()) else {
            return Err(Error::Degenerate(format!(
                "joint {j} is triangulated in none of the {nf} frames"
            )));
        };
        let at = |f: usize| points[f][j].unwrap_or_else(Vector3::zeros);
        for (f, o) in out.iter_mut().enumerate() {
            o[j] = if f <= first {
                at(first)
            } else if f >= last {
                at(last)
            } else {
                let k = known.partition_point(|&g| g <= f);
                let (a, b) = (known[k - 1], known[k.min(known.len() - 1)]);
                if a == f || b == a {
                    at(a)
                } else {
                    let w = (f - a) as f64 / (b - a) as f64;
                    at(a) * (1.0 - w) + at(b) * w
                }
            };
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_are_filled_linearly_and_by_the_nearest_end() {
        let p = |x: f64| Some(Vector3::new(x, 0.0, 1.0));
        let points = vec![
            vec![None, p(5.0)],
            vec![p(1.0), None],
            vec![None, None],
            vec![None, p(2.0)],
            vec![p(4.0), None],
            vec![None, None],
        ];
        let f = fill_gaps(&points).unwrap();
        let close = |j: usize, want: [f64; 6]| {
            for (r, w) in f.iter().zip(want) {
                assert!(
                    (r[j].x - w).abs() < 1e-12 && r[j].z == 1.0,
                    "joint {j}: {f:?}"
                );
            }
        };
        close(0, [1.0, 1.0, 2.0, 3.0, 4.0, 4.0]);
        close(1, [5.0, 4.0, 3.0, 2.0, 2.0, 2.0]);
        let e = fill_gaps(&[vec![p(1.0), None], vec![p(1.0), None]]).unwrap_err();
        assert!(e.to_string().contains("joint 1"), "{e}");
    }
}
