//! Stage 4: the initial rig, from the pairs' `F` and the focal lengths ([`super::initial_rig`]),
//! with a common field of view searched and every candidate scored by how well its rig
//! explains all views at once ([`multiview_score`]); and, when given, a candidate rig from
//! elsewhere scored the same way ([`InitializationReport`]).
//!
//! # Example
//!
//! The sparse view graph of the search, the frames that score a candidate, and the score
//! itself on the true rig and on a wrong one:
//!
//! ```
//! use gcpose::calibrate::initialization::{
//!     SCORE_FRAMES, SearchPairs, multiview_score, multiview_score_on, search_score_frames, select_pairs,
//! };
//! use gcpose::calibrate::observations::SubjectObservations;
//! use gcpose::calibrate::pairwise::PairGeometry;
//! use gcpose::nalgebra::Matrix3;
//! // `cap`, `det`: 10 frames of a synthetic capture of the Human3.6M rig, BODY_25B keypoints,
//! // 1 px of noise (hidden lines; see `calibrate`'s example).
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
//! // Five cameras, every pair estimated; pair (0, 1) failed.
//! let pair = |i: usize, j: usize, inliers: usize| PairGeometry {
//!     i, j, correspondences: 500, inliers, inlier_rms_sampson_px: 1.0,
//!     f: (inliers > 0).then(Matrix3::identity), inlier_mask: vec![], failure: None,
//! };
//! let pairs: Vec<PairGeometry> = (0..5).flat_map(|i| (i + 1..5).map(move |j| (i, j)))
//!     .map(|(i, j)| pair(i, j, if (i, j) == (0, 1) { 0 } else { 100 + 10 * i + j }))
//!     .collect();
//! let tree = select_pairs(5, &pairs, 0);
//! assert_eq!(tree.len(), 4); // a spanning tree, without the failed pair
//! assert!(!tree.contains(&0));
//! let more = select_pairs(5, &pairs, 2);
//! assert!(more.len() > 4 && tree.iter().all(|k| more.contains(k)));
//! assert_eq!(SearchPairs::default(), SearchPairs::Spanning { extras: 3 });
//! assert_eq!((search_score_frames(4), search_score_frames(16)), (SCORE_FRAMES, SCORE_FRAMES / 4));
//!
//! let view = SubjectObservations::gather(&det, &vec![vec![Some(0); 10]; 4], 0.3);
//! let good = multiview_score(&cap.rig, &view, 20.0).expect("joints in three views");
//! // Cameras 1, 2 and 3 turned by 2° about different axes.
//! let mut turned = cap.rig.clone();
//! for (c, axis) in [(1, [1.0, 0.0, 0.0]), (2, [0.0, 1.0, 0.0]), (3, [0.0, 0.0, 1.0])] {
//!     let r = gcpose::nalgebra::Rotation3::new(gcpose::nalgebra::Vector3::from(axis) * 2f64.to_radians()).into_inner();
//!     turned.cameras[c].pose = gcpose::camera::Pose::from_center(r * turned.cameras[c].pose.r, &cap.rig.cameras[c].center());
//! }
//! let bad = multiview_score(&turned, &view, 20.0).expect("joints in three views");
//! assert!(good < 2.0 && bad > 2.0 * good, "{good} px against {bad} px");
//! assert!(multiview_score_on(&cap.rig, &view, 20.0, 2).expect("two frames") < 2.0);
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::intrinsics::FirstIntrinsics;
use super::observations::SubjectObservations;
use super::pairwise::{Correspondences, PairGeometry};
use super::pipeline::{CalibrationReport, Context};
use super::structure::triangulate_frame_in;
use super::timing::Steps;
use super::{InitialRigReport, initial_rig};
use crate::camera::{Camera, Intrinsics, Rig};
use crate::{Error, Result};
use rayon::prelude::*;
use serde::Serialize;

