//! Keypoints of a [`Layout`] from a CMU motion-capture skeleton: each keypoint is a CMU joint,
//! a midpoint of two joints, or a point rigidly attached to a joint's frame.
//!
//! # Where each keypoint comes from
//!
//! CMU's BVH skeleton puts a joint at the start of each ASF bone, so `LeftHip`, `LeftKnee`,
//! `LeftAnkle` are the hip, knee and ankle joint centres, `LeftShoulder`, `LeftElbow`,
//! `LeftWrist` the shoulder (glenohumeral), elbow and wrist centres, `LeftToe` the toe
//! (metatarsophalangeal) joint and `LeftToe_End` the end of the toes. On the spine, `Neck` (the
//! start of the upper neck) sits at shoulder height on the midline and `Head` (the start of the
//! head bone) at about chin height; `Head_End` lies on the head's axis, and we take it to be at
//! nose-tip height (on 131_01, standing: shoulders 1.24-1.27 m, `Neck` 1.27 m, `Head` 1.36 m,
//! `Head_End` 1.45 m). That choice is the head model's one assumption about the CMU skeleton:
//! with it the standing stature of 131_01 (head top above the lowest heel or toe tip) is
//! 1.60 m, against 1.63 m predicted from the leg length by Winter's fractions
//! ([`stature_from_legs`]); Winter's proportions would put that subject's nose about 0.04 m
//! higher than `Head_End`, so the head top may be low by that much.
//!
//! The joint names are bvh11's (CMU 131_01). Files in cgspeed's naming (fairmotion's 01_01:
//! `LeftUpLeg`, `LeftLeg`, `LeftFoot`, `LeftArm`, `Spine`, `Neck1`, ...) name the same joints
//! of the same ASF skeleton and are read through [`Motion::cmu_joint`].
//!
//! | keypoint | source |
//! |---|---|
//! | `LShoulder`, `LElbow`, `LWrist`, `LHip`, `LKnee`, `LAnkle` (and `R`) | the joint `Left<part>` (`Right<part>`) |
//! | `Neck` (BODY_25, COCO-19, HALPE-26), `Thorax` (Human3.6M) | `Neck` |
//! | `UpperNeck` (BODY_25B) | `Head` |
//! | `MidHip`, `Hip` (Human3.6M, HALPE-26), `BodyCenter` (COCO-19) | midpoint of `LeftHip` and `RightHip` |
//! | `Spine` (Human3.6M) | `Chest` (the top of the lower back, halfway from the pelvis to the neck) |
//! | `Nose`, `LEye`, `REye`, `LEar`, `REar`, `HeadTop`, `Head` (head top in HALPE-26 and Human3.6M) | `Head_End` plus an offset in the head's frame |
//! | `LHeel` | `LeftAnkle` plus an offset in the ankle's frame |
//! | `LBigToe` | `LeftToe_End` plus an offset in the toe's frame |
//! | `LSmallToe` | `LeftToe` plus an offset in the toe's frame |
//!
//! The offsets are the [`adult`] model's, `(left, forward, up)` in metres, mirrored (`left`
//! negated) on the right side. A joint's frame is its global rotation from forward kinematics
//! ([`Motion::rotations`]) applied to the rest pose, in which a CMU subject stands upright
//! facing `-y` (world) with the left along `+x`. So the face points turn with the head (yaw,
//! pitch and roll) and stay rigidly attached to it, and the heel and toe tips move with the
//! foot and the toes.
//!
//! # Example
//!
//! ```
//! use gcpose::layout::Layout;
//! use gcpose::motion::mapping::{MAX_MOTION_EXTENT_M, Source, implausible_keypoint, keypoints, source, stature_from_legs};
//! use gcpose::motion::{Bvh, CMU_UNIT_METRES, Motion};
//!
//! let walk = Motion::from_bvh(&Bvh::read("data/mocap/cmu/01_01_first360.bvh".as_ref())?, CMU_UNIT_METRES);
//! let layout = Layout::Body25b;
//! let k = keypoints(&walk, layout)?;
//! assert_eq!((k.len(), k[0].len()), (walk.len(), layout.num_keypoints()));
//! assert_eq!(implausible_keypoint(&k, layout), None);
//! let h = stature_from_legs(&walk)?;
//! assert!((1.4..2.1).contains(&h), "stature {h} m");
//! // The head top is above the ankles by about the stature.
//! let (top, ankle) = (layout.index_of("HeadTop").unwrap(), layout.index_of("LAnkle").unwrap());
//! assert!((k[0][top].z - k[0][ankle].z - h).abs() < 0.3 * h);
//! assert!(matches!(source("LAnkle"), Some(Source::Joint(_))));
//! assert_eq!(source("Tail"), None);
//! // A keypoint thrown far away (a corrupt channel) is named.
//! let mut bad = k.clone();
//! bad[3][top].x += 2.0 * MAX_MOTION_EXTENT_M;
//! assert!(implausible_keypoint(&bad, layout).is_some());
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::Motion;
use super::kinematics::CMU_NAMINGS;
use crate::layout::{Layout, adult};
use crate::{Error, Result};
use nalgebra::Vector3;

