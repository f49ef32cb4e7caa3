"""The peers of the paper-repro Table 2, on the observations the runner exports.

    python3 paper-repro/peers.py OBSERVATIONS.json RESULTS.json

(the runner calls it with paper-repro/.venv/bin/python when that venv exists). Per camera pair,
on the same pooled correspondences and RANSAC threshold as gcpose:

- OpenCV findFundamentalMat(USAC_MAGSAC), then E = K2^T F K1 and recoverPose;
- OpenCV findEssentialMat(USAC_MAGSAC) on K-normalized points, then recoverPose;
- PoseLib estimate_fundamental, then E = K2^T F K1 and recoverPose (OpenCV's);
- PoseLib estimate_relative_pose (the true K given).

Each writes R, t with x2 = R x1 + t (camera 1 to camera 2); the runner computes the errors.
Per scene, pycolmap's bundle_adjustment (Ceres) from the exported 8-point start: SIMPLE_PINHOLE,
one focal length free per camera, principal point fixed, Huber at 5 px, TWO_CAMS_FROM_WORLD
gauge (as paper-repro/ceres_ba.py). A package that is missing is listed under "missing" and its
rows are left out; the script itself only fails when numpy is missing or the input is bad.
"""
import json
import sys
import time

try:
    import numpy as np
except ImportError:  # Nothing can run; the runner marks every peer row.
    print("numpy is not installed", file=sys.stderr)
    sys.exit(3)

versions = {"numpy": np.__version__, "python": sys.version.split()[0]}
missing = []
try:
    import cv2

    versions["opencv"] = cv2.__version__
except ImportError:
    cv2 = None
    missing.append("opencv-python-headless")
try:
    import poselib

    versions["poselib"] = poselib.__version__
except ImportError:
    poselib = None
    missing.append("poselib")
try:
    import pycolmap

    versions["pycolmap"] = pycolmap.__version__
except ImportError:
    pycolmap = None
    missing.append("pycolmap")


def pose(R, t, t0):
    return {"R": np.asarray(R, dtype=float).tolist(), "t": np.asarray(t, dtype=float).ravel().tolist(),
            "time_s": time.perf_counter() - t0}


def guarded(fn):
    try:
        return fn()
    except Exception as e:  # A peer's failure on one pair is a result, not a crash.
        return {"error": f"{type(e).__name__}: {e}"}


def normalized(x, K):
    h = np.hstack([x, np.ones((len(x), 1))]) @ np.linalg.inv(K).T
    return h[:, :2] / h[:, 2:]


def pose_from_f(F, K1, K2, x1, x2, mask):
    E = K2.T @ F @ K1
    n1, n2 = normalized(x1, K1), normalized(x2, K2)
    m = mask.ravel().astype(bool) if mask is not None else np.ones(len(x1), bool)
    _, R, t, _ = cv2.recoverPose(E, n1[m], n2[m], np.eye(3))
    return R, t


def pairs(scene):
    cams = scene["cameras"]
    out = []
    for p in scene["pairs"]:
        i, j, thr = p["i"], p["j"], p["threshold_px"]
        x1 = np.array(p["x1"], dtype=np.float64).reshape(-1, 2)
        x2 = np.array(p["x2"], dtype=np.float64).reshape(-1, 2)
        K1, K2 = np.array(cams[i]["K"]), np.array(cams[j]["K"])
        r = {"i": i, "j": j}
        if len(x1) < 8:
            out.append(r)
            continue
        if cv2 is not None:
            def f_magsac():
                t0 = time.perf_counter()
                F, mask = cv2.findFundamentalMat(x1, x2, cv2.USAC_MAGSAC, thr, 0.9999, 10000)
                if F is None or F.shape != (3, 3):
                    return {"error": "no F"}
                R, t = pose_from_f(F, K1, K2, x1, x2, mask)
                return pose(R, t, t0)

            def e_magsac():
                t0 = time.perf_counter()
                n1, n2 = normalized(x1, K1), normalized(x2, K2)
                f = 0.25 * (K1[0, 0] + K1[1, 1] + K2[0, 0] + K2[1, 1])
                E, mask = cv2.findEssentialMat(n1, n2, np.eye(3), method=cv2.USAC_MAGSAC, prob=0.9999,
                                               threshold=thr / f, maxIters=10000)
                if E is None or E.shape != (3, 3):
                    return {"error": "no E"}
                _, R, t, _ = cv2.recoverPose(E, n1, n2, np.eye(3), mask=mask)
                return pose(R, t, t0)

            r["opencv_f_magsac"] = guarded(f_magsac)
            r["opencv_e_magsac"] = guarded(e_magsac)
        if poselib is not None:
            def pl_f():
                t0 = time.perf_counter()
                F, info = poselib.estimate_fundamental(x1, x2, {"max_epipolar_error": thr}, {})
                mask = np.array(info["inliers"], dtype=bool)
                if cv2 is None:
                    return {"error": "recoverPose needs OpenCV"}
                R, t = pose_from_f(np.asarray(F), K1, K2, x1, x2, mask)
                return pose(R, t, t0)

            def pl_rel():
                t0 = time.perf_counter()
                c1 = {"model": "PINHOLE", "width": int(cams[i]["width"]), "height": int(cams[i]["height"]),
                      "params": [K1[0, 0], K1[1, 1], K1[0, 2], K1[1, 2]]}
                c2 = {"model": "PINHOLE", "width": int(cams[j]["width"]), "height": int(cams[j]["height"]),
                      "params": [K2[0, 0], K2[1, 1], K2[0, 2], K2[1, 2]]}
                p, _ = poselib.estimate_relative_pose(x1, x2, c1, c2, {"max_epipolar_error": thr}, {})
                return pose(p.R, p.t, t0)

            r["poselib_f"] = guarded(pl_f)
            r["poselib_relpose"] = guarded(pl_rel)
        out.append(r)
    return out


