//! Refinement of one 3D point by the (confidence-weighted) reprojection error, through the
//! full camera model including distortion. A small dense problem (3 unknowns, 2 residuals a
//! view) solved with the `levenberg-marquardt` crate (MINPACK's trust-region LM).

use crate::camera::Camera;
use crate::{Error, Result};
use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{Dyn, OMatrix, OVector, Owned, U3, Vector2, Vector3};

/// Options for [`refine_point`].
///
/// Example: [here](refine_point#examples).
#[derive(Clone, Copy, Debug)]
pub struct PointRefineOptions {
    /// Relative tolerance on the cost reduction (MINPACK `ftol`). Default `1e-12`.
    pub ftol: f64,
    /// Relative tolerance on the step (MINPACK `xtol`). Default `1e-12`.
    pub xtol: f64,
    /// Evaluations allowed, as a multiple of (unknowns + 1) (MINPACK `patience`). Default 50.
    pub patience: usize,
}

impl Default for PointRefineOptions {
    fn default() -> Self {
        Self {
            ftol: 1e-12,
            xtol: 1e-12,
            patience: 50,
        }
    }
}

/// Outcome of [`refine_point`].
///
/// Example: [here](refine_point#examples).
#[derive(Clone, Copy, Debug)]
pub struct RefinedPoint {
    /// The refined point.
    pub point: Vector3<f64>,
    /// Weighted RMS reprojection error before, px.
    pub initial_rms: f64,
    /// Weighted RMS reprojection error after, px.
    pub final_rms: f64,
    /// Residual evaluations used.
    pub evaluations: usize,
    /// Whether LM reported convergence (`ftol`, `xtol` or `gtol` met, or zero residual).
    pub converged: bool,
}

struct PointProblem<'a> {
    cameras: &'a [&'a Camera],
    pixels: &'a [Vector2<f64>],
    sqrt_w: Vec<f64>,
    x: Vector3<f64>,
}

impl PointProblem<'_> {
    fn rms(&self) -> f64 {
        let wsum: f64 = self.sqrt_w.iter().map(|s| s * s).sum();
        let r = self.residual_vector();
        (r.norm_squared() / wsum.max(f64::MIN_POSITIVE)).sqrt()
    }

    fn residual_vector(&self) -> OVector<f64, Dyn> {
        let mut r = OVector::<f64, Dyn>::zeros(2 * self.cameras.len());
        for (i, (cam, px)) in self.cameras.iter().zip(self.pixels).enumerate() {
            let e = (cam.project(&self.x) - px) * self.sqrt_w[i];
            r[2 * i] = e.x;
            r[2 * i + 1] = e.y;
        }
        r
    }
}

impl LeastSquaresProblem<f64, Dyn, U3> for PointProblem<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, U3>;
    type ParameterStorage = Owned<f64, U3>;

    fn set_params(&mut self, x: &Vector3<f64>) {
        self.x = *x;
    }

    fn params(&self) -> Vector3<f64> {
        self.x
    }

    fn residuals(&self) -> Option<OVector<f64, Dyn>> {
        let r = self.residual_vector();
        r.iter().all(|v| v.is_finite()).then_some(r)
    }

    fn jacobian(&self) -> Option<OMatrix<f64, Dyn, U3>> {
        let mut j = OMatrix::<f64, Dyn, U3>::zeros(2 * self.cameras.len());
        for (i, cam) in self.cameras.iter().enumerate() {
            let d = cam.project_with_jacobians(&self.x).d_point * self.sqrt_w[i];
            j.fixed_view_mut::<2, 3>(2 * i, 0).copy_from(&d);
        }
        j.iter().all(|v| v.is_finite()).then_some(j)
    }
}

