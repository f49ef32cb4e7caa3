#!/usr/bin/env python3
"""Independent reference for `gcpose::motion::butterworth` (scipy), written without the Rust code.

Pose2Sim filters 3D joint trajectories with a zero-phase Butterworth low-pass of "order 4",
which it builds as `scipy.signal.butter(order / 2, cutoff / (fs / 2), 'low')` run forward and
backward by `scipy.signal.filtfilt(b, a, x, padlen=3 * max(len(a), len(b)))` (odd padding,
initial conditions from `lfilter_zi` scaled by the first padded sample). This script writes,
for a few frame rates, the second-order coefficients and the filtfilt of a fixed test signal,
as the JSON fixture tests/fixtures/butterworth_scipy.json.

Usage (from the repository root; needs `python3 -m pip install numpy scipy`):
    python3 scripts/butterworth_reference.py --out tests/fixtures/butterworth_scipy.json
"""
import argparse
import json

import numpy as np
import scipy
from scipy import signal


def test_signal(n, fs):
    # A slow motion, a fast wobble above the cut-off and a step, all from closed forms so that
    # the Rust test can rebuild the same input.
    t = np.arange(n) / fs
    return (
        0.3 * np.sin(2 * np.pi * 1.3 * t + 0.4)
        + 0.05 * np.sin(2 * np.pi * 17.0 * t)
        + 0.02 * np.cos(2 * np.pi * 29.0 * t + 1.0)
        + 0.1 * (t > t[n // 2])
        + 0.8
    )


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--out", required=True)
    a = p.parse_args()
    cases = []
    for fs, n in [(120.0, 97), (60.0, 50), (30.0, 40), (50.0, 11)]:
        cutoff = 6.0
        b, aa = signal.butter(2, cutoff / (fs / 2), "low", analog=False)
        padlen = 3 * max(len(aa), len(b))
        x = test_signal(n, fs)
        y = signal.filtfilt(b, aa, x, padlen=padlen)
        cases.append(
            {
                "sample_rate_hz": fs,
                "cutoff_hz": cutoff,
                "n": n,
                "b": b.tolist(),
                "a": aa.tolist(),
                "padlen": padlen,
                "x": x.tolist(),
                "filtfilt": y.tolist(),
            }
        )
    out = {
        "source": "scripts/butterworth_reference.py, scipy %s, numpy %s"
        % (scipy.__version__, np.__version__),
        "signal": "0.3 sin(2 pi 1.3 t + 0.4) + 0.05 sin(2 pi 17 t) + 0.02 cos(2 pi 29 t + 1) + 0.1 [t > t[n/2]] + 0.8, t = k / fs",
        "cases": cases,
    }
    with open(a.out, "w") as f:
        json.dump(out, f, indent=1)
        f.write("\n")


if __name__ == "__main__":
    main()