/// Which initial rig started the bundle adjustment, when another candidate was given.
///
/// Example: [the module's](crate::calibrate::pipeline#example).
#[derive(Clone, Debug, Serialize)]
pub struct InitializationReport {
    /// `classical` or the candidate's name (`ttr`).
    pub chosen: String,
    /// The classical rig's multi-view score (median reprojection px), `None` when stage 4
    /// found no classical rig.
    pub classical_score_px: Option<f64>,
    /// The candidate's score, `None` when its joints do not triangulate in three views.
    pub candidate_score_px: Option<f64>,
    /// The candidate's focal length `fx` per camera (px), whether or not it was chosen: what
    /// a learned candidate predicted, to compare with the calibrated focal lengths.
    pub candidate_focal_px: Vec<f64>,
    /// Why, in words.
    pub reason: String,
}

/// A field-of-view search whose candidates' scores (the median multi-view reprojection error)
/// all lie within this ratio of each other has not determined the field of view. On a
/// two-camera ring (`gcpose synth --rig ring:2`) they span 1.2723 to 1.2738 px (0.12%), and the
/// rig built on its pick was 15° off; on the Pose2Sim demo they span 16 to 28 px.
///
/// Example: [the module's](crate::calibrate::pipeline#example).
pub const FLAT_SEARCH_RATIO: f64 = 0.02;

/// The field-of-view search's candidates: this many focal lengths, `FOV_RANGE.0` to
/// `FOV_RANGE.1` times each camera's larger image side, evenly spaced in the logarithm.
///
/// Example: [the module's](crate::calibrate::pipeline#example).
pub const FOV_STEPS: usize = 14;

/// The range of the field-of-view search, in focal lengths per larger image side.
///
/// Example: [the module's](crate::calibrate::pipeline#example).
pub const FOV_RANGE: (f64, f64) = (0.4, 2.5);

/// Which camera pairs build the field-of-view search's candidate rigs
/// ([`CalibrateOptions::search_pairs`](super::pipeline::CalibrateOptions::search_pairs)).
///
/// Example: [the module's](crate::calibrate::initialization#example).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SearchPairs {
    /// Every pair with an `F` (the exhaustive search: each candidate rig is built from all
    /// `C (C - 1) / 2` pairs).
    All,
    /// The pairs of [`select_pairs`]: a spanning tree of the view graph of the most inliers,
    /// plus each camera's `extras` pairs of the most inliers. The search picks the field of
    /// view on them, and the chosen candidate's rig is then built once more from every pair
    /// (the one of the lower [`multiview_score`] is kept). The candidates are scored on
    /// [`search_score_frames`] frames. On a rig of up to `extras + 1` cameras (and at most
    /// four) every pair is selected on every scored frame, and the search is the exhaustive
    /// one.
    Spanning {
        /// Pairs kept per camera beyond the spanning tree. Default 3.
        extras: usize,
    },
}

impl Default for SearchPairs {
    fn default() -> Self {
        Self::Spanning { extras: 3 }
    }
}

/// The pairs (indices into `pairs`, ascending) of a well-connected sparse view graph over `n`
/// cameras: a maximum spanning forest of the usable pairs (with an `F`) weighted by their
/// RANSAC inliers (Kruskal; ties by index), plus usable pairs in order of inliers until every
/// camera has `extras` (or all of its own). The selection connects whatever the usable pairs
/// connect; the rotation averaging still sees loops around every camera, and a pair with few
/// common keypoints (a narrow overlap, a poorly conditioned `F`) is left out unless it is
/// needed to connect a camera.
///
/// Example: [the module's](crate::calibrate::initialization#example).
pub fn select_pairs(n: usize, pairs: &[PairGeometry], extras: usize) -> Vec<usize> {
    let mut order: Vec<usize> = (0..pairs.len())
        .filter(|&k| pairs[k].f.is_some() && pairs[k].i < n && pairs[k].j < n)
        .collect();
    order.sort_by(|&a, &b| pairs[b].inliers.cmp(&pairs[a].inliers).then(a.cmp(&b)));
    let mut keep = vec![false; pairs.len()];
    // Kruskal with a union-find of path halving.
    let mut parent: Vec<usize> = (0..n).collect();
    let find = |parent: &mut Vec<usize>, mut x: usize| {
        while parent[x] != x {
            parent[x] = parent[parent[x]];
            x = parent[x];
        }
        x
    };
    for &k in &order {
        let (a, b) = (find(&mut parent, pairs[k].i), find(&mut parent, pairs[k].j));
        if a != b {
            parent[a] = b;
            keep[k] = true;
        }
    }
    let mut taken = vec![0usize; n];
    for &k in &order {
        let (i, j) = (pairs[k].i, pairs[k].j);
        if taken[i] < extras || taken[j] < extras {
            keep[k] = true;
        }
        if keep[k] {
            taken[i] += 1;
            taken[j] += 1;
        }
    }
    (0..pairs.len()).filter(|&k| keep[k]).collect()
}

