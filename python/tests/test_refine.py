"""`gcpose.refine` is `gcpose refine`: the CLI's defaults (soft_l1:5, one outlier round at 30 px)
and its divergence check (`gcpose::eval::divergence`, the code both call), which raises
`RefineDivergedError` naming the criterion and the cameras where the CLI exits 3."""

import subprocess

import numpy as np
import pytest

import gcpose
from conftest import BVH, DEMO, ROOT, load_json, read_trc
from test_demo import _numbers

REFERENCE = ROOT / "data" / "pose2sim-demo" / "calibration" / "Calib_qualisys.toml"
CRITERIA = {"reprojection_growth", "reprojection_lost", "focal_runaway", "rotation_jump", "few_kept"}


def cli_refine(cli, calibration, keypoints, out, *flags):
    return subprocess.run(
        [str(cli), "refine", "--calibration", str(calibration), "--keypoints", str(keypoints),
         "--layout", "body25b", "--out", str(out), *flags],
        capture_output=True, text=True,
    )


@pytest.fixture(scope="module")
def s11_scene(cli, tmp_path_factory):
    """Human3.6M S11, 60 frames of CMU 131_01 at 120 Hz, BODY_25B, `gcpose synth`'s default
    detector noise: the scene of tests/refine_cli.rs on which a squared loss diverges."""
    scene = tmp_path_factory.mktemp("s11") / "scene"
    subprocess.run(
        [str(cli), "synth", "--rig", "h36m:S11", "--layout", "body25b", "--frames", "60",
         "--fps", "120", "--motion", str(BVH), "--out", str(scene)],
        check=True, capture_output=True,
    )
    return scene


def test_a_diverging_refinement_raises_naming_the_criterion_and_cameras(cli, s11_scene, tmp_path):
    truth = gcpose.Calibration.from_toml(s11_scene / "calibration.toml")
    kp = gcpose.read_openpose(s11_scene / "pose", "body25b", people="all")
    with pytest.raises(gcpose.RefineDivergedError) as e:
        gcpose.refine(truth, kp, layout="body25b", loss="trivial", outliers=())
    err = e.value
    assert isinstance(err, gcpose.CalibrationError)
    assert "diverged" in str(err)
    assert err.problems, "a divergence names at least one criterion"
    for p in err.problems:
        assert p["criterion"] in CRITERIA, p
        assert p["message"] in str(err), p
        assert set(p["cameras"]) <= set(truth.names), p
    jumps = [p for p in err.problems if p["criterion"] == "rotation_jump"]
    assert len(jumps) == 1 and jumps[0]["degrees"] > 10.0, err.problems
    assert len(jumps[0]["cameras"]) == 2 and jumps[0]["cameras"] == jumps[0]["pair"]
    assert set(err.report) == {"solve", "before", "after"}

    # The CLI on the same files refuses the same run for the same reasons, and writes nothing.
    out = tmp_path / "cli"
    o = cli_refine(cli, s11_scene / "calibration.toml", s11_scene / "pose", out,
                   "--loss", "trivial", "--outliers", "none")
    assert o.returncode == 3, o.stderr
    assert not out.exists()
    for p in err.problems:
        assert p["message"] in o.stderr, (p["message"], o.stderr)

    # The defaults (the CLI's) do not diverge on this scene.
    refined = gcpose.refine(truth, kp, layout="body25b")
    assert refined.report["rounds"][-1]["observations"] > 0.5 * refined.report["rounds"][0]["observations"]
    assert len(refined.report["rounds"]) == 2, "one outlier round at 30 px by default"


