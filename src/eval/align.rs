//! Similarity alignment of point sets (Umeyama 1991).
//!
//! # Example
//!
//! ```
//! use gcpose::eval::align::{Similarity, umeyama};
//! use gcpose::nalgebra::{Rotation3, Vector3};
//!
//! let truth = Similarity {
//!     scale: 2.5,
//!     r: Rotation3::from_euler_angles(0.1, -0.4, 1.2).into_inner(),
//!     t: Vector3::new(1.0, -2.0, 0.5),
//! };
//! let src = [Vector3::new(0.0, 0.0, 0.0), Vector3::new(1.0, 0.0, 0.2), Vector3::new(0.0, 1.0, 0.4), Vector3::new(0.3, 0.2, 1.0)];
//! let dst: Vec<Vector3<f64>> = src.iter().map(|x| truth.apply(x)).collect();
//! let s = umeyama(&src, &dst, true).expect("not collinear");
//! assert!((s.scale - truth.scale).abs() < 1e-12 && (s.r - truth.r).norm() < 1e-12 && (s.t - truth.t).norm() < 1e-12);
//! // Without scale, the rigid part only.
//! assert_eq!(umeyama(&src, &dst, false).expect("not collinear").scale, 1.0);
//! let back = s.inverse();
//! assert!((back.apply(&dst[3]) - src[3]).norm() < 1e-12);
//! assert_eq!(Similarity::identity().apply(&src[1]), src[1]);
//! assert!(umeyama(&src[..2], &dst[..2], true).is_none());
//! ```

use nalgebra::{Matrix3, Vector3};

/// A similarity transform `y = s R x + t`.
///
/// Example: [the module's](crate::eval::align#example).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Similarity {
    /// Scale `s > 0`.
    pub scale: f64,
    /// Rotation `R`.
    pub r: Matrix3<f64>,
    /// Translation `t`.
    pub t: Vector3<f64>,
}

impl Similarity {
    /// The identity.
    ///
    /// Example: [the module's](crate::eval::align#example).
    pub fn identity() -> Self {
        Self {
            scale: 1.0,
            r: Matrix3::identity(),
            t: Vector3::zeros(),
        }
    }

    /// `s R x + t`.
    ///
    /// Example: [the module's](crate::eval::align#example).
    pub fn apply(&self, x: &Vector3<f64>) -> Vector3<f64> {
        self.r * x * self.scale + self.t
    }

    /// The inverse transform.
    ///
    /// Example: [the module's](crate::eval::align#example).
    pub fn inverse(&self) -> Self {
        let rt = self.r.transpose();
        Self {
            scale: 1.0 / self.scale,
            r: rt,
            t: -(rt * self.t) / self.scale,
        }
    }
}

/// The similarity minimizing `Σ ||dst_i - (s R src_i + t)||²` (Umeyama, "Least-squares
/// estimation of transformation parameters between two point patterns", PAMI 1991, eqs. 40-42).
/// With `with_scale = false`, `s = 1` (a rigid alignment). `None` for fewer than 3 points, a
/// degenerate (collinear) source set, or mismatched lengths.
///
/// Example: [the module's](crate::eval::align#example).
pub fn umeyama(src: &[Vector3<f64>], dst: &[Vector3<f64>], with_scale: bool) -> Option<Similarity> {
    let n = src.len();
    if n < 3 || n != dst.len() {
        return None;
    }
    let inv_n = 1.0 / n as f64;
    let mu_s = src.iter().sum::<Vector3<f64>>() * inv_n;
    let mu_d = dst.iter().sum::<Vector3<f64>>() * inv_n;
    let mut cov = Matrix3::zeros();
    let mut var_s = 0.0;
    for (s, d) in src.iter().zip(dst) {
        let (a, b) = (s - mu_s, d - mu_d);
        cov += b * a.transpose();
        var_s += a.norm_squared();
    }
    cov *= inv_n;
    var_s *= inv_n;
    let svd = cov.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let sv = svd.singular_values;
    // Rank < 2 (collinear or coincident source points) leaves the rotation undetermined.
    let mut order: Vec<usize> = (0..3).collect();
    order.sort_by(|&i, &j| sv[j].total_cmp(&sv[i]));
    if var_s <= 0.0 || sv[order[1]] <= 1e-12 * sv[order[0]].max(f64::MIN_POSITIVE) {
        return None;
    }
    let mut d = Matrix3::identity();
    if u.determinant() * vt.determinant() < 0.0 {
        d[(order[2], order[2])] = -1.0;
    }
    let r = u * d * vt;
    let scale = if with_scale {
        (d * Matrix3::from_diagonal(&sv)).trace() / var_s
    } else {
        1.0
    };
    let t = mu_d - r * mu_s * scale;
    Some(Similarity { scale, r, t })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::so3;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn recovers_a_known_similarity_and_its_inverse() {
        let mut rng = ChaCha8Rng::seed_from_u64(51);
        let sim = Similarity {
            scale: 2.7,
            r: so3::exp(&Vector3::new(0.3, -2.0, 1.1)),
            t: Vector3::new(1.0, -4.0, 0.5),
        };
        let src: Vec<Vector3<f64>> = (0..20)
            .map(|_| Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0)))
            .collect();
        let dst: Vec<Vector3<f64>> = src.iter().map(|x| sim.apply(x)).collect();
        let est = umeyama(&src, &dst, true).expect("generic");
        assert!((est.scale - 2.7).abs() < 1e-12);
        assert!((est.r - sim.r).amax() < 1e-12 && (est.t - sim.t).norm() < 1e-12);
        let inv = est.inverse();
        assert!((inv.apply(&est.apply(&src[3])) - src[3]).norm() < 1e-12);
        let rigid = umeyama(&src, &dst, false).expect("generic");
        assert_eq!(rigid.scale, 1.0);
        assert!((rigid.r - sim.r).amax() < 1e-12);
    }

    #[test]
    fn reflections_are_never_returned_and_degenerate_sets_are_refused() {
        let src = vec![
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.0, 1.0, 0.0),
            Vector3::new(0.0, 0.0, 1.0),
        ];
        let mirrored: Vec<Vector3<f64>> =
            src.iter().map(|p| Vector3::new(-p.x, p.y, p.z)).collect();
        let est = umeyama(&src, &mirrored, true).expect("non-degenerate");
        assert!((est.r.determinant() - 1.0).abs() < 1e-12);
        let line: Vec<Vector3<f64>> = (0..5).map(|i| Vector3::new(i as f64, 0.0, 0.0)).collect();
        assert!(umeyama(&line, &line, true).is_none());
        assert!(umeyama(&src[..2], &src[..2], true).is_none());
    }
}
