"""`read_openpose(..., fps=[one per camera])` is `gcpose calibrate --fps 60,60,30,30` (issue 15):
cameras of different rates on one timeline, which `calibrate` takes at the timeline's rate. The
scene is tests/fps_cli.rs's: the synthetic webcam rig (four 1280 x 720 webcams, σ = 2 px, 10%
outliers, seed 1), 300 frames at 60 Hz of CMU 131_01, once as recorded and once with cam_03 and
cam_04 at 30 Hz (their even frames, renumbered 0..149)."""


import numpy as np
import pytest

import gcpose
from conftest import BVH, assert_same_rig, cli_calibration

SIZE = (1280, 720)
RATES = [60, 60, 30, 30]


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """(the full folder, the mixed-rate folder, the true rig)."""
    root = tmp_path_factory.mktemp("fps")
    kp, truth, rate = gcpose.synth("webcam", BVH, "coco17", 300, fps=60, seed=1,
                                   noise="sigma_px=2,outlier_rate=0.1")
    assert rate == 60 and kp.shape == (4, 300, 17, 3)
    gcpose.write_openpose(root / "full", kp, truth.names)
    gcpose.write_openpose(root / "mixed", kp[:2], truth.names[:2])
    gcpose.write_openpose(root / "mixed", kp[2:, ::2], truth.names[2:])
    return root / "full", root / "mixed", truth


def nan_equal(a, b):
    return a.shape == b.shape and bool(((a == b) | (np.isnan(a) & np.isnan(b))).all())


def test_cameras_of_different_rates_are_read_onto_one_timeline(scene):
    full_dir, mixed_dir, truth = scene
    kp, info = gcpose.read_openpose(mixed_dir, "coco17", fps=RATES, return_info=True)
    # 60 Hz; the 30 Hz cameras' last frame 149 is timeline frame 298.
    assert info["fps"] == 60.0
    assert kp.shape == (4, 299, 17, 3) and info["frames"] == list(range(299))
    assert info["names"] == truth.names
    t = info["timeline"]
    assert t["timeline_hz"] == 60.0 and t["span"] == [0, 298] and t["frames"] == 299
    assert [c["step"] for c in t["cameras"]] == [1, 1, 2, 2]
    assert [c["rate_hz"] for c in t["cameras"]] == [60, 60, 30, 30]
    assert [c["frames"] for c in t["cameras"]] == [299, 299, 150, 150]
    assert t["multi_camera_frames"] == 299 and t["warnings"] == []
    # The 60 Hz cameras as recorded; the 30 Hz ones on the even timeline frames, the same
    # instants of the full take, and missing (NaN, as an empty view) on the odd ones.
    full = gcpose.read_openpose(full_dir, "coco17")
    assert nan_equal(kp[:2], full[:2, :299])
    assert nan_equal(kp[2:, 0::2], full[2:, 0:299:2])
    assert np.isnan(kp[2:, 1::2]).all()
    assert np.isfinite(kp[2:, 0::2]).any(axis=(2, 3)).all(), "a 30 Hz frame without a detection"
    everyone = gcpose.read_openpose(mixed_dir, "coco17", people="all", fps=RATES)
    assert everyone.shape[:2] == (4, 299) and np.isnan(everyone[2:, 1::2]).all()


def test_one_rate_reads_as_before(scene):
    _, mixed_dir, _ = scene
    # Without fps: the frame numbers every camera has, each folder's 0..149 as one instant.
    old, info = gcpose.read_openpose(mixed_dir, "coco17", return_info=True)
    assert old.shape == (4, 150, 17, 3) and info["frames"] == list(range(150))
    assert info["fps"] is None and info["timeline"] is None
    assert nan_equal(old, gcpose.read_openpose(mixed_dir, "coco17"))
    for fps in (30, 30.0, [30], [30] * 4):
        kp, info = gcpose.read_openpose(mixed_dir, "coco17", fps=fps, return_info=True)
        assert nan_equal(kp, old) and info["fps"] == 30.0 and info["timeline"] is None, fps


def test_cameras_that_share_few_instants_are_warned_about(scene):
    _, mixed_dir, _ = scene
    # 25 and 30 Hz record the same instant only at 5 Hz.
    kp, info = gcpose.read_openpose(mixed_dir, "coco17", fps=[60, 60, 30, 25], return_info=True)
    t = info["timeline"]
    assert info["fps"] == t["timeline_hz"] == 300.0
    assert [c["step"] for c in t["cameras"]] == [5, 5, 10, 12]
    assert kp.shape[1] == len(info["frames"]) == t["frames"]
    assert len(t["warnings"]) == 3
    assert all("cam_04_json" in w and "only at 5 Hz" in w for w in t["warnings"]), t["warnings"]


