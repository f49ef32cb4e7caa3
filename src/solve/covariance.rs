//! How well the solution determines each camera parameter: the marginal covariance of the
//! camera-side parameters at the optimum, `Σ = σ̂² S⁻¹`.
//!
//! `S = H_cc - H_cp H_pp⁻¹ H_pc` is the Schur complement of the Gauss-Newton Hessian on the
//! points, which is exactly the reduced camera system of the solver at zero damping: its
//! inverse is the camera block of `H⁻¹`, so every point is marginalized (re-optimized), not
//! held. `σ̂² = 2 C / (m - n)` is the unit-weight variance from the final cost `C` with `m`
//! scalar residuals and `n` unknowns. The gauge (first camera's pose, the scale) is held, so
//! the figures are relative to it: camera 0's pose has no uncertainty, the others' are
//! relative to camera 0 and in the scale of the held baseline.
//!
//! Each camera's free parameters are mapped to what users read (the rotation error angle, the
//! camera centre, `fx`, `cx`, `cy`, `k1`, `k2`) through the solver's own update by central
//! differences, `Σ_g = J Σ Jᵀ`, so shared parameters and the gauge's sphere are covered; a
//! camera's time offset, a parameter of its own, is read off the diagonal.
//!
//! # Example
//!
//! With more frames the focal lengths are better determined (the full solve is in
//! [the problem's example](crate::solve::problem#example)):
//!
//! ```
//! use gcpose::solve::covariance::uncertainty;
//! use gcpose::solve::synthetic::{Scene, SceneSpec, problem};
//! use gcpose::solve::ProblemOptions;
//!
//! let sigma_fx = |frames: usize| {
//!     let scene = Scene::generate(&SceneSpec { frames, joints: 12, sigma_px: 1.0, ..SceneSpec::standard() }, 10);
//!     let (p, state) = problem(&scene, &scene.rig, &scene.points, &ProblemOptions::default()).expect("a problem");
//!     uncertainty(&p, &state).expect("regular").cameras[2].fx_px.expect("free")
//! };
//! assert!(sigma_fx(8) < sigma_fx(2));
//! ```

use super::parameterization::Layout;
use super::problem::{Problem, State};
use super::{schur, schur_banded};
use crate::camera::{Camera, so3};
use nalgebra::{DMatrix, Matrix3};
use serde::Serialize;

/// One camera's one-σ uncertainties; `None` where the quantity is held (by the options or the
/// gauge).
///
/// Example: [the module's](crate::solve::problem#example).
#[derive(Clone, Debug, Serialize)]
pub struct CameraUncertainty {
    /// Camera name.
    pub name: String,
    /// RMS rotation error angle, `sqrt(tr Σ_φ)` of the left-perturbation angle `φ`, degrees.
    pub rotation_deg: Option<f64>,
    /// RMS camera-centre error, `sqrt(tr Σ_C)`, in the rig's units.
    pub centre: Option<f64>,
    /// Focal length `fx`, px.
    pub fx_px: Option<f64>,
    /// The same as a percentage of `fx`.
    pub fx_pct: Option<f64>,
    /// Principal point `cx`, px.
    pub cx_px: Option<f64>,
    /// Principal point `cy`, px.
    pub cy_px: Option<f64>,
    /// Radial distortion `k1`.
    pub k1: Option<f64>,
    /// Radial distortion `k2`.
    pub k2: Option<f64>,
    /// The time offset ([`super::time_offset`]), frames; `None` without one (and for the
    /// reference camera 0).
    pub time_offset_frames: Option<f64>,
}

/// The uncertainty report of a refinement.
///
/// Example: [the module's](crate::solve::problem#example).
#[derive(Clone, Debug, Serialize)]
pub struct Uncertainty {
    /// How it was computed, in words.
    pub method: String,
    /// Unit-weight standard deviation `σ̂`, px for the reprojection error.
    pub sigma: f64,
    /// Degrees of freedom `m - n`.
    pub dof: usize,
    /// Per camera, in rig order.
    pub cameras: Vec<CameraUncertainty>,
}

/// Number of quantities per camera that the report maps to: rotation angle (3), centre (3),
/// fx, cx, cy, k1, k2.
const OUT: usize = 11;

