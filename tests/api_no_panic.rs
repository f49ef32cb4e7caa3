//! Issue 13, section 1: no public entry point panics on input built in code. Property tests
//! drive `calibrate`, `check`, `refine`, the triangulators, the point refinement and the
//! fundamental-matrix RANSAC with ragged, empty, non-finite and mismatched inputs; each
//! asserts that the call returns (no panic, caught by `catch_unwind`) and that it returns an
//! `Err` where the input is invalid. The GB residuals (camera-level, normalized and the
//! rig-level means) get the same: the same camera twice, NaN cameras and pixels, ragged and
//! mismatched lists. Three deterministic tests reproduce the three panics the
//! issue reports and assert the error names the camera, person or field.

use gcpose::calibrate::pipeline::{CalibrateOptions, calibrate};
use gcpose::calibrate::validate::validate_input;
use gcpose::calibrate::world_frame::BodyModel;
use gcpose::camera::{Camera, Rig};
use gcpose::check::{CheckOptions, check};
use gcpose::gc::bilinear::Gb2;
use gcpose::gc::calibrated::{PixelGb2, PixelGb3, PixelGb4};
use gcpose::gc::corrector::mean_gb_losses;
use gcpose::gc::quadrilinear::Gb4;
use gcpose::gc::trilinear::Gb3;
use gcpose::gc::view::NormalizedCamera;
use gcpose::io::openpose::{CameraDetections, Detections, Keypoint, Person};
use gcpose::layout::Layout;
use gcpose::nalgebra::{Matrix3x4, Vector2, Vector3};
use gcpose::robust::fundamental::estimate_fundamental;
use gcpose::robust::ransac::RansacOptions;
use gcpose::solve::{RefineOptions, refine};
use gcpose::triangulation::algebraic::triangulate_weighted;
use gcpose::triangulation::dlt::triangulate_dlt;
use gcpose::triangulation::refine::{PointRefineOptions, refine_point};
use gcpose::triangulation::robust::{RobustOptions, triangulate_robust};
use proptest::prelude::*;
use std::panic::{AssertUnwindSafe, catch_unwind};

/// Runs `f`, failing the test with the panic's message if it panics.
fn no_panic<T>(what: &str, f: impl FnOnce() -> T) -> T {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(v) => v,
        Err(e) => {
            let msg = e
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            panic!("{what} panicked: {msg}");
        }
    }
}

/// A coordinate: mostly ordinary pixels, sometimes not finite.
fn coord() -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => 0.0..1000.0f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
    ]
}

/// A confidence: mostly in [0, 1], sometimes negative (a missing keypoint) or NaN.
fn confidence() -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => 0.0..1.0f64,
        1 => Just(-1.0),
        1 => Just(f64::NAN),
    ]
}

fn keypoint() -> impl Strategy<Value = Keypoint> {
    (coord(), coord(), confidence()).prop_map(|(x, y, confidence)| Keypoint { x, y, confidence })
}

fn layout() -> impl Strategy<Value = Option<Layout>> {
    prop_oneof![
        Just(None),
        Just(Some(Layout::H36m17)),
        Just(Some(Layout::Coco17)),
        Just(Some(Layout::Body25b))
    ]
}

/// Detections of up to 3 cameras and 3 frames, each camera with its own frame count and each
/// person with its own keypoint count (ragged), against a declared keypoint count and layout.
fn detections() -> impl Strategy<Value = Detections> {
    (0usize..4, 0usize..4, 0usize..26, layout()).prop_flat_map(|(nc, nf, nk, layout)| {
        let person = (prop_oneof![4 => Just(nk), 1 => 0usize..26])
            .prop_flat_map(|n| prop::collection::vec(keypoint(), n))
            .prop_map(|keypoints| Person { keypoints });
        let frame = prop::collection::vec(person, 0..3);
        let camera = (prop_oneof![4 => Just(nf), 1 => 0usize..4])
            .prop_flat_map(move |f| prop::collection::vec(frame.clone(), f));
        prop::collection::vec(camera, nc).prop_map(move |cams| Detections {
            folder: "in-memory".into(),
            layout,
            num_keypoints: nk,
            frames: (0..nf as u64).collect(),
            dropped_frames: Vec::new(),
            cameras: cams
                .into_iter()
                .enumerate()
                .map(|(c, frames)| CameraDetections {
                    name: format!("cam{c}"),
                    folder: format!("cam{c}").into(),
                    frames,
                })
                .collect(),
        })
    })
}

