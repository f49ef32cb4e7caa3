//! A figure of the rig: camera frustums and the 3D skeleton, seen from an oblique viewpoint,
//! as SVG (like the paper's camera figure: estimate in red, reference in green).
//!
//! The SVG is written directly: the drawing is a few hundred line segments under one fixed
//! orthographic projection, and plotting crates would need a system font library for the
//! labels, which SVG leaves to the viewer.
//!
//! # Example
//!
//! ```
//! use gcpose::figure::{FigureOptions, Skeleton, rig_svg};
//! use gcpose::nalgebra::Vector3;
//! use gcpose::rigs::{Lens, ring};
//!
//! let lens = Lens { image_size: [1000.0, 1000.0], focal_px: 1150.0 };
//! let rig = ring(4, 5.0, 1.5, &Vector3::new(0.0, 0.0, 1.0), &lens)?;
//! let joints = [Some(Vector3::new(0.0, 0.0, 1.0)), Some(Vector3::new(0.0, 0.0, 1.7)), None];
//! let skeleton = Skeleton { joints: &joints, bones: &[(0, 1), (1, 2)] };
//! let opts = FigureOptions { width: 400.0, height: 300.0, ..FigureOptions::default() };
//! let svg = rig_svg(&rig, Some(&rig), Some(&skeleton), &opts);
//! assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
//! assert!(svg.contains(r#"width="400""#));
//! // Every camera is labelled twice (estimate and reference).
//! for cam in &rig.cameras {
//!     assert_eq!(svg.matches(&format!(">{}</text>", cam.name)).count(), 2);
//! }
//! # Ok::<(), gcpose::Error>(())
//! ```

use crate::camera::Rig;
use nalgebra::{Matrix3, Vector2, Vector3};
use std::fmt::Write;

/// Options for [`rig_svg`].
///
/// Example: [the module's](crate::figure#example).
#[derive(Clone, Copy, Debug)]
pub struct FigureOptions {
    /// Viewing azimuth about the world z axis, degrees. Default 35.
    pub azimuth_deg: f64,
    /// Viewing elevation above the floor plane, degrees. Default 25.
    pub elevation_deg: f64,
    /// Canvas width, px. Default 960.
    pub width: f64,
    /// Canvas height, px. Default 720.
    pub height: f64,
    /// Frustum depth as a fraction of the scene's extent. Default 0.08.
    pub frustum_scale: f64,
}

impl Default for FigureOptions {
    fn default() -> Self {
        Self {
            azimuth_deg: 35.0,
            elevation_deg: 25.0,
            width: 960.0,
            height: 720.0,
            frustum_scale: 0.08,
        }
    }
}

/// One skeleton frame to draw: joints (`None` if missing) and bones as joint index pairs.
///
/// Example: [the module's](crate::figure#example).
pub struct Skeleton<'a> {
    /// Joint positions, world frame.
    pub joints: &'a [Option<Vector3<f64>>],
    /// Bones as pairs of joint indices.
    pub bones: &'a [(usize, usize)],
}

struct View {
    rot: Matrix3<f64>,
    scale: f64,
    offset: Vector2<f64>,
    height: f64,
}

impl View {
    fn project(&self, p: &Vector3<f64>) -> Vector2<f64> {
        let q = self.rot * p;
        Vector2::new(
            q.x * self.scale + self.offset.x,
            self.height - (q.y * self.scale + self.offset.y),
        )
    }
}

fn frustum(cam: &crate::camera::Camera, depth: f64) -> (Vector3<f64>, [Vector3<f64>; 4]) {
    let c = cam.center();
    let k = &cam.intrinsics;
    let rt = cam.pose.r.transpose();
    let [w, h] = cam.image_size;
    let corners = [[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]].map(|[u, v]| {
        let ray = k.to_normalized(&Vector2::new(u, v));
        c + rt * Vector3::new(ray.x, ray.y, 1.0) * depth
    });
    (c, corners)
}

