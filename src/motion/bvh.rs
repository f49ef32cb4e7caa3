//! A reader for BVH (Biovision hierarchy) motion-capture files, as distributed by the CMU
//! Graphics Lab Motion Capture Database.
//!
//! # Example
//!
//! ```
//! use gcpose::motion::bvh::{Bvh, Channel, Joint};
//!
//! let text = "HIERARCHY
//! ROOT Hips
//! {
//!   OFFSET 0 0 0
//!   CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
//!   JOINT Knee
//!   {
//!     OFFSET 0 -10 0
//!     CHANNELS 3 Zrotation Xrotation Yrotation
//!     End Site
//!     {
//!       OFFSET 0 -10 0
//!     }
//!   }
//! }
//! MOTION
//! Frames: 2
//! Frame Time: 0.1
//! 0 20 0 0 0 0 0 0 0
//! 0 20 0 0 0 0 90 0 0
//! ";
//! let bvh = Bvh::parse(text).expect("valid BVH");
//! assert_eq!((bvh.joints.len(), bvh.num_channels, bvh.frames.len(), bvh.frame_time), (3, 9, 2, 0.1));
//! let knee: &Joint = &bvh.joints[bvh.joint_index("Knee").expect("a joint")];
//! assert_eq!((knee.parent, knee.offset, knee.first_channel), (Some(0), [0.0, -10.0, 0.0], 6));
//! assert_eq!(knee.channels[0], Channel::Zrotation);
//! assert!(bvh.joint_index("Knee_End").is_some());
//! // Errors name the line.
//! assert!(Bvh::parse(&text.replace("Frames: 2", "Frames: x")).unwrap_err().contains("line"));
//! let walk = Bvh::read("data/mocap/cmu/01_01_first360.bvh".as_ref())?;
//! assert_eq!(walk.frames.len(), 360);
//! # Ok::<(), gcpose::Error>(())
//! ```

use crate::{Error, Result};
use std::path::Path;

/// One channel of a joint, in the order the file lists them.
///
/// Example: [the module's](crate::motion::bvh#example).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Channel {
    /// Translation along x.
    Xposition,
    /// Translation along y.
    Yposition,
    /// Translation along z.
    Zposition,
    /// Rotation about x, degrees.
    Xrotation,
    /// Rotation about y, degrees.
    Yrotation,
    /// Rotation about z, degrees.
    Zrotation,
}

impl Channel {
    fn parse(s: &str) -> Option<Self> {
        Some(match s.to_ascii_lowercase().as_str() {
            "xposition" => Channel::Xposition,
            "yposition" => Channel::Yposition,
            "zposition" => Channel::Zposition,
            "xrotation" => Channel::Xrotation,
            "yrotation" => Channel::Yrotation,
            "zrotation" => Channel::Zrotation,
            _ => return None,
        })
    }
}

/// A joint of the hierarchy. End sites are joints with no channels, named `<parent>_End`.
///
/// Example: [the module's](crate::motion::bvh#example).
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    /// Name as in the file.
    pub name: String,
    /// Index of the parent joint; `None` for the root.
    pub parent: Option<usize>,
    /// Offset from the parent, in file units.
    pub offset: [f64; 3],
    /// Channels in file order.
    pub channels: Vec<Channel>,
    /// Index of this joint's first channel in a frame's value list.
    pub first_channel: usize,
}

/// A parsed BVH file: the hierarchy (joints in file order, parents before children) and the
/// motion (one row of channel values per frame).
///
/// Example: [the module's](crate::motion::bvh#example).
#[derive(Clone, Debug, PartialEq)]
pub struct Bvh {
    /// Joints in file order.
    pub joints: Vec<Joint>,
    /// Seconds per frame.
    pub frame_time: f64,
    /// Channel values, one row per frame (`num_channels` values each).
    pub frames: Vec<Vec<f64>>,
    /// Total channels per frame.
    pub num_channels: usize,
}

struct Tokens<'a> {
    words: Vec<(usize, &'a str)>,
    pos: usize,
}

