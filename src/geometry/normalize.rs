//! Hartley normalization of image points (Hartley & Zisserman, sec. 4.4.4; Hartley 1997,
//! "In defense of the eight-point algorithm").
//!
//! # Example
//!
//! ```
//! use gcpose::geometry::normalize::{apply, hartley_transform, similarity};
//! use gcpose::nalgebra::Vector2;
//!
//! let pts = [Vector2::new(100.0, 200.0), Vector2::new(300.0, 250.0), Vector2::new(220.0, 400.0)];
//! let t = hartley_transform(&pts).expect("not empty");
//! let moved: Vec<Vector2<f64>> = pts.iter().map(|p| apply(&t, p)).collect();
//! // Centroid at the origin, mean distance √2 (Hartley's normalization).
//! let centroid = moved.iter().sum::<Vector2<f64>>() / 3.0;
//! let mean = moved.iter().map(|p| p.norm()).sum::<f64>() / 3.0;
//! assert!(centroid.norm() < 1e-12 && (mean - 2f64.sqrt()).abs() < 1e-12);
//! assert!(hartley_transform(&[]).is_none());
//! // `similarity(s, c)` maps p to s (p - c).
//! let s = similarity(0.5, &Vector2::new(10.0, 20.0));
//! assert!((apply(&s, &Vector2::new(12.0, 16.0)) - Vector2::new(1.0, -2.0)).norm() < 1e-12);
//! ```

use nalgebra::{Matrix3, Vector2};

/// The similarity `T = [[s, 0, -s cx], [0, s, -s cy], [0, 0, 1]]` that moves the centroid `c`
/// of `points` to the origin and scales them isotropically so that their mean distance from it
/// is `sqrt(2)`. `None` when `points` is empty, holds a non-finite coordinate, or all points
/// coincide.
///
/// Example: [the module's](crate::geometry::normalize#example).
pub fn hartley_transform(points: &[Vector2<f64>]) -> Option<Matrix3<f64>> {
    if points.is_empty() {
        return None;
    }
    let n = points.len() as f64;
    let c = points.iter().sum::<Vector2<f64>>() / n;
    let mean_dist = points.iter().map(|p| (p - c).norm()).sum::<f64>() / n;
    if !(mean_dist.is_finite() && mean_dist > 0.0) {
        return None;
    }
    let s = std::f64::consts::SQRT_2 / mean_dist;
    Some(similarity(s, &c))
}

/// `[[s, 0, -s c.x], [0, s, -s c.y], [0, 0, 1]]`: `x -> s (x - c)`.
///
/// Example: [the module's](crate::geometry::normalize#example).
pub fn similarity(s: f64, c: &Vector2<f64>) -> Matrix3<f64> {
    Matrix3::new(s, 0.0, -s * c.x, 0.0, s, -s * c.y, 0.0, 0.0, 1.0)
}

/// Applies an affine transform (last row `[0, 0, 1]`, as from [`hartley_transform`]) to a point.
///
/// Example: [the module's](crate::geometry::normalize#example).
pub fn apply(t: &Matrix3<f64>, p: &Vector2<f64>) -> Vector2<f64> {
    Vector2::new(
        t[(0, 0)] * p.x + t[(0, 1)] * p.y + t[(0, 2)],
        t[(1, 0)] * p.x + t[(1, 1)] * p.y + t[(1, 2)],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalized_points_have_zero_centroid_and_mean_distance_sqrt2() {
        let pts: Vec<Vector2<f64>> = (0..13)
            .map(|i| Vector2::new(300.0 + 40.0 * (i as f64).sin(), 700.0 - 9.0 * i as f64))
            .collect();
        let t = hartley_transform(&pts).expect("points are spread");
        let q: Vec<Vector2<f64>> = pts.iter().map(|p| apply(&t, p)).collect();
        let c = q.iter().sum::<Vector2<f64>>() / q.len() as f64;
        let d = q.iter().map(|p| p.norm()).sum::<f64>() / q.len() as f64;
        assert!(c.norm() < 1e-12, "centroid {c:?}");
        assert!((d - 2f64.sqrt()).abs() < 1e-12, "mean distance {d}");
        // `apply` agrees with the homogeneous product.
        let h = t * pts[3].push(1.0);
        assert!((h.xy() / h.z - q[3]).norm() < 1e-12);
    }

    #[test]
    fn coincident_or_empty_points_have_no_transform() {
        assert!(hartley_transform(&[]).is_none());
        assert!(hartley_transform(&[Vector2::new(1.0, 2.0); 5]).is_none());
        assert!(hartley_transform(&[Vector2::new(f64::NAN, 2.0), Vector2::zeros()]).is_none());
    }
}