/// Whether `det` breaks a shape rule that every entry point relies on.
fn ragged(det: &Detections) -> bool {
    det.layout
        .is_some_and(|l| l.num_keypoints() != det.num_keypoints)
        || det.cameras.iter().any(|c| {
            c.frames.len() != det.frames.len()
                || c.frames.iter().flatten().any(|p| {
                    p.keypoints.len() != det.num_keypoints
                        || p.keypoints.iter().any(|k| {
                            !k.confidence.is_finite()
                                || (k.confidence > 0.0 && !(k.x.is_finite() && k.y.is_finite()))
                        })
                })
        })
}

fn lens() -> gcpose::rigs::Lens {
    gcpose::rigs::Lens {
        image_size: [1000.0, 1000.0],
        focal_px: 1150.0,
    }
}

fn ring(n: usize) -> Rig {
    gcpose::rigs::ring(n.max(1), 5.0, 1.5, &Vector3::new(0.0, 0.0, 1.0), &lens())
        .expect("valid ring")
}

/// Two cameras, one frame, one person of `nk` keypoints each: well formed.
fn two_cameras(nk: usize) -> Detections {
    two_cameras_in(Some(Layout::H36m17), nk)
}

/// [`two_cameras`] in `layout` (`None`: detections that name no layout).
fn two_cameras_in(layout: Option<Layout>, nk: usize) -> Detections {
    let person = Person {
        keypoints: (0..nk)
            .map(|j| Keypoint {
                x: 100.0 + 10.0 * j as f64,
                y: 200.0 + 5.0 * j as f64,
                confidence: 0.9,
            })
            .collect(),
    };
    Detections {
        folder: "in-memory".into(),
        layout,
        num_keypoints: nk,
        frames: vec![0, 1],
        dropped_frames: Vec::new(),
        cameras: (0..2)
            .map(|c| CameraDetections {
                name: format!("cam{c}"),
                folder: format!("cam{c}").into(),
                frames: vec![vec![person.clone()]; 2],
            })
            .collect(),
    }
}

#[test]
fn calibrate_refuses_a_camera_with_fewer_frames() {
    let mut det = two_cameras(17);
    det.cameras[1].frames.pop();
    let opts = CalibrateOptions::for_layout(Layout::H36m17, vec![[1000.0, 1000.0]; 2]);
    let e = no_panic("calibrate", || calibrate(&det, &opts)).expect_err("ragged frames");
    let msg = e.to_string();
    assert!(msg.contains("cam1") && msg.contains("1 frames"), "{msg}");
}

#[test]
fn calibrate_refuses_a_person_with_fewer_keypoints_than_the_layout() {
    let mut det = two_cameras(17);
    det.cameras[0].frames[1][0].keypoints.truncate(12);
    let opts = CalibrateOptions::for_layout(Layout::H36m17, vec![[1000.0, 1000.0]; 2]);
    let e = no_panic("calibrate", || calibrate(&det, &opts)).expect_err("short person");
    let msg = e.to_string();
    assert!(
        msg.contains("cam0") && msg.contains("person 0") && msg.contains("12 keypoints"),
        "{msg}"
    );
}

#[test]
fn calibrate_refuses_a_body_model_of_another_layout() {
    let det = two_cameras(17);
    let mut opts = CalibrateOptions::for_layout(Layout::H36m17, vec![[1000.0, 1000.0]; 2]);
    opts.body = BodyModel::for_layout(Layout::Body25b, None);
    let e = no_panic("calibrate", || calibrate(&det, &opts)).expect_err("wrong body");
    let msg = e.to_string();
    assert!(
        msg.contains("layout body25b") && msg.contains("layout h36m17"),
        "{msg}"
    );
    // The failure is a std::error::Error whose source is the crate's error.
    let source = std::error::Error::source(&*e).expect("a source");
    assert!(source.to_string().contains("layout h36m17"));
}

