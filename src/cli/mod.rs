//! Argument parsing and dispatch of the `gcpose` subcommands.
//!
//! Exit codes: 0 on success, 2 on bad input (unreadable or malformed files, inconsistent
//! inputs, bad arguments: the message names the file), 1 when the output cannot be written,
//! 3 when a calibration stops with a diagnosis (static subject, cameras that share nothing,
//! too few cameras, an inside-out or mirrored solution).
//!
//! Progress and messages go to standard error through [`say`], which ignores a failed write:
//! a closed or full stderr (`2>&1 | head -1`, `2>/dev/full`) never changes what a run does or
//! its exit status. A closed stdout (`| head`) is not an error; a stdout that cannot be written
//! otherwise (`>/dev/full`) is exit 1, with a message that names standard output and, for
//! `synth` and `refine`, says that `--out` is complete.

mod calibrate;
mod check;
mod eval;
mod refine;
mod staging;
mod synth;
mod table;
mod train;

use clap::{Parser, Subcommand};
use std::io::Write;
use std::process::ExitCode;

/// Exit status for bad input (as clap uses for bad arguments).
const EXIT_BAD_INPUT: u8 = 2;
/// Exit status when the result cannot be written.
const EXIT_OUTPUT: u8 = 1;
/// Exit status of a calibration that stopped with a diagnosis.
const EXIT_CALIBRATION_FAILED: u8 = 3;

/// Camera calibration from human keypoints.
#[derive(Parser, Debug)]
#[command(name = "gcpose", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Calibrate a rig (intrinsics, extrinsics, metric scale) and the 3D motion from keypoint
    /// detections alone: no board, no known intrinsics.
    Calibrate(calibrate::CalibrateArgs),
    /// How well a calibration explains a set of keypoint detections: per camera pair median
    /// Sampson distance, per camera median reprojection error of DLT-triangulated joints.
    Check(check::CheckArgs),
    /// Compare an estimated calibration with a reference (per camera after a similarity
    /// alignment, per pair without), and estimated 3D keypoints with the truth (MPJPE,
    /// PA-MPJPE, N-MPJPE).
    Eval(eval::EvalArgs),
    /// Synthesize a multi-view capture: a rig, a BVH motion mapped to a keypoint layout and
    /// detector-like noise, written as OpenPose JSON, calibration, ground truth and manifest.
    Synth(synth::SynthArgs),
    /// Refine a calibration on keypoint detections by bundle adjustment; writes the refined
    /// calibration, the 3D keypoints (TRC) and a report.
    Refine(refine::RefineArgs),
    /// Train a learned model (cargo feature `learned`) on synthetic scenes: weights and a
    /// manifest (command, seed, data split, commit, held-out metrics).
    Train(train::TrainArgs),
}

/// Why a command failed.
pub enum Failure {
    /// Bad input: the message names the file or argument.
    Input(String),
    /// The output could not be written.
    Output(std::io::Error),
    /// A calibration stopped with a diagnosis.
    Calibration(String),
}

impl From<gcpose::Error> for Failure {
    fn from(e: gcpose::Error) -> Self {
        Failure::Input(e.to_string())
    }
}

/// Parses the arguments, runs the subcommand and maps failures to exit codes.
pub fn run() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Calibrate(args) => calibrate::run(&args),
        Command::Check(args) => check::run(&args),
        Command::Eval(args) => eval::run(&args),
        Command::Synth(args) => synth::run(&args),
        Command::Refine(args) => refine::run(&args),
        Command::Train(args) => train::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Input(message)) => {
            say(&format!("error: {message}"));
            ExitCode::from(EXIT_BAD_INPUT)
        }
        Err(Failure::Calibration(message)) => {
            say(&format!("error: calibration failed: {message}"));
            ExitCode::from(EXIT_CALIBRATION_FAILED)
        }
        Err(Failure::Output(e)) if e.kind() == std::io::ErrorKind::BrokenPipe => ExitCode::SUCCESS,
        Err(Failure::Output(e)) => {
            say(&format!("error: cannot write the output: {e}"));
            ExitCode::from(EXIT_OUTPUT)
        }
    }
}

/// Writes one line to standard error, ignoring a failed write: progress and messages never
/// decide a run's outcome (`eprintln!` panics when stderr is closed or full).
pub fn say(line: &str) {
    let mut err = std::io::stderr().lock();
    let _ = writeln!(err, "{line}").and_then(|()| err.flush());
}

/// The numbers of `--gc LIST`, comma separated (their range is [`GcOptions::new`]'s check).
///
/// [`GcOptions::new`]: gcpose::solve::GcOptions::new
pub fn parse_gc_orders(list: &str) -> Result<Vec<usize>, Failure> {
    list.split(',')
        .map(|t| t.trim().parse::<usize>())
        .collect::<Result<_, _>>()
        .map_err(|_| gc_orders_error(list))
}

fn gc_orders_error(list: &str) -> Failure {
    Failure::Input(format!("--gc {list}: expected a list of 2, 3 and 4"))
}

/// Parses `--gc LIST` (any of 2, 3, 4) into the solver's GC options with weight `weight`.
pub fn parse_gc(list: &str, weight: f64) -> Result<gcpose::solve::GcOptions, Failure> {
    use gcpose::solve::{GcArgument, GcOptions};
    GcOptions::new(parse_gc_orders(list)?, weight).map_err(|e| match e {
        GcArgument::Orders => gc_orders_error(list),
        GcArgument::Weight => Failure::Input(format!("--gc-weight {weight} must be positive")),
    })
}

/// Writes `text` to standard output in one piece, after everything has been computed. The
/// error names standard output (its kind is kept: a closed pipe is not a failure).
pub fn emit(text: &str) -> Result<(), Failure> {
    write_stdout(text).map_err(|e| {
        Failure::Output(std::io::Error::new(
            e.kind(),
            format!("standard output: {e}"),
        ))
    })
}

/// [`emit`] after a command has committed its output folder `out`: the error says that the
/// results in `out` are complete, and only the summary on standard output is lost.
pub fn emit_after(text: &str, out: &std::path::Path) -> Result<(), Failure> {
    write_stdout(text).map_err(|e| {
        Failure::Output(std::io::Error::new(
            e.kind(),
            format!(
                "standard output: {e} (the results in {} are complete; only this summary is lost)",
                out.display()
            ),
        ))
    })
}

fn write_stdout(text: &str) -> std::io::Result<()> {
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes()).and_then(|()| out.flush())
}
