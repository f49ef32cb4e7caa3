//! Procedural rigs: a ring, a dome, random placements.
//!
//! World frame of every procedural rig: metres, z up, the floor is the plane z = 0 and the
//! subject stands at the origin (the default [`SubjectBox`] is a standing adult's bounding
//! box, the default target the pelvis height). Each camera is placed with
//! [`Pose::look_at`] (world up `+z`, no roll unless asked for), so its optical axis goes
//! through the target. Cameras are ideal pinholes: square pixels, principal point at the
//! image centre, no skew and no distortion. Names are `cam_00`, `cam_01`, ...
//!
//! # Example
//!
//! ```
//! use gcpose::nalgebra::Vector3;
//! use gcpose::rigs::procedural::{
//!     DomeOptions, Lens, RANDOM_MAX_TRIES, RandomPlacement, SubjectBox, default_target, dome, random, ring,
//! };
//!
//! let lens = Lens::default();
//! lens.validate()?;
//! assert!(Lens { focal_px: -1.0, ..lens }.validate().is_err());
//! let k = lens.intrinsics();
//! assert_eq!((k.cx, k.cy), (lens.image_size[0] / 2.0, lens.image_size[1] / 2.0));
//! let target = default_target();
//! let rig = ring(4, 3.0, 1.5, &target, &lens)?;
//! assert!(rig.cameras.iter().all(|c| ((c.center() - Vector3::new(0.0, 0.0, 1.5)).norm() - 3.0).abs() < 1e-9));
//! let subject = SubjectBox::default();
//! assert_eq!(subject.corners().len(), 8);
//! assert!(rig.cameras.iter().all(|c| subject.seen_by(c)));
//!
//! let opts = DomeOptions { n: 12, ..DomeOptions::default() };
//! opts.validate()?;
//! let counts = opts.ring_counts();
//! assert_eq!(counts.iter().sum::<usize>(), 12);
//! let d = dome(&opts, &lens)?;
//! assert!(d.cameras.iter().all(|c| ((c.center() - opts.target).norm() - opts.radius_m).abs() < 1e-9));
//!
//! let placement = RandomPlacement::default();
//! placement.validate()?;
//! // Each camera is redrawn (at most RANDOM_MAX_TRIES times) until it sees the whole subject.
//! let r = random(5, &placement, &lens, 7)?;
//! assert!(RANDOM_MAX_TRIES > 0 && r.cameras.iter().all(|c| placement.subject.seen_by(c)));
//! assert_eq!(r, random(5, &placement, &lens, 7)?);
//! # Ok::<(), gcpose::Error>(())
//! ```

use crate::camera::{Camera, Intrinsics, Pose, Rig};
use crate::{Error, Result};
use nalgebra::{Matrix3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

/// Image size and focal length shared by the cameras of a procedural rig.
///
/// Example: [the module's](crate::rigs::procedural#example).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lens {
    /// Image width and height, px. Default 1920 × 1080 (Panoptic's HD cameras).
    pub image_size: [f64; 2],
    /// Focal length, px. Default 1000 (a 88° horizontal field of view at 1920 px, so that the
    /// default rigs frame the whole subject from 3 m).
    pub focal_px: f64,
}

impl Default for Lens {
    fn default() -> Self {
        Self {
            image_size: [1920.0, 1080.0],
            focal_px: 1000.0,
        }
    }
}

impl Lens {
    /// Finite, positive sizes and focal length.
    ///
    /// Example: [the module's](crate::rigs::procedural#example).
    pub fn validate(&self) -> Result<()> {
        let ok = |v: f64| v.is_finite() && v > 0.0;
        if !(ok(self.image_size[0]) && ok(self.image_size[1]) && ok(self.focal_px)) {
            return Err(Error::Invalid(format!(
                "lens: image size {:?} and focal {} px must be finite and positive",
                self.image_size, self.focal_px
            )));
        }
        Ok(())
    }

    /// `K` with the principal point at the image centre.
    ///
    /// Example: [the module's](crate::rigs::procedural#example).
    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics::new(
            self.focal_px,
            self.image_size[0] / 2.0,
            self.image_size[1] / 2.0,
        )
    }
}