def relative_rotations_deg(a, b):
    """Per pair of cameras, the angle between the relative rotations R_i R_j^T of two rigs
    (free of the world frame)."""
    out = []
    for i in range(len(a.R)):
        for j in range(i + 1, len(a.R)):
            d = (a.R[i] @ a.R[j].T) @ (b.R[i] @ b.R[j].T).T
            out.append(np.degrees(np.arccos(np.clip((np.trace(d) - 1) / 2, -1, 1))))
    return np.array(out)


def test_a_mixed_rate_rig_calibrates_as_the_full_scene_and_as_the_cli(scene, cli, tmp_path):
    full_dir, mixed_dir, truth = scene
    kp, info = gcpose.read_openpose(mixed_dir, "coco17", fps=RATES, return_info=True)
    mixed = gcpose.calibrate(kp, "coco17", SIZE, names=truth.names, fps=info["fps"])
    full = gcpose.calibrate(gcpose.read_openpose(full_dir, "coco17"), "coco17", SIZE,
                            names=truth.names, fps=60)
    assert mixed.report["status"] == "ok" and mixed.report["frames"] == 299
    # Every camera started together: the sync search on the timeline finds offset 0.
    assert [c["offset_frames"] for c in mixed.report["sync"]["cameras"]] == [0, 0, 0]
    assert mixed.report["sync"]["frame_rate_hz"] == 60.0
    # tests/fps_cli.rs's criteria: the median relative rotation against the truth within
    # 0.05° of the full scene's, and every relative rotation within 0.3° of the full rig's.
    e_mixed, e_full = relative_rotations_deg(mixed, truth), relative_rotations_deg(full, truth)
    between = relative_rotations_deg(mixed, full)
    focal = np.abs(mixed.K[:, 0, 0] / truth.K[:, 0, 0] - 1)
    print(f"relative rotation against the truth, median and max: mixed {np.median(e_mixed):.3f}° "
          f"{e_mixed.max():.3f}°, full {np.median(e_full):.3f}° {e_full.max():.3f}°; mixed "
          f"against full up to {between.max():.3f}°; focal errors {np.round(100 * focal, 2)} %")
    assert np.median(e_mixed) <= np.median(e_full) + 0.05
    assert between.max() <= 0.3
    assert focal.max() <= 0.05

    # `gcpose calibrate --fps 60,60,30,30` on the same folder: the same rig.
    by_cli, _ = cli_calibration(cli, mixed_dir, tmp_path / "cli", SIZE,
                                "--fps", ",".join(map(str, RATES)))
    assert_same_rig(mixed, by_cli)


def test_bad_fps_lists_are_value_errors_naming_fps_and_the_camera(scene):
    _, mixed_dir, _ = scene

    def refused(fps, pattern):
        with pytest.raises(ValueError, match=pattern):
            gcpose.read_openpose(mixed_dir, "coco17", fps=fps)

    refused([60, 30], r"^fps: 2 rates for 4 cameras \(give one for all, or one per camera\)")
    refused([], r"^fps: 0 rates for 4 cameras")
    refused([60, 60, -30, 30], r"^fps: camera 3 \(cam_03_json\): frame rate -30 Hz")
    refused([60, 60, 30, float("inf")], r"^fps: camera 4 \(cam_04_json\)")
    refused([60, 60, 30, float("nan")], r"^fps: camera 4 \(cam_04_json\)")
    refused([60, 60, 30, 0], r"^fps: camera 4 \(cam_04_json\)")
    refused(0, r"^fps: camera 1 \(cam_01_json\)")
    refused([60, 60, "thirty", 30], r"^fps: `thirty` is not a frame rate")
    refused([30, 30, 29.97, 29.97],
            r"^fps: camera 1 \(cam_01_json\) at 30 Hz and camera 3 \(cam_03_json\) at 29.97 Hz "
            r"have no common timeline.*same rate")
    # calibrate takes the timeline's one rate, and says where the list goes.
    kp = gcpose.read_openpose(mixed_dir, "coco17", fps=RATES)
    with pytest.raises(ValueError, match=r"^fps: \[60, 60, 30, 30\]: .*read_openpose"):
        gcpose.calibrate(kp, "coco17", SIZE, fps=RATES)