/// Renders the rig (and optionally a reference rig and a skeleton) as an SVG document.
///
/// Example: [the module's](crate::figure#example).
pub fn rig_svg(
    rig: &Rig,
    reference: Option<&Rig>,
    skeleton: Option<&Skeleton>,
    opts: &FigureOptions,
) -> String {
    let (az, el) = (
        opts.azimuth_deg.to_radians(),
        opts.elevation_deg.to_radians(),
    );
    // Screen x to the right, y up: rotate the world about z by -az, then tilt by el.
    let rz = Matrix3::new(
        az.cos(),
        az.sin(),
        0.0,
        -az.sin(),
        az.cos(),
        0.0,
        0.0,
        0.0,
        1.0,
    );
    let rx = Matrix3::new(
        1.0,
        0.0,
        0.0,
        0.0,
        -el.sin(),
        el.cos(),
        0.0,
        el.cos(),
        el.sin(),
    );
    let rot = rx * rz;
    let mut points: Vec<Vector3<f64>> = rig.cameras.iter().map(|c| c.center()).collect();
    if let Some(r) = reference {
        points.extend(r.cameras.iter().map(|c| c.center()));
    }
    if let Some(s) = skeleton {
        points.extend(s.joints.iter().flatten().copied());
    }
    let extent = points
        .iter()
        .flat_map(|a| points.iter().map(move |b| (a - b).norm()))
        .fold(0.0, f64::max)
        .max(1e-9);
    let depth = opts.frustum_scale * extent;
    // Floor grid (z = 0) under the scene, 1 m spacing over the cameras' footprint.
    let (gx0, gx1) = points
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.x), b.max(p.x))
        });
    let (gy0, gy1) = points
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.y), b.max(p.y))
        });
    let (gx0, gx1, gy0, gy1) = (gx0.floor(), gx1.ceil(), gy0.floor(), gy1.ceil());
    let mut all = points.clone();
    all.extend(
        [[gx0, gy0], [gx0, gy1], [gx1, gy0], [gx1, gy1]].map(|[x, y]| Vector3::new(x, y, 0.0)),
    );
    for r in std::iter::once(rig).chain(reference) {
        for c in &r.cameras {
            all.extend(frustum(c, depth).1);
        }
    }
    let proj: Vec<Vector3<f64>> = all.iter().map(|p| rot * p).collect();
    let (mut lo, mut hi) = (
        Vector2::repeat(f64::INFINITY),
        Vector2::repeat(f64::NEG_INFINITY),
    );
    for p in &proj {
        lo = lo.inf(&p.xy());
        hi = hi.sup(&p.xy());
    }
    let margin = 40.0;
    let span = (hi - lo).map(|v| v.max(1e-9));
    let scale = ((opts.width - 2.0 * margin) / span.x).min((opts.height - 2.0 * margin) / span.y);
    let centre_px = Vector2::new(opts.width, opts.height) * 0.5;
    let offset = centre_px - (lo + hi) * 0.5 * scale;
    let view = View {
        rot,
        scale,
        offset,
        height: opts.height,
    };

    let mut svg = String::new();
    let _ = writeln!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="12">"#,
        w = opts.width,
        h = opts.height
    );
    let _ = writeln!(svg, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let line = |svg: &mut String, a: &Vector3<f64>, b: &Vector3<f64>, colour: &str, width: f64| {
        let (p, q) = (view.project(a), view.project(b));
        let _ = writeln!(
            svg,
            r#"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{colour}" stroke-width="{width}"/>"#,
            p.x, p.y, q.x, q.y
        );
    };
    if (gx1 - gx0) * (gy1 - gy0) < 1e4 {
        let mut x = gx0;
        while x <= gx1 {
            line(
                &mut svg,
                &Vector3::new(x, gy0, 0.0),
                &Vector3::new(x, gy1, 0.0),
                "#dddddd",
                1.0,
            );
            x += 1.0;
        }
        let mut y = gy0;
        while y <= gy1 {
            line(
                &mut svg,
                &Vector3::new(gx0, y, 0.0),
                &Vector3::new(gx1, y, 0.0),
                "#dddddd",
                1.0,
            );
            y += 1.0;
        }
    }
    for (r, colour) in reference
        .into_iter()
        .map(|r| (r, "#2e9e44"))
        .chain(std::iter::once((rig, "#d62728")))
    {
        for cam in &r.cameras {
            let (c, k) = frustum(cam, depth);
            for i in 0..4 {
                line(&mut svg, &c, &k[i], colour, 1.5);
                line(&mut svg, &k[i], &k[(i + 1) % 4], colour, 1.5);
            }
            let p = view.project(&c);
            let _ = writeln!(
                svg,
                r#"<text x="{:.1}" y="{:.1}" fill="{colour}">{}</text>"#,
                p.x + 4.0,
                p.y - 4.0,
                xml_escape(&cam.name)
            );
        }
    }
    if let Some(s) = skeleton {
        for &(a, b) in s.bones {
            if let (Some(Some(pa)), Some(Some(pb))) = (s.joints.get(a), s.joints.get(b)) {
                line(&mut svg, pa, pb, "#1f4e9e", 2.5);
            }
        }
        for p in s.joints.iter().flatten() {
            let q = view.project(p);
            let _ = writeln!(
                svg,
                r##"<circle cx="{:.1}" cy="{:.1}" r="2.5" fill="#1f4e9e"/>"##,
                q.x, q.y
            );
        }
    }
    let legend = if reference.is_some() {
        "red: estimate, green: reference, blue: skeleton"
    } else {
        "red: cameras, blue: skeleton"
    };
    let _ = writeln!(
        svg,
        r##"<text x="10" y="{:.1}" fill="#444">{legend}; grid 1 m on z = 0</text>"##,
        opts.height - 10.0
    );
    svg.push_str("</svg>\n");
    svg
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Camera, Intrinsics, Pose};

    #[test]
    fn svg_draws_every_frustum_and_bone_inside_the_canvas() {
        let cams: Vec<Camera> = (0..4)
            .map(|i| {
                let a = i as f64 * std::f64::consts::FRAC_PI_2;
                let eye = Vector3::new(4.0 * a.cos(), 4.0 * a.sin(), 2.0);
                let pose = Pose::look_at(&eye, &Vector3::new(0.0, 0.0, 1.0), &Vector3::z())
                    .expect("generic");
                Camera::new(
                    format!("cam<{i}>"),
                    Intrinsics::new(1000.0, 500.0, 500.0),
                    pose,
                    [1000.0, 1000.0],
                )
            })
            .collect();
        let rig = Rig::new(cams);
        let joints = [
            Some(Vector3::new(0.0, 0.0, 1.0)),
            Some(Vector3::new(0.0, 0.0, 1.7)),
            None,
        ];
        let bones = [(0, 1), (1, 2)];
        let opts = FigureOptions::default();
        let svg = rig_svg(
            &rig,
            Some(&rig),
            Some(&Skeleton {
                joints: &joints,
                bones: &bones,
            }),
            &opts,
        );
        // 8 frustum lines per camera per rig, one drawable bone (the other joint is missing).
        assert_eq!(svg.matches(r##"stroke="#d62728""##).count(), 32);
        assert_eq!(svg.matches(r##"stroke="#2e9e44""##).count(), 32);
        assert_eq!(svg.matches(r##"stroke="#1f4e9e""##).count(), 1);
        assert!(svg.contains("cam&lt;0&gt;"));
        for cap in svg.split("x1=\"").skip(1) {
            let x: f64 = cap
                .split('"')
                .next()
                .and_then(|v| v.parse().ok())
                .expect("number");
            assert!((0.0..=opts.width).contains(&x), "{x}");
        }
    }
}
