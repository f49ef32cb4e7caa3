"""`calibrate(..., sync=, max_offset=, distortion=)` is `gcpose calibrate --sync --max-offset
--distortion` (issue 15, webcam rigs). The scene is tests/fps_cli.rs's
`subframe_offsets_of_cameras_at_30_and_60_hz`: the synthetic webcam rig (four 1280 x 720 webcams
with k1 = -0.35, -0.2, +0.15, 0; σ = 2 px, 10% outliers, seed 1), 300 frames at 60 Hz of CMU
131_01, the cameras' streams offset by 0, +0.8, -1.6 and +2.4 frames."""


import numpy as np
import pytest

import gcpose
from conftest import BVH, assert_same_rig, cli_calibration

SIZE = (1280, 720)
OFFSETS = [0.0, 0.8, -1.6, 2.4]
NOISE = "sigma_px=2,outlier_rate=0.1"


@pytest.fixture(scope="module")
def offset_scene():
    """(keypoints, the true rig) of the offset scene."""
    kp, truth, rate = gcpose.synth("webcam", BVH, "coco17", 300, fps=60, seed=1, noise=NOISE,
                                   time_offsets=OFFSETS)
    assert rate == 60 and kp.shape == (4, 300, 17, 3)
    return kp, truth


def offsets(cal):
    """report["sync"]'s offsets of cameras 1.. against camera 0, frames."""
    return np.array([c["offset_frames"] for c in cal.report["sync"]["cameras"]])


def test_subframe_sync_recovers_each_offset_as_the_cli(offset_scene, cli, tmp_path):
    kp, truth = offset_scene
    cal = gcpose.calibrate(kp, "coco17", SIZE, names=truth.names, fps=60, sync="subframe")
    found = offsets(cal)
    print(f"subframe offsets {np.round(found, 3)} for {OFFSETS[1:]}")
    assert cal.report["status"] == "ok"
    assert len(found) == 3 and np.abs(found - OFFSETS[1:]).max() <= 0.2
    # Fractional: not the whole frames of sync="frames".
    assert np.abs(found - np.round(found)).max() > 0.1
    for c in cal.report["sync"]["cameras"]:
        assert abs(c["offset_ms"] - c["offset_frames"] * 1000 / 60) < 1e-9

    # `gcpose calibrate --sync subframe` on the same keypoints: the same rig and offsets.
    scene = tmp_path / "scene"
    gcpose.write_openpose(scene, kp, truth.names)
    by_cli, rep = cli_calibration(cli, scene, tmp_path / "cli", SIZE,
                                  "--fps", "60", "--sync", "subframe")
    assert_same_rig(cal, by_cli)
    np.testing.assert_allclose(found, [c["offset_frames"] for c in rep["sync"]["cameras"]],
                               rtol=0, atol=1e-12)


def test_frames_sync_recovers_whole_frames_and_is_the_default(offset_scene):
    kp, truth = offset_scene
    cal = gcpose.calibrate(kp, "coco17", SIZE, names=truth.names, fps=60, sync="frames")
    found = offsets(cal)
    print(f"whole-frame offsets {found} for {OFFSETS[1:]}")
    assert cal.report["status"] == "ok"
    # Each the whole frame nearest the truth (none of the true offsets is half a frame).
    np.testing.assert_array_equal(found, np.round(OFFSETS[1:]))
    # The defaults (sync="frames", max_offset=15, distortion="none") are the CLI's: a call
    # without them is this one.
    default = gcpose.calibrate(kp, "coco17", SIZE, names=truth.names, fps=60)
    np.testing.assert_array_equal(offsets(default), found)
    for name in ["K", "dist", "R", "t"]:
        np.testing.assert_array_equal(getattr(default, name), getattr(cal, name), err_msg=name)
    assert not np.any(default.dist)


def test_unsynchronized_streams_under_sync_none_are_a_diagnosis(offset_scene):
    kp, truth = offset_scene
    with pytest.raises(gcpose.CalibrationError, match="look offset in time") as e:
        gcpose.calibrate(kp, "coco17", SIZE, names=truth.names, fps=60, sync="none")
    assert e.value.report["sync"]["looks_offset"] is True


def test_distortion_k1_recovers_each_camera_k1():
    # The synchronized scene (no offsets): the webcams' own k1.
    kp, truth, _ = gcpose.synth("webcam", BVH, "coco17", 300, fps=60, seed=1, noise=NOISE)
    assert np.abs(truth.dist[:, 0]).max() > 0.3
    cal = gcpose.calibrate(kp, "coco17", SIZE, names=truth.names, fps=60, distortion="k1")
    rep = cal.report["distortion"]
    print("k1", [(round(c["k1"], 3), round(c["k1_sigma"], 3)) for c in rep["cameras"]],
          "truth", truth.dist[:, 0].tolist())
    assert len(rep["cameras"]) == 4
    for c, k1, true_k1 in zip(rep["cameras"], cal.dist[:, 0], truth.dist[:, 0]):
        # tests/calibrate_cli.rs's criteria for a kept k1: σ <= 0.05, within 0.03 of the truth.
        assert c["held"] is None and c["k1"] == k1
        assert c["k1_sigma"] <= 0.05 and abs(k1 - true_k1) <= 0.03, (c, true_k1)
    # k1 alone: k2 stays at 0.
    assert not np.any(cal.dist[:, 1])


def test_bad_sync_and_distortion_values_are_value_errors_naming_the_parameter(offset_scene):
    kp, truth = offset_scene
    kp = kp[:, :60]

    def refused(pattern, **kw):
        with pytest.raises(ValueError, match=pattern):
            gcpose.calibrate(kp, "coco17", SIZE, names=truth.names, **kw)

    refused(r"sync: .*`sub`.*none, frames or subframe", sync="sub")
    refused(r"sync: .*`Frames`", sync="Frames")
    refused(r"distortion: .*`k3`.*none, k1, k1k2 or auto", distortion="k3")
    refused(r"max_offset: 0 must be .* at least 1", max_offset=0)
    refused(r"max_offset: -2 must be", max_offset=-2)
    refused(r"max_offset: 2.5 must be a whole number", max_offset=2.5)
    refused(r"max_offset: .* must be a whole number", max_offset="3")
    refused(r"free_k1 and distortion", free_k1=True, distortion="k1")
    with pytest.raises(ValueError, match=r"time_offsets: 3 values for the 4 cameras"):
        gcpose.synth("webcam", BVH, "coco17", 10, fps=60, time_offsets=[0, 1, 2])
    with pytest.raises(ValueError, match=r"k1: 2 values for the 4 cameras"):
        gcpose.synth("webcam", BVH, "coco17", 10, fps=60, k1=[0, 0])
