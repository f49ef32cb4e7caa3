//! The subject's detections in one compact, dense layout, gathered once per subject choice and
//! read by every stage's hot loop by reference (instead of walking the nested people of
//! [`Detections`] again in each stage).
//!
//! Pixels are `f32` (at 4000 px an `f32` resolves 0.0002 px, a hundred times below the
//! resolution of a 2D detector's JSON output), confidences `f32`; a missing or unconfident
//! keypoint has confidence 0. A 70 000-frame, 31-camera take of 25 keypoints is 54 million
//! entries, 650 MB, against about 1.3 GB for the same in [`Detections`]' `f64` keypoints
//! (every person, not the subject alone).
//!
//! # Example
//!
//! ```
//! use gcpose::calibrate::observations::{Subject, SubjectObservations};
//! // `cap`, `det`: 10 frames of a synthetic capture of the Human3.6M rig, one person per view,
//! // BODY_25B keypoints (hidden lines; see `calibrate`'s example).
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
//! let mut subject = Subject::new(&det, vec![vec![Some(0); 10]; 4], 0.3);
//! let view: &SubjectObservations = &subject.view;
//! assert_eq!((view.num_cameras(), view.num_frames(), view.num_keypoints()), (4, 10, 25));
//! assert_eq!(view, &SubjectObservations::gather(&det, &subject.subjects, 0.3));
//! let k = &det.cameras[1].frames[3][0].keypoints[5];
//! let (pixel, confidence) = view.get(1, 3, 5).expect("confident");
//! assert!((pixel - k.pixel()).norm() < 1e-3 && (confidence - k.confidence).abs() < 1e-6);
//! assert_eq!(view.pixel(1, 3, 5), Some(pixel));
//! assert_eq!(view.get(4, 3, 5), None); // no camera 4
//! assert_eq!(view.bytes(), 4 * 10 * 25 * 12);
//! // The solver's grid, and a layout of two frames.
//! let grid = view.to_refine_input(None);
//! assert_eq!(grid[1][3][5], view.get(1, 3, 5));
//! let two = view.select_frames(&[3, 7]);
//! assert_eq!((two.num_frames(), two.get(1, 0, 5)), (2, view.get(1, 3, 5)));
//! let mut swapped = view.clone();
//! swapped.swap(1, 3, 5, 6);
//! assert_eq!(swapped.get(1, 3, 6), view.get(1, 3, 5));
//! // On the true rig the cross-view choice keeps the only person.
//! let before = subject.subjects.clone();
//! subject.reselect(&cap.rig, &det, 0.3);
//! assert_eq!(subject.subjects, before);
//! # Ok::<(), gcpose::Error>(())
//! ```

use crate::io::openpose::Detections;
use nalgebra::Vector2;

use super::structure::InlierMask;

/// The subject's confident observations, `[camera][frame][keypoint]` in one flat array.
///
/// Example: [the module's](crate::calibrate::observations#example).
#[derive(Clone, Debug, PartialEq)]
pub struct SubjectObservations {
    cameras: usize,
    frames: usize,
    keypoints: usize,
    /// Pixels, flat `[camera][frame][keypoint]`.
    px: Vec<[f32; 2]>,
    /// Confidences, same index; 0 where the keypoint is missing or not above the threshold.
    conf: Vec<f32>,
}

impl SubjectObservations {
    /// The confident keypoints (confidence above `threshold`) of the subject
    /// (`subjects[camera][frame]`, an index into that frame's people) of every camera.
    ///
    /// Example: [the module's](crate::calibrate::observations#example).
    pub fn gather(det: &Detections, subjects: &[Vec<Option<usize>>], threshold: f64) -> Self {
        let (cameras, frames, keypoints) = (det.num_cameras(), det.frames.len(), det.num_keypoints);
        let len = cameras * frames * keypoints;
        let mut px = vec![[0.0f32; 2]; len];
        let mut conf = vec![0.0f32; len];
        for (c, cam) in det.cameras.iter().enumerate() {
            for (f, people) in cam.frames.iter().enumerate().take(frames) {
                let Some(s) = subjects.get(c).and_then(|s| s.get(f)).copied().flatten() else {
                    continue;
                };
                let Some(person) = people.get(s) else {
                    continue;
                };
                for (j, k) in person.keypoints.iter().enumerate().take(keypoints) {
                    // A confidence above the threshold (>= 0) is above 0 too, so that 0 can
                    // stand for "absent".
                    if k.is_confident(threshold) && k.confidence > 0.0 {
                        let i = (c * frames + f) * keypoints + j;
                        px[i] = [k.x as f32, k.y as f32];
                        conf[i] = k.confidence as f32;
                    }
                }
            }
        }
        Self {
            cameras,
            frames,
            keypoints,
            px,
            conf,
        }
    }