/// How a keypoint is computed from the skeleton.
///
/// Example: [the module's](crate::motion::mapping#example).
#[derive(Clone, Debug, PartialEq)]
pub enum Source {
    /// The position of a joint.
    Joint(String),
    /// The midpoint of two joints.
    Midpoint(String, String),
    /// `position(origin) + rotation(frame) · offset`, with `offset` in world rest-pose axes.
    Attached {
        /// The joint whose rotation carries the offset.
        frame: String,
        /// The joint the offset starts from.
        origin: String,
        /// The offset in world axes of the rest pose, metres.
        offset: Vector3<f64>,
    },
}

/// `(left, forward, up)` to world rest-pose axes (left `+x`, forward `-y`, up `+z`).
fn rest(v: [f64; 3], mirror: bool) -> Vector3<f64> {
    let left = if mirror { -v[0] } else { v[0] };
    Vector3::new(left, -v[1], v[2])
}

/// The source of a keypoint by its layout name (see the module documentation); `None` for a
/// name that no layout uses.
///
/// Example: [the module's](crate::motion::mapping#example).
pub fn source(keypoint: &str) -> Option<Source> {
    let joint = |j: String| Some(Source::Joint(j));
    let attached = |frame: String, origin: String, offset: [f64; 3], mirror: bool| {
        Some(Source::Attached {
            frame,
            origin,
            offset: rest(offset, mirror),
        })
    };
    let head =
        |offset: [f64; 3], mirror: bool| attached("Head".into(), "Head_End".into(), offset, mirror);
    let sided = keypoint
        .strip_prefix('L')
        .map(|p| ("Left", p, false))
        .or_else(|| keypoint.strip_prefix('R').map(|p| ("Right", p, true)));
    if let Some((side, part, mirror)) = sided {
        return match part {
            "Shoulder" | "Elbow" | "Wrist" | "Hip" | "Knee" | "Ankle" => {
                joint(format!("{side}{part}"))
            }
            "Eye" => head(adult::LEFT_EYE, mirror),
            "Ear" => head(adult::LEFT_EAR, mirror),
            "Heel" => attached(
                format!("{side}Ankle"),
                format!("{side}Ankle"),
                adult::LEFT_HEEL,
                mirror,
            ),
            "BigToe" => attached(
                format!("{side}Toe"),
                format!("{side}Toe_End"),
                adult::LEFT_BIG_TOE,
                mirror,
            ),
            "SmallToe" => attached(
                format!("{side}Toe"),
                format!("{side}Toe"),
                adult::LEFT_SMALL_TOE,
                mirror,
            ),
            _ => None,
        };
    }
    match keypoint {
        "Neck" | "Thorax" => joint("Neck".into()),
        "UpperNeck" => joint("Head".into()),
        "Spine" => joint("Chest".into()),
        "MidHip" | "Hip" | "BodyCenter" => {
            Some(Source::Midpoint("LeftHip".into(), "RightHip".into()))
        }
        "Nose" => head(adult::NOSE, false),
        "HeadTop" | "Head" => head(adult::HEAD_TOP, false),
        _ => None,
    }
}

/// A source resolved to joint indices.
enum Resolved {
    Joint(usize),
    Midpoint(usize, usize),
    Attached(usize, usize, Vector3<f64>),
}