def test_demo_refine_matches_the_cli(cli, tmp_path):
    out = tmp_path / "refined"
    o = cli_refine(cli, REFERENCE, DEMO, out)
    assert o.returncode == 0, o.stderr
    start = gcpose.Calibration.from_toml(REFERENCE)
    kp = gcpose.read_openpose(DEMO, "body25b", people="all")
    py = gcpose.refine(start, kp, layout="body25b")
    ref = gcpose.Calibration.from_toml(out / "calibration.toml")
    assert py.names == ref.names
    moved = np.abs(py.K[:, 0, 0] / start.K[:, 0, 0] - 1).max()
    assert moved > 1e-3, "the focal lengths are free by default, as in the CLI"
    for name in ["K", "dist", "R", "t"]:
        # R crosses the TOML as a Rodrigues vector: a few ulps.
        np.testing.assert_allclose(getattr(py, name), getattr(ref, name), rtol=0, atol=1e-9, err_msg=name)
    trc = read_trc(out / "points3d.trc")
    assert trc.shape == py.points3d.shape
    assert (np.isnan(trc) == np.isnan(py.points3d)).all()
    np.testing.assert_allclose(py.points3d, trc, rtol=0, atol=1e-9)
    solve = load_json(out / "report.json")["solve"]
    pairs = list(_numbers(py.report, solve))
    assert len(pairs) > 20
    for path, x, y in pairs:
        assert x == pytest.approx(y, rel=0, abs=1e-9), path


@pytest.mark.parametrize(
    "flags, kwargs",
    [
        (["--free", "none", "--shared", "focal,pp"], dict(free=(), shared=("focal", "pp"))),
        (["--gc", "2,3", "--gc-weight", "0.5"], dict(gc=(2, 3), gc_weight=0.5)),
        (["--free", "none", "--hold-rig", "--smooth", "20", "--fps", "60"],
         dict(free=(), hold_rig=True, smooth=20.0, fps=60.0)),
    ],
    ids=["shared", "gc", "smooth"],
)
def test_the_cli_flags_are_keywords_with_the_same_result(cli, tmp_path, flags, kwargs):
    """Every `gcpose refine` flag is a keyword of `gcpose.refine`, built into the solver's
    options by the same code: the demo refined from the reference agrees with the CLI's."""
    out = tmp_path / "refined"
    o = cli_refine(cli, REFERENCE, DEMO, out, *flags)
    assert o.returncode == 0, o.stderr
    start = gcpose.Calibration.from_toml(REFERENCE)
    kp = gcpose.read_openpose(DEMO, "body25b", people="all")
    py = gcpose.refine(start, kp, layout="body25b", **kwargs)
    ref = gcpose.Calibration.from_toml(out / "calibration.toml")
    for name in ["K", "dist", "R", "t"]:
        np.testing.assert_allclose(getattr(py, name), getattr(ref, name), rtol=0, atol=1e-9, err_msg=name)
    np.testing.assert_allclose(py.points3d, read_trc(out / "points3d.trc"), rtol=0, atol=1e-9)
    if kwargs.get("free") == () and "shared" not in kwargs:
        # Nothing of the rig is free: it stays exactly the reference.
        for name in ["K", "R", "t"]:
            np.testing.assert_allclose(getattr(py, name), getattr(start, name), rtol=0, atol=1e-9)
    if "shared" in kwargs:
        # One shared update (additive, px): the focal lengths keep their differences.
        moved = py.K[:, 0, 0] - start.K[:, 0, 0]
        assert np.ptp(moved) < 1e-6 and abs(moved[0]) > 0.1, moved


@pytest.mark.parametrize(
    "kwargs, words",
    [
        (dict(shared=("focal",)), ["`focal` is in both free and shared"]),
        (dict(free=("k3",)), ["free", "`k3`"]),
        (dict(smooth=20.0), ["smooth needs hold_rig and free none"]),
        (dict(gc=(5,)), ["gc", "2, 3 and 4"]),
        (dict(outliers=(10.0, 30.0)), ["outliers", "decreasing"]),
        (dict(fps=0.0), ["fps", "positive"]),
    ],
)
def test_settings_that_do_not_fit_raise_naming_them(kwargs, words):
    start = gcpose.Calibration.from_toml(REFERENCE)
    kp = gcpose.read_openpose(DEMO, "body25b", people="all")
    with pytest.raises(ValueError) as e:
        gcpose.refine(start, kp, layout="body25b", **kwargs)
    for w in words:
        assert w in str(e.value)