/// At most this many frames, evenly spaced, score a candidate rig of the field-of-view search
/// ([`multiview_score`]): a median over 300 frames of 17 to 25 joints seen by three or more
/// cameras is one over thousands of observations, and a long take (2700 frames) then costs
/// no more to score than a short one.
///
/// Example: [the module's](crate::calibrate::initialization#example).
pub const SCORE_FRAMES: usize = 300;

/// How well a rig explains all views at once: the median reprojection error (px) of the
/// joints that three or more cameras see (both cameras of a stereo pair), triangulated
/// robustly, over at most [`SCORE_FRAMES`] evenly spaced frames (`None` without such joints).
///
/// Example: [the module's](crate::calibrate::initialization#example).
pub fn multiview_score(rig: &Rig, view: &SubjectObservations, thr: f64) -> Option<f64> {
    multiview_score_on(rig, view, thr, SCORE_FRAMES)
}

/// The frames that score a candidate of the field-of-view search under
/// [`SearchPairs::Spanning`] on a rig of `cameras` cameras: [`SCORE_FRAMES`] up to four
/// cameras, `SCORE_FRAMES · 4 / cameras` beyond. The robust triangulation of a joint seen by
/// `C` cameras tries every pair of its views against every view, so a frame costs about `C³`;
/// fewer frames keep the observations behind the median near those of a four-camera rig
/// (75 frames of 16 views of 17 joints are some 15 000).
///
/// Example: [the module's](crate::calibrate::initialization#example).
pub fn search_score_frames(cameras: usize) -> usize {
    (SCORE_FRAMES * 4 / cameras.max(4)).max(1)
}

/// [`multiview_score`] over at most `max_frames` evenly spaced frames.
///
/// Example: [the module's](crate::calibrate::initialization#example).
pub fn multiview_score_on(
    rig: &Rig,
    view: &SubjectObservations,
    thr: f64,
    max_frames: usize,
) -> Option<f64> {
    let nf = view.num_frames();
    // Three views over-determine a joint more than two; a stereo pair has only two.
    let min_views = 3.min(rig.len());
    let frames: Vec<usize> = (0..nf)
        .step_by(nf.div_ceil(max_frames.max(1)).max(1))
        .collect();
    let mut errs: Vec<f64> = frames
        .into_par_iter()
        .flat_map_iter(|f| {
            triangulate_frame_in(rig, view, f, thr)
                .into_iter()
                .filter_map(move |(j, t)| {
                    let p = t.point?;
                    (t.views.len() >= min_views).then(|| {
                        t.views
                            .into_iter()
                            .filter_map(move |(c, inlier)| {
                                let px = view.pixel(c, f, j)?;
                                let e = (rig.cameras[c].project(&p) - px).norm();
                                Some(if inlier { e } else { e.max(thr) })
                            })
                            .collect::<Vec<_>>()
                    })
                })
                .flatten()
        })
        .collect();
    if errs.is_empty() {
        return None;
    }
    errs.sort_by(f64::total_cmp);
    Some(errs[errs.len() / 2])
}