/// An axis-aligned box that must be seen whole by every camera.
///
/// Example: [the module's](crate::rigs::procedural#example).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SubjectBox {
    /// Lower corner, m.
    pub min: Vector3<f64>,
    /// Upper corner, m.
    pub max: Vector3<f64>,
}

impl Default for SubjectBox {
    /// A standing adult with arms down or slightly raised: 1 m × 1 m × 1.9 m on the floor.
    fn default() -> Self {
        Self {
            min: Vector3::new(-0.5, -0.5, 0.0),
            max: Vector3::new(0.5, 0.5, 1.9),
        }
    }
}

impl SubjectBox {
    /// The eight corners.
    ///
    /// Example: [the module's](crate::rigs::procedural#example).
    pub fn corners(&self) -> [Vector3<f64>; 8] {
        std::array::from_fn(|i| {
            Vector3::new(
                if i & 1 == 0 { self.min.x } else { self.max.x },
                if i & 2 == 0 { self.min.y } else { self.max.y },
                if i & 4 == 0 { self.min.z } else { self.max.z },
            )
        })
    }

    /// Whether every corner is in front of `camera` and projects inside its image.
    ///
    /// Example: [the module's](crate::rigs::procedural#example).
    pub fn seen_by(&self, camera: &Camera) -> bool {
        self.corners()
            .iter()
            .all(|x| camera.depth(x) > 0.0 && camera.in_image(&camera.project(x)))
    }
}

/// Pelvis height of the default subject, the default target of every procedural rig.
///
/// Example: [the module's](crate::rigs::procedural#example).
pub fn default_target() -> Vector3<f64> {
    Vector3::new(0.0, 0.0, 1.0)
}

fn camera_at(i: usize, eye: &Vector3<f64>, target: &Vector3<f64>, lens: &Lens) -> Result<Camera> {
    let pose = Pose::look_at(eye, target, &Vector3::z()).ok_or_else(|| {
        Error::Invalid(format!(
            "camera {i} at {eye:?} cannot look at {target:?} with z up (same point or looking straight up or down)"
        ))
    })?;
    Ok(Camera::new(
        format!("cam_{i:02}"),
        lens.intrinsics(),
        pose,
        lens.image_size,
    ))
}

fn positive(name: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Error::Invalid(format!(
            "{name} = {v} must be finite and positive"
        )))
    }
}

/// `n` cameras evenly spaced on a horizontal circle of `radius_m` around the z axis at height
/// `height_m`, camera `i` at azimuth `2π i / n` (camera 0 on +x), all looking at `target`.
///
/// Example: [the module's](crate::rigs::procedural#example).
pub fn ring(
    n: usize,
    radius_m: f64,
    height_m: f64,
    target: &Vector3<f64>,
    lens: &Lens,
) -> Result<Rig> {
    lens.validate()?;
    positive("ring radius_m", radius_m)?;
    if n == 0 || !height_m.is_finite() {
        return Err(Error::Invalid(format!(
            "ring: {n} cameras at height {height_m} m: need at least one camera and a finite height"
        )));
    }
    (0..n)
        .map(|i| {
            let a = 2.0 * PI * i as f64 / n as f64;
            let eye = Vector3::new(radius_m * a.cos(), radius_m * a.sin(), height_m);
            camera_at(i, &eye, target, lens)
        })
        .collect::<Result<Vec<_>>>()
        .map(Rig::new)
}

/// A dome: cameras on a sphere around `target`, in horizontal rings at the given elevations.
///
/// Example: [the module's](crate::rigs::procedural#example).
#[derive(Clone, Debug, PartialEq)]
pub struct DomeOptions {
    /// Number of cameras. Default 31, like Panoptic Studio's HD cameras.
    pub n: usize,
    /// Distance from every camera to the target, m. Default 3.0 (Panoptic's dome is 5.5 m
    /// across).
    pub radius_m: f64,
    /// Elevation of each ring above the target's horizontal plane, degrees, strictly between
    /// -90 and 90. Default `[-10, 15, 40]`.
    pub elevations_deg: Vec<f64>,
    /// The point every camera looks at. Default [`default_target`].
    pub target: Vector3<f64>,
}

