//! The frames that estimate the rig on a long take (issue 16, scale): a subset well spread by
//! where the subject stands in every image and by its pose, chosen by farthest-point sampling,
//! on which the pairwise geometry, the focal lengths and the initial rig (stages 2 to 4) are
//! estimated; every frame is then triangulated and refined on that rig (stages 5 to 8).
//!
//! A take of 1200 frames at 120 Hz holds 10 s of motion, most of its frames near copies of
//! their neighbours: a few hundred frames spread over the poses and the image areas carry
//! nearly all of its information about the rig, at a fraction of the cost of the stages whose
//! cost grows with the frames (RANSAC, the relative poses' cheirality, the field-of-view
//! search's rigs).
//!
//! # Example
//!
//! ```
//! use gcpose::calibrate::frame_subset::{REFINE_FRAMES, RIG_FRAMES, spread_frames, take_frames};
//! use gcpose::calibrate::observations::Subject;
//! // `det`: 60 frames of a synthetic capture of the Human3.6M rig, BODY_25B keypoints (hidden
//! // lines; see `calibrate`'s example).
//! # use gcpose::layout::Layout;
//! # use gcpose::rigs::spec::RigSpec;
//! # use gcpose::synth::capture::{CaptureOptions, capture};
//! # use gcpose::synth::noise::NoiseOptions;
//! # let cap = capture(&CaptureOptions {
//! #     rig: RigSpec::H36m("S1".into()),
//! #     motion: "data/mocap/cmu/01_01_first360.bvh".into(),
//! #     unit: gcpose::motion::CMU_UNIT_METRES,
//! #     layout: Layout::Body25b,
//! #     frames: 60,
//! #     fps: Some(30.0),
//! #     noise: NoiseOptions { sigma_px: 1.0, ..NoiseOptions::ideal() },
//! #     seed: 1,
//! #     k1: None,
//! #     k2: None,
//! #     time_offsets: None,
//! # })?;
//! # let det = cap.subject_detections(Layout::Body25b);
//! let subject = Subject::new(&det, vec![vec![Some(0); 60]; 4], 0.3);
//! let diag: Vec<f64> = cap.rig.cameras.iter().map(|c| c.image_size[0].hypot(c.image_size[1])).collect();
//! let pick = spread_frames(&subject.view, &diag, 12);
//! assert_eq!(pick.len(), 12);
//! assert!(pick.windows(2).all(|w| w[0] < w[1]) && *pick.last().unwrap() < 60);
//! // A walk: the spread frames cover the take, not one end of it.
//! assert!(pick[0] < 15 && pick[11] >= 45, "{pick:?}");
//! let (sub_det, sub) = take_frames(&det, &subject, &pick);
//! assert_eq!((sub_det.frames.len(), sub.view.num_frames()), (12, 12));
//! assert_eq!(sub.view.get(1, 3, 0), subject.view.get(1, pick[3], 0));
//! // `calibrate` cuts a take so only when it is longer than RIG_FRAMES (for stages 2 to 4)
//! // or REFINE_FRAMES (for stages 5 and 6), by default.
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::observations::{Subject, SubjectObservations};
use crate::io::openpose::{CameraDetections, Detections};
use rayon::prelude::*;

/// Default of [`CalibrateOptions::rig_frames`](super::pipeline::CalibrateOptions::rig_frames):
/// takes longer than this many frames estimate the rig on this many.
///
/// Example: [the module's](crate::calibrate::frame_subset#example).
pub const RIG_FRAMES: usize = 300;

/// Default of
/// [`CalibrateOptions::refine_frames`](super::pipeline::CalibrateOptions::refine_frames): on
/// takes longer than this many frames, the rig's refinement (stages 5 and 6: the robust
/// triangulation, the three bundle-adjustment passes and the focal profile) runs on this many
/// spread frames, and every frame is then triangulated on the settled rig. 1200 frames (10 s
/// at 120 Hz) is the longest take that issue 16 measured with the refinement on every frame,
/// so takes up to it run stage 6 as before.
///
/// Example: [the module's](crate::calibrate::frame_subset#example).
pub const REFINE_FRAMES: usize = 1200;