impl<'a> Tokens<'a> {
    fn new(text: &'a str) -> Self {
        let words = text
            .lines()
            .enumerate()
            .flat_map(|(i, l)| l.split_whitespace().map(move |w| (i + 1, w)))
            .collect();
        Self { words, pos: 0 }
    }
    fn next(&mut self) -> Option<(usize, &'a str)> {
        let w = self.words.get(self.pos).copied();
        self.pos += 1;
        w
    }
    fn line(&self) -> usize {
        self.words
            .get(self.pos.saturating_sub(1))
            .map_or(0, |w| w.0)
    }
}

impl Bvh {
    /// Reads and parses a BVH file.
    ///
    /// Example: [the module's](crate::motion::bvh#example).
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::parse(&text).map_err(|m| Error::parse(path, m))
    }

    /// Parses BVH text. The error message names the line.
    ///
    /// Example: [the module's](crate::motion::bvh#example).
    pub fn parse(text: &str) -> std::result::Result<Self, String> {
        let mut tok = Tokens::new(text);
        match tok.next() {
            Some((_, w)) if w.eq_ignore_ascii_case("HIERARCHY") => {}
            _ => return Err("line 1: expected HIERARCHY".into()),
        }
        let mut joints = Vec::new();
        let mut num_channels = 0;
        match tok.next() {
            Some((_, w)) if w.eq_ignore_ascii_case("ROOT") => {}
            other => {
                return Err(format!(
                    "line {}: expected ROOT, found {:?}",
                    tok.line(),
                    other.map(|o| o.1)
                ));
            }
        }
        parse_joint(&mut tok, None, &mut joints, &mut num_channels, 0)?;
        match tok.next() {
            Some((_, w)) if w.eq_ignore_ascii_case("MOTION") => {}
            other => {
                return Err(format!(
                    "line {}: expected MOTION after the hierarchy (a second ROOT or unbalanced braces?), found {:?}",
                    tok.line(),
                    other.map(|o| o.1)
                ));
            }
        }
        let expect = |tok: &mut Tokens, want: &str| match tok.next() {
            Some((_, w)) if w.eq_ignore_ascii_case(want) => Ok(()),
            other => Err(format!(
                "line {}: expected `{want}`, found {:?}",
                tok.line(),
                other.map(|o| o.1)
            )),
        };
        expect(&mut tok, "Frames:")?;
        let n_frames: usize = tok
            .next()
            .and_then(|(_, w)| w.parse().ok())
            .ok_or_else(|| format!("line {}: Frames: needs a whole number", tok.line()))?;
        expect(&mut tok, "Frame")?;
        expect(&mut tok, "Time:")?;
        let frame_time: f64 = tok
            .next()
            .and_then(|(_, w)| w.parse().ok())
            .filter(|t: &f64| t.is_finite() && *t > 0.0)
            .ok_or_else(|| format!("line {}: Frame Time: needs a positive number", tok.line()))?;
        // Frame rows are whole lines: a row with the wrong number of values is an error.
        let motion_start = tok.line();
        // The declared count only sizes the buffer, so a corrupt one cannot exhaust memory.
        let mut frames = Vec::with_capacity(n_frames.min(text.len() / 2 + 1));
        for (i, line) in text.lines().enumerate().skip(motion_start) {
            if line.trim().is_empty() {
                continue;
            }
            let vals: std::result::Result<Vec<f64>, _> =
                line.split_whitespace().map(str::parse).collect();
            let vals = vals.map_err(|_| format!("line {}: frame values must be numbers", i + 1))?;
            // `f64::from_str` reads `NaN`, `inf` and overflows to infinity: none is a pose.
            if let Some(k) = vals.iter().position(|v| !v.is_finite()) {
                return Err(format!(
                    "line {}: frame {}, channel {}: {} is not a finite number",
                    i + 1,
                    frames.len(),
                    k + 1,
                    line.split_whitespace().nth(k).unwrap_or("?")
                ));
            }
            if vals.len() != num_channels {
                return Err(format!(
                    "line {}: frame {} has {} values but the hierarchy declares {} channels",
                    i + 1,
                    frames.len(),
                    vals.len(),
                    num_channels
                ));
            }
            frames.push(vals);
        }
        if frames.len() != n_frames {
            return Err(format!(
                "Frames: {n_frames} declared but {} frame rows found",
                frames.len()
            ));
        }
        Ok(Self {
            joints,
            frame_time,
            frames,
            num_channels,
        })
    }

    /// Index of the joint named `name`.
    ///
    /// Example: [the module's](crate::motion::bvh#example).
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }
}

