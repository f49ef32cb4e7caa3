"""triangulate, estimate_fundamental, check, refine and synth on synthetic scenes whose truth is
known."""

import numpy as np
import pytest

import gcpose
from conftest import BVH


@pytest.fixture(scope="module")
def ideal():
    """An ideal capture: exact projections of the true joints, confidence 1."""
    return gcpose.synth("ring:4", BVH, "coco17", 30, seed=3, noise="ideal")


def test_synth_keypoints_are_the_projections_of_its_truth(ideal):
    kp, truth, fps = ideal
    assert kp.shape == (4, 30, 17, 3) and fps > 0
    assert truth.names == ["cam_01", "cam_02", "cam_03", "cam_04"]
    px = truth.project(truth.points3d)
    np.testing.assert_allclose(kp[..., :2], px, atol=1e-9)
    assert (kp[..., 2] == 1).all()


def test_synth_with_a_second_person_gives_two_people_per_view():
    kp, truth, _ = gcpose.synth("ring:3", BVH, "coco17", 5, seed=1, second_person=True)
    assert kp.shape == (3, 5, 2, 17, 3)
    with pytest.raises(ValueError, match="rig: "):
        gcpose.synth("ring:x", BVH, "coco17", 5)
    with pytest.raises(ValueError, match="frames must be at least 1"):
        gcpose.synth("ring:3", BVH, "coco17", 0)


def test_triangulate_recovers_the_truth_and_flags_a_bad_view(ideal):
    _, truth, _ = ideal
    x = truth.points3d[:5].reshape(-1, 3)
    px = truth.project(x)
    pts, inliers, errors = gcpose.triangulate(truth, px)
    np.testing.assert_allclose(pts, x, atol=1e-6)
    assert inliers.all() and np.nanmax(errors) < 1e-6
    # Camera 2 sees point 0 100 px to the right; camera 3 does not see point 1 at all.
    px[2, 0, 0] += 100.0
    px[3, 1] = np.nan
    pts, inliers, errors = gcpose.triangulate(truth, px)
    np.testing.assert_allclose(pts, x, atol=1e-6)
    assert not inliers[0, 2] and inliers[0, [0, 1, 3]].all()
    assert errors[0, 2] == pytest.approx(100.0, abs=1e-3)
    assert np.isnan(errors[1, 3]) and not inliers[1, 3]


def test_estimate_fundamental_finds_the_epipolar_geometry_and_its_outliers(ideal):
    _, truth, _ = ideal
    x = truth.points3d.reshape(-1, 3)
    px = truth.project(x)
    x1, x2 = px[0].copy(), px[1].copy()
    rng = np.random.default_rng(7)
    bad = rng.choice(len(x1), len(x1) // 5, replace=False)
    x2[bad] += rng.uniform(40, 80, (len(bad), 2)) * rng.choice([-1, 1], (len(bad), 2))
    F, mask, report = gcpose.estimate_fundamental(x1, x2, 2.0, seed=1)
    assert np.linalg.norm(F) == pytest.approx(1.0)
    h1 = np.c_[x1, np.ones(len(x1))]
    h2 = np.c_[x2, np.ones(len(x2))]
    good = np.setdiff1d(np.arange(len(x1)), bad)
    # Sampson distance of the true matches, px.
    Fx1, Ftx2 = h1 @ F.T, h2 @ F
    e = np.einsum("ij,ij->i", h2, Fx1)
    d = np.abs(e) / np.sqrt(Fx1[:, 0] ** 2 + Fx1[:, 1] ** 2 + Ftx2[:, 0] ** 2 + Ftx2[:, 1] ** 2)
    assert np.max(d[good]) < 1e-6
    assert mask[good].all()
    assert mask.sum() == report["num_inliers"] < len(x1)


def test_check_reports_zero_error_on_the_truth_and_more_on_a_moved_camera(ideal):
    kp, truth, _ = ideal
    report = gcpose.check(truth, kp)
    assert report["median_reprojection_px"] < 1e-6
    moved = gcpose.Calibration(truth.names, truth.image_sizes, truth.K, truth.dist, truth.R, truth.t + [[0.2, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0]])
    assert gcpose.check(moved, kp)["median_reprojection_px"] > 1.0


def test_refine_takes_a_moved_camera_back_to_the_detections(ideal):
    kp, truth, _ = ideal
    t = truth.t.copy()
    t[2] += [0.05, -0.03, 0.02]
    start = gcpose.Calibration(truth.names, truth.image_sizes, truth.K, truth.dist, truth.R, t)
    before = gcpose.check(start, kp)["median_reprojection_px"]
    refined = gcpose.refine(start, kp, layout="coco17")
    after = gcpose.check(refined, kp)["median_reprojection_px"]
    assert before > 1.0 and after < 1e-3 * before
    assert refined.points3d.shape == (30, 17, 3)
    assert refined.report["rms_px"] < 1e-3
