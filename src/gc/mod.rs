//! The Gröbner-basis corrector (paper section 3.4): multi-view residuals GB-2, GB-3, GB-4 and
//! their aggregate `L_GC` (paper eq. 25).
//!
//! Every residual is built from normalized cameras `P̃ = N P` and points `m̃ = N m`
//! ([`view`]), precomputes per camera subset what does not depend on the joint (`F`, `T`, `Q`
//! and the gradients of their norms), and returns per joint residuals with analytic Jacobians
//! with respect to any parameters `θ` of the cameras, given `dP̃/dθ`.
//!
//! # Example
//!
//! ```
//! use gcpose::gc::view::NormalizedCamera;
//! use gcpose::gc::{CENTRE_TOL, DEGENERACY_TOL};
//! use gcpose::geometry::fundamental::from_projections;
//! use gcpose::nalgebra::Vector3;
//! use gcpose::rigs::{Lens, ring};
//!
//! let lens = Lens { image_size: [1000.0, 1000.0], focal_px: 1150.0 };
//! let rig = ring(2, 5.0, 1.5, &Vector3::new(0.0, 0.0, 1.0), &lens)?;
//! let [a, b] = [0, 1].map(|k| NormalizedCamera::from_camera(&rig.cameras[k]));
//! let (a, b) = (a?, b?);
//! // The same camera twice: rounding leaves F about 1e-15, below the tolerance; two views pass it.
//! let scale = |p: &gcpose::nalgebra::Matrix3x4<f64>, q: &gcpose::nalgebra::Matrix3x4<f64>| p.norm_squared() * q.norm_squared();
//! assert!(from_projections(&a.p, &a.p).norm() <= DEGENERACY_TOL * scale(&a.p, &a.p));
//! assert!(from_projections(&a.p, &b.p).norm() > DEGENERACY_TOL * scale(&a.p, &b.p));
//! // Two centres 5 m apart are far more than `CENTRE_TOL` apart as unit homogeneous 4-vectors.
//! let h = |c: Vector3<f64>| c.push(1.0).normalize();
//! let (ca, cb) = (h(rig.cameras[0].center()), h(rig.cameras[1].center()));
//! assert!((ca - cb).norm().min((ca + cb).norm()) > CENTRE_TOL);
//! # Ok::<(), gcpose::Error>(())
//! ```

pub mod bilinear;
pub mod calibrated;
pub mod corrector;
pub mod exterior;
pub mod quadrilinear;
#[cfg(test)]
pub(crate) mod testing;
pub mod trilinear;
pub mod view;

/// A multi-view tensor (`F`, `T`, `Q`) whose norm is at most this fraction of the product of
/// its cameras' norms (each to the degree the tensor has in it) is taken as zero: the cameras
/// share a centre. Rounding leaves about `1e-15` for the same camera twice; a baseline of
/// `1e-6` of the scene's scale still gives about `1e-6`.
///
/// Example: [the module's](crate::gc#example).
pub const DEGENERACY_TOL: f64 = 1e-12;

/// Two homogeneous camera centres (unit 4-vectors, up to sign) closer than this are one centre.
/// The centre of a normalized camera is known to rounding (about `1e-15`); a baseline of
/// `1e-6` of the scene's scale is about `1e-6` apart.
///
/// Example: [the module's](crate::gc#example).
pub const CENTRE_TOL: f64 = 1e-9;

/// The homogeneous centre of `p` (its right null vector, from the four 3x3 minors), scaled to
/// unit norm; `None` when `p` has rank below 3 or is not finite.
pub(crate) fn homogeneous_centre(p: &nalgebra::Matrix3x4<f64>) -> Option<nalgebra::Vector4<f64>> {
    let minor = |skip: usize| {
        let cols: Vec<usize> = (0..4).filter(|&c| c != skip).collect();
        nalgebra::Matrix3::from_fn(|r, c| p[(r, cols[c])]).determinant()
    };
    let c = nalgebra::Vector4::new(minor(0), -minor(1), minor(2), -minor(3));
    let n = c.norm();
    (n.is_finite() && n > 0.0).then(|| c / n)
}

/// `Err(Degenerate)` naming the first two of `p` (by position in the subset) that share a
/// centre. A subset that repeats a camera among others (GB-3 of `[a, b, a]`) has a trifocal or
/// quadrifocal tensor that does not vanish, but the repeated pair has no baseline: its
/// residual constrains nothing the other cameras do not (issue 13).
pub(crate) fn check_distinct_centres(
    residual: &str,
    p: &[&nalgebra::Matrix3x4<f64>],
) -> crate::Result<()> {
    let centres: Vec<_> = p.iter().map(|m| homogeneous_centre(m)).collect();
    for a in 0..p.len() {
        for b in 0..a {
            if let (Some(ca), Some(cb)) = (&centres[a], &centres[b]) {
                let apart = (ca - cb).norm().min((ca + cb).norm());
                if apart <= CENTRE_TOL {
                    return Err(crate::Error::Degenerate(format!(
                        "{residual}: cameras {b} and {a} of the subset share a centre (no baseline between them)"
                    )));
                }
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3x4, Vector4};

    #[test]
    fn the_centre_is_the_null_vector_and_a_shared_one_is_refused() {
        let p = Matrix3x4::new(
            800.0, 3.0, 320.0, 10.0, 0.5, 790.0, 240.0, -20.0, 0.01, 0.02, 1.0, 4.0,
        );
        let c = homogeneous_centre(&p).unwrap();
        assert!((p * c).norm() < 1e-12 * p.norm(), "{}", p * c);
        assert!((c.norm() - 1.0).abs() < 1e-15);
        // Another camera at the same centre (a rotation about it, another focal length).
        let q = Matrix3x4::new(
            400.0, 0.0, 100.0, 0.0, 0.0, 410.0, 50.0, 0.0, 0.3, -0.1, 1.0, 0.0,
        );
        let centre = Vector4::new(c[0], c[1], c[2], c[3]);
        let m = q.fixed_columns::<3>(0).into_owned();
        let q = Matrix3x4::from_columns(&[
            m.column(0).into_owned(),
            m.column(1).into_owned(),
            m.column(2).into_owned(),
            -(m * centre.fixed_rows::<3>(0)) / centre[3],
        ]);
        assert!(check_distinct_centres("GB-3", &[&p, &q]).is_err());
        let mut moved = q;
        moved[(0, 3)] += 1e-3 * q.norm();
        assert!(check_distinct_centres("GB-3", &[&p, &moved]).is_ok());
        assert!(homogeneous_centre(&Matrix3x4::zeros()).is_none());
    }
}
