//! Cameras of different frame rates on one timeline (issue 15, `--fps` per camera).
//!
//! Camera `c` records at `r_c` Hz, and its frame number `n` is taken at `n / r_c` s: every
//! camera's frame 0 is one instant (what OpenPose's numbering from 0 gives cameras started
//! together; a constant offset is for the sync search, [`crate::calibrate::sync`]). The
//! timeline's rate `T` is the least common multiple of the rates: the least `T <=`
//! [`MAX_TIMELINE_HZ`] (or the highest rate, where that is higher) that is a whole multiple
//! `T = s_c r_c` of every rate (to a relative [`RATE_TOLERANCE`]). Camera `c`'s frame `n` is then timeline frame `s_c n`: 60 and 30 Hz
//! share a 60 Hz timeline (steps 1 and 2), 25 and 30 Hz a 150 Hz one (steps 6 and 5).
//!
//! Rates without such a `T` are refused with an error naming two cameras that have none: 29.97
//! and 30 Hz (NTSC's 30000/1001 against 30) meet only every 1000 frames, at 29970 Hz. Such
//! cameras sample nearly the same instants and drift apart by one frame in about 1000 (33 s);
//! for a shorter take, give them one rate and let the sync search take up the offset.
//!
//! The timeline keeps every timeline frame of the span that every camera covers, from the
//! latest first frame to the earliest last frame (the counterpart of keeping the frames every
//! camera has at one rate), whether or not a camera has a frame there: frame `k` of the
//! detections is timeline frame `first + k`, so that index differences are time, as the sync
//! search, the time offsets and the smoothness of the motion pass assume. A camera without a
//! frame at a timeline frame has no people there, which every stage already handles as a
//! missing detection.
//!
//! # Example
//!
//! ```
//! use gcpose::io::openpose::{CameraStream, Keypoint, Person, Streams};
//! use gcpose::io::timeline::{
//!     CoincidentPair, MAX_TIMELINE_HZ, RATE_HINT_RATIO, RATE_TOLERANCE, Timeline,
//!     TimelineCamera, TimelineReport, on_timeline, rate_hint,
//! };
//!
//! let t = Timeline::new(&[60.0, 30.0], &["fast", "slow"])?;
//! assert_eq!((t.rate_hz, t.steps.clone()), (60.0, vec![1, 2]));
//! assert!(!t.is_single_rate() && Timeline::new(&[30.0, 30.0], &["a", "b"])?.is_single_rate());
//! // 59.94 and 29.97 Hz are whole multiples within RATE_TOLERANCE; 7 and 143 Hz meet only
//! // at 1001 Hz, above MAX_TIMELINE_HZ.
//! assert_eq!(Timeline::new(&[59.94, 29.97], &["a", "b"])?.steps, vec![1, 2]);
//! assert!(RATE_TOLERANCE < 1e-3 && MAX_TIMELINE_HZ < 1001.0);
//! assert!(Timeline::new(&[7.0, 143.0], &["a", "b"]).is_err());
//! assert_eq!(Timeline::new(&[25.0, 30.0], &["a", "b"])?.steps, vec![6, 5]);
//! let e = Timeline::new(&[29.97, 30.0], &["a", "b"]).unwrap_err().to_string();
//! assert!(e.contains("camera 1 (a)") && e.contains("camera 2 (b)"), "{e}");
//! // One rate for every camera, or one per camera.
//! assert_eq!(Timeline::for_cameras(&[30.0], &["a", "b"])?.steps, vec![1, 1]);
//! assert_eq!(Timeline::for_cameras(&[60.0, 30.0], &["a", "b"])?, t);
//! let e = Timeline::for_cameras(&[60.0, 30.0], &["a", "b", "c"]).unwrap_err().to_string();
//! assert!(e.contains("2 rates for 3 cameras"), "{e}");
//!
//! // Camera `fast` has frames 0..6, `slow` frames 0..3: timeline frames 0..=4, `slow` on the
//! // even ones.
//! let person = Person { keypoints: vec![Keypoint { x: 1.0, y: 2.0, confidence: 0.9 }] };
//! let stream = |name: &str, n: u64| CameraStream {
//!     name: name.into(),
//!     folder: name.into(),
//!     frames: (0..n).map(|f| (f, vec![person.clone()])).collect(),
//! };
//! let streams = Streams {
//!     folder: "in-memory".into(),
//!     layout: None,
//!     num_keypoints: 1,
//!     cameras: vec![stream("fast", 6), stream("slow", 3)],
//! };
//! // Read at one rate, the frames would be paired as if `slow`'s frame 2 were `fast`'s frame
//! // 2: their spans differ by 2x (at least RATE_HINT_RATIO), so a hint suggests the rates.
//! assert!(6.0 / 3.0 >= RATE_HINT_RATIO);
//! let hint = rate_hint(&streams, 60.0).expect("spans 6 and 3 frames");
//! assert!(hint.contains("--fps 60,30"), "{hint}");
//! // At one rate only the frame numbers both cameras have are kept: 0, 1, 2.
//! assert_eq!(streams.clone().common_frames()?.frames, vec![0, 1, 2]);
//! let (det, report): (_, TimelineReport) = on_timeline(streams, &t)?;
//! assert_eq!(det.frames, vec![0, 1, 2, 3, 4]);
//! assert_eq!(det.dropped_frames, vec![5]);
//! let seen: Vec<bool> = det.cameras[1].frames.iter().map(|p| !p.is_empty()).collect();
//! assert_eq!(seen, vec![true, false, true, false, true]);
//! assert_eq!((report.timeline_hz, report.multi_camera_frames), (60.0, 3));
//! let slow: &TimelineCamera = &report.cameras[1];
//! assert_eq!((slow.rate_hz, slow.step, slow.frames), (30.0, 2, 3));
//! let pair: &CoincidentPair = &report.pairs[0];
//! assert_eq!((pair.coincident_hz, pair.coincident_frames), (30.0, 3));
//! assert!(report.warnings().is_empty());
//! # Ok::<(), gcpose::Error>(())
//! ```

