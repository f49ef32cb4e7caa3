//! Wall time of every stage of [`super::pipeline::calibrate`] and of their sub-steps, the
//! process's peak memory, and the [`Progress`] a caller watches the stages through.
//!
//! # Example
//!
//! ```
//! use gcpose::calibrate::timing::{Lines, Progress, StageTime, StepTime, Steps, Timing, peak_memory_mb, run_stage};
//!
//! // A caller that records what it is shown.
//! #[derive(Default)]
//! struct Record(Vec<String>);
//! impl Progress for Record {
//!     fn stage(&mut self, stage: usize, of: usize, what: &str) {
//!         self.0.push(format!("{stage}/{of} {what}"));
//!     }
//!     fn advance(&mut self, done: usize, total: usize) {
//!         self.0.push(format!("{done} of {total}"));
//!     }
//! }
//! let mut seen = Record::default();
//! let (sum, time): (u64, StageTime) = run_stage(&mut seen, (2, 8), "pairwise", "RANSAC F", |s: &mut Steps| {
//!     s.expect(2);
//!     let a = s.time("first half", |_| (0..1000u64).sum::<u64>());
//!     s.advance();
//!     let b = s.time("second half", |_| (1000..2000u64).sum::<u64>());
//!     s.advance();
//!     a + b
//! });
//! assert_eq!(sum, 1999 * 2000 / 2);
//! assert_eq!(seen.0, ["2/8 RANSAC F", "0 of 2", "1 of 2", "2 of 2"]);
//! let names: Vec<&str> = time.steps.iter().map(|s: &StepTime| s.name.as_str()).collect();
//! assert_eq!((time.stage, names), (2, vec!["first half", "second half"]));
//! assert!(time.steps.iter().map(|s| s.seconds).sum::<f64>() <= time.seconds);
//!
//! // A closure sees each stage's line.
//! let mut lines = Vec::new();
//! let mut log = |l: &str| lines.push(l.to_string());
//! let mut progress = Lines(&mut log);
//! let mut steps = Steps::new(&mut progress);
//! steps.note("a note");
//! assert!(steps.into_steps().is_empty());
//! assert_eq!(lines, ["a note"]);
//!
//! let timing = Timing { stages: vec![time.clone(), time], total_s: 1.0, ..Timing::default() };
//! assert!(timing.staged_s() <= timing.total_s && timing.summary().starts_with("1.00 s (pairwise"));
//! let (mb, what) = peak_memory_mb();
//! assert!(mb.is_none_or(|m| m > 0.0) && !what.is_empty());
//! ```

use serde::Serialize;
use std::time::Instant;

/// The wall time of one sub-step of a stage.
///
/// Example: [the module's](crate::calibrate::timing#example).
#[derive(Clone, Debug, Serialize)]
pub struct StepTime {
    /// What the step does (`field-of-view search`, `pass 1`, `focal profile`, ...).
    pub name: String,
    /// Wall seconds.
    pub seconds: f64,
}

/// The wall time of one stage, with its sub-steps (their sum is at most the stage's time: what
/// lies between them is bookkeeping).
///
/// Example: [the module's](crate::calibrate::timing#example).
#[derive(Clone, Debug, Serialize)]
pub struct StageTime {
    /// 1-based stage number.
    pub stage: usize,
    /// The stage's name (`subjects`, `pairwise`, ...).
    pub name: String,
    /// Wall seconds.
    pub seconds: f64,
    /// Its sub-steps, in order.
    pub steps: Vec<StepTime>,
}

/// Where the time of a run went (`report.json`'s `timing`).
///
/// Example: [the module's](crate::calibrate::timing#example).
#[derive(Clone, Debug, Default, Serialize)]
pub struct Timing {
    /// Every stage that ran, in order.
    pub stages: Vec<StageTime>,
    /// Wall seconds of the whole run (the stages, and the option checks before them).
    pub total_s: f64,
    /// Peak resident memory of the process so far, MB (10^6 bytes), when the system reports
    /// it (Linux: `VmHWM` of `/proc/self/status`). Whole process: the input that the caller
    /// read is included.
    pub peak_memory_mb: Option<f64>,
    /// What `peak_memory_mb` measures, in words.
    pub memory_measure: String,
    /// Bytes of the compact subject layout the stages read
    /// ([`super::observations::SubjectObservations`]).
    pub layout_bytes: usize,
}

impl Timing {
    /// The seconds of every stage, summed.
    ///
    /// Example: [the module's](crate::calibrate::timing#example).
    pub fn staged_s(&self) -> f64 {
        self.stages.iter().map(|s| s.seconds).sum()
    }

    /// One line: the total, and each stage's share.
    ///
    /// Example: [the module's](crate::calibrate::timing#example).
    pub fn summary(&self) -> String {
        let stages: Vec<String> = self
            .stages
            .iter()
            .map(|s| format!("{} {:.2}", s.name, s.seconds))
            .collect();
        format!(
            "{:.2} s ({}){}",
            self.total_s,
            stages.join(", "),
            self.peak_memory_mb
                .map_or_else(String::new, |m| format!("; peak memory {m:.0} MB"))
        )
    }
}

/// Peak resident memory of this process, MB, and what was measured: `VmHWM` (the high-water
/// mark of the resident set) of `/proc/self/status` on Linux; `None` elsewhere.
///
/// Example: [the module's](crate::calibrate::timing#example).
pub fn peak_memory_mb() -> (Option<f64>, &'static str) {
    let what = "peak resident set of the process (VmHWM, /proc/self/status)";
    let Ok(s) = std::fs::read_to_string("/proc/self/status") else {
        return (None, "not reported on this system");
    };
    let kb = s
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok());
    (kb.map(|k| k * 1024.0 / 1e6), what)
}

