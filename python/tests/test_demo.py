"""The bindings reproduce `gcpose calibrate` on the bundled Pose2Sim demo to 1e-9."""

import math

import numpy as np

import gcpose
from conftest import DEMO, load_json, read_trc


def test_read_openpose_keeps_what_the_cli_reads():
    kp, info = gcpose.read_openpose(DEMO, "body25b", people="all", return_info=True)
    assert kp.shape[0] == 4 and kp.shape[3:] == (25, 3)
    assert info["names"] == ["cam1", "cam2", "cam3", "cam4"]
    assert info["frames"] == sorted(info["frames"]) and len(info["frames"]) == kp.shape[1]
    # Every file holds at least one person; padding (all NaN) only after the real ones.
    people = ~np.isnan(kp).all(axis=(3, 4))
    assert people[:, :, 0].all()
    assert (people[:, :, 1:] <= people[:, :, :-1]).all()
    best = gcpose.read_openpose(DEMO, "body25b")
    assert best.shape == (4, kp.shape[1], 25, 3)


def test_demo_calibration_matches_the_cli(demo_cli, demo_py):
    cli = gcpose.Calibration.from_toml(demo_cli / "calibration.toml")
    assert demo_py.names == cli.names
    for name in ["K", "dist", "R", "t", "image_sizes"]:
        a, b = getattr(demo_py, name), getattr(cli, name)
        assert a.shape == b.shape, name
        # R crosses the TOML as a Rodrigues vector: a few ulps.
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9, err_msg=name)
    trc = read_trc(demo_cli / "points3d.trc")
    assert trc.shape == demo_py.points3d.shape
    assert (np.isnan(trc) == np.isnan(demo_py.points3d)).all()
    np.testing.assert_allclose(demo_py.points3d, trc, rtol=0, atol=1e-9)


def _numbers(a, b, path=""):
    """Every number of two JSON values, pairwise (times left out: they differ between runs; so
    does the whole `timing` object, whose stage seconds and peak memory are of the process)."""
    if isinstance(a, dict):
        assert set(a) >= set(b) - {"keypoints", "layout", "image_sizes"}, path
        for k in b:
            if k in ("keypoints", "layout", "image_sizes") and path == "":
                continue
            if k.endswith("time_s") or (k == "timing" and path == ""):
                continue
            yield from _numbers(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            yield from _numbers(x, y, f"{path}[{i}]")
    elif isinstance(a, (int, float)) and not isinstance(a, bool):
        yield path, a, b
    else:
        assert a == b, f"{path}: {a!r} != {b!r}"


def test_demo_report_matches_the_cli(demo_cli, demo_py):
    cli = load_json(demo_cli / "report.json")
    assert demo_py.report["status"] == cli["status"] == "ok"
    pairs = list(_numbers(demo_py.report, cli))
    assert len(pairs) > 100
    for path, x, y in pairs:
        assert math.isclose(x, y, rel_tol=0, abs_tol=1e-9), f"{path}: {x} vs {y}"