use super::openpose::{CameraDetections, Detections, Streams};
use crate::{Error, Result};
use serde::Serialize;

/// The highest timeline rate, Hz: rates whose least common multiple is higher are refused
/// (their frames coincide too rarely to calibrate from, and the timeline would hold mostly
/// empty frames), unless it is the highest rate itself (cameras of one rate above it).
///
/// Example: [the module's](self#example).
pub const MAX_TIMELINE_HZ: f64 = 1000.0;

/// Relative tolerance of "a whole multiple of a rate": `|T / r - round(T / r)| <= 1e-6 T / r`
/// (rates typed with a few decimals, 59.94 and 29.97, are whole multiples of each other).
///
/// Example: [the module's](self#example).
pub const RATE_TOLERANCE: f64 = 1e-6;

/// The common timeline of cameras at the rates `camera_rates_hz` (module documentation).
///
/// Example: [the module's](self#example).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Timeline {
    /// The timeline's rate `T`, Hz.
    pub rate_hz: f64,
    /// Each camera's rate, Hz, in camera order.
    pub camera_rates_hz: Vec<f64>,
    /// Each camera's step `s_c = T / r_c`: its frame `n` is timeline frame `s_c n`.
    pub steps: Vec<u64>,
}

/// The least `T` that is a whole multiple of every rate, with the steps: a multiple of the
/// highest rate, at most [`MAX_TIMELINE_HZ`] or that rate itself where it is higher (cameras of
/// one rate above it share its timeline).
fn common_multiple(rates: &[f64]) -> Option<(f64, Vec<u64>)> {
    let top = rates.iter().copied().fold(f64::NAN, f64::max);
    if !top.is_finite() {
        return None;
    }
    let most = ((MAX_TIMELINE_HZ / top * (1.0 + RATE_TOLERANCE)).floor() as u64).max(1);
    (1..=most).find_map(|s0| {
        let t = s0 as f64 * top;
        let steps: Option<Vec<u64>> = rates
            .iter()
            .map(|&r| {
                let x = t / r;
                let s = x.round();
                (s >= 1.0 && (x - s).abs() <= RATE_TOLERANCE * x).then_some(s as u64)
            })
            .collect();
        steps.map(|s| (t, s))
    })
}

/// A camera as the user counts them (from 1), with its name.
fn camera(c: usize, names: &[&str]) -> String {
    match names.get(c) {
        Some(n) => format!("camera {} ({n})", c + 1),
        None => format!("camera {}", c + 1),
    }
}