/// What a caller sees of a run: each stage as it starts and ends, and the progress of the
/// stages that count their work (the field-of-view search's candidates, the bundle
/// adjustment's passes, the focal profile's solves). Every method has an empty default.
///
/// Example: [the module's](crate::calibrate::timing#example).
pub trait Progress {
    /// Stage `stage` of `of` starts; `what` says what it does, in one line.
    fn stage(&mut self, _stage: usize, _of: usize, _what: &str) {}
    /// A note within the running stage (a pass that is not one of the eight).
    fn note(&mut self, _what: &str) {}
    /// `done` of `total` units of the running stage's work are done.
    fn advance(&mut self, _done: usize, _total: usize) {}
    /// The stage ended after `time`.
    fn finished(&mut self, _time: &StageTime) {}
}

/// A [`Progress`] that passes each stage's line (`[k/8] ...`) and each note to a closure:
/// what [`super::pipeline::calibrate_with_progress`] takes.
///
/// Example: [the module's](crate::calibrate::timing#example).
pub struct Lines<'a>(pub &'a mut dyn FnMut(&str));

impl Progress for Lines<'_> {
    fn stage(&mut self, stage: usize, of: usize, what: &str) {
        (self.0)(&format!("[{stage}/{of}] {what}"));
    }
    fn note(&mut self, what: &str) {
        (self.0)(what);
    }
}

/// The clock of one running stage: its sub-steps are timed through it, and its progress
/// passed on.
///
/// Example: [the module's](crate::calibrate::timing#example).
pub struct Steps<'a> {
    steps: Vec<StepTime>,
    progress: &'a mut dyn Progress,
    done: usize,
    total: usize,
}

impl<'a> Steps<'a> {
    /// A clock for a stage reporting to `progress`.
    ///
    /// Example: [the module's](crate::calibrate::timing#example).
    pub fn new(progress: &'a mut dyn Progress) -> Self {
        Self {
            steps: Vec::new(),
            progress,
            done: 0,
            total: 0,
        }
    }

    /// Runs `f` as the sub-step `name`, and records its time.
    ///
    /// Example: [the module's](crate::calibrate::timing#example).
    pub fn time<T>(&mut self, name: &str, f: impl FnOnce(&mut Self) -> T) -> T {
        let t = Instant::now();
        let out = f(self);
        self.steps.push(StepTime {
            name: name.to_string(),
            seconds: t.elapsed().as_secs_f64(),
        });
        out
    }

    /// The stage's work grows by `units` (counted off by [`Self::advance`]).
    ///
    /// Example: [the module's](crate::calibrate::timing#example).
    pub fn expect(&mut self, units: usize) {
        self.total += units;
        self.progress.advance(self.done, self.total);
    }

    /// One unit of the stage's work is done.
    ///
    /// Example: [the module's](crate::calibrate::timing#example).
    pub fn advance(&mut self) {
        self.done += 1;
        self.progress.advance(self.done, self.total.max(self.done));
    }

    /// A note to the caller.
    ///
    /// Example: [the module's](crate::calibrate::timing#example).
    pub fn note(&mut self, what: &str) {
        self.progress.note(what);
    }

    /// The sub-steps timed so far.
    ///
    /// Example: [the module's](crate::calibrate::timing#example).
    pub fn into_steps(self) -> Vec<StepTime> {
        self.steps
    }
}

/// Runs `f` as stage `stage` of `of`, named `name`, announced as `what`; returns its output
/// and its time (with the sub-steps `f` timed).
///
/// Example: [the module's](crate::calibrate::timing#example).
pub fn run_stage<T>(
    progress: &mut dyn Progress,
    (stage, of): (usize, usize),
    name: &str,
    what: &str,
    f: impl FnOnce(&mut Steps) -> T,
) -> (T, StageTime) {
    progress.stage(stage, of, what);
    let t = Instant::now();
    let mut steps = Steps::new(progress);
    let out = f(&mut steps);
    let steps = steps.into_steps();
    let time = StageTime {
        stage,
        name: name.to_string(),
        seconds: t.elapsed().as_secs_f64(),
        steps,
    };
    progress.finished(&time);
    (out, time)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Default)]
    struct Record(Vec<String>);
    impl Progress for Record {
        fn stage(&mut self, stage: usize, of: usize, what: &str) {
            self.0.push(format!("{stage}/{of} {what}"));
        }
        fn advance(&mut self, done: usize, total: usize) {
            self.0.push(format!("{done}/{total}"));
        }
        fn finished(&mut self, t: &StageTime) {
            self.0.push(format!("end {} {}", t.name, t.steps.len()));
        }
    }

    /// A stage's sub-steps are recorded in order inside its time, and its progress reaches
    /// the caller.
    #[test]
    fn a_stage_times_its_steps_and_reports_progress() {
        let mut rec = Record::default();
        let (out, t) = run_stage(&mut rec, (2, 8), "pairwise", "pairs", |s| {
            s.expect(2);
            let a = s.time("one", |s| {
                s.advance();
                1
            });
            let b = s.time("two", |s| {
                s.advance();
                2
            });
            a + b
        });
        assert_eq!(out, 3);
        assert_eq!(t.stage, 2);
        let names: Vec<&str> = t.steps.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(names, ["one", "two"]);
        assert!(t.steps.iter().map(|s| s.seconds).sum::<f64>() <= t.seconds);
        assert_eq!(rec.0, ["2/8 pairs", "0/2", "1/2", "2/2", "end pairwise 2"]);
    }

    #[test]
    fn the_peak_memory_is_read_on_linux() {
        let (mb, what) = peak_memory_mb();
        if cfg!(target_os = "linux") {
            assert!(mb.is_some_and(|m| m > 0.1), "{mb:?} ({what})");
        }
    }
}
