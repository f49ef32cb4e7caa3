"""Calibration TOML (Pose2Sim/Anipose schema): round trips, and failed writes leave files."""

import tomllib

import numpy as np
import pytest

import gcpose
from conftest import ROOT


def test_round_trip_is_exact_in_text_and_close_in_numbers(demo_py, tmp_path):
    a = tmp_path / "a.toml"
    demo_py.to_toml(a)
    back = gcpose.Calibration.from_toml(a)
    assert back.names == demo_py.names
    for name in ["K", "dist", "R", "t", "image_sizes"]:
        np.testing.assert_allclose(getattr(back, name), getattr(demo_py, name), rtol=0, atol=1e-12)
    b = tmp_path / "b.toml"
    back.to_toml(b)
    # Written again, the file has the same tables, keys and numbers (R crosses as a Rodrigues
    # vector and back, a round-off apart).
    ta, tb = tomllib.loads(a.read_text()), tomllib.loads(b.read_text())
    assert list(ta) == list(tb) == demo_py.names + ["metadata"]
    for cam in demo_py.names:
        assert list(ta[cam]) == list(tb[cam])
        for key, value in ta[cam].items():
            if isinstance(value, str) or isinstance(value, bool):
                assert value == tb[cam][key]
            else:
                np.testing.assert_allclose(value, tb[cam][key], rtol=1e-15, atol=1e-15, err_msg=key)
    assert back.points3d is None and back.report is None


def test_pose2sim_file_reads_and_projects_like_its_numbers(tmp_path):
    path = next((ROOT / "data" / "pose2sim-demo" / "calibration").glob("*.toml"))
    cal = gcpose.Calibration.from_toml(path)
    assert len(cal) == 4
    assert np.allclose(cal.R @ np.swapaxes(cal.R, 1, 2), np.eye(3), atol=1e-12)
    # A point 1 m in front of camera 0 on its axis lands on its principal point.
    x = cal.R[0].T @ (np.array([0.0, 0.0, 1.0]) - cal.t[0])
    px = cal.project(x[None, :])
    np.testing.assert_allclose(px[0, 0], cal.K[0, :2, 2], atol=1e-6)


def test_a_failed_write_keeps_the_earlier_file(demo_py, tmp_path):
    path = tmp_path / "calibration.toml"
    demo_py.to_toml(path)
    before = path.read_text()
    broken = gcpose.Calibration(
        demo_py.names, demo_py.image_sizes, demo_py.K.copy(), demo_py.dist, demo_py.R, demo_py.t
    )
    broken.K[1, 0, 0] = np.inf
    with pytest.raises(ValueError, match="K: camera 1"):
        broken.to_toml(path)
    assert path.read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["calibration.toml"]


def test_reading_a_bad_file_names_it(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[cam]\nname = 'cam'\nmatrix = 3\n")
    with pytest.raises(ValueError, match="bad.toml"):
        gcpose.Calibration.from_toml(path)
    with pytest.raises(OSError, match="missing.toml"):
        gcpose.Calibration.from_toml(tmp_path / "missing.toml")