def bundle_adjustment(doc):
    """pycolmap's bundle adjustment of the exported problem (see paper-repro/ceres_ba.py)."""
    obs = doc["observations"]
    rec = pycolmap.Reconstruction()
    per_cam = [[] for _ in doc["cameras"]]
    for (p, c, u, v) in obs:
        per_cam[c].append((p, u, v))
    track = [[] for _ in doc["points"]]
    for i, c in enumerate(doc["cameras"]):
        cam = pycolmap.Camera(model="SIMPLE_PINHOLE", width=int(c["width"]), height=int(c["height"]),
                              params=[c["f"], c["cx"], c["cy"]], camera_id=i + 1)
        rec.add_camera_with_trivial_rig(cam)
        kps = np.array([[u, v] for (_, u, v) in per_cam[i]], dtype=np.float64).reshape(-1, 2)
        img = pycolmap.Image(name=c["name"], keypoints=kps, camera_id=i + 1, image_id=i + 1)
        pose = pycolmap.Rigid3d(pycolmap.Rotation3d(np.array(c["R"])), np.array(c["t"]))
        rec.add_image_with_trivial_frame(img, pose)
        for k, (p, _, _) in enumerate(per_cam[i]):
            track[p].append(pycolmap.TrackElement(i + 1, k))
    for p, xyz in enumerate(doc["points"]):
        rec.add_point3D(np.array(xyz), pycolmap.Track(track[p]))
    opts = pycolmap.BundleAdjustmentOptions()
    opts.refine_focal_length = True
    opts.refine_principal_point = False
    opts.refine_extra_params = False
    opts.ceres.loss_function_type = pycolmap.LossFunctionType.HUBER
    opts.ceres.loss_function_scale = float(doc["loss"].split(":")[1])
    so = opts.ceres.solver_options
    so.function_tolerance = 1e-6
    so.gradient_tolerance = 1e-10
    so.parameter_tolerance = 1e-8
    so.max_num_iterations = 100
    so.minimizer_progress_to_stdout = False
    config = pycolmap.BundleAdjustmentConfig()
    for i in range(len(doc["cameras"])):
        config.add_image(i + 1)
    config.fix_gauge(pycolmap.BundleAdjustmentGauge.TWO_CAMS_FROM_WORLD)
    ba = pycolmap.create_default_bundle_adjuster(opts, config, rec)
    t0 = time.perf_counter()
    summary = ba.solve().ceres_summary
    wall = time.perf_counter() - t0
    cams = []
    for i in range(len(doc["cameras"])):
        img = rec.images[i + 1]
        cfw = img.cam_from_world()
        cams.append({"R": cfw.rotation.matrix().tolist(), "t": np.asarray(cfw.translation).tolist(),
                     "f": float(rec.cameras[i + 1].params[0])})
    return {"cameras": cams, "time_s": wall, "termination": str(summary.termination_type),
            "initial_cost": summary.initial_cost, "final_cost": summary.final_cost}


def main():
    if len(sys.argv) != 3:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    src, dst = sys.argv[1], sys.argv[2]
    doc = json.load(open(src))
    if doc.get("format") != "gcpose-paper-repro-observations":
        print(f"{src}: not a gcpose paper-repro observations file", file=sys.stderr)
        sys.exit(2)
    out = {"versions": versions, "missing": missing, "scenes": []}
    for scene in doc["scenes"]:
        res = {"name": scene["name"], "pairs": pairs(scene)}
        if pycolmap is not None:
            res["ba"] = guarded(lambda: bundle_adjustment(scene["ba"]))
        out["scenes"].append(res)
    with open(dst + ".tmp", "w") as f:
        json.dump(out, f)
    import os

    os.replace(dst + ".tmp", dst)


if __name__ == "__main__":
    main()