impl Default for DomeOptions {
    fn default() -> Self {
        Self {
            n: 31,
            radius_m: 3.0,
            elevations_deg: vec![-10.0, 15.0, 40.0],
            target: default_target(),
        }
    }
}

impl DomeOptions {
    /// At least one camera per ring, a positive radius, elevations inside (-90°, 90°).
    ///
    /// Example: [the module's](crate::rigs::procedural#example).
    pub fn validate(&self) -> Result<()> {
        positive("dome radius_m", self.radius_m)?;
        if self.elevations_deg.is_empty() || self.n < self.elevations_deg.len() {
            return Err(Error::Invalid(format!(
                "dome: {} cameras for {} rings: need at least one camera per ring",
                self.n,
                self.elevations_deg.len()
            )));
        }
        if let Some(e) = self
            .elevations_deg
            .iter()
            .find(|e| !(e.is_finite() && e.abs() < 90.0))
        {
            return Err(Error::Invalid(format!(
                "dome: elevation {e}° is not strictly between -90° and 90°"
            )));
        }
        Ok(())
    }

    /// How many cameras each ring gets: proportional to the ring's circumference
    /// (`cos(elevation)`), at least one, by largest remainders so that they add up to `n`.
    ///
    /// Example: [the module's](crate::rigs::procedural#example).
    pub fn ring_counts(&self) -> Vec<usize> {
        let rings = self.elevations_deg.len();
        let w: Vec<f64> = self
            .elevations_deg
            .iter()
            .map(|e| e.to_radians().cos())
            .collect();
        let total: f64 = w.iter().sum();
        // One camera per ring first, the rest shared out by weight.
        let spare = self.n.saturating_sub(rings) as f64;
        let share: Vec<f64> = w.iter().map(|wi| spare * wi / total).collect();
        let mut counts: Vec<usize> = share.iter().map(|s| 1 + s.floor() as usize).collect();
        let mut order: Vec<usize> = (0..rings).collect();
        order.sort_by(|&a, &b| {
            let (ra, rb) = (share[a] - share[a].floor(), share[b] - share[b].floor());
            rb.total_cmp(&ra).then(a.cmp(&b))
        });
        let mut left = self.n.saturating_sub(counts.iter().sum());
        for &i in order.iter().cycle().take(rings * 2) {
            if left == 0 {
                break;
            }
            counts[i] += 1;
            left -= 1;
        }
        counts
    }
}

/// The dome of `opts`: ring `k` holds [`DomeOptions::ring_counts`]`[k]` cameras evenly spaced
/// in azimuth, each ring rotated by half a spacing from the one below so that cameras do not
/// stack in columns. Cameras are numbered ring by ring, lowest elevation first as listed.
///
/// Example: [the module's](crate::rigs::procedural#example).
pub fn dome(opts: &DomeOptions, lens: &Lens) -> Result<Rig> {
    lens.validate()?;
    opts.validate()?;
    let mut cameras = Vec::with_capacity(opts.n);
    for (k, (&e, count)) in opts
        .elevations_deg
        .iter()
        .zip(opts.ring_counts())
        .enumerate()
    {
        let e = e.to_radians();
        let offset = if k % 2 == 1 { PI / count as f64 } else { 0.0 };
        for j in 0..count {
            let a = offset + 2.0 * PI * j as f64 / count as f64;
            let dir = Vector3::new(e.cos() * a.cos(), e.cos() * a.sin(), e.sin());
            let eye = opts.target + opts.radius_m * dir;
            cameras.push(camera_at(cameras.len(), &eye, &opts.target, lens)?);
        }
    }
    Ok(Rig::new(cameras))
}

