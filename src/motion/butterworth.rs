//! The zero-phase Butterworth low-pass with which Pose2Sim filters 3D joint trajectories: a
//! second-order digital Butterworth section run forward and backward (`filtfilt`), a
//! fourth-order zero-phase filter in all ("order 4, cut-off 6 Hz" in Pose2Sim's `Config.toml`,
//! which calls `scipy.signal.butter(order / 2, ...)` and `scipy.signal.filtfilt`).
//!
//! Design: the analog prototype `H(s) = Ωc² / (s² + √2 Ωc s + Ωc²)` mapped by the bilinear
//! transform with the cut-off prewarped, `K = tan(π fc / fs)`:
//! `b = [K², 2K², K²] / D`, `a = [1, 2(K² - 1) / D, (1 - √2 K + K²) / D]`,
//! `D = 1 + √2 K + K²`. One pass has `|H| = 1/√2` at `fc` exactly (the prewarping) and gain 1
//! at DC; the forward-backward pass squares the magnitude and cancels the phase, so the
//! zero-phase filter has gain `|H|²`: 1 at DC, 1/2 (-6.02 dB) at the cut-off, and falls as
//! `(fc / f)⁴` above it.
//!
//! Edges as scipy's `filtfilt` (the default `padtype="odd"`, Pose2Sim's
//! `padlen = 3 max(len(a), len(b)) = 9`): the signal is extended at each end by its point
//! reflection about the end sample, and each pass starts from the steady state
//! (`lfilter_zi`) of a constant signal equal to its first sample. A trajectory is filtered
//! in its runs of consecutive known samples; runs of at most [`PADLEN`] samples are too short
//! to pad and stay as they are (Pose2Sim skips them too).
//!
//! # Example
//!
//! ```
//! use gcpose::motion::butterworth::{Butterworth, PADLEN, POSE2SIM_CUTOFF_HZ, smooth_trajectories};
//! use gcpose::nalgebra::Vector3;
//!
//! let fs = 60.0;
//! let f = Butterworth::low_pass(POSE2SIM_CUTOFF_HZ, fs)?;
//! assert!(Butterworth::low_pass(40.0, fs).is_err()); // above Nyquist
//! assert!((f.zero_phase_gain(0.0) - 1.0).abs() < 1e-12);
//! assert!((f.zero_phase_gain(POSE2SIM_CUTOFF_HZ) - 0.5).abs() < 1e-9);
//! assert!(f.zero_phase_gain(20.0) < 0.01);
//! // From the steady state, a constant input passes unchanged.
//! let z = f.steady_state();
//! let y = f.lfilter(&[2.0; 20], [2.0 * z[0], 2.0 * z[1]]);
//! assert!(y.iter().all(|v| (v - 2.0).abs() < 1e-12));
//! // Zero phase: a slow sine keeps its timing; a fast one is removed.
//! let x: Vec<f64> = (0..120).map(|i| {
//!     let t = i as f64 / fs;
//!     (2.0 * std::f64::consts::PI * t).sin() + 0.3 * (2.0 * std::f64::consts::PI * 25.0 * t).sin()
//! }).collect();
//! let s = f.filtfilt(&x).expect("longer than PADLEN");
//! let err = (20..100).map(|i| (s[i] - (2.0 * std::f64::consts::PI * i as f64 / fs).sin()).abs()).fold(0.0, f64::max);
//! assert!(err < 0.02, "{err}");
//! assert!(f.filtfilt(&x[..PADLEN]).is_none());
//! // Per joint and coordinate, over runs of known frames.
//! let points: Vec<Vec<Option<Vector3<f64>>>> = x.iter().map(|&v| vec![Some(Vector3::new(v, 0.0, 1.0)), None]).collect();
//! let smooth = smooth_trajectories(&f, &points)?;
//! assert!(smooth.iter().zip(&s).all(|(p, v)| (p[0].unwrap().x - v).abs() < 1e-12 && p[1].is_none()));
//! # Ok::<(), gcpose::Error>(())
//! ```