fn resolve(motion: &Motion, layout: Layout, keypoint: &str) -> Result<Resolved> {
    let src = source(keypoint).ok_or_else(|| {
        Error::Invalid(format!(
            "layout {layout}: no mapping from a CMU skeleton to keypoint {keypoint}"
        ))
    })?;
    let find = |j: &str| {
        motion.cmu_joint(j).ok_or_else(|| {
            let other = CMU_NAMINGS
                .iter()
                .find(|(bvh11, _)| *bvh11 == j)
                .map_or(String::new(), |(_, cgspeed)| {
                    format!(", '{cgspeed}' in cgspeed's naming")
                });
            Error::Invalid(format!(
                "layout {layout}, keypoint {keypoint}: the skeleton has no joint '{j}'{other} \
                 (a CMU skeleton is expected)"
            ))
        })
    };
    Ok(match src {
        Source::Joint(j) => Resolved::Joint(find(&j)?),
        Source::Midpoint(a, b) => Resolved::Midpoint(find(&a)?, find(&b)?),
        Source::Attached {
            frame,
            origin,
            offset,
        } => Resolved::Attached(find(&frame)?, find(&origin)?, offset),
    })
}

/// A keypoint farther than this from the motion's median position (in any frame) is not a
/// person's: a corrupt channel value of the BVH. A subject walks a few metres in a take.
///
/// Example: [the module's](crate::motion::mapping#example).
pub const MAX_MOTION_EXTENT_M: f64 = 100.0;

/// The first keypoint of `keypoints` (`[frame][keypoint]`, metres, as [`keypoints`] returns
/// them) that is not finite or lies farther than [`MAX_MOTION_EXTENT_M`] from the median of
/// every keypoint, as a message naming the frame (of the motion's `MOTION` section, from 0) and
/// the keypoint; `None` when every keypoint is plausible.
///
/// Example: [the module's](crate::motion::mapping#example).
pub fn implausible_keypoint(keypoints: &[Vec<Vector3<f64>>], layout: Layout) -> Option<String> {
    let names = layout.keypoint_names();
    let name = |j: usize| {
        names
            .get(j)
            .map_or_else(|| j.to_string(), |n| n.to_string())
    };
    let mut axes: [Vec<f64>; 3] = Default::default();
    for x in keypoints.iter().flatten() {
        if x.iter().all(|v| v.is_finite()) {
            for (a, v) in axes.iter_mut().zip(x.iter()) {
                a.push(*v);
            }
        }
    }
    let mut median = Vector3::zeros();
    for (k, a) in axes.iter_mut().enumerate() {
        a.sort_by(f64::total_cmp);
        median[k] = a.get(a.len() / 2).copied().unwrap_or(0.0);
    }
    for (f, frame) in keypoints.iter().enumerate() {
        for (j, x) in frame.iter().enumerate() {
            let finite = x.iter().all(|v| v.is_finite());
            if !finite || (x - median).norm() > MAX_MOTION_EXTENT_M {
                return Some(format!(
                    "frame {f} (of the MOTION section, from 0): keypoint {} is at ({:.3e}, {:.3e}, {:.3e}) m, {}: a corrupt channel value",
                    name(j),
                    x.x,
                    x.y,
                    x.z,
                    if finite {
                        format!(
                            "more than {MAX_MOTION_EXTENT_M} m from the motion's median position"
                        )
                    } else {
                        "not finite".to_string()
                    }
                ));
            }
        }
    }
    None
}

