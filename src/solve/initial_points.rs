//! Initial 3D joints for the bundle adjustment: confidence-weighted linear (DLT)
//! triangulation on undistorted normalized rays (Hartley & Zisserman, section 12.2). Small and
//! private on purpose: the crate's triangulation module will replace it.

use crate::camera::Camera;
use nalgebra::{Matrix4, Vector2, Vector3};

/// The point minimizing `Σ w² ||A_i X||²` over unit homogeneous `X`, with the rows
/// `A_i = [x (r3ᵀ, t3) - (r1ᵀ, t1); y (r3ᵀ, t3) - (r2ᵀ, t2)]` of each view's `[R | t]` on its
/// undistorted normalized point `(x, y)`. `None` with fewer than 2 usable views, a point at
/// infinity, or a point behind one of the cameras.
pub(crate) fn triangulate(views: &[(&Camera, Vector2<f64>, f64)]) -> Option<Vector3<f64>> {
    let mut ata = Matrix4::zeros();
    let mut used = 0;
    for (cam, px, w) in views {
        let Some(xn) = cam.normalized_ray(px) else {
            continue;
        };
        let m = cam.pose.matrix();
        for (coord, row) in [(xn.x, 0), (xn.y, 1)] {
            let a = (m.row(2) * coord - m.row(row)) * *w;
            ata += a.transpose() * a;
        }
        used += 1;
    }
    if used < 2 {
        return None;
    }
    let eig = ata.symmetric_eigen();
    let (k, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    let h = eig.eigenvectors.column(k);
    if h[3].abs() < 1e-12 * h.norm() {
        return None;
    }
    let x = Vector3::new(h[0], h[1], h[2]) / h[3];
    let in_front = views.iter().all(|(c, _, _)| c.depth(&x) > 0.0);
    (x.iter().all(|v| v.is_finite()) && in_front).then_some(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Distortion, Intrinsics, Pose};

    #[test]
    fn recovers_an_exact_point_through_distortion() {
        let x = Vector3::new(0.2, -0.1, 1.3);
        let cams: Vec<Camera> = (0..3)
            .map(|i| {
                let a = i as f64 * 1.9;
                let eye = Vector3::new(4.0 * a.cos(), 4.0 * a.sin(), 1.2);
                let pose = Pose::look_at(&eye, &Vector3::new(0.0, 0.0, 1.0), &Vector3::z())
                    .expect("generic");
                let mut c = Camera::new(
                    "c",
                    Intrinsics::new(1100.0, 500.0, 500.0),
                    pose,
                    [1000.0, 1000.0],
                );
                c.distortion = Distortion {
                    k1: -0.15,
                    k2: 0.05,
                    ..Distortion::none()
                };
                c
            })
            .collect();
        let views: Vec<_> = cams.iter().map(|c| (c, c.project(&x), 0.9)).collect();
        let got = triangulate(&views).expect("three views");
        assert!((got - x).norm() < 1e-9, "{got}");
        assert!(triangulate(&views[..1]).is_none());
    }
}