fn parse_offset(tok: &mut Tokens) -> std::result::Result<[f64; 3], String> {
    match tok.next() {
        Some((_, "OFFSET")) => {}
        other => {
            return Err(format!(
                "line {}: expected OFFSET, found {:?}",
                tok.line(),
                other.map(|o| o.1)
            ));
        }
    }
    let mut o = [0.0; 3];
    for v in &mut o {
        *v = tok
            .next()
            .and_then(|(_, w)| w.parse().ok())
            .filter(|v: &f64| v.is_finite())
            .ok_or_else(|| format!("line {}: OFFSET needs three finite numbers", tok.line()))?;
    }
    Ok(o)
}

/// A joint has at most 6 channels; the bound only sizes buffers.
const MAX_CHANNELS: usize = 6;

/// The deepest joint nesting read (a human skeleton is about 10 deep): deeper is a corrupt
/// file, refused before the recursion could exhaust the stack.
const MAX_DEPTH: usize = 256;

fn parse_joint(
    tok: &mut Tokens,
    parent: Option<usize>,
    joints: &mut Vec<Joint>,
    num_channels: &mut usize,
    depth: usize,
) -> std::result::Result<(), String> {
    if depth > MAX_DEPTH {
        return Err(format!(
            "line {}: joints nested more than {MAX_DEPTH} deep",
            tok.line()
        ));
    }
    let name = tok
        .next()
        .ok_or("unexpected end of file after ROOT/JOINT")?
        .1
        .to_string();
    match tok.next() {
        Some((_, "{")) => {}
        other => {
            return Err(format!(
                "line {}: expected `{{` after joint {name}, found {:?}",
                tok.line(),
                other.map(|o| o.1)
            ));
        }
    }
    let offset = parse_offset(tok)?;
    match tok.next() {
        Some((_, "CHANNELS")) => {}
        other => {
            return Err(format!(
                "line {}: joint {name}: expected CHANNELS, found {:?}",
                tok.line(),
                other.map(|o| o.1)
            ));
        }
    }
    let n: usize = tok
        .next()
        .and_then(|(_, w)| w.parse().ok())
        .ok_or_else(|| format!("line {}: joint {name}: CHANNELS needs a count", tok.line()))?;
    let mut channels = Vec::with_capacity(n.min(MAX_CHANNELS));
    for _ in 0..n {
        let (line, w) = tok.next().ok_or("unexpected end of file in CHANNELS")?;
        channels.push(Channel::parse(w).ok_or_else(|| {
            format!("line {line}: joint {name}: `{w}` is not a channel (declared CHANNELS {n}: is the count wrong?)")
        })?);
    }
    let index = joints.len();
    joints.push(Joint {
        name: name.clone(),
        parent,
        offset,
        channels,
        first_channel: *num_channels,
    });
    *num_channels += n;
    loop {
        match tok.next() {
            Some((_, "}")) => return Ok(()),
            Some((_, "JOINT")) => parse_joint(tok, Some(index), joints, num_channels, depth + 1)?,
            Some((_, "End")) => {
                match tok.next() {
                    Some((_, "Site")) => {}
                    _ => return Err(format!("line {}: expected `End Site`", tok.line())),
                }
                match tok.next() {
                    Some((_, "{")) => {}
                    _ => return Err(format!("line {}: expected `{{` after End Site", tok.line())),
                }
                let offset = parse_offset(tok)?;
                match tok.next() {
                    Some((_, "}")) => {}
                    _ => {
                        return Err(format!(
                            "line {}: expected `}}` closing End Site",
                            tok.line()
                        ));
                    }
                }
                joints.push(Joint {
                    name: format!("{name}_End"),
                    parent: Some(index),
                    offset,
                    channels: Vec::new(),
                    first_channel: *num_channels,
                });
            }
            Some((line, w)) => return Err(format!("line {line}: joint {name}: unexpected `{w}`")),
            None => {
                return Err(format!(
                    "unexpected end of file: joint {name} is not closed"
                ));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMALL: &str = "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n JOINT Knee\n {\n  OFFSET 0 -2 0\n  CHANNELS 3 Zrotation Yrotation Xrotation\n  End Site\n  {\n   OFFSET 0 -2 0\n  }\n }\n}\nMOTION\nFrames: 2\nFrame Time: 0.5\n0 1 0 0 0 0 0 0 0\n1 1 0 0 0 0 90 0 0\n";

    #[test]
    fn non_finite_values_are_refused_naming_the_line() {
        for (bad, line, needle) in [
            (
                "0 1 0 0 0 0 NaN 0 0",
                20,
                "line 20: frame 1, channel 7: NaN",
            ),
            (
                "inf 1 0 0 0 0 0 0 0",
                20,
                "line 20: frame 1, channel 1: inf",
            ),
            (
                "0 1e400 0 0 0 0 0 0 0",
                20,
                "line 20: frame 1, channel 2: 1e400",
            ),
        ] {
            let text = SMALL.replace("1 1 0 0 0 0 90 0 0", bad);
            let e = Bvh::parse(&text).expect_err(needle);
            assert!(e.contains(needle), "{e}");
            assert!(e.starts_with(&format!("line {line}:")), "{e}");
        }
        let e =
            Bvh::parse(&SMALL.replace("OFFSET 0 -2 0\n  CHANNELS", "OFFSET 0 nan 0\n  CHANNELS"))
                .expect_err("NaN offset");
        assert!(
            e.contains("line 8: OFFSET needs three finite numbers"),
            "{e}"
        );
        // Deep nesting is refused, not a stack overflow.
        let mut deep = String::from("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 0\n");
        for _ in 0..100_000 {
            deep.push_str("JOINT b { OFFSET 0 0 0 CHANNELS 0\n");
        }
        let e = Bvh::parse(&deep).expect_err("too deep");
        assert!(e.contains("nested more than"), "{e}");
    }

    #[test]
    fn parses_a_small_hierarchy() {
        let b = Bvh::parse(SMALL).expect("valid");
        assert_eq!(b.joints.len(), 3);
        assert_eq!(b.joints[2].name, "Knee_End");
        assert_eq!(b.joints[2].parent, Some(1));
        assert_eq!(b.num_channels, 9);
        assert_eq!(b.frames.len(), 2);
        assert_eq!(b.joints[1].first_channel, 6);
    }

    #[test]
    fn broken_hierarchy_and_wrong_channel_counts_are_errors_naming_the_line() {
        let unbalanced = SMALL.replacen(" }\n}\nMOTION", " }\nMOTION", 1);
        let e = Bvh::parse(&unbalanced).unwrap_err();
        assert!(e.contains("line"), "{e}");
        let short_row = SMALL.replace("1 1 0 0 0 0 90 0 0", "1 1 0 0 0 0 90 0");
        let e = Bvh::parse(&short_row).unwrap_err();
        assert!(
            e.contains("line 20") && e.contains("8 values") && e.contains("9 channels"),
            "{e}"
        );
        let bad_count = SMALL.replace("CHANNELS 3 Zrotation", "CHANNELS 4 Zrotation");
        let e = Bvh::parse(&bad_count).unwrap_err();
        assert!(e.contains("not a channel"), "{e}");
        let frames = SMALL.replace("Frames: 2", "Frames: 3");
        assert!(Bvh::parse(&frames).unwrap_err().contains("3 declared"));
        assert!(Bvh::parse("ROOT x").unwrap_err().contains("HIERARCHY"));
    }

    #[test]
    fn reads_the_cmu_files() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/mocap/cmu");
        let b = Bvh::read(&dir.join("131_01.bvh")).expect("valid CMU file");
        assert_eq!(b.frames.len(), 994);
        assert!((b.frame_time - 1.0 / 120.0).abs() < 1e-6);
        assert_eq!(
            b.joints.iter().filter(|j| !j.channels.is_empty()).count(),
            31
        );
        let missing = Bvh::read(&dir.join("nope.bvh")).unwrap_err().to_string();
        assert!(missing.contains("nope.bvh"));
    }
}