impl Timeline {
    /// The timeline of cameras at `rates_hz` (one per camera; `names` for the messages).
    /// Errors: no rates; a rate that is not positive and finite (naming the camera); no
    /// common multiple up to [`MAX_TIMELINE_HZ`] (naming two cameras that have none, or
    /// every camera where each pair has one but not all together).
    ///
    /// Example: [the module's](self#example).
    pub fn new(rates_hz: &[f64], names: &[&str]) -> Result<Self> {
        if rates_hz.is_empty() {
            return Err(Error::Invalid("frame rates: no camera".into()));
        }
        for (c, &r) in rates_hz.iter().enumerate() {
            if !(r.is_finite() && r > 0.0) {
                return Err(Error::Invalid(format!(
                    "{}: frame rate {r} Hz is not a positive frame rate",
                    camera(c, names)
                )));
            }
        }
        let Some((rate_hz, steps)) = common_multiple(rates_hz) else {
            let n = rates_hz.len();
            let pair = (0..n)
                .flat_map(|a| (a + 1..n).map(move |b| (a, b)))
                .find(|&(a, b)| common_multiple(&[rates_hz[a], rates_hz[b]]).is_none());
            let which = match pair {
                Some((a, b)) => format!(
                    "{} at {} Hz and {} at {} Hz",
                    camera(a, names),
                    rates_hz[a],
                    camera(b, names),
                    rates_hz[b]
                ),
                None => format!("the cameras at {rates_hz:?} Hz"),
            };
            return Err(Error::Invalid(format!(
                "{which} have no common timeline of at most {MAX_TIMELINE_HZ} Hz (no rate up \
                 to it is a whole multiple of each), so their frames almost never show the \
                 same instant. Rates such as 29.97 (30000/1001) and 30 Hz drift apart by one \
                 frame in about 1000: for a take shorter than that, give both the same rate \
                 and let the sync search find the offset; otherwise resample one camera's \
                 detections to the other's rate first"
            )));
        };
        Ok(Self {
            rate_hz,
            camera_rates_hz: rates_hz.to_vec(),
            steps,
        })
    }

    /// The timeline of the `names` cameras at `given` rates: one rate for every camera, or one
    /// per camera ([`Timeline::new`] checks each). The error for another count says how many
    /// rates there are for how many cameras; callers prefix the argument's name (`--fps`,
    /// `fps`).
    ///
    /// Example: [the module's](self#example).
    pub fn for_cameras(given: &[f64], names: &[&str]) -> Result<Self> {
        let n = names.len();
        let rates = match given.len() {
            1 => vec![given[0]; n],
            k if k == n => given.to_vec(),
            k => {
                return Err(Error::Invalid(format!(
                    "{k} rates for {n} cameras (give one for all, or one per camera)"
                )));
            }
        };
        Self::new(&rates, names)
    }

    /// Whether every camera is at the timeline's rate (every step 1).
    ///
    /// Example: [the module's](self#example).
    pub fn is_single_rate(&self) -> bool {
        self.steps.iter().all(|&s| s == 1)
    }
}

/// One camera on the timeline (`report.json` `frame_rates.cameras`).
///
/// Example: [the module's](self#example).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TimelineCamera {
    /// The camera folder's name.
    pub camera: String,
    /// Its frame rate, Hz.
    pub rate_hz: f64,
    /// Its frame `n` is timeline frame `step × n`.
    pub step: u64,
    /// Its frames within the timeline's span.
    pub frames: usize,
}

/// Two cameras' frames at the same instants (`report.json` `frame_rates.pairs`).
///
/// Example: [the module's](self#example).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CoincidentPair {
    /// The two cameras' folder names.
    pub cameras: [String; 2],
    /// The rate at which both have a frame, Hz: `T / lcm(s_a, s_b)`.
    pub coincident_hz: f64,
    /// Timeline frames of the span where both have a frame.
    pub coincident_frames: usize,
}

