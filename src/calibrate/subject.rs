//! Picking the subject in each camera and frame before any geometry exists: spatial tracking
//! over time, started from the most confident person. Once a first rig exists,
//! [`crate::check::select_subjects`] re-picks by cross-view epipolar consistency.
//!
//! # Example
//!
//! Four cameras see a walking subject; camera 3 also sees a second, more confident person
//! (the same motion a third of a second later, 2 m away). Tracking alone follows that person
//! there; the views' epipolar agreement picks the subject.
//!
//! ```
//! use gcpose::calibrate::subject::{
//!     MAX_JUMP_FRACTION, MIN_SECOND_PERSON_FRACTION, consistent_tracks, motion_extent, second_tracks, track_subjects,
//! };
//! use gcpose::layout::Layout;
//! use gcpose::rigs::spec::RigSpec;
//! use gcpose::synth::capture::{CaptureOptions, capture, openpose_person};
//! use gcpose::synth::noise::NoiseOptions;
//!
//! let noise = NoiseOptions { sigma_px: 1.0, second_person: true, second_person_time_shift: 10, ..NoiseOptions::ideal() };
//! let cap = capture(&CaptureOptions {
//!     rig: RigSpec::Ring(4),
//!     motion: "data/mocap/cmu/01_01_first360.bvh".into(),
//!     unit: gcpose::motion::CMU_UNIT_METRES,
//!     layout: Layout::Body25b,
//!     frames: 40,
//!     fps: Some(30.0),
//!     noise,
//!     seed: 1,
//!     k1: None,
//!     k2: None,
//!     time_offsets: None,
//! })?;
//! let mut det = cap.subject_detections(Layout::Body25b);
//! det.frames.truncate(30);
//! det.cameras.iter_mut().for_each(|c| c.frames.truncate(30));
//! for (f, people) in det.cameras[3].frames.iter_mut().enumerate() {
//!     people[0].keypoints.iter_mut().for_each(|k| k.confidence *= 0.9);
//!     people.insert(0, openpose_person(cap.views[f][3].second_person.as_ref().expect("asked for")));
//! }
//!
//! // No track moves by more than MAX_JUMP_FRACTION of the image diagonal between frames.
//! let diag: Vec<f64> = vec![1920f64.hypot(1080.0); 4];
//! let first = track_subjects(&det, &diag, 0.3);
//! assert!(first[3].iter().all(|s| *s == Some(0)) && first[0].iter().all(|s| *s == Some(0)));
//! // Camera 3 holds a second person in every frame, well above MIN_SECOND_PERSON_FRACTION.
//! let second = second_tracks(&det, &first, 0.3);
//! assert!(second[0].is_none() && second[3].as_ref().is_some_and(|t| t.iter().all(|s| *s == Some(1))));
//! let (subjects, chosen) = consistent_tracks(&det, &first, &second, &|_, _| 3.0, 0.3, 20, 1);
//! assert_eq!(chosen, [0, 0, 0, 1]);
//! assert!(subjects[3].iter().all(|s| *s == Some(1)));
//! // The subject moves; the same detections frozen at the first frame do not.
//! assert!(motion_extent(&det, &subjects, 0.3).iter().all(|m| *m > 1.0));
//! let mut still = det.clone();
//! still.cameras.iter_mut().for_each(|c| { let first = c.frames[0].clone(); c.frames.iter_mut().for_each(|f| *f = first.clone()) });
//! assert!(motion_extent(&still, &subjects, 0.3).iter().all(|m| *m < 1e-9));
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::pairwise::{correspondences, estimate_pair};
use crate::io::openpose::{Detections, Person, most_confident};
use nalgebra::Vector2;

/// A tracked person may move at most this fraction of the image diagonal between consecutive
/// frames; farther, the track is lost and restarts from the most confident person.
///
/// Example: [the module's](crate::calibrate::subject#example).
pub const MAX_JUMP_FRACTION: f64 = 0.15;

fn centroid(p: &Person, threshold: f64) -> Option<Vector2<f64>> {
    let pts: Vec<Vector2<f64>> = p
        .keypoints
        .iter()
        .filter(|k| k.is_confident(threshold))
        .map(|k| k.pixel())
        .collect();
    (!pts.is_empty()).then(|| pts.iter().sum::<Vector2<f64>>() / pts.len() as f64)
}

