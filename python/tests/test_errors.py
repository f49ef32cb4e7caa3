"""Bad input raises ValueError with the Rust message; a diagnosis raises CalibrationError with
the report."""

import numpy as np
import pytest

import gcpose
from conftest import DEMO, DEMO_SIZE


@pytest.fixture(scope="module")
def demo_kp():
    return gcpose.read_openpose(DEMO, "body25b", people="all")


def test_unknown_layout_lists_the_valid_ones(demo_kp):
    with pytest.raises(ValueError, match="unknown keypoint layout 'body99'.*body25b"):
        gcpose.calibrate(demo_kp, "body99", DEMO_SIZE)
    with pytest.raises(ValueError, match="unknown keypoint layout"):
        gcpose.read_openpose(DEMO, "body99")


def test_keypoint_shape_and_count_are_checked(demo_kp):
    with pytest.raises(ValueError, match=r"keypoints: shape \[4, 3\]"):
        gcpose.calibrate(np.zeros((4, 3)), "body25b", DEMO_SIZE)
    with pytest.raises(ValueError, match="25 keypoints per person, but layout coco17 has 17"):
        gcpose.calibrate(demo_kp, "coco17", DEMO_SIZE)
    with pytest.raises(ValueError, match="names: 2 camera names for 4 cameras"):
        gcpose.calibrate(demo_kp, "body25b", DEMO_SIZE, names=["a", "b"])


def test_image_sizes_are_checked(demo_kp):
    with pytest.raises(ValueError, match="image_sizes: 3 sizes for 4 cameras"):
        gcpose.calibrate(demo_kp, "body25b", [DEMO_SIZE] * 3)
    with pytest.raises(ValueError, match=r"image_sizes: camera 2 \(cam_03\): -5x1920"):
        gcpose.calibrate(demo_kp, "body25b", [DEMO_SIZE, DEMO_SIZE, (-5, 1920), DEMO_SIZE])
    # Keypoints outside the declared image: the wrong size is bad input, not a diagnosis.
    with pytest.raises(ValueError, match="image"):
        gcpose.calibrate(demo_kp, "body25b", (1920, 1088))


def test_a_keypoint_that_is_not_a_pixel_is_named(demo_kp):
    kp = demo_kp.copy()
    kp[2, 7, 0, 4] = [np.inf, 3.0, 0.9]
    with pytest.raises(ValueError, match=r"keypoints\[2, 7, 0, 4\] \(camera cam_03, frame 7\)"):
        gcpose.calibrate(kp, "body25b", DEMO_SIZE)


def test_options_are_checked(demo_kp):
    with pytest.raises(ValueError, match="loss"):
        gcpose.calibrate(demo_kp, "body25b", DEMO_SIZE, loss="bogus:1")
    with pytest.raises(ValueError, match="outliers: -1"):
        gcpose.calibrate(demo_kp, "body25b", DEMO_SIZE, outliers=[-1])
    with pytest.raises(ValueError, match="height: 9 m is not a human height"):
        gcpose.calibrate(demo_kp, "body25b", DEMO_SIZE, height=9)
    with pytest.raises(ValueError, match="gc"):
        gcpose.calibrate(demo_kp, "body25b", DEMO_SIZE, gc=[5])
    with pytest.raises(ValueError, match="principal_point"):
        gcpose.calibrate(demo_kp, "body25b", DEMO_SIZE, principal_point="wobbly")


def test_a_static_subject_is_a_diagnosis_with_its_report(demo_kp):
    static = np.repeat(demo_kp[:, :1], demo_kp.shape[1], axis=1)
    with pytest.raises(gcpose.CalibrationError, match="static") as e:
        gcpose.calibrate(static, "body25b", DEMO_SIZE)
    report = e.value.report
    assert report["status"] == "failed"
    assert "static" in report["error"]
    assert report["cameras"] == ["cam_01", "cam_02", "cam_03", "cam_04"]


def test_a_missing_folder_is_an_os_error(tmp_path):
    with pytest.raises(OSError, match="nowhere"):
        gcpose.read_openpose(tmp_path / "nowhere", "body25b")


def test_fundamental_input_is_checked():
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 1000, (20, 2))
    with pytest.raises(ValueError, match="20 points in view 1 but 19 in view 2"):
        gcpose.estimate_fundamental(x, x[:19], 2.0)
    with pytest.raises(ValueError, match=r"x1: shape \[20, 3\]"):
        gcpose.estimate_fundamental(np.zeros((20, 3)), x, 2.0)
    with pytest.raises(ValueError, match="threshold"):
        gcpose.estimate_fundamental(x, x, -1.0)
    with pytest.raises(gcpose.CalibrationError, match="5 correspondences, need at least 7") as e:
        gcpose.estimate_fundamental(x[:5], x[:5], 2.0)
    assert e.value.report is None


def test_triangulate_and_rig_input_are_checked(demo_py):
    with pytest.raises(ValueError, match=r"pixels: 3 cameras, the calibration has 4"):
        gcpose.triangulate(demo_py, np.zeros((3, 5, 2)))
    bent = gcpose.Calibration(
        demo_py.names, demo_py.image_sizes, demo_py.K, demo_py.dist, demo_py.R * 1.1, demo_py.t
    )
    with pytest.raises(ValueError, match=r"R: camera 0 \(cam1\): not a rotation"):
        gcpose.triangulate(bent, np.zeros((4, 5, 2)))