/// The keypoints of `layout`, `[frame][keypoint]`, in the motion's world (metres, z up), by
/// the rules of the module documentation. Errors when the skeleton lacks a CMU joint that a
/// keypoint needs, or when the motion's rotations do not match its positions.
///
/// Example: [the module's](crate::motion::mapping#example).
pub fn keypoints(motion: &Motion, layout: Layout) -> Result<Vec<Vec<Vector3<f64>>>> {
    if motion.rotations.len() != motion.positions.len() {
        return Err(Error::Invalid(format!(
            "motion has {} frames of positions but {} of rotations",
            motion.positions.len(),
            motion.rotations.len()
        )));
    }
    let sources: Vec<Resolved> = layout
        .keypoint_names()
        .iter()
        .map(|k| resolve(motion, layout, k))
        .collect::<Result<_>>()?;
    let n = motion.names.len();
    motion
        .positions
        .iter()
        .zip(&motion.rotations)
        .enumerate()
        .map(|(f, (p, r))| {
            if p.len() != n || r.len() != n {
                return Err(Error::Invalid(format!(
                    "motion frame {f}: {} positions and {} rotations for {n} joints",
                    p.len(),
                    r.len()
                )));
            }
            Ok(sources
                .iter()
                .map(|s| match *s {
                    Resolved::Joint(j) => p[j],
                    Resolved::Midpoint(a, b) => (p[a] + p[b]) * 0.5,
                    Resolved::Attached(frame, origin, ref offset) => p[origin] + r[frame] * offset,
                })
                .collect())
        })
        .collect()
}

