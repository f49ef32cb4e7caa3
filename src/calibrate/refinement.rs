//! Stage 6: refinement by bundle adjustment in three passes, from the initial rig and the
//! inliers of the robust triangulation. The first pass refines on them; the subject is then
//! chosen again on the refined rig, left/right label swaps are repaired ([`super::swaps`]),
//! the joints triangulated again, and the second pass refines from the first's rig; the final
//! pass ([`FinalPass`]) is scaled to the noise the second measured, on every detection of the
//! subject. With `--gc` the Gröbner-basis pass follows ([`super::gc_pass`]); then the focal
//! profile ([`super::focal_profile`]), the shared-focal test ([`super::shared_focal`]) and the
//! checks of the refined rig ([`super::diagnosis::check_refined`]).
//!
//! # Example
//!
//! The passes' options follow the calibration's (the passes themselves: [the pipeline's
//! example](crate::calibrate::pipeline#example)):
//!
//! ```
//! use gcpose::calibrate::pipeline::CalibrateOptions;
//! use gcpose::calibrate::refinement::pass_options;
//! use gcpose::solve::Freedom;
//!
//! let opts = CalibrateOptions::without_body(vec![[1000.0, 1000.0]; 3]);
//! let ropts = pass_options(&opts);
//! assert_eq!(ropts.problem.intrinsics.focal, Freedom::PerCamera);
//! assert_eq!(ropts.outlier_thresholds_px, opts.outlier_thresholds_px);
//! assert_eq!(ropts.problem.reprojection.expect("on").loss, opts.loss);
//! // A known focal length is held; `--focal shared` moves one for the rig.
//! let known = CalibrateOptions { focal_px: Some(1150.0), ..opts.clone() };
//! assert_eq!(pass_options(&known).problem.intrinsics.focal, Freedom::Fixed);
//! let shared = CalibrateOptions { focal: Freedom::Shared, ..opts };
//! assert_eq!(pass_options(&shared).problem.intrinsics.focal, Freedom::Shared);
//! ```

use super::diagnosis::check_refined;
use super::focal_profile::{FocalUncertaintyFrom, focal_from_covariance, focal_profile};
use super::gc_pass::gc_pass;
use super::observations::Subject;
use super::pipeline::{CalibrateOptions, CalibrationReport, Context, FinalPass};
use super::shared_focal::shared_focal_test;
use super::structure::{InlierMask, Points, triangulate_all_in};
use super::timing::Steps;
use crate::camera::Rig;
use crate::robust::loss::Loss;
use crate::solve::{Freedom, RefineOptions, Refinement, ReprojectionOptions, refine, refine_from};
use crate::{Error, Result};
use serde::Serialize;

/// What the final refinement pass used.
///
/// Example: [the module's](crate::calibrate::pipeline#example).
#[derive(Clone, Debug, Serialize)]
pub struct FinalPassReport {
    /// The noise the second pass measured, px per axis.
    pub sigma_px: f64,
    /// Scale of its Huber loss, px.
    pub huber_px: f64,
    /// Its outlier thresholds, px.
    pub thresholds_px: Vec<f64>,
}

/// The refined rig, its joints, and what the later stages refine from.
///
/// Example: [the module's](crate::calibrate::pipeline#example).
#[derive(Clone, Debug)]
pub struct Refined {
    /// The rig of the last pass kept.
    pub rig: Rig,
    /// Its joints `[frame][keypoint]`.
    pub points: Points,
    /// The observations the last pass kept (the focal profile's and the motion pass's input).
    pub inliers: crate::solve::DetectionGrid,
    /// The options of that pass.
    pub options: RefineOptions,
}