/// A frame is a candidate when this many cameras see at least [`MIN_KEYPOINTS`] of the
/// subject's keypoints (fewer give no correspondence).
const MIN_CAMERAS: usize = 2;

/// Keypoints a camera must see in a frame to count for [`MIN_CAMERAS`].
const MIN_KEYPOINTS: usize = 3;

/// Offsets of a keypoint from the subject's centre are clipped at this many times the
/// subject's scale, so that one wrong detection moves a frame's descriptor by a bounded amount.
const CLIP: f32 = 3.0;

/// The weight of the pose against the image coverage: a pose whose every keypoint moves by
/// one scale of the subject counts as much as the subject moving by `POSE_WEIGHT` of the
/// image diagonal.
const POSE_WEIGHT: f32 = 0.1;

/// The descriptor of each frame, `None` for a frame that is not a candidate. Per camera: the
/// subject's centre (median of its keypoints) and scale (median distance from the centre),
/// over the image diagonal; then each keypoint's offset from the centre over the scale,
/// clipped at [`CLIP`] and weighted by `POSE_WEIGHT / sqrt(keypoints)`. A camera that does
/// not see the subject in the frame takes its mean over the candidate frames (it neither
/// draws nor repels the sampling), a keypoint it does not see sits at the centre.
fn descriptors(view: &SubjectObservations, diag: &[f64]) -> Vec<Option<Vec<f32>>> {
    let (nc, nf, nk) = (view.num_cameras(), view.num_frames(), view.num_keypoints());
    let dim = 3 + 2 * nk;
    let w = POSE_WEIGHT / (nk.max(1) as f32).sqrt();
    let median = |v: &mut Vec<f32>| {
        v.sort_by(f32::total_cmp);
        v[v.len() / 2]
    };
    // Per frame, per camera: the block of the descriptor, `None` when the camera sees too few.
    let blocks: Vec<Vec<Option<Vec<f32>>>> = (0..nf)
        .into_par_iter()
        .map(|f| {
            (0..nc)
                .map(|c| {
                    let pts: Vec<Option<[f32; 2]>> = (0..nk)
                        .map(|j| {
                            view.pixel(c, f, j)
                                .map(|p| [(p.x / diag[c]) as f32, (p.y / diag[c]) as f32])
                        })
                        .collect();
                    let seen: Vec<[f32; 2]> = pts.iter().flatten().copied().collect();
                    if seen.len() < MIN_KEYPOINTS {
                        return None;
                    }
                    let mx = median(&mut seen.iter().map(|p| p[0]).collect());
                    let my = median(&mut seen.iter().map(|p| p[1]).collect());
                    let scale = median(
                        &mut seen
                            .iter()
                            .map(|p| ((p[0] - mx).powi(2) + (p[1] - my).powi(2)).sqrt())
                            .collect(),
                    )
                    .max(1e-6);
                    let mut b = Vec::with_capacity(dim);
                    b.extend([mx, my, scale]);
                    for p in &pts {
                        let o = p.map_or([0.0, 0.0], |p| {
                            [
                                ((p[0] - mx) / scale).clamp(-CLIP, CLIP),
                                ((p[1] - my) / scale).clamp(-CLIP, CLIP),
                            ]
                        });
                        b.extend([w * o[0], w * o[1]]);
                    }
                    Some(b)
                })
                .collect()
        })
        .collect();
    let candidate: Vec<bool> = blocks
        .iter()
        .map(|b| b.iter().flatten().count() >= MIN_CAMERAS.min(nc))
        .collect();
    // Each camera's mean block over the candidate frames that see the subject.
    let means: Vec<Vec<f32>> = (0..nc)
        .map(|c| {
            let mut sum = vec![0.0f64; dim];
            let mut count = 0usize;
            for (f, b) in blocks.iter().enumerate() {
                if let (true, Some(b)) = (candidate[f], &b[c]) {
                    sum.iter_mut().zip(b).for_each(|(s, v)| *s += *v as f64);
                    count += 1;
                }
            }
            sum.iter()
                .map(|s| (s / count.max(1) as f64) as f32)
                .collect()
        })
        .collect();
    blocks
        .into_iter()
        .zip(&candidate)
        .map(|(b, &ok)| {
            ok.then(|| {
                b.into_iter()
                    .zip(&means)
                    .flat_map(|(b, m)| b.unwrap_or_else(|| m.clone()))
                    .collect()
            })
        })
        .collect()
}