/// The subject's stature predicted from its leg, `H = (thigh + shank) / 0.491` with Winter's
/// fractions (thigh 0.245 H, shank 0.246 H), averaged over both legs at the first frame.
/// Errors when the skeleton lacks the CMU leg joints or the motion has no frame.
///
/// Example: [the module's](crate::motion::mapping#example).
pub fn stature_from_legs(motion: &Motion) -> Result<f64> {
    let f = motion
        .positions
        .first()
        .ok_or_else(|| Error::Invalid("motion has no frame".into()))?;
    let mut leg = 0.0;
    for side in ["Left", "Right"] {
        let j = |p: &str| {
            motion
                .cmu_joint(&format!("{side}{p}"))
                .ok_or_else(|| Error::Invalid(format!("the skeleton has no joint '{side}{p}'")))
        };
        let (hip, knee, ankle) = (j("Hip")?, j("Knee")?, j("Ankle")?);
        leg += (f[hip] - f[knee]).norm() + (f[knee] - f[ankle]).norm();
    }
    Ok(leg / 2.0 / 0.491)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::{Bvh, CMU_UNIT_METRES};
    use std::path::Path;
    use std::sync::OnceLock;

    #[test]
    fn a_corrupt_channel_value_is_named_by_frame_and_keypoint() {
        let layout = Layout::Body25b;
        let kp = keypoints(cmu_131_01(), layout).expect("maps");
        assert!(implausible_keypoint(&kp, layout).is_none());
        let mut bad = kp.clone();
        bad[17][3] = Vector3::new(1e308 * CMU_UNIT_METRES, 0.0, 1.0);
        let e = implausible_keypoint(&bad, layout).expect("implausible");
        assert!(
            e.starts_with("frame 17 ") && e.contains(layout.keypoint_names()[3]),
            "{e}"
        );
        bad[17][3].x = f64::NAN;
        assert!(
            implausible_keypoint(&bad, layout)
                .expect("NaN")
                .contains("not finite")
        );
    }

    fn cmu_131_01() -> &'static Motion {
        static M: OnceLock<Motion> = OnceLock::new();
        M.get_or_init(|| {
            let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/mocap/cmu/131_01.bvh");
            Motion::from_bvh(&Bvh::read(&path).expect("valid"), CMU_UNIT_METRES)
        })
    }

    /// The first 360 frames (3 s: standing, a crouch, a jump) of CMU 01_01 in cgspeed's naming
    /// (fairmotion's copy).
    fn cmu_01_01() -> &'static Motion {
        static M: OnceLock<Motion> = OnceLock::new();
        M.get_or_init(|| {
            let path =
                Path::new(env!("CARGO_MANIFEST_DIR")).join("data/mocap/cmu/01_01_first360.bvh");
            Motion::from_bvh(&Bvh::read(&path).expect("valid"), CMU_UNIT_METRES)
        })
    }

    fn at(layout: Layout, name: &str) -> usize {
        layout.index_of(name).expect("keypoint of the layout")
    }

    /// Head top above the lowest foot keypoint (heels, toe tips) at frame `f`.
    fn stature(kp: &[Vec<Vector3<f64>>], f: usize) -> f64 {
        let l = Layout::Body25b;
        let floor = l
            .feet()
            .iter()
            .map(|&k| kp[f][k].z)
            .fold(f64::INFINITY, f64::min);
        kp[f][at(l, "HeadTop")].z - floor
    }

    #[test]
    fn every_layout_maps_and_every_keypoint_has_a_source() {
        let m = cmu_131_01();
        for l in Layout::ALL {
            let kp = keypoints(m, l).expect("CMU skeleton");
            assert_eq!(kp.len(), m.len());
            assert!(kp.iter().all(|f| f.len() == l.num_keypoints()));
        }
        assert!(source("LPinky").is_none() && source("Tail").is_none());
        let mut broken = m.clone();
        broken.names[m.joint("Head_End").expect("end site")] = "Skull".into();
        let e = keypoints(&broken, Layout::Coco17)
            .expect_err("no Head_End")
            .to_string();
        assert!(e.contains("Head_End") && e.contains("Nose"), "{e}");
        broken.rotations.clear();
        assert!(keypoints(&broken, Layout::H36m17).is_err());
    }

    #[test]
    fn stature_of_131_01_is_adult_and_agrees_with_the_legs() {
        let m = cmu_131_01();
        let kp = keypoints(m, Layout::Body25b).expect("CMU skeleton");
        let from_legs = stature_from_legs(m).expect("legs");
        // The sequence starts and ends standing.
        let (first, last) = (stature(&kp, 0), stature(&kp, m.len() - 1));

        // Standing at the start: the tallest of the first second's frames.
        let standing = (0..120).map(|f| stature(&kp, f)).fold(0.0, f64::max);
        eprintln!(
            "stature: standing {standing:.5} m (first frame {first:.3}, last {last:.3}), \
             from the legs {from_legs:.3} m"
        );
        // The issue's range for an adult subject.
        assert!((1.6..=1.9).contains(&standing), "stature {standing}");
        assert!(
            (standing - from_legs).abs() < 0.05 * from_legs,
            "{standing} vs legs {from_legs}"
        );
        // The last frames are a stop with bent knees and bowed head: shorter, still adult.
        assert!(last > 1.45 && last < standing && first <= standing);
    }

    #[test]
    fn rigid_bones_keep_their_length_and_all_bones_are_near_the_adult_model() {
        let m = cmu_131_01();
        let h = stature_from_legs(m).expect("legs");
        for l in Layout::ALL {
            let kp = keypoints(m, l).expect("CMU skeleton");
            for b in l.bones() {
                let lengths: Vec<f64> = kp
                    .iter()
                    .map(|f| (f[b.child] - f[b.parent]).norm())
                    .collect();
                let name = format!(
                    "{l} {}-{}",
                    l.keypoint_names()[b.parent],
                    l.keypoint_names()[b.child]
                );
                if b.segment.is_rigid() {
                    for x in &lengths {
                        assert!(
                            (x - lengths[0]).abs() < 1e-9,
                            "{name} drifts: {x} vs {}",
                            lengths[0]
                        );
                    }
                }
                // Against the model scaled to this subject's stature.
                let mean = lengths.iter().sum::<f64>() / lengths.len() as f64;
                let model = b.segment.length_for_stature(h);
                assert!(
                    (mean / model - 1.0).abs() < 0.25,
                    "{name}: {mean:.3} m, model {model:.3} m"
                );
            }
        }
    }

    #[test]
    fn left_keypoints_are_on_the_left_and_the_face_and_toes_point_forward() {
        let m = cmu_131_01();
        let hips = m.joint("Hips").expect("root");
        for l in Layout::ALL {
            let kp = keypoints(m, l).expect("CMU skeleton");
            let pairs = l.left_right_pairs();
            let mut right_of = vec![0usize; pairs.len()];
            let mut frames = 0;
            for f in (0..m.len()).step_by(7) {
                frames += 1;
                // The pelvis's left axis (rest-pose +x turned by the root).
                let left = m.rotations[f][hips] * Vector3::x();
                let forward = m.rotations[f][hips] * -Vector3::y();
                for (k, [a, b]) in pairs.iter().enumerate() {
                    let name = l.keypoint_names()[*a];
                    if (kp[f][*a] - kp[f][*b]).dot(&left) > 0.0 {
                        continue;
                    }
                    right_of[k] += 1;
                    // Shoulders, hips, eyes and ears never cross; feet and hands may (131_01
                    // has a crossover step near frame 450).
                    let trunk_or_head = ["LShoulder", "LHip", "LEye", "LEar"].contains(&name);
                    assert!(!trunk_or_head, "{l} frame {f}: {name} is right of its twin");
                }
                // The face looks the way the pelvis faces while the head is upright (near
                // frame 371 the subject bends down and looks at the floor).
                let head_up = m.rotations[f][m.joint("Head").expect("joint")] * Vector3::z();
                let ids = (l.index_of("Nose"), l.index_of("LEar"), l.index_of("REar"));
                if let (Some(nose), Some(le), Some(re), true) =
                    (ids.0, ids.1, ids.2, head_up.z > 0.8)
                {
                    let ears = (kp[f][le] + kp[f][re]) * 0.5;
                    assert!((kp[f][nose] - ears).dot(&forward) > 0.0, "{l} frame {f}");
                }
                // Along the foot's own axis (ankle joint to toe joint, from positions only),
                // the heel is behind the ankle and the toe tips ahead of the toe joint.
                for side in ["L", "R"] {
                    let id = |n: &str| l.index_of(&format!("{side}{n}"));
                    let (Some(heel), Some(big), Some(small), Some(ankle)) =
                        (id("Heel"), id("BigToe"), id("SmallToe"), id("Ankle"))
                    else {
                        continue;
                    };
                    let full = if side == "L" { "Left" } else { "Right" };
                    let joint =
                        |n: &str| m.positions[f][m.joint(&format!("{full}{n}")).expect("joint")];
                    let axis = (joint("Toe") - joint("Ankle")).normalize();
                    let p = &kp[f];
                    assert!(
                        (p[heel] - p[ankle]).dot(&axis) < -0.03,
                        "{l} frame {f} {side}"
                    );
                    assert!(
                        (p[big] - joint("Toe")).dot(&axis) > 0.03,
                        "{l} frame {f} {side}"
                    );
                    assert!(
                        (p[small] - joint("Toe")).dot(&axis) > 0.0,
                        "{l} frame {f} {side}"
                    );
                }
            }
            for (k, [a, _]) in pairs.iter().enumerate() {
                let name = l.keypoint_names()[*a];
                assert!(
                    right_of[k] * 10 < frames,
                    "{l} {name}: right of its twin in {} of {frames} frames",
                    right_of[k]
                );
            }
        }
        // And the subject walks the way it faces: from y = 1.9 m to y = -0.7 m, facing -y.
        let f = m.len() / 2;
        let walked = m.positions[m.len() - 1][hips] - m.positions[0][hips];
        assert!(walked.y < -2.0 && (m.rotations[f][hips] * -Vector3::y()).y < -0.5);
    }

    #[test]
    fn vertical_is_up_and_feet_are_on_the_floor_when_standing() {
        // Frame 3: standing at the start of 131_01 (CMU's floor is z = 0).
        let m = cmu_131_01();
        let f = 3;
        for l in Layout::ALL {
            let kp = keypoints(m, l).expect("CMU skeleton");
            let mean = |ids: &[usize]| {
                ids.iter().map(|&k| kp[f][k]).sum::<Vector3<f64>>() / ids.len() as f64
            };
            let v = l.vertical();
            let up = (mean(&v.top) - mean(&v.bottom)).normalize();
            let tilt = up.z.clamp(-1.0, 1.0).acos().to_degrees();
            assert!(tilt < 10.0, "{l}: vertical tilted {tilt} deg");
            let lowest = l
                .feet()
                .iter()
                .map(|&k| kp[f][k].z)
                .fold(f64::INFINITY, f64::min);
            // Heels and toe tips touch the floor; ankles sit an ankle height above it.
            let floor = if l.feet().len() == 6 {
                -0.03..0.03
            } else {
                0.05..0.15
            };
            assert!(floor.contains(&lowest), "{l}: lowest foot point {lowest}");
        }
    }

    #[test]
    fn mapped_joints_are_the_cmu_joints() {
        let m = cmu_131_01();
        let kp = keypoints(m, Layout::H36m17).expect("CMU skeleton");
        let l = Layout::H36m17;
        let f = 321;
        let p = &m.positions[f];
        let j = |n: &str| p[m.joint(n).expect("joint")];
        assert_eq!(kp[f][at(l, "LKnee")], j("LeftKnee"));
        assert_eq!(kp[f][at(l, "RWrist")], j("RightWrist"));
        assert_eq!(kp[f][at(l, "Thorax")], j("Neck"));
        assert!((kp[f][at(l, "Hip")] - (j("LeftHip") + j("RightHip")) / 2.0).norm() < 1e-15);
        // The head top is the head model's height above Head_End along the head's up axis.
        let top = kp[f][at(l, "Head")];
        let up = m.rotations[f][m.joint("Head").expect("joint")] * Vector3::z();
        assert!((top - j("Head_End") - up * adult::HEAD_TOP_ABOVE_NOSE).norm() < 1e-12);
    }

    /// A file in cgspeed's naming (01_01: `LeftUpLeg`, `LeftArm`, `Neck1`, ...) maps to the same
    /// CMU joints as one in bvh11's (131_01: `LeftHip`, `LeftShoulder`, `Neck`, ...), though
    /// some names mean other joints there, and gives a body of the same build: standing
    /// stature within 5% of the legs' prediction, left keypoints on the left, feet on the
    /// floor.
    #[test]
    fn both_namings_of_the_cmu_skeleton_map_to_the_same_joints() {
        let (cg, b11) = (cmu_01_01(), cmu_131_01());
        let id = |m: &Motion, n: &str| m.joint(n).expect("joint");
        for (canonical, cgspeed) in [
            ("LeftHip", "LeftUpLeg"),
            ("LeftShoulder", "LeftArm"),
            ("Neck", "Neck1"),
            ("RightToe_End", "RightToeBase_End"),
            ("Head_End", "Head_End"),
        ] {
            assert_eq!(
                cg.cmu_joint(canonical),
                Some(id(cg, cgspeed)),
                "{canonical}"
            );
            assert_eq!(
                b11.cmu_joint(canonical),
                Some(id(b11, canonical)),
                "{canonical}"
            );
        }
        let l = Layout::H36m17;
        let kp = keypoints(cg, l).expect("CMU skeleton");
        let f = 100;
        assert_eq!(kp[f][at(l, "LKnee")], cg.positions[f][id(cg, "LeftLeg")]);
        assert_eq!(kp[f][at(l, "RWrist")], cg.positions[f][id(cg, "RightHand")]);
        assert_eq!(kp[f][at(l, "Thorax")], cg.positions[f][id(cg, "Neck1")]);
        for l in Layout::ALL {
            let kp = keypoints(cg, l).expect("CMU skeleton");
            assert_eq!(kp.len(), cg.len());
            let hips = id(cg, "Hips");
            for (f, p) in kp.iter().enumerate() {
                let left = cg.rotations[f][hips] * Vector3::x();
                let (ls, rs) = (at(l, "LShoulder"), at(l, "RShoulder"));
                assert!((p[ls] - p[rs]).dot(&left) > 0.2, "{l} frame {f}");
            }
        }
        let kp = keypoints(cg, Layout::Body25b).expect("CMU skeleton");
        let standing = stature(&kp, 0);
        let from_legs = stature_from_legs(cg).expect("legs");
        assert!(
            (standing - from_legs).abs() < 0.05 * from_legs,
            "{standing} vs legs {from_legs}"
        );
        let lowest = Layout::Body25b
            .feet()
            .iter()
            .map(|&k| kp[0][k].z)
            .fold(f64::INFINITY, f64::min);
        assert!(lowest.abs() < 0.03, "lowest foot point {lowest}");
        // A skeleton in neither naming is refused, naming the joint in bvh11's.
        let mut broken = cg.clone();
        broken.names[id(cg, "LeftLeg")] = "LeftShin".into();
        let e = keypoints(&broken, Layout::Coco17)
            .expect_err("no knee")
            .to_string();
        assert!(
            e.contains("'LeftKnee', 'LeftLeg' in cgspeed's naming"),
            "{e}"
        );
    }
}
