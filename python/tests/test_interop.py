"""Our calibration TOML loads in aniposelib (from PyPI), and its projections of our points3d
agree with ours."""

import numpy as np

import gcpose



def test_aniposelib_loads_our_calibration_and_projects_like_us(demo_py, tmp_path):
    from aniposelib.cameras import CameraGroup

    path = tmp_path / "calibration.toml"
    demo_py.to_toml(path)
    group = CameraGroup.load(str(path))
    assert [c.get_name() for c in group.cameras] == demo_py.names
    x = demo_py.points3d.reshape(-1, 3)
    x = x[~np.isnan(x).any(axis=1)]
    assert len(x) > 1000
    theirs = group.project(x)  # [C, N, 2]
    ours = demo_py.project(x)
    assert theirs.shape == ours.shape
    np.testing.assert_allclose(theirs, ours, rtol=0, atol=1e-6)
    for c, cam in enumerate(group.cameras):
        np.testing.assert_allclose(cam.get_camera_matrix(), demo_py.K[c], atol=0)
        np.testing.assert_allclose(cam.get_size(), demo_py.image_sizes[c], atol=0)