/// The bundle adjustment's options for the first two passes from the calibration's.
///
/// Example: [the module's](crate::calibrate::pipeline#example).
pub fn pass_options(opts: &CalibrateOptions) -> RefineOptions {
    let mut ropts = RefineOptions::default();
    ropts.problem.intrinsics.focal = if opts.intrinsics.is_some() || opts.focal_px.is_some() {
        Freedom::Fixed
    } else {
        opts.focal
    };
    if opts.intrinsics.is_none() {
        ropts.problem.intrinsics.principal_point = opts.principal_point;
    }
    if opts.free_k1 && opts.intrinsics.is_none() {
        ropts.problem.intrinsics.k1 = Freedom::PerCamera;
    }
    // The radial terms' freedoms (src/calibrate/distortion.rs); `auto` frees k1 only on the
    // settled rig, in the distortion step after the final pass.
    if opts.distortion.frees_from_the_first_pass() && opts.intrinsics.is_none() {
        (ropts.problem.intrinsics.k1, ropts.problem.intrinsics.k2) = opts.distortion.freedoms();
    }
    ropts.problem.reprojection = Some(ReprojectionOptions {
        loss: opts.loss,
        ..ReprojectionOptions::default()
    });
    if let Some(b) = opts.body.as_ref().filter(|_| opts.bone_length) {
        // σ is 2% of each bone's length: the residual is relative, so the reconstruction's
        // arbitrary units before the world-frame step do not matter.
        ropts.problem.bone_length = Some(b.bone_length_family());
    }
    ropts.outlier_thresholds_px = opts.outlier_thresholds_px.clone();
    ropts.min_confidence = opts.confidence;
    ropts
}

/// With one focal length for every camera (one field of view where the image sizes differ):
/// every camera of `rig` starts at the median field of view.
fn share_focal(rig: &mut Rig, sizes: &[[f64; 2]]) {
    let mut fov: Vec<f64> = rig
        .cameras
        .iter()
        .zip(sizes)
        .map(|(c, s)| c.intrinsics.fx / s[0].max(s[1]))
        .collect();
    if let Some(m) = crate::check::median(&mut fov) {
        for (c, s) in rig.cameras.iter_mut().zip(sizes) {
            let f = m * s[0].max(s[1]);
            c.intrinsics.fx = f;
            c.intrinsics.fy = f;
        }
    }
}

/// The final pass ([`FinalPass`]) from the second pass `refined` on `every` detection of the
/// subject: `σ̂` is the median over cameras of the second pass's median reprojection error,
/// over 1.1774. `None` when no camera has a median. With `warm`, its joints start at the
/// second pass's ([`refine_from`]), not at their triangulation on its rig.
fn final_pass(
    refined: &Refinement,
    every: &crate::solve::DetectionGrid,
    ropts: &RefineOptions,
    fp: &FinalPass,
    warm: bool,
) -> Option<Result<(Refinement, RefineOptions, FinalPassReport)>> {
    let mut medians: Vec<f64> = refined
        .report
        .cameras
        .iter()
        .filter_map(|c| c.median_px)
        .collect();
    medians.sort_by(f64::total_cmp);
    let &m = medians.get(medians.len() / 2)?;
    // The median of the norm of a 2D isotropic Gaussian error is 1.1774 σ.
    let sigma = (m / 1.1774).max(0.1);
    let mut fopts = ropts.clone();
    fopts.problem.reprojection = Some(ReprojectionOptions {
        loss: Loss::Huber(fp.huber_sigmas * sigma),
        ..ReprojectionOptions::default()
    });
    fopts.outlier_thresholds_px = fp.threshold_sigmas.iter().map(|k| k * sigma).collect();
    let start = warm.then_some(refined.points.as_slice());
    Some(refine_from(&refined.rig, every, &fopts, start).map(|r| {
        let rep = FinalPassReport {
            sigma_px: sigma,
            huber_px: fp.huber_sigmas * sigma,
            thresholds_px: fopts.outlier_thresholds_px.clone(),
        };
        (r, fopts, rep)
    }))
}

