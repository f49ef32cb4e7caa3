"""examples/python/batch_recordings.py on a local two-worker Dask cluster: three small synthetic
recordings, one of them degenerate (a static subject)."""

import json
import subprocess
import sys

import numpy as np

import gcpose
from conftest import BVH, ROOT

SCRIPT = ROOT / "examples" / "python" / "batch_recordings.py"


def make_recordings(root):
    for name, seed in [("rec_a", 1), ("rec_b", 2), ("rec_static", 3)]:
        kp, truth, _ = gcpose.synth("ring:4", BVH, "coco17", 120, seed=seed)
        if name == "rec_static":
            kp = np.repeat(kp[:, :1], kp.shape[1], axis=1)
        gcpose.write_openpose(root / name / "pose", kp, truth.names)
    return truth


def test_batch_calibrates_the_good_recordings_and_logs_the_degenerate_one(tmp_path):
    recordings, out = tmp_path / "recordings", tmp_path / "out"
    truth = make_recordings(recordings)
    # An earlier result of the degenerate recording: a failed run must leave it as it was.
    (out / "rec_static").mkdir(parents=True)
    (out / "rec_static" / "calibration.toml").write_text("earlier\n")
    w, h = truth.image_sizes[0]
    run = subprocess.run(
        [sys.executable, str(SCRIPT), str(recordings), str(out), "--layout", "coco17",
         "--image-size", f"{w:g}x{h:g}", "--workers", "2"],
        capture_output=True, text=True, timeout=600,
    )
    assert run.returncode == 3, run.stderr
    summary = json.loads((out / "summary.json").read_text())
    status = {r["recording"]: r["status"] for r in summary["results"]}
    assert status == {"rec_a": "ok", "rec_b": "ok", "rec_static": "failed"}, run.stderr
    # Both worker processes took part? Not guaranteed with three tasks; that each task ran in
    # a worker process, not in the script, is.
    import os
    assert all(r["pid"] != os.getpid() for r in summary["results"] if "pid" in r)
    assert "rec_static: failed (diagnosis)" in run.stderr and "static" in run.stderr
    failed = json.loads((out / "rec_static.failed.json").read_text())
    assert "static" in failed["error"] and failed["report"]["status"] == "failed"
    assert (out / "rec_static" / "calibration.toml").read_text() == "earlier\n"
    for name in ["rec_a", "rec_b"]:
        cal = gcpose.Calibration.from_toml(out / name / "calibration.toml")
        assert cal.names == truth.names
        points = np.load(out / name / "points3d.npy")
        assert points.shape == (120, 17, 3)
        report = json.loads((out / name / "report.json").read_text())
        assert report["status"] == "ok"
        assert not (out / f"{name}.failed.json").exists()
    # Nothing half-written is left beside the results.
    assert sorted(p.name for p in out.iterdir()) == [
        "rec_a", "rec_b", "rec_static", "rec_static.failed.json", "summary.json"]