/// Random camera placements around the subject.
///
/// Example: [the module's](crate::rigs::procedural#example).
#[derive(Clone, Debug, PartialEq)]
pub struct RandomPlacement {
    /// Horizontal distance from the z axis, m, drawn uniformly in `[min, max]`. Default
    /// `[2.5, 5.0]`.
    pub radius_m: [f64; 2],
    /// Camera height above the floor, m, uniform in `[min, max]`. Default `[0.5, 2.8]`.
    pub height_m: [f64; 2],
    /// The nominal target. Default [`default_target`].
    pub target: Vector3<f64>,
    /// Each camera looks at the target displaced uniformly in a cube of this half-size, m.
    /// Default 0.2.
    pub target_jitter_m: f64,
    /// Roll about the optical axis, uniform in `[-roll_deg, roll_deg]`. Default 5.
    pub roll_deg: f64,
    /// A placement is redrawn until this box is seen whole (see [`SubjectBox::seen_by`]).
    pub subject: SubjectBox,
}

impl Default for RandomPlacement {
    fn default() -> Self {
        Self {
            radius_m: [2.5, 5.0],
            height_m: [0.5, 2.8],
            target: default_target(),
            target_jitter_m: 0.2,
            roll_deg: 5.0,
            subject: SubjectBox::default(),
        }
    }
}

/// Placements tried per camera before [`random`] gives up.
///
/// Example: [the module's](crate::rigs::procedural#example).
pub const RANDOM_MAX_TRIES: usize = 1000;

impl RandomPlacement {
    /// Ordered, finite, non-negative ranges with a positive radius.
    ///
    /// Example: [the module's](crate::rigs::procedural#example).
    pub fn validate(&self) -> Result<()> {
        let range = |name: &str, r: [f64; 2]| {
            if r[0].is_finite() && r[1].is_finite() && r[0] <= r[1] {
                Ok(())
            } else {
                Err(Error::Invalid(format!(
                    "random placement: {name} {r:?} is not an ordered finite range"
                )))
            }
        };
        range("radius_m", self.radius_m)?;
        range("height_m", self.height_m)?;
        positive("random placement radius_m[0]", self.radius_m[0])?;
        let ok = |v: f64| v.is_finite() && v >= 0.0;
        if !(ok(self.target_jitter_m) && ok(self.roll_deg)) {
            return Err(Error::Invalid(format!(
                "random placement: target_jitter_m {} and roll_deg {} must be finite and >= 0",
                self.target_jitter_m, self.roll_deg
            )));
        }
        Ok(())
    }
}