/// Stage 6 from the initial rig `rig0` and the inliers of stage 5 (see the module
/// documentation). Reports into `report` (`swaps`, `structure`, `final_pass`, `gc_pass`,
/// `focal_uncertainty`, `shared_focal_test`, `refinement`); errors when the first pass fails,
/// the shared-focal test refuses one focal length, or [`check_refined`] finds the rig's
/// intrinsics undetermined.
///
/// Example: [the module's](crate::calibrate::pipeline#example).
pub fn stage(
    cx: &Context,
    mut rig0: Rig,
    subject: &mut Subject,
    inliers: &InlierMask,
    report: &mut CalibrationReport,
    steps: &mut Steps,
) -> Result<Refined> {
    let (opts, det, tau, thr0) = (cx.opts, cx.det, cx.opts.confidence, cx.first_threshold_px());
    let mut ropts = pass_options(opts);
    // Issue 15 (`--sync subframe`): the cameras' continuous time offsets, estimated from the
    // final pass on, each later pass starting from the last one's (src/calibrate/sync.rs).
    let offsets = super::sync::bundle_offsets(report);
    if ropts.problem.intrinsics.focal == Freedom::Shared {
        share_focal(&mut rig0, cx.sizes());
    }
    let profiled = opts.focal_uncertainty && opts.intrinsics.is_none() && opts.focal_px.is_none();
    // Three passes, then the focal profile's solves.
    steps.expect(3);
    let detections = subject.view.to_refine_input(Some(inliers));
    let mut refined = steps.time("pass 1", |s| {
        let r = refine(&rig0, &detections, &ropts);
        s.advance();
        r
    })?;
    // Second pass: the first rig's inlier sets were chosen on a rough geometry; choose them
    // again on the refined rig (subjects too), repair left/right label swaps against the
    // refined joints, and refine once more from it.
    steps.time("cross-view subject choice", |_| {
        subject.reselect(&refined.rig, det, tau)
    });
    if let Some(b) = &opts.body {
        let median = refined
            .report
            .cameras
            .iter()
            .filter_map(|c| c.median_px)
            .fold(0.0, f64::max);
        report.swaps = Some(steps.time("swap repair", |_| {
            super::swaps::repair_swaps(
                &refined.rig,
                &mut subject.view,
                &refined.points,
                &b.left_right,
                2.0 * median,
            )
        }));
    }
    let (_, inliers, structure) = steps.time("triangulation", |_| {
        triangulate_all_in(&refined.rig, &subject.view, thr0)
    });
    report.structure = Some(structure);
    let detections = subject.view.to_refine_input(Some(&inliers));
    match steps.time("pass 2", |s| {
        let r = refine(&refined.rig, &detections, &ropts);
        s.advance();
        r
    }) {
        Ok(r) => refined = r,
        Err(e) => report.warnings.push(format!(
            "second refinement pass failed, keeping the first: {e}"
        )),
    }
    drop(detections);
    ropts.problem.time_offsets = offsets;
    // Final pass: the robust loss and the shrinking outlier thresholds scaled to the noise
    // the second pass measured, on every detection of the subject (the rounds choose the
    // inliers again, so the gate of the rough robust triangulation no longer binds).
    let mut profile_detections = refined.inliers.clone();
    let mut profile_opts = ropts.clone();
    // Every confident detection of the subject, for the final and the Gröbner-basis passes.
    let every = subject.view.to_refine_input(None);
    if let Some(fp) = &opts.final_pass {
        let pass = steps.time("final pass", |s| {
            let r = final_pass(&refined, &every, &ropts, fp, opts.warm_start);
            s.advance();
            r
        });
        match pass {
            Some(Ok((r, fopts, rep))) => {
                report.final_pass = Some(rep);
                profile_detections = r.inliers.clone();
                profile_opts = fopts;
                super::sync::carry(&mut profile_opts, &r);
                refined = r;
            }
            Some(Err(e)) => report.warnings.push(format!(
                "final refinement pass failed, keeping the second: {e}"
            )),
            None => {}
        }
    }
    // Keep only the radial terms the data determine (`none`: probe the undistorted lens).
    if opts.intrinsics.is_none() {
        let (rep, held, warnings) = steps.time("distortion", |_| {
            super::distortion::settle(opts.distortion, &refined, &every, &profile_opts)
        });
        if let Some(r) = held {
            profile_detections = r.inliers.clone();
            profile_opts.problem.intrinsics.k1 = Freedom::Fixed;
            super::sync::carry(&mut profile_opts, &r);
            refined = r;
        }
        report.warnings.extend(warnings);
        report.distortion = Some(rep);
    }
    if let Some(gc) = &opts.gc {
        steps.note("Gröbner-basis pass: the last pass with the GC families");
        let pass = steps.time("Gröbner-basis pass", |_| {
            gc_pass(&refined, &every, &subject.view, &profile_opts, gc)
        });
        match pass {
            Ok((gp, kept)) => {
                if let Some((r, gopts)) = kept {
                    profile_detections = r.inliers.clone();
                    profile_opts = gopts;
                    super::sync::carry(&mut profile_opts, &r);
                    refined = r;
                } else {
                    report.warnings.push(format!(
                        "the Gröbner-basis families drove the rig away from the detections (median reprojection {:.2} -> {:.2} px, joints' observations {} -> {}): their pass was rejected, the rig is the reprojection-only one",
                        gp.median_px[0].unwrap_or(f64::NAN),
                        gp.median_px[1].unwrap_or(f64::NAN),
                        gp.observations[0],
                        gp.observations[1],
                    ));
                }
                report.gc_pass = Some(gp);
            }
            Err(e) => report.warnings.push(format!(
                "the Gröbner-basis pass failed, keeping the reprojection-only rig: {e}"
            )),
        }
    }
    drop(every);
    if profiled && opts.focal_uncertainty_from == FocalUncertaintyFrom::Covariance {
        report.focal_uncertainty = steps.time("focal covariance", |_| {
            focal_from_covariance(&refined.rig, refined.report.uncertainty.as_ref())
        });
    } else if profiled {
        steps.note("focal uncertainty: profile of the bundle-adjustment cost");
        let solves = if ropts.problem.intrinsics.focal == Freedom::Shared {
            3
        } else {
            1 + 2 * refined.rig.len()
        };
        steps.expect(solves);
        report.focal_uncertainty = steps.time("focal profile", |s| {
            let start = opts.warm_start.then_some(refined.points.as_slice());
            focal_profile(
                &refined.rig,
                &profile_detections,
                &profile_opts,
                start,
                &mut |k| {
                    for _ in 0..k {
                        s.advance();
                    }
                },
            )
        });
    }
    if ropts.problem.intrinsics.focal == Freedom::Shared {
        steps.note("one focal length: tested against one per camera");
        let test = steps.time("shared-focal test", |_| {
            shared_focal_test(&refined.rig, &profile_detections, &profile_opts)
        });
        // Cameras of image sizes more than SHARED_FOCAL_MAX_START_SPREAD apart start at one
        // field of view, not one focal length, and keep their difference in pixels.
        report.shared_focal_test = test.unwrap_or_else(|e| {
            report.warnings.push(format!(
                "--focal shared on cameras of different image sizes: {e}; the test was left out"
            ));
            None
        });
        if let Some(t) = &report.shared_focal_test {
            let what = format!(
                "--focal shared: fitted one per camera, the focal lengths spread {:.0}% apart ({}) and the fit improves far beyond chance (likelihood ratio {:.0} against {:.0} at p = 0.001)",
                t.spread_pct,
                t.free_focal_px
                    .iter()
                    .map(|f| format!("{f:.0}"))
                    .collect::<Vec<_>>()
                    .join(", "),
                t.statistic,
                t.critical
            );
            match t.verdict.as_str() {
                "refused" => {
                    return Err(Error::Degenerate(format!(
                        "{what}: the cameras do not share one focal length, and forcing one bends the rig; run with --focal per-camera"
                    )));
                }
                "warned" => report.warnings.push(format!(
                    "{what}: the cameras may not share one focal length; compare with --focal per-camera"
                )),
                _ => {}
            }
        }
    }
    super::sync::settle(report, &refined);
    let Refinement {
        rig,
        points,
        report: refine_report,
        ..
    } = refined;
    report.refinement = Some(refine_report);
    steps.time("checks", |_| {
        check_refined(&rig, opts, det.frames.len(), report)
    })?;
    Ok(Refined {
        rig,
        points,
        inliers: profile_detections,
        options: profile_opts,
    })
}