/// At most `m` frames of `view` (ascending), well spread over the subject's positions in
/// every image and its poses: farthest-point sampling of the frames' descriptors (Euclidean),
/// from the frame that the most cameras see with the most keypoints; ties go to the earlier
/// frame, so the choice is deterministic. Frames that fewer than two cameras see are never
/// chosen; when at most `m` others remain, they are all returned. `diag[c]` is camera `c`'s
/// image diagonal, px.
///
/// Example: [the module's](crate::calibrate::frame_subset#example).
pub fn spread_frames(view: &SubjectObservations, diag: &[f64], m: usize) -> Vec<usize> {
    let desc = descriptors(view, diag);
    let candidates: Vec<usize> = (0..desc.len()).filter(|&f| desc[f].is_some()).collect();
    if candidates.len() <= m {
        return candidates;
    }
    let (nc, nk) = (view.num_cameras(), view.num_keypoints());
    let seen = |f: usize| {
        (0..nc)
            .flat_map(|c| (0..nk).map(move |j| (c, j)))
            .filter(|&(c, j)| view.pixel(c, f, j).is_some())
            .count()
    };
    // The first frame: the most observations (the earliest of equals).
    let first = candidates
        .iter()
        .copied()
        .max_by(|&a, &b| seen(a).cmp(&seen(b)).then(b.cmp(&a)))
        .unwrap_or(candidates[0]);
    let vecs: Vec<&[f32]> = candidates
        .iter()
        .map(|&f| desc[f].as_deref().unwrap_or(&[]))
        .collect();
    let dist2 =
        |a: &[f32], b: &[f32]| -> f32 { a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum() };
    let mut nearest = vec![f32::INFINITY; candidates.len()];
    let mut chosen = Vec::with_capacity(m);
    let mut next = candidates.iter().position(|&f| f == first).unwrap_or(0);
    for _ in 0..m {
        chosen.push(candidates[next]);
        let c = vecs[next];
        nearest
            .par_iter_mut()
            .zip(&vecs)
            .for_each(|(d, v)| *d = d.min(dist2(c, v)));
        // The farthest from every frame chosen so far; chosen frames are at distance 0.
        let (k, d) =
            nearest
                .iter()
                .enumerate()
                .fold((0, f32::NEG_INFINITY), |(bk, bd), (k, &d)| {
                    if d > bd { (k, d) } else { (bk, bd) }
                });
        if d <= 0.0 {
            break;
        }
        next = k;
    }
    chosen.sort_unstable();
    chosen
}