/// `n` cameras placed at random (uniform azimuth, radius and height from `placement`), each
/// looking at a jittered target with a small roll, redrawn until it sees the subject box
/// whole. Deterministic for a given `seed`. `Error::Degenerate` when a camera cannot be placed
/// in [`RANDOM_MAX_TRIES`] draws (the lens is too narrow for the distances asked).
///
/// Example: [the module's](crate::rigs::procedural#example).
pub fn random(n: usize, placement: &RandomPlacement, lens: &Lens, seed: u64) -> Result<Rig> {
    lens.validate()?;
    placement.validate()?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let uniform = |rng: &mut ChaCha8Rng, r: [f64; 2]| {
        if r[0] < r[1] {
            rng.random_range(r[0]..r[1])
        } else {
            r[0]
        }
    };
    let j = placement.target_jitter_m;
    let mut cameras = Vec::with_capacity(n);
    for i in 0..n {
        let mut placed = None;
        for _ in 0..RANDOM_MAX_TRIES {
            let a = rng.random_range(0.0..2.0 * PI);
            let r = uniform(&mut rng, placement.radius_m);
            let h = uniform(&mut rng, placement.height_m);
            let eye = Vector3::new(r * a.cos(), r * a.sin(), h);
            let jitter = Vector3::from_fn(|_, _| uniform(&mut rng, [-j, j]));
            let roll = uniform(&mut rng, [-placement.roll_deg, placement.roll_deg]).to_radians();
            let Ok(mut cam) = camera_at(i, &eye, &(placement.target + jitter), lens) else {
                continue;
            };
            // Roll about the optical axis: rotate the camera frame about its own z.
            let rz = Matrix3::new(
                roll.cos(),
                -roll.sin(),
                0.0,
                roll.sin(),
                roll.cos(),
                0.0,
                0.0,
                0.0,
                1.0,
            );
            cam.pose = Pose::from_center(rz * cam.pose.r, &eye);
            if placement.subject.seen_by(&cam) {
                placed = Some(cam);
                break;
            }
        }
        cameras.push(placed.ok_or_else(|| {
            Error::Degenerate(format!(
                "random rig: camera {i} could not see the subject box in {RANDOM_MAX_TRIES} placements"
            ))
        })?);
    }
    Ok(Rig::new(cameras))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn assert_all_see(rig: &Rig, b: &SubjectBox) {
        for c in &rig.cameras {
            assert!(
                b.seen_by(c),
                "{} at {} misses the subject",
                c.name,
                c.center()
            );
            // The optical axis (image centre) hits the target region.
            let d = c.pose.r.row(2).transpose();
            assert!(d.z.abs() < 0.99, "{}", c.name);
        }
    }

    #[test]
    fn ring_cameras_sit_on_the_circle_and_see_the_subject() {
        let lens = Lens::default();
        let rig = ring(8, 3.5, 1.6, &default_target(), &lens).unwrap();
        assert_eq!(rig.len(), 8);
        for c in &rig.cameras {
            let e = c.center();
            assert!((e.xy().norm() - 3.5).abs() < 1e-12 && (e.z - 1.6).abs() < 1e-12);
            let t = c.pose.transform(&default_target());
            assert!(t.x.abs() < 1e-12 && t.y.abs() < 1e-12 && t.z > 0.0);
            // Image up is world up: the head projects above the feet.
            let head = c.project(&Vector3::new(0.0, 0.0, 1.8));
            let feet = c.project(&Vector3::new(0.0, 0.0, 0.0));
            assert!(head.y < feet.y);
        }
        assert_all_see(&rig, &SubjectBox::default());
        assert!(ring(0, 3.0, 1.0, &default_target(), &lens).is_err());
        assert!(ring(4, -3.0, 1.0, &default_target(), &lens).is_err());
    }

    #[test]
    fn dome_has_the_requested_count_and_sees_the_subject() {
        let lens = Lens::default();
        for n in [3, 10, 31, 64] {
            let opts = DomeOptions {
                n,
                ..DomeOptions::default()
            };
            let rig = dome(&opts, &lens).unwrap();
            assert_eq!(rig.len(), n);
            assert_eq!(opts.ring_counts().iter().sum::<usize>(), n);
            assert_all_see(&rig, &SubjectBox::default());
            for c in &rig.cameras {
                assert!(((c.center() - opts.target).norm() - opts.radius_m).abs() < 1e-12);
            }
        }
        let opts = DomeOptions::default();
        // Rings proportional to cos(elevation): the 40° ring is the smallest.
        let counts = opts.ring_counts();
        assert!(counts[2] < counts[1] && counts[2] < counts[0], "{counts:?}");
        assert!(
            dome(
                &DomeOptions {
                    n: 2,
                    ..DomeOptions::default()
                },
                &lens
            )
            .is_err()
        );
        assert!(
            dome(
                &DomeOptions {
                    elevations_deg: vec![90.0],
                    ..DomeOptions::default()
                },
                &lens
            )
            .is_err()
        );
    }

    #[test]
    fn random_rigs_are_seeded_and_see_the_subject() {
        let lens = Lens::default();
        let p = RandomPlacement::default();
        let a = random(12, &p, &lens, 7).unwrap();
        let b = random(12, &p, &lens, 7).unwrap();
        let c = random(12, &p, &lens, 8).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_all_see(&a, &p.subject);
        for cam in &a.cameras {
            let e = cam.center();
            let r = e.xy().norm();
            assert!(r >= p.radius_m[0] && r <= p.radius_m[1]);
            assert!(e.z >= p.height_m[0] && e.z <= p.height_m[1]);
        }
        // A lens too narrow for the distances cannot frame the subject: an error, not a loop.
        let narrow = Lens {
            focal_px: 20000.0,
            ..lens
        };
        assert!(matches!(
            random(1, &p, &narrow, 1),
            Err(Error::Degenerate(_))
        ));
    }
}