    /// Number of cameras.
    ///
    /// Example: [the module's](crate::calibrate::observations#example).
    pub fn num_cameras(&self) -> usize {
        self.cameras
    }

    /// Number of frames.
    ///
    /// Example: [the module's](crate::calibrate::observations#example).
    pub fn num_frames(&self) -> usize {
        self.frames
    }

    /// Keypoints per frame.
    ///
    /// Example: [the module's](crate::calibrate::observations#example).
    pub fn num_keypoints(&self) -> usize {
        self.keypoints
    }

    fn index(&self, c: usize, f: usize, j: usize) -> Option<usize> {
        (c < self.cameras && f < self.frames && j < self.keypoints)
            .then(|| (c * self.frames + f) * self.keypoints + j)
    }

    /// The observation of keypoint `j` in camera `c`, frame `f`: pixel and confidence, when
    /// confident.
    ///
    /// Example: [the module's](crate::calibrate::observations#example).
    pub fn get(&self, c: usize, f: usize, j: usize) -> Option<(Vector2<f64>, f64)> {
        let i = self.index(c, f, j)?;
        let w = self.conf[i];
        (w > 0.0).then(|| {
            let [x, y] = self.px[i];
            (Vector2::new(x as f64, y as f64), w as f64)
        })
    }

    /// The pixel of [`Self::get`].
    ///
    /// Example: [the module's](crate::calibrate::observations#example).
    pub fn pixel(&self, c: usize, f: usize, j: usize) -> Option<Vector2<f64>> {
        self.get(c, f, j).map(|o| o.0)
    }

    /// Exchanges keypoints `a` and `b` (pixel and confidence) of camera `c`, frame `f`.
    ///
    /// Example: [the module's](crate::calibrate::observations#example).
    pub fn swap(&mut self, c: usize, f: usize, a: usize, b: usize) {
        if let (Some(ia), Some(ib)) = (self.index(c, f, a), self.index(c, f, b)) {
            self.px.swap(ia, ib);
            self.conf.swap(ia, ib);
        }
    }

    /// The bundle adjustment's input `[camera][frame][keypoint]`: every observation, or only
    /// the inliers (`inliers[c][f][j]`) when given.
    ///
    /// Example: [the module's](crate::calibrate::observations#example).
    pub fn to_refine_input(&self, inliers: Option<&InlierMask>) -> crate::solve::DetectionGrid {
        (0..self.cameras)
            .map(|c| {
                (0..self.frames)
                    .map(|f| {
                        (0..self.keypoints)
                            .map(|j| {
                                let keep = inliers.is_none_or(|m| {
                                    m.get(c)
                                        .and_then(|m| m.get(f))
                                        .and_then(|m| m.get(j))
                                        .copied()
                                        .unwrap_or(false)
                                });
                                if keep { self.get(c, f, j) } else { None }
                            })
                            .collect()
                    })
                    .collect()
            })
            .collect()
    }

    /// The observations of frames `frames` (indices of this layout, in the given order) as a
    /// layout of `frames.len()` frames; an index past the end gives an empty frame.
    ///
    /// Example: [the module's](crate::calibrate::observations#example).
    pub fn select_frames(&self, frames: &[usize]) -> Self {
        let (k, m) = (self.keypoints, frames.len());
        let mut px = vec![[0.0f32; 2]; self.cameras * m * k];
        let mut conf = vec![0.0f32; self.cameras * m * k];
        for c in 0..self.cameras {
            for (g, &f) in frames.iter().enumerate() {
                if f >= self.frames {
                    continue;
                }
                let (from, to) = ((c * self.frames + f) * k, (c * m + g) * k);
                px[to..to + k].copy_from_slice(&self.px[from..from + k]);
                conf[to..to + k].copy_from_slice(&self.conf[from..from + k]);
            }
        }
        Self {
            cameras: self.cameras,
            frames: m,
            keypoints: k,
            px,
            conf,
        }
    }

    /// Bytes held by the layout.
    ///
    /// Example: [the module's](crate::calibrate::observations#example).
    pub fn bytes(&self) -> usize {
        self.px.len() * std::mem::size_of::<[f32; 2]>() + self.conf.len() * 4
    }
}