use crate::{Error, Result};
use nalgebra::Vector3;
use std::f64::consts::{PI, SQRT_2};

/// Samples of odd padding at each end of a run (scipy's `padlen` for a second-order section,
/// `3 max(len(a), len(b))`). A run must be longer than this to be filtered.
///
/// Example: [the module's](crate::motion::butterworth#example).
pub const PADLEN: usize = 9;

/// Pose2Sim's default cut-off frequency for 3D joints, Hz.
///
/// Example: [the module's](crate::motion::butterworth#example).
pub const POSE2SIM_CUTOFF_HZ: f64 = 6.0;

/// One second-order Butterworth low-pass section, `y[n] = b·x[n..n-2] - a[1..]·y[n-1..n-2]`
/// (`a[0] = 1`), and its zero-phase (forward-backward) application.
///
/// Example: [the module's](crate::motion::butterworth#example).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Butterworth {
    /// Numerator coefficients.
    pub b: [f64; 3],
    /// Denominator coefficients, `a[0] = 1`.
    pub a: [f64; 3],
    /// The sample rate the section was designed for, Hz.
    pub sample_rate_hz: f64,
}

impl Butterworth {
    /// The second-order section with cut-off `cutoff_hz` at `sample_rate_hz` (module
    /// documentation). Errors, naming the values, unless `0 < cutoff_hz < sample_rate_hz / 2`.
    ///
    /// Example: [the module's](crate::motion::butterworth#example).
    pub fn low_pass(cutoff_hz: f64, sample_rate_hz: f64) -> Result<Self> {
        if !(sample_rate_hz.is_finite() && sample_rate_hz > 0.0) {
            return Err(Error::Invalid(format!(
                "Butterworth filter: the frame rate must be positive, got {sample_rate_hz} Hz"
            )));
        }
        if !(cutoff_hz.is_finite() && cutoff_hz > 0.0 && cutoff_hz < 0.5 * sample_rate_hz) {
            return Err(Error::Invalid(format!(
                "Butterworth filter: the cut-off must lie between 0 and half the frame rate ({} Hz), got {cutoff_hz} Hz",
                0.5 * sample_rate_hz
            )));
        }
        let k = (PI * cutoff_hz / sample_rate_hz).tan();
        let k2 = k * k;
        let d = 1.0 + SQRT_2 * k + k2;
        Ok(Self {
            b: [k2 / d, 2.0 * k2 / d, k2 / d],
            a: [1.0, 2.0 * (k2 - 1.0) / d, (1.0 - SQRT_2 * k + k2) / d],
            sample_rate_hz,
        })
    }

    /// The gain of the zero-phase filter at `frequency_hz`: `|H(e^{iω})|²`, `ω = 2π f / fs`.
    ///
    /// Example: [the module's](crate::motion::butterworth#example).
    pub fn zero_phase_gain(&self, frequency_hz: f64) -> f64 {
        let w = 2.0 * PI * frequency_hz / self.sample_rate_hz;
        // H(z) at z = e^{iω}: polynomials in z^-1 = e^{-iω}.
        let eval = |c: &[f64; 3]| {
            let re = c[0] + c[1] * w.cos() + c[2] * (2.0 * w).cos();
            let im = -c[1] * w.sin() - c[2] * (2.0 * w).sin();
            re * re + im * im
        };
        eval(&self.b) / eval(&self.a)
    }

    /// One causal pass (direct form II transposed) from the state `zi`.
    ///
    /// Example: [the module's](crate::motion::butterworth#example).
    pub fn lfilter(&self, x: &[f64], zi: [f64; 2]) -> Vec<f64> {
        let [b0, b1, b2] = self.b;
        let [_, a1, a2] = self.a;
        let [mut z0, mut z1] = zi;
        x.iter()
            .map(|&v| {
                let y = b0 * v + z0;
                z0 = b1 * v - a1 * y + z1;
                z1 = b2 * v - a2 * y;
                y
            })
            .collect()
    }