/// Minimizes `Σ_i w_i ||π_i(X) - x_i||²` over the point `X`, started at `initial` (for example a
/// DLT solution). `weights` defaults to 1 per view. The result is never worse than the start:
/// when LM fails numerically, the initial point comes back with `converged = false`.
///
/// Errors: [`Error::Invalid`] when `cameras`, `pixels` and `weights` differ in length, or a
/// pixel, weight or the start is not finite, or a weight is negative (naming the view);
/// [`Error::Degenerate`] with fewer than two views (two residuals cannot fix three
/// unknowns).
///
/// # Examples
///
/// ```
/// use gcpose::camera::Camera;
/// use gcpose::nalgebra::{Vector2, Vector3};
/// use gcpose::rigs::{Lens, ring};
/// use gcpose::triangulation::refine::{PointRefineOptions, RefinedPoint, refine_point};
/// let lens = Lens { image_size: [1000.0, 1000.0], focal_px: 1150.0 };
/// let rig = ring(3, 5.0, 1.5, &Vector3::new(0.0, 0.0, 1.0), &lens)?;
/// let cams: Vec<&Camera> = rig.cameras.iter().collect();
/// let x = Vector3::new(0.1, -0.2, 1.1);
/// let px: Vec<Vector2<f64>> = cams.iter().map(|c| c.project(&x)).collect();
/// let start = x + Vector3::new(0.05, -0.04, 0.03); // e.g. a DLT solution on noisy pixels
/// let r: RefinedPoint = refine_point(&cams, &px, None, &start, &PointRefineOptions::default())?;
/// assert!(r.converged && (r.point - x).norm() < 1e-9);
/// assert!(r.final_rms < 1e-6 && r.initial_rms > 1.0);
/// // Three cameras and two pixels: an error naming the counts, not a panic.
/// assert!(refine_point(&cams, &px[..2], None, &start, &PointRefineOptions::default()).is_err());
/// # Ok::<(), gcpose::Error>(())
/// ```
pub fn refine_point(
    cameras: &[&Camera],
    pixels: &[Vector2<f64>],
    weights: Option<&[f64]>,
    initial: &Vector3<f64>,
    opts: &PointRefineOptions,
) -> Result<RefinedPoint> {
    let n = cameras.len();
    if pixels.len() != n || weights.is_some_and(|w| w.len() != n) {
        return Err(Error::Invalid(format!(
            "point refinement: {n} cameras, {} pixels{}: one of each per view",
            pixels.len(),
            weights.map_or_else(String::new, |w| format!(", {} weights", w.len()))
        )));
    }
    if n < 2 {
        return Err(Error::Degenerate(format!(
            "point refinement: {n} view(s), need two"
        )));
    }
    if !initial.iter().all(|v| v.is_finite()) {
        return Err(Error::Invalid(format!(
            "point refinement: the start {initial:?} is not finite"
        )));
    }
    if let Some(i) = pixels.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(Error::Invalid(format!(
            "point refinement: view {i}: pixel {:?} is not finite",
            pixels[i]
        )));
    }
    let sqrt_w: Vec<f64> = match weights {
        Some(w) => {
            if let Some(i) = w.iter().position(|w| !(w.is_finite() && *w >= 0.0)) {
                return Err(Error::Invalid(format!(
                    "point refinement: view {i}: weight {} is not a finite number >= 0",
                    w[i]
                )));
            }
            w.iter().map(|w| w.sqrt()).collect()
        }
        None => vec![1.0; n],
    };
    let problem = PointProblem {
        cameras,
        pixels,
        sqrt_w,
        x: *initial,
    };
    let initial_rms = problem.rms();
    let (solved, report) = LevenbergMarquardt::new()
        .with_ftol(opts.ftol)
        .with_xtol(opts.xtol)
        .with_patience(opts.patience)
        .minimize(problem);
    let final_rms = solved.rms();
    if !(final_rms.is_finite() && final_rms <= initial_rms) {
        return Ok(RefinedPoint {
            point: *initial,
            initial_rms,
            final_rms: initial_rms,
            evaluations: report.number_of_evaluations,
            converged: false,
        });
    }
    Ok(RefinedPoint {
        point: solved.x,
        initial_rms,
        final_rms,
        evaluations: report.number_of_evaluations,
        converged: report.termination.was_successful(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The test ring with strong radial distortion.
    fn ring(n: usize) -> Vec<Camera> {
        crate::rigs::testing::distorted_ring(n, -0.2, 0.2)
    }

    #[test]
    fn recovers_the_point_from_a_perturbed_start_through_distortion() {
        let mut rng = ChaCha8Rng::seed_from_u64(41);
        let cams = ring(4);
        let refs: Vec<&Camera> = cams.iter().collect();
        for _ in 0..20 {
            let x = Vector3::new(
                rng.random_range(-0.4..0.4),
                rng.random_range(-0.4..0.4),
                rng.random_range(0.2..1.8),
            );
            let px: Vec<Vector2<f64>> = cams.iter().map(|c| c.project(&x)).collect();
            let start = x + Vector3::new(0.05, -0.04, 0.03);
            let out = refine_point(&refs, &px, None, &start, &PointRefineOptions::default())
                .expect("valid input");
            assert!(out.converged);
            assert!((out.point - x).norm() < 1e-9, "{}", (out.point - x).norm());
            assert!(out.final_rms < 1e-7 && out.initial_rms > 1.0);
        }
    }

    #[test]
    fn weights_pull_the_point_toward_the_trusted_views() {
        let cams = ring(3);
        let refs: Vec<&Camera> = cams.iter().collect();
        let x = Vector3::new(0.1, 0.2, 1.0);
        let mut px: Vec<Vector2<f64>> = cams.iter().map(|c| c.project(&x)).collect();
        px[2] += Vector2::new(30.0, 0.0);
        let even =
            refine_point(&refs, &px, None, &x, &PointRefineOptions::default()).expect("valid");
        let trusting = refine_point(
            &refs,
            &px,
            Some(&[1.0, 1.0, 1e-4]),
            &x,
            &PointRefineOptions::default(),
        )
        .expect("valid");
        assert!((trusting.point - x).norm() < 0.1 * (even.point - x).norm());
    }
}