/// `out[camera][frame]`: the index of the tracked subject in `detections.cameras[c].frames[f]`.
/// Per camera, the track starts at the most confident person of the first frame that has one;
/// each next frame takes the person whose confident-keypoint centroid is nearest to the
/// previous subject's, unless it moved more than [`MAX_JUMP_FRACTION`] of the image diagonal,
/// in which case the most confident person restarts the track. `diagonals[c]` is camera `c`'s
/// image diagonal in px.
///
/// Example: [the module's](crate::calibrate::subject#example).
pub fn track_subjects(
    detections: &Detections,
    diagonals: &[f64],
    threshold: f64,
) -> Vec<Vec<Option<usize>>> {
    detections
        .cameras
        .iter()
        .zip(diagonals)
        .map(|(cam, &diag)| {
            let mut prev: Option<Vector2<f64>> = None;
            cam.frames
                .iter()
                .map(|people| {
                    let nearest = prev.and_then(|p| {
                        people
                            .iter()
                            .enumerate()
                            .filter_map(|(i, q)| Some((i, (centroid(q, threshold)? - p).norm())))
                            .min_by(|a, b| a.1.total_cmp(&b.1))
                            .filter(|(_, d)| *d <= MAX_JUMP_FRACTION * diag)
                            .map(|(i, _)| i)
                    });
                    let pick = nearest.or_else(|| most_confident(people, threshold));
                    if let Some(i) = pick {
                        prev = centroid(&people[i], threshold).or(prev);
                    }
                    pick
                })
                .collect()
        })
        .collect()
}

/// How much the subject moves: per camera, the median over keypoints of the RMS distance of
/// the keypoint's confident detections from their mean position, px. A static person gives
/// only as many distinct correspondences as the layout has keypoints.
///
/// Example: [the module's](crate::calibrate::subject#example).
pub fn motion_extent(
    detections: &Detections,
    subjects: &[Vec<Option<usize>>],
    threshold: f64,
) -> Vec<f64> {
    detections
        .cameras
        .iter()
        .zip(subjects)
        .map(|(cam, subj)| {
            let mut spreads: Vec<f64> = (0..detections.num_keypoints)
                .filter_map(|j| {
                    let pts: Vec<Vector2<f64>> = cam
                        .frames
                        .iter()
                        .zip(subj)
                        .filter_map(|(people, s)| {
                            let k = &people[(*s)?].keypoints[j];
                            k.is_confident(threshold).then(|| k.pixel())
                        })
                        .collect();
                    if pts.len() < 2 {
                        return None;
                    }
                    let mean = pts.iter().sum::<Vector2<f64>>() / pts.len() as f64;
                    Some(
                        (pts.iter().map(|p| (p - mean).norm_squared()).sum::<f64>()
                            / pts.len() as f64)
                            .sqrt(),
                    )
                })
                .collect();
            spreads.sort_by(f64::total_cmp);
            spreads.get(spreads.len() / 2).copied().unwrap_or(0.0)
        })
        .collect()
}

/// A camera's second track is considered when a second person is there in at least this
/// fraction of its frames.
///
/// Example: [the module's](crate::calibrate::subject#example).
pub const MIN_SECOND_PERSON_FRACTION: f64 = 0.1;

/// Per camera, a second track when a second person is there often enough
/// ([`MIN_SECOND_PERSON_FRACTION`]): in every frame with two or more people, the person
/// nearest to the track's previous position among those that `first` did not take (the
/// second most confident where the track has no position yet). `None` for a camera that
/// holds one person.
///
/// Example: [the module's](crate::calibrate::subject#example).
pub fn second_tracks(
    detections: &Detections,
    first: &[Vec<Option<usize>>],
    threshold: f64,
) -> Vec<Option<Vec<Option<usize>>>> {
    detections
        .cameras
        .iter()
        .zip(first)
        .map(|(cam, first)| {
            let crowded = cam.frames.iter().filter(|p| p.len() >= 2).count();
            if (crowded as f64) < MIN_SECOND_PERSON_FRACTION * cam.frames.len().max(1) as f64 {
                return None;
            }
            let mut prev: Option<Vector2<f64>> = None;
            Some(
                cam.frames
                    .iter()
                    .zip(first)
                    .map(|(people, taken)| {
                        let others = people
                            .iter()
                            .enumerate()
                            .filter(|(i, _)| Some(*i) != *taken)
                            .filter_map(|(i, q)| Some((i, centroid(q, threshold)?)));
                        let pick = match prev {
                            Some(p) => {
                                others.min_by(|a, b| (a.1 - p).norm().total_cmp(&(b.1 - p).norm()))
                            }
                            None => others.max_by(|a, b| {
                                confidence(&people[a.0]).total_cmp(&confidence(&people[b.0]))
                            }),
                        };
                        pick.map(|(i, c)| {
                            prev = Some(c);
                            i
                        })
                    })
                    .collect(),
            )
        })
        .collect()
}