/// A COCO-17 body model's indices all lie inside BODY_25B's 25 keypoints (BODY_25B begins
/// in COCO-17's order), and BODY_25 and BODY_25B both have 25: only the layouts tell these
/// mismatches apart, and each is refused naming both (or, where the detections name no layout,
/// the model's layout and both keypoint counts); the detections' own layout passes.
#[test]
fn validate_input_refuses_a_body_model_of_another_layout_naming_both() {
    let opts = |l: Layout| CalibrateOptions::for_layout(l, vec![[1000.0, 1000.0]; 2]);
    let coco = BodyModel::for_layout(Layout::Coco17, None).expect("shoulders");
    let highest = coco.bones.iter().map(|b| b.0.max(b.1)).max();
    assert!(highest.is_some_and(|k| k < 25), "{highest:?}");
    for (detections, model, named) in [
        (
            Some(Layout::Body25b),
            Layout::Coco17,
            ["layout coco17", "in layout body25b"],
        ),
        (
            Some(Layout::Body25),
            Layout::Body25b,
            ["layout body25b", "in layout body25 "],
        ),
        (
            None,
            Layout::Coco17,
            ["layout coco17 (17 keypoints)", "have 25 keypoints"],
        ),
    ] {
        let det = two_cameras_in(detections, 25);
        let e = validate_input(&det, &opts(model))
            .expect_err("another layout")
            .to_string();
        assert!(named.iter().all(|n| e.contains(n)), "{e}");
        let own = detections.unwrap_or(Layout::Body25b);
        validate_input(&det, &opts(own)).expect("the detections' own layout");
    }
}