fn readout(cam: &Camera, base: &Camera) -> [f64; OUT] {
    let phi = so3::log(&(cam.pose.r * base.pose.r.transpose()));
    let c = cam.center();
    [
        phi.x,
        phi.y,
        phi.z,
        c.x,
        c.y,
        c.z,
        cam.intrinsics.fx,
        cam.intrinsics.cx,
        cam.intrinsics.cy,
        cam.distortion.k1,
        cam.distortion.k2,
    ]
}

/// `J = d readout / d (camera c's free parameters)`, by central differences of the solver's
/// update, with the global indices of those parameters.
fn readout_jacobian(layout: &Layout, c: usize, cam: &Camera) -> (Vec<usize>, DMatrix<f64>) {
    let cols: Vec<usize> = layout.cameras[c].iter().map(|&(_, g)| g).collect();
    let mut j = DMatrix::zeros(OUT, cols.len());
    let mut delta = vec![0.0; layout.num_reduced];
    for (q, &g) in cols.iter().enumerate() {
        // The update is linear in the intrinsics and smooth in the pose.
        let h = 1e-6;
        let at = |s: f64, delta: &mut Vec<f64>| {
            delta[g] = s;
            let mut moved = cam.clone();
            layout.update_camera(c, &mut moved, delta);
            delta[g] = 0.0;
            readout(&moved, cam)
        };
        let (p, m) = (at(h, &mut delta), at(-h, &mut delta));
        for r in 0..OUT {
            j[(r, q)] = (p[r] - m[r]) / (2.0 * h);
        }
    }
    (cols, j)
}

/// The marginal covariance of the reduced (camera-side) parameters, `σ̂² S⁻¹`, with `σ̂²` and
/// the degrees of freedom; `None` when `S` is not positive definite (a parameter the data do
/// not determine at all) or there are no degrees of freedom.
pub(crate) fn reduced_covariance(
    problem: &Problem,
    state: &State,
) -> Option<(DMatrix<f64>, f64, usize)> {
    let maps = problem.layout.column_maps(&state.rig);
    let red = if problem.smoothness.is_some() {
        schur_banded::reduce(
            problem,
            state,
            &maps,
            0.0,
            &mut schur_banded::BandedCache::default(),
        )
    } else {
        schur::reduce(problem, state, &maps, 0.0, &mut Vec::new())
    };
    if !red.ok {
        return None;
    }
    let camera_residuals: usize = problem
        .camera_terms
        .iter()
        .map(|t| {
            t.family
                .evaluate(&state.rig, false)
                .iter()
                .map(|b| b.residuals.len())
                .sum::<usize>()
        })
        .sum();
    let m = 2 * problem.num_observations()
        + problem.bone_terms.len()
        + 3 * problem.smooth_terms.len()
        + camera_residuals;
    let n = problem.num_parameters();
    let dof = m.checked_sub(n).filter(|&d| d > 0)?;
    let var = 2.0 * problem.cost(state) / dof as f64;
    let inv = red.s.cholesky()?.inverse();
    Some((inv * var, var.sqrt(), dof))
}

/// The per-camera uncertainties at `state`, the optimum of `problem`.
///
/// Example: [the module's](crate::solve::problem#example).
pub fn uncertainty(problem: &Problem, state: &State) -> Option<Uncertainty> {
    let (cov, sigma, dof) = reduced_covariance(problem, state)?;
    let cameras = state
        .rig
        .cameras
        .iter()
        .enumerate()
        .map(|(c, cam)| {
            let (cols, j) = readout_jacobian(&problem.layout, c, cam);
            let sub = DMatrix::from_fn(cols.len(), cols.len(), |a, b| cov[(cols[a], cols[b])]);
            let g = &j * sub * j.transpose();
            // A quantity is held when no free parameter moves it.
            let moved = |r: usize| (0..cols.len()).any(|q| j[(r, q)].abs() > 1e-9);
            let sd = |r: usize| moved(r).then(|| g[(r, r)].max(0.0).sqrt());
            let trace3 = |r0: usize| {
                (r0..r0 + 3).any(moved).then(|| {
                    let b: Matrix3<f64> = g.fixed_view::<3, 3>(r0, r0).into_owned();
                    b.trace().max(0.0).sqrt()
                })
            };
            CameraUncertainty {
                name: cam.name.clone(),
                rotation_deg: trace3(0).map(f64::to_degrees),
                centre: trace3(3),
                fx_px: sd(6),
                fx_pct: sd(6).map(|s| 100.0 * s / cam.intrinsics.fx),
                cx_px: sd(7),
                cy_px: sd(8),
                k1: sd(9),
                k2: sd(10),
                time_offset_frames: problem.time_column(c).map(|g| cov[(g, g)].max(0.0).sqrt()),
            }
        })
        .collect();
    Some(Uncertainty {
        method: "marginal covariance σ̂² S⁻¹ (Schur complement on the points, Gauss-Newton at the optimum; relative to the gauge)".into(),
        sigma,
        dof,
        cameras,
    })
}

