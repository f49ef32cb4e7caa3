"""Empty, NaN and mismatched input built in code: an exception a caller can catch (ValueError,
OSError or CalibrationError), never a Rust panic (pyo3's PanicException is a BaseException)."""

import numpy as np
import pytest

import gcpose

OK = (ValueError, OSError, gcpose.CalibrationError)


@pytest.fixture(scope="module")
def rig():
    _, truth, _ = gcpose.synth("ring:3", __import__("conftest").BVH, "coco17", 5, noise="ideal")
    return truth


CASES = {
    "calibrate, no camera": lambda r: gcpose.calibrate(np.zeros((0, 5, 17, 3)), "coco17", (1920, 1080)),
    "calibrate, no frame": lambda r: gcpose.calibrate(np.zeros((3, 0, 17, 3)), "coco17", (1920, 1080)),
    "calibrate, one camera": lambda r: gcpose.calibrate(np.ones((1, 5, 17, 3)), "coco17", (1920, 1080)),
    "calibrate, all NaN": lambda r: gcpose.calibrate(np.full((3, 5, 17, 3), np.nan), "coco17", (1920, 1080)),
    "calibrate, all zero": lambda r: gcpose.calibrate(np.zeros((3, 5, 17, 3)), "coco17", (1920, 1080)),
    "calibrate, no people": lambda r: gcpose.calibrate(np.zeros((3, 5, 0, 17, 3)), "coco17", (1920, 1080)),
    "calibrate, NaN size": lambda r: gcpose.calibrate(np.ones((3, 5, 17, 3)), "coco17", (np.nan, 1080)),
    "check, no frame": lambda r: gcpose.check(r, np.zeros((3, 0, 17, 3))),
    "check, wrong cameras": lambda r: gcpose.check(r, np.zeros((2, 5, 17, 3))),
    "check, all NaN": lambda r: gcpose.check(r, np.full((3, 5, 17, 3), np.nan)),
    "refine, no frame": lambda r: gcpose.refine(r, np.zeros((3, 0, 17, 3))),
    "refine, all NaN": lambda r: gcpose.refine(r, np.full((3, 5, 17, 3), np.nan)),
    "refine, wrong layout": lambda r: gcpose.refine(r, np.zeros((3, 5, 17, 3)), layout="body25"),
    "triangulate, no point": lambda r: gcpose.triangulate(r, np.zeros((3, 0, 2))),
    "triangulate, inf": lambda r: gcpose.triangulate(r, np.full((3, 2, 2), np.inf)),
    "fundamental, empty": lambda r: gcpose.estimate_fundamental(np.zeros((0, 2)), np.zeros((0, 2)), 2.0),
    "fundamental, NaN": lambda r: gcpose.estimate_fundamental(np.full((30, 2), np.nan), np.zeros((30, 2)), 2.0),
    "fundamental, coincident": lambda r: gcpose.estimate_fundamental(np.ones((30, 2)), np.ones((30, 2)), 2.0),
    "project, wrong shape": lambda r: r.project(np.zeros((4, 2))),
    "rig, empty": lambda r: gcpose.Calibration([], np.zeros((0, 2)), np.zeros((0, 3, 3)), np.zeros((0, 5)), np.zeros((0, 3, 3)), np.zeros((0, 3))).to_toml("/nonexistent/x.toml"),
    "rig, wrong K": lambda r: gcpose.check(gcpose.Calibration(r.names, r.image_sizes, r.K[:2], r.dist, r.R, r.t), np.zeros((3, 5, 17, 3))),
    "synth, bad layout": lambda r: gcpose.synth("ring:3", "nowhere.bvh", "coco99", 5),
    "synth, no file": lambda r: gcpose.synth("ring:3", "nowhere.bvh", "coco17", 5),
    "write_openpose, wrong names": lambda r: gcpose.write_openpose("/tmp", np.zeros((3, 1, 17, 3)), ["a"]),
}


@pytest.mark.parametrize("name", list(CASES))
def test_hostile_input_raises_a_catchable_error(rig, name):
    try:
        result = CASES[name](rig)
    except OK:
        return
    except BaseException as e:  # a panic, or an exception the caller cannot expect
        pytest.fail(f"{name}: {type(e).__name__}: {e}")
    # A few cases have a well-defined answer: no point, or nothing triangulated.
    if name == "triangulate, no point":
        assert result[0].shape == (0, 3)
    elif name in ("check, all NaN", "check, no frame"):
        # check reports missing data as None figures and notes, not as an error.
        assert result["median_reprojection_px"] is None and result["notes"]
    else:
        pytest.fail(f"{name}: returned {result!r} instead of raising")
