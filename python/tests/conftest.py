"""Shared fixtures: the repository's demo data, the release CLI, and the CLI's own run on the
demo (the reference the bindings must reproduce)."""

import json
import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DEMO = ROOT / "data" / "pose2sim-demo" / "pose"
BVH = ROOT / "data" / "mocap" / "cmu" / "131_01.bvh"
DEMO_SIZE = (1088, 1920)


def cli_path() -> Path:
    """The release CLI: $GCPOSE_CLI, else target/release/gcpose (or $CARGO_TARGET_DIR's)."""
    if "GCPOSE_CLI" in os.environ:
        return Path(os.environ["GCPOSE_CLI"])
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    if not target.is_absolute():
        target = ROOT / target
    return target / "release" / "gcpose"


@pytest.fixture(scope="session")
def cli() -> Path:
    path = cli_path()
    if not path.exists():
        pytest.fail(f"{path}: no release CLI; run `cargo build --release` first (or set GCPOSE_CLI)")
    return path


@pytest.fixture(scope="session")
def demo_cli(cli, tmp_path_factory) -> Path:
    """`gcpose calibrate` on the demo with its defaults: the folder with calibration.toml,
    points3d.trc and report.json."""
    out = tmp_path_factory.mktemp("demo_cli") / "out"
    subprocess.run(
        [str(cli), "calibrate", "--keypoints", str(DEMO), "--layout", "body25b",
         "--image-size", "x".join(map(str, DEMO_SIZE)), "--out", str(out), "--quiet"],
        check=True,
    )
    return out


@pytest.fixture(scope="session")
def demo_py():
    """The same calibration through the bindings (every person, as the CLI reads them)."""
    import gcpose

    kp = gcpose.read_openpose(DEMO, "body25b", people="all")
    return gcpose.calibrate(kp, "body25b", DEMO_SIZE, names=["cam1", "cam2", "cam3", "cam4"])


def read_trc(path: Path):
    """The joints of a TRC file as [F, J, 3] floats (NaN for empty cells)."""
    import numpy as np

    lines = path.read_text().splitlines()
    rows = []
    for line in lines[5:]:
        if not line.strip():
            continue
        cells = line.split("\t")[2:]
        rows.append([float(c) if c.strip() else float("nan") for c in cells])
    a = np.array(rows)
    return a.reshape(a.shape[0], -1, 3)


def load_json(path: Path):
    return json.loads(path.read_text())


def cli_calibration(cli: Path, keypoints: Path, out: Path, size, *flags):
    """`gcpose calibrate` of the COCO-17 `keypoints` folder at one image `size` with `flags`,
    into `out`: its rig (`gcpose.Calibration`) and its report.json."""
    import gcpose

    subprocess.run(
        [str(cli), "calibrate", "--keypoints", str(keypoints), "--layout", "coco17",
         "--image-size", "x".join(map(str, size)), *flags, "--out", str(out), "--quiet"],
        check=True,
    )
    return gcpose.Calibration.from_toml(out / "calibration.toml"), load_json(out / "report.json")


def assert_same_rig(a, b):
    """The two calibrations' K, dist, R and t agree to 1e-9 (R crosses the TOML as a Rodrigues
    vector: a few ulps)."""
    import numpy as np

    for name in ["K", "dist", "R", "t"]:
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=1e-9,
                                   err_msg=name)