    /// The state of the section after a constant input of 1 forever (scipy's `lfilter_zi`):
    /// the solution of `(I - Aᵀ) z = b[1..] - a[1..] b0`, `A` the companion matrix of `a`.
    ///
    /// Example: [the module's](crate::motion::butterworth#example).
    pub fn steady_state(&self) -> [f64; 2] {
        let [b0, b1, b2] = self.b;
        let [_, a1, a2] = self.a;
        let (c0, c1) = (b1 - a1 * b0, b2 - a2 * b0);
        let z0 = (c0 + c1) / (1.0 + a1 + a2);
        [z0, c1 - a2 * z0]
    }

    /// The zero-phase filter of `x` (scipy's `filtfilt` with odd padding of [`PADLEN`]
    /// samples). `None` when `x` has at most [`PADLEN`] samples.
    ///
    /// Example: [the module's](crate::motion::butterworth#example).
    pub fn filtfilt(&self, x: &[f64]) -> Option<Vec<f64>> {
        let n = x.len();
        if n <= PADLEN {
            return None;
        }
        let (first, last) = (x[0], x[n - 1]);
        let mut ext = Vec::with_capacity(n + 2 * PADLEN);
        ext.extend((1..=PADLEN).rev().map(|i| 2.0 * first - x[i]));
        ext.extend_from_slice(x);
        ext.extend((1..=PADLEN).map(|i| 2.0 * last - x[n - 1 - i]));
        let zi = self.steady_state();
        let scaled = |s: f64| [zi[0] * s, zi[1] * s];
        let mut y = self.lfilter(&ext, scaled(ext[0]));
        y.reverse();
        let mut y = self.lfilter(&y, scaled(y[0]));
        y.reverse();
        Some(y[PADLEN..PADLEN + n].to_vec())
    }
}

