#!/usr/bin/env python3
"""Calibrate every recording of a folder, in parallel, on a Dask cluster (a laptop or many nodes).

    python examples/python/batch_recordings.py RECORDINGS OUT --layout body25b --image-size 1920x1080
    python examples/python/batch_recordings.py RECORDINGS OUT ... --scheduler tcp://head:8786

RECORDINGS holds one folder per recording; each is a folder of per-camera OpenPose JSON folders
(as `gcpose calibrate --keypoints` takes), or holds one in `pose/`. For each recording `NAME`,
OUT/NAME/ receives calibration.toml (Pose2Sim/Anipose), points3d.npy ([F, J, 3], NaN where a
joint is not reconstructed) and report.json. Each recording's outputs are written into a
temporary folder beside OUT/NAME and renamed into place only when they are all written, so a
reader never sees half a recording; an earlier result is replaced only by a new success. A
recording that fails (bad input, or a diagnosis such as a static subject) is logged, its error
and report go to OUT/NAME.failed.json, and the others go on. OUT/summary.json lists every
recording's outcome. Exit status 0 when every recording calibrated, 3 when some did not.

Why Dask: `pip install dask[distributed]` is pure Python (about 20 MB with its dependencies,
against Ray's ~200 MB wheel with its own object store and dashboard), `LocalCluster` runs the same
code on one machine, and `--scheduler` points it at any existing cluster (dask-jobqueue on SLURM
or PBS, Kubernetes, or `dask scheduler` / `dask worker` by hand): the map is one
`client.map(...)`, and each task's exception stays with its future. gcpose releases the GIL in
its solves, so `--threads` per worker also run in parallel; worker processes keep one bad
recording from taking the others with it.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import shutil
import socket
import sys
import tempfile
import time
import traceback
from pathlib import Path

log = logging.getLogger("batch_recordings")


def keypoint_folder(recording: Path) -> Path:
    pose = recording / "pose"
    return pose if pose.is_dir() else recording


def parse_size(text: str) -> tuple[float, float]:
    w, _, h = text.lower().partition("x")
    try:
        size = (float(w), float(h))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--image-size: `{text}` is not WxH (for example 1920x1080)")
    if not all(v > 0 for v in size):
        raise argparse.ArgumentTypeError(f"--image-size: `{text}` is not a positive size")
    return size


def write_json_atomic(path: Path, value) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(value, f, indent=2)
            f.write("\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def publish(staged: Path, final: Path) -> None:
    """Renames the finished folder `staged` to `final`, replacing an earlier one only after the
    new one is complete (two renames; the old folder is deleted last)."""
    old = None
    if final.exists():
        old = final.with_name(f".{final.name}.old-{os.getpid()}-{time.time_ns()}")
        os.replace(final, old)
    try:
        os.replace(staged, final)
    except BaseException:
        if old is not None:
            os.replace(old, final)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def calibrate_one(recording: str, out: str, layout: str, image_size, options: dict) -> dict:
    """One task: calibrate `recording`, publish OUT/NAME or write OUT/NAME.failed.json. Returns a
    summary line; never raises for the recording's own failure."""
    import numpy as np

    import gcpose

    rec, out_dir = Path(recording), Path(out)
    name = rec.name
    start = time.time()
    result = {"recording": name, "worker": socket.gethostname(), "pid": os.getpid()}
    failed = out_dir / f"{name}.failed.json"
    try:
        kp, info = gcpose.read_openpose(keypoint_folder(rec), layout, people="all", return_info=True)
        cal = gcpose.calibrate(kp, layout, image_size, names=info["names"], **options)
        staged = Path(tempfile.mkdtemp(prefix=f".{name}.", dir=out_dir))
        try:
            cal.to_toml(staged / "calibration.toml")
            np.save(staged / "points3d.npy", cal.points3d)
            write_json_atomic(staged / "report.json", cal.report)
            publish(staged, out_dir / name)
        except BaseException:
            shutil.rmtree(staged, ignore_errors=True)
            raise
        failed.unlink(missing_ok=True)
        median = (cal.report.get("final_reprojection") or {}).get("overall_median_px")
        result.update(status="ok", median_reprojection_px=median, frames=int(kp.shape[1]))
    except gcpose.CalibrationError as e:
        result.update(status="failed", kind="diagnosis", error=str(e))
        write_json_atomic(failed, {"error": str(e), "report": e.report})
    except Exception as e:  # bad input, unreadable files: this recording only
        result.update(status="failed", kind=type(e).__name__, error=str(e))
        write_json_atomic(
            failed, {"error": f"{type(e).__name__}: {e}", "traceback": traceback.format_exc()}
        )
    result["time_s"] = time.time() - start
    return result


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("recordings", type=Path, help="folder of recordings (one subfolder each)")
    p.add_argument("out", type=Path, help="output folder (created if missing)")
    p.add_argument("--layout", required=True, help="keypoint layout, e.g. body25b, coco17")
    p.add_argument("--image-size", required=True, type=parse_size, help="WxH of every camera")
    p.add_argument("--scheduler", help="address of a running Dask scheduler (default: a LocalCluster)")
    p.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes (default 2)")
    p.add_argument("--threads", type=int, default=1, help="threads per LocalCluster worker (default 1)")
    p.add_argument("--seed", type=int, default=0, help="seed of gcpose.calibrate")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")

    if not args.recordings.is_dir():
        log.error("%s: not a folder", args.recordings)
        return 2
    recordings = sorted(
        d for d in args.recordings.iterdir() if d.is_dir() and not d.name.startswith(".")
    )
    if not recordings:
        log.error("%s: no recording folders", args.recordings)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)

    from dask.distributed import Client, LocalCluster, as_completed

    if args.scheduler:
        cluster, client = None, Client(args.scheduler)
    else:
        cluster = LocalCluster(
            n_workers=args.workers, threads_per_worker=args.threads, processes=True,
            dashboard_address=None,
        )
        client = Client(cluster)
    try:
        log.info("%d recordings on %s", len(recordings), client.dashboard_link or client.scheduler.address)
        futures = client.map(
            calibrate_one,
            [str(r) for r in recordings],
            out=str(args.out.resolve()),
            layout=args.layout,
            image_size=args.image_size,
            options={"seed": args.seed},
            pure=False,
        )
        results = []
        for future in as_completed(futures):
            try:
                r = future.result()
            except Exception as e:  # the task itself died (a lost worker, ...)
                r = {"recording": "?", "status": "failed", "kind": "task", "error": repr(e)}
            results.append(r)
            if r["status"] == "ok":
                log.info("%s: ok, median reprojection %.2f px (%.1f s)", r["recording"],
                         r["median_reprojection_px"] or float("nan"), r["time_s"])
            else:
                log.error("%s: failed (%s): %s", r["recording"], r["kind"], r["error"])
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    results.sort(key=lambda r: r["recording"])
    failed = [r for r in results if r["status"] != "ok"]
    write_json_atomic(
        args.out / "summary.json",
        {"recordings": len(results), "ok": len(results) - len(failed), "failed": len(failed),
         "results": results},
    )
    log.info("%d of %d recordings calibrated; summary in %s", len(results) - len(failed),
             len(results), args.out / "summary.json")
    return 3 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
