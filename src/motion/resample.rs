//! Resampling a point trajectory to another frame rate by linear interpolation in time.
//!
//! Source frame `i` is at time `i / source_fps`; output frame `k` at `k / fps`. Each output
//! point is `(1 - w) X_i + w X_{i+1}` with `i = floor(t source_fps)`, `w` the fraction: the
//! points move on chords between source samples. At CMU's 120 Hz a chord departs from the
//! true path by `a Δt² / 8` for acceleration `a`, about 0.2 mm for a wrist at 30 m/s², so linear
//! interpolation of keypoint positions is as good as interpolating joint rotations here. (Rigid
//! offsets such as the face points shrink slightly on a chord; the effect is of the same
//! order.)
//!
//! # Example
//!
//! ```
//! use gcpose::motion::resample::{resample_linear, resample_linear_from};
//! use gcpose::nalgebra::Vector3;
//!
//! // A point moving at 1 m/s along x, sampled at 10 Hz.
//! let source: Vec<Vec<Vector3<f64>>> = (0..11).map(|i| vec![Vector3::new(i as f64 / 10.0, 0.0, 1.0)]).collect();
//! let out = resample_linear(&source, 10.0, 25.0, 26)?;
//! assert!(out.iter().enumerate().all(|(k, p)| (p[0].x - k as f64 / 25.0).abs() < 1e-12));
//! assert_eq!(resample_linear(&source, 10.0, 10.0, 11)?, source);
//! assert!(resample_linear(&source, 10.0, 25.0, 27).is_err()); // past the last sample
//! let late = resample_linear_from(&source, 10.0, 25.0, 5, 0.33)?;
//! assert!((late[0][0].x - 0.33).abs() < 1e-12);
//! # Ok::<(), gcpose::Error>(())
//! ```

use crate::{Error, Result};
use nalgebra::Vector3;

/// Times closer than this to a source sample (relative, in source frames) take that sample
/// exactly, so that resampling at the source rate returns the source frames bit for bit.
const SNAP: f64 = 1e-9;

/// `frames` output frames at `fps` from `source[frame][point]` sampled at `source_fps`,
/// starting at the first source frame. Errors when a rate is not positive and finite, or the
/// source is too short: the last output time `(frames - 1) / fps` must not pass the last source
/// sample `(len - 1) / source_fps`; the message gives both counts.
///
/// Example: [the module's](crate::motion::resample#example).
pub fn resample_linear(
    source: &[Vec<Vector3<f64>>],
    source_fps: f64,
    fps: f64,
    frames: usize,
) -> Result<Vec<Vec<Vector3<f64>>>> {
    resample_linear_from(source, source_fps, fps, frames, 0.0)
}

/// [`resample_linear`] with output frame `k` at time `start_s + k / fps` (a camera whose
/// exposures are offset from another's). Errors as [`resample_linear`] does, and when
/// `start_s` is negative or not finite.
///
/// Example: [the module's](crate::motion::resample#example).
pub fn resample_linear_from(
    source: &[Vec<Vector3<f64>>],
    source_fps: f64,
    fps: f64,
    frames: usize,
    start_s: f64,
) -> Result<Vec<Vec<Vector3<f64>>>> {
    for (what, v) in [("source rate", source_fps), ("output rate", fps)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(Error::Invalid(format!(
                "{what} must be positive and finite, got {v} Hz"
            )));
        }
    }
    if !(start_s.is_finite() && start_s >= 0.0) {
        return Err(Error::Invalid(format!(
            "the start time must be finite and not negative, got {start_s} s"
        )));
    }
    if frames == 0 {
        return Ok(Vec::new());
    }
    let first = start_s * source_fps;
    let last = first + (frames - 1) as f64 * source_fps / fps;
    if source.is_empty() || last > (source.len() - 1) as f64 + SNAP {
        let needed = last.ceil() as usize + 1;
        return Err(Error::Invalid(format!(
            "the motion has {} frames at {source_fps} Hz ({:.3} s), but {frames} frames at {fps} Hz \
             from {start_s:.3} s need {needed} source frames ({:.3} s)",
            source.len(),
            source.len().saturating_sub(1) as f64 / source_fps,
            start_s + (frames - 1) as f64 / fps
        )));
    }
    Ok((0..frames)
        .map(|k| {
            let s = first + k as f64 * source_fps / fps;
            let i = s.floor() as usize;
            let w = s - i as f64;
            if w < SNAP || i + 1 >= source.len() {
                source[i.min(source.len() - 1)].clone()
            } else if 1.0 - w < SNAP {
                source[i + 1].clone()
            } else {
                source[i]
                    .iter()
                    .zip(&source[i + 1])
                    .map(|(a, b)| a * (1.0 - w) + b * w)
                    .collect()
            }
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(n: usize) -> Vec<Vec<Vector3<f64>>> {
        (0..n)
            .map(|i| vec![Vector3::new(i as f64, 2.0 * i as f64, 0.0)])
            .collect()
    }

    #[test]
    fn same_rate_is_identity_and_half_rate_takes_every_other_frame() {
        let src = line(10);
        assert_eq!(resample_linear(&src, 120.0, 120.0, 10).unwrap(), src);
        let half = resample_linear(&src, 120.0, 60.0, 5).unwrap();
        for (k, f) in half.iter().enumerate() {
            assert_eq!(f, &src[2 * k]);
        }
    }

    #[test]
    fn interpolates_linearly_between_samples() {
        // 120 Hz -> 90 Hz: output frame 1 at source time 4/3.
        let out = resample_linear(&line(10), 120.0, 90.0, 3).unwrap();
        assert!((out[1][0] - Vector3::new(4.0 / 3.0, 8.0 / 3.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn too_short_names_the_counts() {
        let e = resample_linear(&line(10), 120.0, 60.0, 6)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("10 frames") && e.contains("6 frames") && e.contains("11"),
            "{e}"
        );
        assert!(resample_linear(&line(10), 120.0, 60.0, 5).is_ok());
    }

    #[test]
    fn a_start_time_shifts_every_sample_by_that_many_source_frames() {
        let src = line(10);
        // 0.25 source frames late at the source rate: a quarter of the way to the next sample.
        let late = resample_linear_from(&src, 120.0, 120.0, 5, 0.25 / 120.0).unwrap();
        for (k, f) in late.iter().enumerate() {
            assert!((f[0].x - (k as f64 + 0.25)).abs() < 1e-12, "{}", f[0].x);
        }
        assert!(resample_linear_from(&src, 120.0, 120.0, 10, 0.5 / 120.0).is_err());
        assert!(resample_linear_from(&src, 120.0, 120.0, 2, -1.0).is_err());
    }
}