/// Stage 4. The focal lengths from two-view geometry are fragile on human keypoints
/// (Bougnoux's formula scatters by tens of percent), so unless focal lengths were given a
/// common field of view is also searched ([`FOV_STEPS`] candidates over [`FOV_RANGE`]); the
/// candidate whose rig has the lowest [`multiview_score`] wins. Errors when the search is flat
/// (the detections do not determine the field of view) or no candidate yields a rig.
///
/// Example: [the module's](crate::calibrate::pipeline#example).
pub fn stage(
    cx: &Context,
    view: &SubjectObservations,
    first: &FirstIntrinsics,
    corr: &[Correspondences],
    report: &mut CalibrationReport,
    steps: &mut Steps,
) -> Result<Rig> {
    let (n, sizes, thr0) = (cx.num_cameras(), cx.sizes(), cx.first_threshold_px());
    let centres = &first.centres;
    let search = first.given.iter().all(Option::is_none);
    let score_frames = match cx.opts.search_pairs {
        SearchPairs::Spanning { .. } if search => search_score_frames(n),
        _ => SCORE_FRAMES,
    };
    let rig_for = |scale: Option<f64>,
                   pairs: &[PairGeometry],
                   corr: &[Correspondences]|
     -> Option<(Rig, InitialRigReport, f64)> {
        let k: Vec<Intrinsics> = match scale {
            None => first.intrinsics.clone(),
            Some(s) => (0..n)
                .map(|c| {
                    Intrinsics::new(s * sizes[c][0].max(sizes[c][1]), centres[c].x, centres[c].y)
                })
                .collect(),
        };
        let (rig, rep) = initial_rig(&report.cameras, sizes, &k, pairs, corr).ok()?;
        let score = multiview_score_on(&rig, view, thr0, score_frames)?;
        Some((rig, rep, score))
    };
    // The candidates are built on the selected pairs (all of them unless the rig is large).
    let selected = match cx.opts.search_pairs {
        SearchPairs::All => None,
        SearchPairs::Spanning { extras } => {
            let keep = select_pairs(n, &report.pairs, extras);
            let usable = report.pairs.iter().filter(|g| g.f.is_some()).count();
            (search && keep.len() < usable).then(|| {
                let p: Vec<PairGeometry> = keep.iter().map(|&k| report.pairs[k].clone()).collect();
                let c: Vec<Correspondences> = keep.iter().map(|&k| corr[k].clone()).collect();
                (p, c)
            })
        }
    };
    report.focal_search_pairs = selected.as_ref().map(|(p, _)| p.len());
    steps.expect(1 + if search { FOV_STEPS } else { 0 } + usize::from(selected.is_some()));
    let rig_on = |scale: Option<f64>, all: bool| -> Option<(Rig, InitialRigReport, f64)> {
        match (&selected, all) {
            (Some((p, c)), false) => rig_for(scale, p, c),
            _ => rig_for(scale, &report.pairs, corr),
        }
    };
    let mut best = steps.time("rig from the two-view focal lengths", |s| {
        let b = rig_on(None, false).map(|b| (None, b));
        s.advance();
        b
    });
    let mut searched = Vec::new();
    if search {
        steps.time("field-of-view search", |s| {
            let (lo, hi) = FOV_RANGE;
            let scales: Vec<f64> = (0..FOV_STEPS)
                .map(|k| lo * (hi / lo).powf(k as f64 / (FOV_STEPS - 1) as f64))
                .collect();
            // The candidates are independent: as many at a time as rayon has threads, then
            // taken in order (the first of equal scores wins, as in a sequential search).
            for batch in scales.chunks(rayon::current_num_threads().max(1)) {
                let rigs: Vec<_> = batch
                    .par_iter()
                    .map(|&f| (f, rig_on(Some(f), false)))
                    .collect();
                for (f, cand) in rigs {
                    if let Some(cand) = cand {
                        searched.push([f, cand.2]);
                        if best.as_ref().is_none_or(|b| cand.2 < b.1.2) {
                            best = Some((Some(f), cand));
                        }
                    }
                    s.advance();
                }
            }
        });
    }
    // The search's pick, built once more from every pair; the better of the two is kept.
    if selected.is_some() {
        if let Some((scale, b)) = &best {
            let scale = *scale;
            let full = steps.time("rig from every pair", |s| {
                let r = rig_on(scale, true);
                s.advance();
                r
            });
            if let Some(full) = full.filter(|f| f.2 <= b.2) {
                best = Some((scale, full));
            }
        }
    }
    let mut best = best.map(|b| b.1);
    // A search whose every candidate explains the views equally has found nothing: the
    // detections do not determine the field of view (two cameras whose optical axes meet, as a
    // stereo pair aimed at one subject does, cannot; nor can a degenerate motion), and any rig
    // built on a focal length picked from it is a guess that the focal profile does not flag.
    let span = |s: &[[f64; 2]]| {
        s.iter().fold((f64::INFINITY, 0.0f64), |(a, b), s| {
            (a.min(s[1]), b.max(s[1]))
        })
    };
    let flat = searched.len() >= 3 && {
        let (lo, hi) = span(&searched);
        hi <= (1.0 + FLAT_SEARCH_RATIO) * lo
    };
    report.focal_search = searched;
    if flat {
        let (lo, hi) = span(&report.focal_search);
        return Err(Error::Degenerate(format!(
            "the detections do not determine the field of view: every focal length from {} to {} times the image side explains the views equally (median reprojection {lo:.3} to {hi:.3} px){}; give --focal-px or --intrinsics",
            FOV_RANGE.0,
            FOV_RANGE.1,
            if n == 2 {
                ": two cameras whose optical axes meet, as a stereo pair aimed at one subject, cannot determine a focal length from their epipolar geometry"
            } else {
                ""
            }
        )));
    }
    if let Some((name, cand)) = &cx.opts.initial_candidate {
        let score = steps.time("candidate rig", |_| multiview_score(cand, view, thr0));
        // Scored as the candidate is, on [`SCORE_FRAMES`] frames.
        let classical = best.as_ref().map(|b| {
            if score_frames == SCORE_FRAMES {
                b.2
            } else {
                multiview_score(&b.0, view, thr0).unwrap_or(b.2)
            }
        });
        let wins = match (score, classical) {
            (Some(s), Some(c)) => s < c,
            (Some(_), None) => true,
            (None, _) => false,
        };
        let reason = match (score, classical) {
            (Some(s), Some(c)) => format!(
                "median multi-view reprojection {s:.2} px ({name}) against {c:.2} px (classical)"
            ),
            (Some(s), None) => format!("no classical rig; {name} scores {s:.2} px"),
            (None, _) => format!("the {name} rig triangulates no joint in three views"),
        };
        report.initialization = Some(InitializationReport {
            chosen: if wins {
                name.clone()
            } else {
                "classical".into()
            },
            classical_score_px: classical,
            candidate_score_px: score,
            candidate_focal_px: cand.cameras.iter().map(|c| c.intrinsics.fx).collect(),
            reason,
        });
        if wins {
            // The candidate, named as the detections' cameras; the classical stage-4 report
            // stays as a record of what it found.
            report.initial_rig = best.take().map(|b| b.1);
            return Ok(Rig::new(
                cand.cameras
                    .iter()
                    .zip(&report.cameras)
                    .map(|(c, n)| Camera {
                        name: n.clone(),
                        ..c.clone()
                    })
                    .collect(),
            ));
        }
    }
    let Some((rig0, rig_report, _)) = best else {
        return Err(
            initial_rig(&report.cameras, sizes, &first.intrinsics, &report.pairs, corr)
                .err()
                .unwrap_or_else(|| {
                    Error::Degenerate(
                        "no focal length gave a rig whose joints triangulate in three or more views (both views of a stereo pair)"
                            .into(),
                    )
                }),
        );
    };
    if !rig_report.rotation_averaging.tight {
        report.warnings.push(format!(
            "the rotation-averaging relaxation is not tight (dual certificate λ_min = {:.2e}, gap up to {:.2e}): the relative rotations disagree",
            rig_report.rotation_averaging.certificate_min_eigenvalue,
            rig_report.rotation_averaging.duality_gap
        ));
    }
    report.initial_rig = Some(rig_report);
    Ok(rig0)
}