fn confidence(p: &Person) -> f64 {
    p.keypoints.iter().map(|k| k.confidence).sum()
}

/// Chooses, per camera, between its first track and its second ([`second_tracks`]) so that
/// the subject is the same person in every view: each pair of cameras scores each pair of
/// tracks by the RANSAC inliers of the fundamental matrix on their pooled correspondences
/// (`threshold_px` per pair, at least `min_corr` correspondences), and the choice with the
/// highest total score over all pairs wins (every choice tried up to 256 of them, else
/// coordinate ascent from the first tracks). Returns the subjects and, per camera, the track
/// chosen (0 the first, 1 the second).
///
/// It cannot tell a second person who makes the subject's motion at the same instant: that
/// person is the subject moved rigidly by some `d`, and camera `c`'s view of it is the view of
/// the subject from camera `c` moved by `-d`, which fits an epipolar geometry as well. The
/// synthetic second person ([`crate::synth::noise::second_person_joints`]) is therefore never
/// at the subject's instant.
///
/// Example: [the module's](crate::calibrate::subject#example).
pub fn consistent_tracks(
    detections: &Detections,
    first: &[Vec<Option<usize>>],
    second: &[Option<Vec<Option<usize>>>],
    threshold_px: &dyn Fn(usize, usize) -> f64,
    threshold: f64,
    min_corr: usize,
    seed: u64,
) -> (Vec<Vec<Option<usize>>>, Vec<usize>) {
    let n = first.len();
    let options: Vec<Vec<&Vec<Option<usize>>>> = (0..n)
        .map(|c| {
            std::iter::once(&first[c])
                .chain(second[c].as_ref())
                .collect()
        })
        .collect();
    let mut choice = vec![0usize; n];
    if options.iter().all(|o| o.len() == 1) {
        return (first.to_vec(), choice);
    }
    // score[(i, j)][a][b]: inliers with track a in camera i and track b in camera j.
    let mut score = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            let mut s = vec![vec![0usize; options[j].len()]; options[i].len()];
            for (a, ta) in options[i].iter().enumerate() {
                for (b, tb) in options[j].iter().enumerate() {
                    let mut subjects = first.to_vec();
                    subjects[i] = (*ta).clone();
                    subjects[j] = (*tb).clone();
                    let corr = correspondences(detections, &subjects, i, j, threshold);
                    s[a][b] =
                        estimate_pair(i, j, &corr, threshold_px(i, j), min_corr, seed).inliers;
                }
            }
            score.push(((i, j), s));
        }
    }
    let total = |choice: &[usize]| -> usize {
        score
            .iter()
            .map(|((i, j), s)| s[choice[*i]][choice[*j]])
            .sum()
    };
    let combos: usize = options.iter().map(Vec::len).product();
    if combos <= 256 {
        let mut best = (total(&choice), choice.clone());
        for k in 1..combos {
            let (mut rest, mut c) = (k, vec![0usize; n]);
            for (cam, o) in options.iter().enumerate() {
                c[cam] = rest % o.len();
                rest /= o.len();
            }
            let t = total(&c);
            if t > best.0 {
                best = (t, c);
            }
        }
        choice = best.1;
    } else {
        loop {
            let mut improved = false;
            for cam in 0..n {
                for alt in 0..options[cam].len() {
                    let mut c = choice.clone();
                    c[cam] = alt;
                    if total(&c) > total(&choice) {
                        choice = c;
                        improved = true;
                    }
                }
            }
            if !improved {
                break;
            }
        }
    }
    let subjects = (0..n).map(|c| options[c][choice[c]].clone()).collect();
    (subjects, choice)
}