/// The detections and the subject of frames `frames` (indices into `det.frames`, ascending)
/// alone: the input of stages 5 and 6 on a frame subset. The subject's layout is
/// `subject.view`'s frames `frames`, not gathered again; an index past the end is left out.
///
/// Example: [the module's](crate::calibrate::frame_subset#example).
pub fn take_frames(det: &Detections, subject: &Subject, frames: &[usize]) -> (Detections, Subject) {
    let frames: Vec<usize> = frames
        .iter()
        .copied()
        .filter(|&f| f < det.frames.len())
        .collect();
    let sub = Detections {
        folder: det.folder.clone(),
        layout: det.layout,
        num_keypoints: det.num_keypoints,
        frames: frames.iter().map(|&f| det.frames[f]).collect(),
        dropped_frames: Vec::new(),
        cameras: det
            .cameras
            .iter()
            .map(|c| CameraDetections {
                name: c.name.clone(),
                folder: c.folder.clone(),
                frames: frames
                    .iter()
                    .map(|&f| c.frames.get(f).cloned().unwrap_or_default())
                    .collect(),
            })
            .collect(),
    };
    let subjects = subject
        .subjects
        .iter()
        .map(|s| {
            frames
                .iter()
                .map(|&f| s.get(f).copied().flatten())
                .collect()
        })
        .collect();
    let view = subject.view.select_frames(&frames);
    (sub, Subject { subjects, view })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::openpose::{CameraDetections, Detections, Keypoint, Person};

    /// Two cameras, `nf` frames of a 4-keypoint subject at `(x(f), 100)` in both images, and
    /// a frame of one camera only.
    fn scene(nf: usize, x: impl Fn(usize) -> f64) -> SubjectObservations {
        let (det, subjects) = scene_det(nf, x);
        SubjectObservations::gather(&det, &subjects, 0.3)
    }

    /// [`scene`]'s detections and subject.
    fn scene_det(nf: usize, x: impl Fn(usize) -> f64) -> (Detections, Vec<Vec<Option<usize>>>) {
        let person = |cx: f64| Person {
            keypoints: [(0.0, 0.0), (10.0, 0.0), (0.0, 20.0), (10.0, 20.0)]
                .iter()
                .map(|&(dx, dy)| Keypoint {
                    x: cx + dx,
                    y: 100.0 + dy,
                    confidence: 0.9,
                })
                .collect(),
        };
        let cam = |name: &str, skip: Option<usize>| CameraDetections {
            name: name.into(),
            folder: name.into(),
            frames: (0..nf)
                .map(|f| {
                    if Some(f) == skip {
                        vec![]
                    } else {
                        vec![person(x(f))]
                    }
                })
                .collect(),
        };
        let det = Detections {
            folder: "x".into(),
            layout: None,
            num_keypoints: 4,
            frames: (0..nf as u64).collect(),
            dropped_frames: vec![],
            cameras: vec![cam("a", None), cam("b", Some(3))],
        };
        let subjects: Vec<Vec<Option<usize>>> = det
            .cameras
            .iter()
            .map(|c| {
                c.frames
                    .iter()
                    .map(|p| (!p.is_empty()).then_some(0))
                    .collect()
            })
            .collect();
        (det, subjects)
    }

    /// The subset's detections, subject and layout are those of the chosen frames: the
    /// layout gathered anew from the subset's detections equals the one selected from the
    /// whole take's, and the frame numbers follow the indices.
    #[test]
    fn the_subset_holds_the_chosen_frames() {
        let (det, subjects) = scene_det(12, |f| 100.0 + 30.0 * f as f64);
        let subject = Subject::new(&det, subjects, 0.3);
        let pick = [1, 3, 7, 11, 40];
        let (sub_det, sub) = take_frames(&det, &subject, &pick);
        assert_eq!(sub_det.frames, vec![1, 3, 7, 11]);
        assert_eq!(sub.view.num_frames(), 4);
        assert_eq!(sub.subjects[1], vec![Some(0), None, Some(0), Some(0)]);
        assert_eq!(
            SubjectObservations::gather(&sub_det, &sub.subjects, 0.3),
            sub.view
        );
        assert_eq!(sub.view.pixel(0, 2, 1), subject.view.pixel(0, 7, 1));
        assert!(sub.view.pixel(1, 1, 0).is_none());
    }

    /// A subject that stands still for most of the take and walks across the image for the
    /// rest: the subset covers the walk (the still frames are one place, so one frame of
    /// them is enough), never takes the frame one camera alone sees, and is the same on a
    /// second run.
    #[test]
    fn the_subset_spreads_over_the_image_and_skips_one_view_frames() {
        // Frames 0..80 at x = 100 (still), 80..100 walking from 100 to 900.
        let x = |f: usize| {
            if f < 80 {
                100.0
            } else {
                100.0 + 40.0 * (f - 79) as f64
            }
        };
        let view = scene(100, x);
        let diag = [1000.0, 1000.0];
        let sub = spread_frames(&view, &diag, 10);
        assert_eq!(sub.len(), 10);
        assert!(!sub.contains(&3), "{sub:?}");
        assert!(sub.windows(2).all(|w| w[0] < w[1]));
        let still = sub.iter().filter(|&&f| f < 80).count();
        assert_eq!(still, 1, "{sub:?}");
        // The walk's two ends are its farthest frames.
        assert!(sub.contains(&99), "{sub:?}");
        assert_eq!(spread_frames(&view, &diag, 10), sub);
        // Without enough distinct frames the sampling stops: 80 copies and 20 others.
        assert_eq!(spread_frames(&view, &diag, 50).len(), 21);
        // Every candidate when they are few.
        assert_eq!(spread_frames(&view, &diag, 200).len(), 99);
    }
}