/// What [`on_timeline`] did (`report.json` `frame_rates`).
///
/// Example: [the module's](self#example).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TimelineReport {
    /// The timeline's rate, Hz: the rate of every frame count of the calibration (sync
    /// offsets, points3d.trc).
    pub timeline_hz: f64,
    /// How camera frames map to timeline frames.
    pub mapping: &'static str,
    /// Every camera, in order.
    pub cameras: Vec<TimelineCamera>,
    /// The first and last timeline frame kept (the span every camera covers).
    pub span: [u64; 2],
    /// Timeline frames kept.
    pub frames: usize,
    /// Timeline frames of the span where at least one camera has a frame.
    pub frames_with_a_camera: usize,
    /// Timeline frames of the span where at least two cameras have a frame: only they can
    /// be triangulated.
    pub multi_camera_frames: usize,
    /// Every pair of cameras.
    pub pairs: Vec<CoincidentPair>,
}

fn gcd(a: u64, b: u64) -> u64 {
    if b == 0 { a } else { gcd(b, a % b) }
}

impl TimelineReport {
    /// What a user should know: each pair of cameras that share fewer instants than the
    /// slower one's frames (its geometry comes from those alone), and fewer than half the
    /// frames with a detection seen by two cameras.
    ///
    /// Example: [the module's](self#example).
    pub fn warnings(&self) -> Vec<String> {
        let mut out = Vec::new();
        for p in &self.pairs {
            let slower = self
                .cameras
                .iter()
                .filter(|c| p.cameras.contains(&c.camera))
                .map(|c| c.rate_hz)
                .fold(f64::INFINITY, f64::min);
            if p.coincident_hz < slower * (1.0 - RATE_TOLERANCE) {
                out.push(format!(
                    "frame rates: {} and {} record the same instant only at {} Hz ({} of the \
                     take's timeline frames): the geometry between them comes from those \
                     frames alone",
                    p.cameras[0], p.cameras[1], p.coincident_hz, p.coincident_frames
                ));
            }
        }
        if 2 * self.multi_camera_frames < self.frames_with_a_camera {
            out.push(format!(
                "frame rates: only {} of the {} timeline frames with a detection have two or \
                 more cameras: the rig and the motion are calibrated from those coincident \
                 frames",
                self.multi_camera_frames, self.frames_with_a_camera
            ));
        }
        out
    }
}

/// Frame counts this far apart (the longest camera's over the shortest's) at one rate suggest
/// cameras of different rates ([`rate_hint`]).
///
/// Example: [the module's](self#example).
pub const RATE_HINT_RATIO: f64 = 1.5;

/// A hint for cameras read at one rate `rate_hz` whose frame spans (last frame number less
/// the first, plus one) differ by [`RATE_HINT_RATIO`] or more: per camera the rate that its
/// span would have over the longest camera's time, rounded to 0.01 Hz, as a `--fps` list.
/// `None` where the spans are alike. Cameras of different rates read as one pair frames of
/// different instants: on a 60 Hz scene with two cameras decimated to 30 Hz, `gcpose
/// calibrate --fps 60` failed with a focal length driven out of range.
///
/// Example: [the module's](self#example).
pub fn rate_hint(streams: &Streams, rate_hz: f64) -> Option<String> {
    let spans: Vec<u64> = streams
        .cameras
        .iter()
        .map(|c| match (c.frames.keys().next(), c.frames.keys().last()) {
            (Some(a), Some(b)) => b - a + 1,
            _ => 0,
        })
        .collect();
    let (lo, hi) = (*spans.iter().min()?, *spans.iter().max()?);
    if lo == 0 || (hi as f64) < RATE_HINT_RATIO * lo as f64 {
        return None;
    }
    let list: Vec<String> = spans
        .iter()
        .map(|&s| {
            let r = (rate_hz * s as f64 / hi as f64 * 100.0).round() / 100.0;
            format!("{r}")
        })
        .collect();
    let counts: Vec<String> = spans.iter().map(|s| s.to_string()).collect();
    Some(format!(
        "the camera folders span {} frames: if the cameras record at different rates, give \
         one rate per camera (for the same take at {rate_hz} Hz in the longest, --fps {}); at \
         one rate their frames are paired as if they showed the same instants",
        counts.join(", "),
        list.join(",")
    ))
}