/// Stage 1: the subject per camera and frame, tracked from the most confident person
/// ([`track_subjects`]); where a camera holds a second person, the track of each camera that
/// makes the views agree ([`consistent_tracks`], `report.subject_tracks`). Errors when the
/// subject is static in every camera ([`super::pipeline::STATIC_FRACTION`],
/// `report.subject_motion_px`).
///
/// Example: [the module's](crate::calibrate::pipeline#example).
pub fn stage(
    cx: &super::pipeline::Context,
    report: &mut super::pipeline::CalibrationReport,
    steps: &mut super::timing::Steps,
) -> crate::Result<Vec<Vec<Option<usize>>>> {
    let (det, tau) = (cx.det, cx.opts.confidence);
    let mut subjects = steps.time("tracking", |_| track_subjects(det, &cx.diag, tau));
    // Several people: the subject must be the same person in every view.
    let second = second_tracks(det, &subjects, tau);
    if second.iter().any(Option::is_some) {
        let (s, chosen) = steps.time("cross-view track choice", |_| {
            consistent_tracks(
                det,
                &subjects,
                &second,
                &|i, j| cx.sampson_threshold_px(i, j),
                tau,
                cx.opts.min_correspondences,
                cx.opts.seed,
            )
        });
        subjects = s;
        report.subject_tracks = chosen;
    }
    report.subject_motion_px = motion_extent(det, &subjects, tau);
    if report
        .subject_motion_px
        .iter()
        .zip(&cx.diag)
        .all(|(m, d)| *m < super::pipeline::STATIC_FRACTION * d)
    {
        return Err(crate::Error::Degenerate(format!(
            "the subject is static: its keypoints move at most {:.1} px (RMS) over {} frames; a still pose gives only as many distinct points as the layout has keypoints, too few to calibrate cameras with unknown intrinsics. Record the person walking through the scene",
            report.subject_motion_px.iter().cloned().fold(0.0, f64::max),
            det.frames.len()
        )));
    }
    Ok(subjects)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::openpose::{CameraDetections, Keypoint};
    use std::path::PathBuf;

    /// A person of three keypoints around `(x, y)`, each of confidence `c`.
    fn person(x: f64, y: f64, c: f64) -> Person {
        Person {
            keypoints: (0..3)
                .map(|k| Keypoint {
                    x: x + 10.0 * k as f64,
                    y,
                    confidence: c,
                })
                .collect(),
        }
    }

    fn detections(cameras: Vec<Vec<Vec<Person>>>) -> Detections {
        let frames = cameras[0].len();
        Detections {
            folder: PathBuf::from("test"),
            layout: None,
            num_keypoints: 3,
            frames: (0..frames as u64).collect(),
            dropped_frames: Vec::new(),
            cameras: cameras
                .into_iter()
                .enumerate()
                .map(|(i, frames)| CameraDetections {
                    name: format!("cam{i}"),
                    folder: PathBuf::from("test"),
                    frames,
                })
                .collect(),
        }
    }

    /// The second track takes the person the first did not, follows them by position when the
    /// detector lists the two in the other order, and is absent for a camera of one person.
    #[test]
    fn the_second_track_follows_the_other_person() {
        // Camera 0: A walks right from x = 100, B stands at x = 600; from frame 3 on the
        // detector lists B first. Camera 1: A alone.
        let cam0: Vec<Vec<Person>> = (0..6)
            .map(|f| {
                let a = person(100.0 + 5.0 * f as f64, 300.0, 0.9);
                let b = person(600.0, 300.0, 0.8);
                if f < 3 { vec![a, b] } else { vec![b, a] }
            })
            .collect();
        let cam1: Vec<Vec<Person>> = (0..6).map(|_| vec![person(200.0, 200.0, 0.9)]).collect();
        let det = detections(vec![cam0, cam1]);
        let first = track_subjects(&det, &[1000.0, 1000.0], 0.3);
        assert_eq!(
            first[0],
            vec![Some(0), Some(0), Some(0), Some(1), Some(1), Some(1)]
        );
        let second = second_tracks(&det, &first, 0.3);
        assert_eq!(
            second[0].as_deref(),
            Some(&[Some(1), Some(1), Some(1), Some(0), Some(0), Some(0)][..])
        );
        assert!(second[1].is_none());
    }
}