#[test]
fn for_layout_sets_the_body_model_that_without_body_leaves_out() {
    let sizes = vec![[1088.0, 1920.0]; 4];
    assert!(CalibrateOptions::without_body(sizes.clone()).body.is_none());
    let opts = CalibrateOptions::for_layout(Layout::Body25b, sizes);
    let body = opts.body.expect("a body model");
    assert_eq!(
        body.bones,
        BodyModel::for_layout(Layout::Body25b, None)
            .expect("body25b")
            .bones
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    #[test]
    fn calibrate_never_panics(
        det in detections(),
        sizes in prop::collection::vec(prop_oneof![4 => Just([1000.0, 1000.0]), 1 => Just([f64::NAN, 1.0])], 0..4),
        body in layout(),
    ) {
        let mut opts = CalibrateOptions::without_body(sizes.clone());
        opts.body = body.and_then(|l| BodyModel::for_layout(l, None));
        opts.focal_uncertainty = false;
        let out = no_panic("calibrate", || calibrate(&det, &opts));
        let bad_body = opts.body.as_ref().is_some_and(|b| {
            b.bones.iter().any(|&(a, c, _)| a.max(c) >= det.num_keypoints)
                || det.layout.is_some_and(|l| b.layout != Some(l))
        });
        let bad_sizes = sizes.len() != det.num_cameras() || sizes.iter().any(|s| s[0].is_nan());
        if det.num_cameras() >= 2 && (ragged(&det) || bad_body || bad_sizes) {
            prop_assert!(out.is_err(), "invalid input accepted");
        }
        if let Err(e) = out {
            prop_assert!(!e.to_string().is_empty());
        }
    }

    #[test]
    fn check_never_panics(det in detections(), n in 1usize..4) {
        let rig = ring(n);
        let out = no_panic("check", || check(&rig, &det, &CheckOptions::default()));
        if ragged(&det) || rig.len() != det.num_cameras() {
            prop_assert!(out.is_err());
        }
    }

    #[test]
    fn refine_never_panics(
        grid in prop::collection::vec(
            prop::collection::vec(
                prop::collection::vec(
                    prop::option::of((coord(), coord(), confidence())),
                    0..5,
                ),
                0..4,
            ),
            0..4,
        ),
        n in 1usize..4,
    ) {
        let rig = ring(n);
        let det: gcpose::solve::DetectionGrid = grid
            .iter()
            .map(|c| {
                c.iter()
                    .map(|f| f.iter().map(|d| d.map(|(x, y, w)| (Vector2::new(x, y), w))).collect())
                    .collect()
            })
            .collect();
        let out = no_panic("refine", || refine(&rig, &det, &RefineOptions::default()));
        // Frames of different joint counts are allowed (a missing joint is `None`); cameras of
        // different frame counts are not.
        let frames = det.first().map_or(0, Vec::len);
        let shape_bad = det.len() != rig.len() || det.iter().any(|c| c.len() != frames);
        let value_bad = det.iter().flatten().flatten().flatten().any(|(p, w)| {
            !(p.x.is_finite() && p.y.is_finite() && w.is_finite())
        });
        if shape_bad || value_bad {
            prop_assert!(out.is_err());
        }
    }

    #[test]
    fn triangulators_never_panic(
        n_cams in 0usize..5,
        pixels in prop::collection::vec((coord(), coord()), 0..5),
        weights in prop::collection::vec(confidence(), 0..5),
        start in (coord(), coord(), coord()),
    ) {
        let rig = ring(n_cams);
        let cams: Vec<&Camera> = rig.cameras.iter().take(n_cams).collect();
        let ps: Vec<Matrix3x4<f64>> = cams.iter().map(|c| c.projection_matrix()).collect();
        let px: Vec<Vector2<f64>> = pixels.iter().map(|&(x, y)| Vector2::new(x, y)).collect();
        let start = Vector3::new(start.0, start.1, start.2);
        let finite = px.iter().all(|p| p.x.is_finite() && p.y.is_finite());
        let lengths_differ = px.len() != cams.len();

        let d = no_panic("triangulate_dlt", || triangulate_dlt(&ps, &px, Some(&weights)));
        if lengths_differ || weights.len() != cams.len() {
            prop_assert!(d.is_err());
        }
        let a = no_panic("triangulate_weighted", || triangulate_weighted(&cams, &px, &weights, 0.3));
        if lengths_differ || weights.len() != cams.len() {
            prop_assert!(a.is_err());
        }
        let r = no_panic("triangulate_robust", || triangulate_robust(&cams, &px, &RobustOptions::default()));
        if lengths_differ || !finite || cams.len() < 2 {
            prop_assert!(r.is_err());
        }
        let p = no_panic("refine_point", || {
            refine_point(&cams, &px, Some(&weights), &start, &PointRefineOptions::default())
        });
        if lengths_differ || weights.len() != cams.len() || !finite || !start.iter().all(|v| v.is_finite()) {
            prop_assert!(p.is_err());
        }
        if let Ok(p) = p {
            prop_assert!(p.point.iter().all(|v| v.is_finite()));
        }
    }

    #[test]
    fn fundamental_ransac_never_panics(
        x1 in prop::collection::vec((coord(), coord()), 0..24),
        x2 in prop::collection::vec((coord(), coord()), 0..24),
        threshold in prop_oneof![4 => 0.1..10.0f64, 1 => Just(f64::NAN), 1 => Just(-1.0)],
    ) {
        let v = |x: &[(f64, f64)]| -> Vec<Vector2<f64>> {
            x.iter().map(|&(a, b)| Vector2::new(a, b)).collect()
        };
        let (x1, x2) = (v(&x1), v(&x2));
        let opts = RansacOptions { threshold, max_iterations: 200, ..RansacOptions::default() };
        let out = no_panic("estimate_fundamental", || estimate_fundamental(&x1, &x2, &opts));
        let finite = x1.iter().chain(&x2).all(|p| p.x.is_finite() && p.y.is_finite());
        let positive = threshold > 0.0; // false for NaN
        if x1.len() != x2.len() || !finite || !positive || x1.len() < 7 {
            prop_assert!(out.is_err());
        }
    }
}

/// Cameras of the test ring picked by index (a repeated index is the same camera twice), the
/// `nan`-th with a NaN focal length and, when `distorted`, every one with strong radial
/// distortion.
fn picked_cameras(picks: &[usize], nan: Option<usize>, distorted: bool) -> Vec<Camera> {
    let rig = ring(4);
    picks
        .iter()
        .enumerate()
        .map(|(k, &i)| {
            let mut c = rig.cameras[i].clone();
            if distorted {
                c.distortion.k1 = -0.25;
                c.distortion.k2 = 0.1;
            }
            if nan == Some(k) {
                c.intrinsics.fx = f64::NAN;
            }
            c
        })
        .collect()
}

/// The outcome a GB constructor must give the first `k` of `picks`: `Err` for a NaN camera;
/// else `Ok` when the cameras are distinct (distinct ring cameras are generic) and
/// `Err(Degenerate)` when all `k` are one camera (the tensor vanishes; rounding leaves about
/// 1e-15, not 0). A camera repeated among others (GB-3 of `[a, b, a]`, GB-4 of `[a, b, c, b]`):
/// its tensor does not vanish, but the repeated pair has no baseline, and both the camera-level
/// residuals ([`PixelGb3`]) and the matrix-level [`Gb3`] and [`Gb4`] refuse it by the camera
/// centres.
fn check_gb<T>(
    out: &gcpose::Result<T>,
    picks: &[usize],
    nan: Option<usize>,
    k: usize,
) -> Result<(), TestCaseError> {
    let distinct = (0..k).all(|a| (0..a).all(|b| picks[a] != picks[b]));

    if nan.is_some_and(|n| n < k) {
        prop_assert!(
            out.is_err(),
            "accepted a NaN camera: picks {picks:?}, NaN {nan:?}"
        );
        return Ok(());
    }
    match out {
        Ok(_) => prop_assert!(distinct, "GB-{k} accepted a repeated camera: {picks:?}"),
        Err(e) => {
            prop_assert!(!distinct, "GB-{k} refused distinct cameras {picks:?}: {e}");
            prop_assert!(matches!(e, gcpose::Error::Degenerate(_)), "{e}");
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    /// The camera-level GB residuals (issue 13): the same camera twice and non-finite cameras
    /// are refused at construction, non-finite pixels at evaluation; nothing panics, and what
    /// is accepted gives finite residuals.
    #[test]
    fn pixel_gb_residuals_never_panic(
        picks in prop::collection::vec(0usize..4, 4),
        nan in prop::option::of(0usize..4),
        distorted in any::<bool>(),
        pixels in prop::collection::vec((coord(), coord()), 4),
    ) {
        let cams = picked_cameras(&picks, nan, distorted);
        let px: Vec<Vector2<f64>> = pixels.iter().map(|&(x, y)| Vector2::new(x, y)).collect();
        let finite = |k: usize| px[..k].iter().all(|p| p.x.is_finite() && p.y.is_finite());

        let g2 = no_panic("PixelGb2::new", || PixelGb2::new([&cams[0], &cams[1]]));
        check_gb(&g2, &picks, nan, 2)?;
        if let Ok(g) = g2 {
            let r = no_panic("residual_px", || g.residual_px([&px[0], &px[1]]));
            if !finite(2) {
                prop_assert!(r.is_err());
            }
            if let Ok(r) = r {
                prop_assert!(r.is_finite());
            }
        }
        let g3 = no_panic("PixelGb3::new", || PixelGb3::new([&cams[0], &cams[1], &cams[2]]));
        check_gb(&g3, &picks, nan, 3)?;
        if let Ok(g) = g3 {
            let r = no_panic("residuals_px", || g.residuals_px([&px[0], &px[1], &px[2]]));
            if !finite(3) {
                prop_assert!(r.is_err());
            }
            if let Ok(r) = r {
                prop_assert!(r.iter().all(|v| v.is_finite()));
            }
        }
        let g4 = no_panic("PixelGb4::new", || {
            PixelGb4::new([&cams[0], &cams[1], &cams[2], &cams[3]])
        });
        check_gb(&g4, &picks, nan, 4)?;
        if let Ok(g) = g4 {
            let r = no_panic("residuals_px", || g.residuals_px([&px[0], &px[1], &px[2], &px[3]]));
            if !finite(4) {
                prop_assert!(r.is_err());
            }
            if let Ok(r) = r {
                prop_assert!(r.iter().all(|v| v.is_finite()));
            }
        }
    }

    /// The normalized GB residuals ([`Gb2`], [`Gb3`], [`Gb4`] on `P̃ = N P`): the same camera
    /// twice (rounding leaves `||F|| ~ 1e-15`, not 0) and NaN matrices are refused, at any
    /// scale of the matrices; nothing panics.
    #[test]
    fn normalized_gb_residuals_refuse_degenerate_and_nan_cameras(
        picks in prop::collection::vec(0usize..4, 4),
        nan in prop::option::of(0usize..4),
        scales in prop::collection::vec(1e-3..1e3f64, 4),
    ) {
        let cams = picked_cameras(&picks, nan, false);
        let p: Vec<Matrix3x4<f64>> = cams
            .iter()
            .zip(&scales)
            .map(|(c, s)| NormalizedCamera::from_camera(c).expect("a valid image size").p * *s)
            .collect();
        let g2 = no_panic("Gb2::new", || Gb2::new(&p[0], &p[1]));
        check_gb(&g2, &picks, nan, 2)?;
        let g3 = no_panic("Gb3::new", || Gb3::new([&p[0], &p[1], &p[2]]));
        check_gb(&g3, &picks, nan, 3)?;
        let g4 = no_panic("Gb4::new", || Gb4::new([&p[0], &p[1], &p[2], &p[3]]));
        check_gb(&g4, &picks, nan, 4)?;
    }

    /// The rig-level GB means (`gcpose check`'s): ragged pixel lists, counts that differ, bad
    /// image sizes, NaN matrices and NaN pixels are `Err`; the same camera twice is not an
    /// error but a degenerate subset, counted and left out.
    #[test]
    fn gb_means_refuse_ragged_input(
        picks in prop::collection::vec(0usize..4, 0..5),
        nan in prop::option::of(0usize..5),
        sizes in prop::collection::vec(
            prop_oneof![6 => Just([1000.0, 1000.0]), 1 => Just([f64::NAN, 1.0]), 1 => Just([0.0, 10.0])],
            0..5,
        ),
        pixels in prop::collection::vec(
            prop::collection::vec(prop::option::of((coord(), coord())), 0..4),
            0..5,
        ),
    ) {
        let cams = picked_cameras(&picks, nan, false);
        let p: Vec<Matrix3x4<f64>> = cams.iter().map(|c| c.projection_matrix()).collect();
        let px: Vec<Vec<Option<Vector2<f64>>>> = pixels
            .iter()
            .map(|c| c.iter().map(|o| o.map(|(x, y)| Vector2::new(x, y))).collect())
            .collect();
        let out = no_panic("mean_gb_losses", || mean_gb_losses(&p, &sizes, &px));
        let counts = sizes.len() != p.len() || px.len() != p.len();
        let ragged = px.iter().any(|c| c.len() != px.first().map_or(0, Vec::len));
        let bad_size = sizes.iter().any(|s| !(s[0] > 0.0 && s[1] > 0.0 && s[0].is_finite()));
        let has_nan = nan.is_some_and(|n| n < p.len());
        let bad_pixel = px.iter().flatten().flatten().any(|x| !(x.x.is_finite() && x.y.is_finite()));
        if counts || ragged || bad_size || has_nan || bad_pixel {
            prop_assert!(out.is_err(), "accepted");
        } else {
            let m = out.expect("valid input");
            let twice = (0..picks.len()).any(|a| (0..a).any(|b| picks[a] == picks[b]));
            prop_assert_eq!(twice, m.families[0].degenerate > 0);
            for v in [m.gb2, m.gb3, m.gb4].into_iter().flatten() {
                prop_assert!(v.is_finite() && v >= 0.0);
            }
        }
    }
}