/// The subject (`subjects[camera][frame]`, an index into that frame's people) and its compact
/// layout, kept in step: the layout is gathered again only when the choice of subject changes.
///
/// Example: [the module's](crate::calibrate::observations#example).
#[derive(Clone, Debug)]
pub struct Subject {
    /// The subject per camera and frame.
    pub subjects: Vec<Vec<Option<usize>>>,
    /// Its confident observations.
    pub view: SubjectObservations,
}

impl Subject {
    /// The subject `subjects` of `det`, gathered at confidence `threshold`.
    ///
    /// Example: [the module's](crate::calibrate::observations#example).
    pub fn new(det: &Detections, subjects: Vec<Vec<Option<usize>>>, threshold: f64) -> Self {
        let view = SubjectObservations::gather(det, &subjects, threshold);
        Self { subjects, view }
    }

    /// The cross-view choice of subject on `rig` ([`crate::check::select_subjects_from`]);
    /// unchanged where it fails.
    ///
    /// Example: [the module's](crate::calibrate::observations#example).
    pub fn reselect(&mut self, rig: &crate::camera::Rig, det: &Detections, threshold: f64) {
        if let Ok(s) = crate::check::select_subjects_from(rig, det, threshold, &self.subjects) {
            if s != self.subjects {
                self.view = SubjectObservations::gather(det, &s, threshold);
                self.subjects = s;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::openpose::{CameraDetections, Keypoint, Person};

    fn person(k: &[(f64, f64, f64)]) -> Person {
        Person {
            keypoints: k
                .iter()
                .map(|&(x, y, confidence)| Keypoint { x, y, confidence })
                .collect(),
        }
    }

    /// The layout returns the subject's confident keypoints, and nothing for another person,
    /// an unconfident keypoint or a frame without a subject.
    #[test]
    fn the_layout_holds_the_subjects_confident_keypoints() {
        let cam = |name: &str| CameraDetections {
            name: name.into(),
            folder: name.into(),
            frames: vec![
                vec![
                    person(&[(1.0, 2.0, 0.9), (3.0, 4.0, 0.1)]),
                    person(&[(5.0, 6.0, 0.8), (7.25, 8.5, 0.7)]),
                ],
                vec![person(&[(9.0, 9.0, 0.9), (9.0, 9.0, 0.9)])],
            ],
        };
        let det = Detections {
            folder: "x".into(),
            layout: None,
            num_keypoints: 2,
            frames: vec![0, 1],
            dropped_frames: vec![],
            cameras: vec![cam("a"), cam("b")],
        };
        let subjects = vec![vec![Some(0), None], vec![Some(1), Some(0)]];
        let v = SubjectObservations::gather(&det, &subjects, 0.3);
        assert_eq!(
            v.get(0, 0, 0),
            Some((Vector2::new(1.0, 2.0), 0.9f32 as f64))
        );
        assert_eq!(v.get(0, 0, 1), None);
        assert_eq!(v.get(0, 1, 0), None);
        assert_eq!(v.pixel(1, 0, 1), Some(Vector2::new(7.25, 8.5)));
        assert_eq!(v.get(2, 0, 0), None);
        let mut s = v.clone();
        s.swap(1, 0, 0, 1);
        assert_eq!(s.pixel(1, 0, 0), Some(Vector2::new(7.25, 8.5)));
        assert_eq!(s.pixel(1, 0, 1), Some(Vector2::new(5.0, 6.0)));
        let mask = vec![vec![vec![true, false], vec![false, false]]; 2];
        let d = v.to_refine_input(Some(&mask));
        assert!(d[1][0][0].is_some() && d[1][0][1].is_none() && d[1][1][0].is_none());
        assert!(v.to_refine_input(None)[1][1][0].is_some());
        // A frame subset holds the chosen frames' observations, in the given order.
        let sub = v.select_frames(&[1, 0, 7]);
        assert_eq!(sub.num_frames(), 3);
        assert_eq!(sub.get(1, 0, 0), v.get(1, 1, 0));
        assert_eq!(sub.get(1, 1, 1), v.get(1, 0, 1));
        assert_eq!(sub.get(0, 1, 0), v.get(0, 0, 0));
        assert!((0..2).all(|c| (0..2).all(|j| sub.get(c, 2, j).is_none())));
    }
}