/// The zero-phase filter ([`Butterworth::filtfilt`]) of every joint's trajectory in
/// `points[frame][joint]`, each coordinate apart, over each run of consecutive frames where
/// the joint is known; runs of at most [`PADLEN`] frames and missing joints stay as they are.
/// Errors (naming the joint) when the frames disagree on the number of joints.
///
/// Example: [the module's](crate::motion::butterworth#example).
pub fn smooth_trajectories(
    filter: &Butterworth,
    points: &[Vec<Option<Vector3<f64>>>],
) -> Result<Vec<Vec<Option<Vector3<f64>>>>> {
    let nj = points.first().map_or(0, Vec::len);
    if let Some((f, p)) = points.iter().enumerate().find(|(_, p)| p.len() != nj) {
        return Err(Error::Invalid(format!(
            "Butterworth filter: frame {f} has {} joints, frame 0 has {nj}",
            p.len()
        )));
    }
    let mut out = points.to_vec();
    for j in 0..nj {
        let mut f = 0;
        while f < points.len() {
            if points[f][j].is_none() {
                f += 1;
                continue;
            }
            let start = f;
            while f < points.len() && points[f][j].is_some() {
                f += 1;
            }
            let run: Vec<Vector3<f64>> = points[start..f].iter().filter_map(|p| p[j]).collect();
            for axis in 0..3 {
                let x: Vec<f64> = run.iter().map(|p| p[axis]).collect();
                if let Some(y) = filter.filtfilt(&x) {
                    for (k, v) in y.into_iter().enumerate() {
                        if let Some(p) = out[start + k][j].as_mut() {
                            p[axis] = v;
                        }
                    }
                }
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fixture's test signal (its `signal` field), rebuilt here.
    fn fixture_signal(n: usize, fs: f64) -> Vec<f64> {
        let half_t = (n / 2) as f64 / fs;
        (0..n)
            .map(|k| {
                let t = k as f64 / fs;
                0.3 * (2.0 * PI * 1.3 * t + 0.4).sin()
                    + 0.05 * (2.0 * PI * 17.0 * t).sin()
                    + 0.02 * (2.0 * PI * 29.0 * t + 1.0).cos()
                    + if t > half_t { 0.1 } else { 0.0 }
                    + 0.8
            })
            .collect()
    }

    fn numbers(v: &serde_json::Value) -> Vec<f64> {
        v.as_array()
            .expect("an array")
            .iter()
            .map(|x| x.as_f64().expect("a number"))
            .collect()
    }

    /// scipy 1.17.1's `butter` and `filtfilt` (scripts/butterworth_reference.py wrote the
    /// fixture): the coefficients to 1e-13, the filtered signal to 1e-12.
    #[test]
    fn matches_scipy_butter_and_filtfilt() {
        let text = include_str!(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/fixtures/butterworth_scipy.json"
        ));
        let fixture: serde_json::Value = serde_json::from_str(text).unwrap();
        let cases = fixture["cases"].as_array().unwrap();
        assert_eq!(cases.len(), 4);
        for case in cases {
            let fs = case["sample_rate_hz"].as_f64().unwrap();
            let fc = case["cutoff_hz"].as_f64().unwrap();
            let n = case["n"].as_u64().unwrap() as usize;
            assert_eq!(case["padlen"].as_u64().unwrap() as usize, PADLEN);
            let f = Butterworth::low_pass(fc, fs).unwrap();
            for (mine, theirs) in [(f.b, numbers(&case["b"])), (f.a, numbers(&case["a"]))] {
                for (m, t) in mine.iter().zip(&theirs) {
                    assert!((m - t).abs() < 1e-13, "{fs} Hz: {mine:?} vs {theirs:?}");
                }
            }
            let x = fixture_signal(n, fs);
            for (m, t) in x.iter().zip(numbers(&case["x"])) {
                assert!((m - t).abs() < 1e-13, "{fs} Hz: the input differs");
            }
            let y = f.filtfilt(&x).unwrap();
            let expected = numbers(&case["filtfilt"]);
            assert_eq!(y.len(), expected.len());
            let worst = y
                .iter()
                .zip(&expected)
                .map(|(m, t)| (m - t).abs())
                .fold(0.0, f64::max);
            assert!(worst < 1e-12, "{fs} Hz: filtfilt off by {worst}");
        }
    }

    #[test]
    fn gain_is_one_at_dc_and_minus_six_db_at_the_cutoff() {
        for fs in [30.0, 50.0, 60.0, 120.0] {
            let f = Butterworth::low_pass(6.0, fs).unwrap();
            assert!((f.zero_phase_gain(0.0) - 1.0).abs() < 1e-12);
            assert!((f.zero_phase_gain(6.0) - 0.5).abs() < 1e-12, "{fs} Hz");
            // An amplitude gain of 1/2: 20 log10(1/2) dB.
            let db = 20.0 * f.zero_phase_gain(6.0).log10();
            assert!((db + 6.0206).abs() < 1e-3, "{db} dB");
            // Monotone fall above the cut-off, far below the pass band at twice the cut-off.
            assert!(f.zero_phase_gain(12.0) < 0.1 && f.zero_phase_gain(3.0) > 0.9);
            // A constant stays constant, edges included (the steady-state start).
            let y = f.filtfilt(&[1.7; 40]).unwrap();
            assert!(y.iter().all(|v| (v - 1.7).abs() < 1e-12), "{y:?}");
        }
    }

    /// Filters a long sinusoid and fits `A sin + B cos` to the middle of the output: the
    /// amplitude is the zero-phase gain (measured, not computed from the coefficients) and the
    /// cosine part, a phase lag, vanishes.
    #[test]
    fn a_sinusoid_keeps_its_phase_and_takes_the_designed_gain() {
        let fs = 120.0;
        let f = Butterworth::low_pass(6.0, fs).unwrap();
        for freq in [2.0, 6.0, 9.0] {
            let n = 2400;
            let w = 2.0 * PI * freq / fs;
            let x: Vec<f64> = (0..n).map(|k| (w * k as f64).sin()).collect();
            let y = f.filtfilt(&x).unwrap();
            let (mut ss, mut sc, mut cc, mut ys, mut yc) = (0.0, 0.0, 0.0, 0.0, 0.0);
            for (k, v) in y.iter().enumerate().take(n - 600).skip(600) {
                let (s, c) = (w * k as f64).sin_cos();
                ss += s * s;
                sc += s * c;
                cc += c * c;
                ys += v * s;
                yc += v * c;
            }
            let det = ss * cc - sc * sc;
            let a = (ys * cc - yc * sc) / det;
            let b = (yc * ss - ys * sc) / det;
            let g = f.zero_phase_gain(freq);
            assert!((a - g).abs() < 1e-6, "{freq} Hz: amplitude {a}, gain {g}");
            assert!(b.abs() < 1e-6, "{freq} Hz: a phase shift ({b})");
        }
        assert!((f.zero_phase_gain(6.0) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn a_symmetric_pulse_stays_symmetric() {
        let f = Butterworth::low_pass(6.0, 60.0).unwrap();
        let n = 301;
        let x: Vec<f64> = (0..n)
            .map(|k| {
                let d = k as f64 - 150.0;
                (-d * d / 20.0).exp() + if d.abs() < 3.0 { 0.5 } else { 0.0 }
            })
            .collect();
        let y = f.filtfilt(&x).unwrap();
        for k in 0..n {
            assert!((y[k] - y[n - 1 - k]).abs() < 1e-12, "frame {k}");
        }
        // And it was smoothed: the peak is lower, the area about the same.
        assert!(y[150] < x[150] - 0.1);
        let (sx, sy): (f64, f64) = (x.iter().sum(), y.iter().sum());
        assert!((sx - sy).abs() < 1e-6 * sx);
    }

    #[test]
    fn trajectories_are_filtered_per_run_and_gaps_stay() {
        let f = Butterworth::low_pass(6.0, 60.0).unwrap();
        let mut points: Vec<Vec<Option<Vector3<f64>>>> = (0..40)
            .map(|k| {
                let t = k as f64 / 60.0;
                vec![
                    Some(Vector3::new((20.0 * t).sin(), t, 1.0)),
                    Some(Vector3::new(0.0, (30.0 * t).cos(), t * t)),
                ]
            })
            .collect();
        points[25][0] = None;
        points[3][1] = None;
        let out = smooth_trajectories(&f, &points).unwrap();
        assert!(out[25][0].is_none() && out[3][1].is_none());
        // Joint 0, frames 0..25: one run, filtered as a whole, coordinate by coordinate.
        let xs: Vec<f64> = (0..25).map(|k| points[k][0].unwrap().x).collect();
        let ys = f.filtfilt(&xs).unwrap();
        for k in 0..25 {
            assert!((out[k][0].unwrap().x - ys[k]).abs() < 1e-15);
            assert!((out[k][0].unwrap().z - 1.0).abs() < 1e-12);
        }
        assert!((out[10][0].unwrap().x - points[10][0].unwrap().x).abs() > 1e-4);
        // Joint 1, frames 0..3: a run of three frames, too short, unchanged.
        for k in 0..3 {
            assert_eq!(out[k][1], points[k][1]);
        }
        assert!(smooth_trajectories(&f, &[vec![None], vec![None, None]]).is_err());
    }

    #[test]
    fn refuses_a_cutoff_above_nyquist_or_a_bad_rate() {
        assert!(Butterworth::low_pass(6.0, 12.0).is_err());
        assert!(Butterworth::low_pass(0.0, 60.0).is_err());
        assert!(Butterworth::low_pass(6.0, f64::NAN).is_err());
        let e = Butterworth::low_pass(6.0, 10.0).unwrap_err().to_string();
        assert!(e.contains("half the frame rate"), "{e}");
        assert!(
            Butterworth::low_pass(6.0, 60.0)
                .unwrap()
                .filtfilt(&[1.0; PADLEN])
                .is_none()
        );
    }
}