#[cfg(test)]
mod tests {
    use crate::camera::so3;
    use crate::solve::synthetic::{Scene, SceneSpec};
    use crate::solve::{RefineOptions, refine};

    fn spec() -> SceneSpec {
        SceneSpec {
            frames: 40,
            ..SceneSpec::standard()
        }
    }

    /// The predicted σ against the scatter of the estimates over independent noise draws:
    /// `(f̂ - f) / σ_f` must have unit RMS, and `|φ|² / tr Σ_φ` (rotation) unit mean.
    #[test]
    fn predicted_sigmas_match_the_scatter_over_noise_draws() {
        let (mut zf, mut zr, mut zc) = (Vec::new(), Vec::new(), Vec::new());
        // Principal points held: on this ring (every optical axis in one plane, a critical
        // configuration of self-calibration) freeing them leaves a direction, all focal
        // lengths up with the principal points shifted, that the data barely see.
        let mut opts = RefineOptions::default();
        opts.solver.function_tolerance = 1e-14;
        opts.solver.parameter_tolerance = 1e-14;
        opts.solver.max_iterations = 1000;
        for seed in 0..120 {
            let scene = Scene::generate(&spec(), 100 + seed);
            let r = refine(&scene.rig, &scene.detections, &opts).expect("refines");
            let u = r.report.uncertainty.expect("determined");
            for (c, (est, truth)) in r.rig.cameras.iter().zip(&scene.rig.cameras).enumerate() {
                let s = &u.cameras[c];
                zf.push((est.intrinsics.fx - truth.intrinsics.fx) / s.fx_px.expect("free"));
                if c > 0 {
                    let sc = s.centre.expect("free");
                    zc.push((est.center() - truth.center()).norm_squared() / (sc * sc));
                    let phi = so3::log(&(est.pose.r * truth.pose.r.transpose()));
                    let sr = s.rotation_deg.expect("free").to_radians();
                    zr.push(phi.norm_squared() / (sr * sr));
                }
            }
        }
        let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        eprintln!(
            "focal z RMS {:.3}, centre {:.3}, rotation {:.3}",
            rms(&zf),
            mean(&zc),
            mean(&zr)
        );
        // 480 draws: the RMS of unit normals has a standard error of 3.2%.
        assert!(
            (0.9..1.1).contains(&rms(&zf)),
            "focal z RMS {:.3}",
            rms(&zf)
        );
        // 360 draws of `|e|² / tr Σ`, which has unit mean; with one dominant axis it is about
        // χ²₁ (variance 2), so the mean has a standard error of 0.075. Measured: 1.21 for the
        // rotation (its σ about 10% low), 0.95 for the centre.
        assert!(
            (0.7..1.35).contains(&mean(&zr)),
            "rotation {:.3}",
            mean(&zr)
        );
        assert!((0.7..1.35).contains(&mean(&zc)), "centre {:.3}", mean(&zc));
    }

    #[test]
    fn the_gauge_and_held_parameters_have_no_uncertainty() {
        let scene = Scene::generate(&spec(), 7);
        let r = refine(&scene.rig, &scene.detections, &RefineOptions::default()).expect("refines");
        let u = r.report.uncertainty.expect("determined");
        let first = &u.cameras[0];
        assert!(first.rotation_deg.is_none() && first.centre.is_none());
        assert!(first.fx_px.is_some(), "camera 0's focal length is free");
        // The baseline camera's centre moves on a sphere: still uncertain, in two directions.
        assert!(u.cameras[1].centre.is_some_and(|c| c > 0.0));
        for c in &u.cameras {
            assert!(c.cx_px.is_none() && c.cy_px.is_none() && c.k1.is_none() && c.k2.is_none());
        }
        assert!(
            (u.sigma - spec().sigma_px).abs() < 0.1 * spec().sigma_px,
            "σ̂ {}",
            u.sigma
        );
    }
}