/// The cameras' frames on the timeline `timeline` (module documentation): the detections of
/// every timeline frame from the latest camera's first frame to the earliest camera's last,
/// each camera with people only on its own frames; [`Detections::frames`] are timeline frame
/// numbers and [`Detections::dropped_frames`] the timeline frames outside that span where
/// some camera has a frame. Errors: not one rate per camera, a camera without frames, a frame
/// number too large for the timeline, or cameras whose frames do not overlap in time.
///
/// Example: [the module's](self#example).
pub fn on_timeline(streams: Streams, timeline: &Timeline) -> Result<(Detections, TimelineReport)> {
    let n = streams.cameras.len();
    if timeline.steps.len() != n {
        return Err(Error::Invalid(format!(
            "{}: {} frame rates for {n} cameras",
            streams.folder.display(),
            timeline.steps.len()
        )));
    }
    // Per camera, its first and last timeline frame.
    let mut ends = Vec::with_capacity(n);
    for (c, (cam, &s)) in streams.cameras.iter().zip(&timeline.steps).enumerate() {
        let (Some(&first), Some(&last)) = (cam.frames.keys().next(), cam.frames.keys().last())
        else {
            return Err(Error::Invalid(format!(
                "camera {} ({}): no frame",
                c + 1,
                cam.name
            )));
        };
        let last = last.checked_mul(s).ok_or_else(|| {
            Error::Invalid(format!(
                "camera {} ({}): frame {last} times its step {s} overflows the timeline",
                c + 1,
                cam.name
            ))
        })?;
        ends.push((first * s, last));
    }
    let lo = ends.iter().map(|e| e.0).max().unwrap_or(0);
    let hi = ends.iter().map(|e| e.1).min().unwrap_or(0);
    if lo > hi {
        let span = |c: usize| {
            format!(
                "camera {} ({}) timeline frames {}..={}",
                c + 1,
                streams.cameras[c].name,
                ends[c].0,
                ends[c].1
            )
        };
        let late = (0..n).max_by_key(|&c| ends[c].0).unwrap_or(0);
        let early = (0..n).min_by_key(|&c| ends[c].1).unwrap_or(0);
        return Err(Error::Invalid(format!(
            "{}: the cameras' frames do not overlap in time at {} Hz: {} but {}",
            streams.folder.display(),
            timeline.rate_hz,
            span(late),
            span(early)
        )));
    }
    let has = |c: usize, t: u64| {
        let s = timeline.steps[c];
        t % s == 0 && streams.cameras[c].frames.contains_key(&(t / s))
    };
    let (mut with_one, mut with_two) = (0, 0);
    for t in lo..=hi {
        match (0..n).filter(|&c| has(c, t)).count() {
            0 => {}
            1 => with_one += 1,
            _ => with_two += 1,
        }
    }
    let mut pairs = Vec::new();
    for a in 0..n {
        for b in a + 1..n {
            let (sa, sb) = (timeline.steps[a], timeline.steps[b]);
            pairs.push(CoincidentPair {
                cameras: [
                    streams.cameras[a].name.clone(),
                    streams.cameras[b].name.clone(),
                ],
                coincident_hz: timeline.rate_hz * gcd(sa, sb) as f64 / (sa * sb) as f64,
                coincident_frames: (lo..=hi).filter(|&t| has(a, t) && has(b, t)).count(),
            });
        }
    }
    let mut dropped: Vec<u64> = Vec::new();
    let mut cameras = Vec::with_capacity(n);
    let mut timeline_cameras = Vec::with_capacity(n);
    for (c, mut cam) in streams.cameras.into_iter().enumerate() {
        let s = timeline.steps[c];
        let mut kept = 0;
        let mut frames = Vec::with_capacity((hi - lo + 1) as usize);
        for t in lo..=hi {
            let people = (t % s == 0).then(|| cam.frames.remove(&(t / s))).flatten();
            kept += usize::from(people.is_some());
            frames.push(people.unwrap_or_default());
        }
        // What is left lies outside the span.
        dropped.extend(cam.frames.keys().map(|f| f * s));
        timeline_cameras.push(TimelineCamera {
            camera: cam.name.clone(),
            rate_hz: timeline.camera_rates_hz[c],
            step: s,
            frames: kept,
        });
        cameras.push(CameraDetections {
            name: cam.name,
            folder: cam.folder,
            frames,
        });
    }
    dropped.sort_unstable();
    dropped.dedup();
    let report = TimelineReport {
        timeline_hz: timeline.rate_hz,
        mapping: "camera c's frame n is timeline frame step_c * n; a timeline frame at T Hz is \
                  at frame / T s",
        cameras: timeline_cameras,
        span: [lo, hi],
        frames: (hi - lo + 1) as usize,
        frames_with_a_camera: with_one + with_two,
        multi_camera_frames: with_two,
        pairs,
    };
    Ok((
        Detections {
            folder: streams.folder,
            layout: streams.layout,
            num_keypoints: streams.num_keypoints,
            frames: (lo..=hi).collect(),
            dropped_frames: dropped,
            cameras,
        },
        report,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::openpose::{CameraStream, Keypoint, Person};

    fn rates(r: &[f64]) -> Result<Timeline> {
        let names: Vec<String> = (0..r.len()).map(|c| format!("cam{}", c + 1)).collect();
        let names: Vec<&str> = names.iter().map(String::as_str).collect();
        Timeline::new(r, &names)
    }

    #[test]
    fn the_timeline_rate_is_the_least_common_multiple() {
        let t = rates(&[60.0, 60.0, 30.0, 30.0]).expect("60 and 30");
        assert_eq!((t.rate_hz, t.steps), (60.0, vec![1, 1, 2, 2]));
        // The slower camera first: the timeline is still the faster one's.
        let t = rates(&[30.0, 60.0]).expect("30 and 60");
        assert_eq!((t.rate_hz, t.steps), (60.0, vec![2, 1]));
        let t = rates(&[25.0, 30.0]).expect("25 and 30");
        assert_eq!((t.rate_hz, t.steps), (150.0, vec![6, 5]));
        let t = rates(&[24.0, 25.0, 30.0]).expect("24, 25 and 30");
        assert_eq!((t.rate_hz, t.steps), (600.0, vec![25, 24, 20]));
        // NTSC rates that are whole multiples of each other, typed with decimals.
        let t = rates(&[59.94, 29.97]).expect("59.94 and 29.97");
        assert!((t.rate_hz - 59.94).abs() < 1e-9 && t.steps == vec![1, 2]);
        let t = rates(&[120.0, 120.0]).expect("one rate");
        assert!(t.is_single_rate() && t.rate_hz == 120.0);
        assert!(!rates(&[60.0, 30.0]).expect("60 and 30").is_single_rate());
    }

    #[test]
    fn rates_without_a_small_common_multiple_are_refused_naming_the_cameras() {
        let e = rates(&[30.0, 29.97]).expect_err("29.97 and 30").to_string();
        assert!(
            e.contains("camera 1 (cam1) at 30 Hz") && e.contains("camera 2 (cam2) at 29.97 Hz"),
            "{e}"
        );
        assert!(e.contains("same rate"), "{e}");
        let ntsc = 30000.0 / 1001.0;
        let e = rates(&[60.0, 60.0, 30.0, ntsc])
            .expect_err("30000/1001 and 60")
            .to_string();
        assert!(
            e.contains("camera 1 (cam1)") && e.contains("camera 4 (cam4)"),
            "{e}"
        );
        // Every pair has a common multiple up to 1000 Hz (420, 220, 462), but all three not
        // (4620).
        let e = rates(&[20.0, 21.0, 22.0]).expect_err("4620 Hz").to_string();
        assert!(e.contains("the cameras at [20.0, 21.0, 22.0] Hz"), "{e}");
        // Just at the limit.
        assert_eq!(rates(&[40.0, 1000.0]).expect("1000 Hz").rate_hz, 1000.0);
        assert!(rates(&[999.0, 1000.0]).is_err());
        // Above the limit only where the highest rate is itself the timeline: cameras of one
        // high rate, or its whole fractions.
        let t = rates(&[2000.0, 2000.0]).expect("one rate above the limit");
        assert!(t.is_single_rate() && t.rate_hz == 2000.0);
        assert_eq!(rates(&[1000.0, 2000.0]).expect("2000 Hz").steps, vec![2, 1]);
        assert!(rates(&[1000.0, 1500.0]).is_err());
        for bad in [0.0, -30.0, f64::NAN, f64::INFINITY] {
            let e = rates(&[60.0, bad]).expect_err("not a rate").to_string();
            assert!(e.contains("camera 2 (cam2)"), "{bad}: {e}");
        }
    }

    fn stream(name: &str, frames: impl Iterator<Item = u64>) -> CameraStream {
        let person = Person {
            keypoints: vec![Keypoint {
                x: 1.0,
                y: 2.0,
                confidence: 0.9,
            }],
        };
        CameraStream {
            name: name.into(),
            folder: name.into(),
            frames: frames.map(|f| (f, vec![person.clone()])).collect(),
        }
    }

    fn streams(cameras: Vec<CameraStream>) -> Streams {
        Streams {
            folder: "in-memory".into(),
            layout: None,
            num_keypoints: 1,
            cameras,
        }
    }

    /// 25 and 30 Hz: people only on each camera's own frames, the two together every 30th
    /// timeline frame (5 Hz), and the warning says so.
    #[test]
    fn cameras_of_25_and_30_hz_meet_at_5_hz() {
        let t = rates(&[25.0, 30.0]).expect("25 and 30");
        // One second each, plus 30 Hz frames starting one frame late.
        let s = streams(vec![stream("a", 0..25), stream("b", 1..31)]);
        let (det, rep) = on_timeline(s, &t).expect("timeline");
        assert!(det.validate().is_ok());
        // a covers 0..=144, b 5..=150: a's frame 0 and b's 29 and 30 are left out.
        assert_eq!(
            (det.frames[0], *det.frames.last().expect("frames")),
            (5, 144)
        );
        assert_eq!(det.dropped_frames, vec![0, 145, 150]);
        for (k, &f) in det.frames.iter().enumerate() {
            assert_eq!(!det.cameras[0].frames[k].is_empty(), f % 6 == 0, "a at {f}");
            assert_eq!(!det.cameras[1].frames[k].is_empty(), f % 5 == 0, "b at {f}");
        }
        // Both at 30, 60, 90, 120.
        assert_eq!(rep.multi_camera_frames, 4);
        assert_eq!(rep.pairs[0].coincident_frames, 4);
        assert!((rep.pairs[0].coincident_hz - 5.0).abs() < 1e-12);
        let w = rep.warnings();
        assert_eq!(w.len(), 2, "{w:?}");
        assert!(
            w[0].contains("only at 5 Hz") && w[0].contains("a and b"),
            "{w:?}"
        );
        assert!(w[1].contains("only 4 of the"), "{w:?}");
    }

    #[test]
    fn streams_that_do_not_overlap_are_refused() {
        let t = rates(&[60.0, 30.0]).expect("60 and 30");
        let e = on_timeline(streams(vec![stream("a", 0..10), stream("b", 10..20)]), &t)
            .expect_err("no overlap")
            .to_string();
        assert!(
            e.contains("do not overlap") && e.contains("camera 2 (b)"),
            "{e}"
        );
        let e = on_timeline(streams(vec![stream("a", 0..10)]), &t)
            .expect_err("one camera")
            .to_string();
        assert!(e.contains("2 frame rates for 1 cameras"), "{e}");
        let e = on_timeline(streams(vec![stream("a", 0..10), stream("b", 0..0)]), &t)
            .expect_err("empty")
            .to_string();
        assert!(e.contains("camera 2 (b): no frame"), "{e}");
        let e = on_timeline(
            streams(vec![
                stream("a", 0..10),
                stream("b", [0, u64::MAX].into_iter()),
            ]),
            &t,
        )
        .expect_err("overflow")
        .to_string();
        assert!(e.contains("overflows"), "{e}");
    }

    #[test]
    fn spans_of_different_lengths_hint_at_rates() {
        let s = streams(vec![stream("a", 0..300), stream("b", 0..150)]);
        let h = rate_hint(&s, 60.0).expect("a hint");
        assert!(h.contains("300, 150") && h.contains("--fps 60,30"), "{h}");
        let s = streams(vec![stream("a", 0..300), stream("b", 0..201)]);
        assert_eq!(rate_hint(&s, 60.0), None);
    }

    /// At one rate the timeline is the frames from the latest first to the earliest last,
    /// every camera present where it has a frame.
    #[test]
    fn at_one_rate_the_span_is_the_common_one() {
        let t = rates(&[30.0, 30.0]).expect("one rate");
        let (det, rep) = on_timeline(streams(vec![stream("a", 0..10), stream("b", 2..12)]), &t)
            .expect("timeline");
        assert_eq!(det.frames, (2..10).collect::<Vec<u64>>());
        assert_eq!(det.dropped_frames, vec![0, 1, 10, 11]);
        assert_eq!((rep.frames, rep.multi_camera_frames), (8, 8));
        assert!(rep.warnings().is_empty());
    }
}
