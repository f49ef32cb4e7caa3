"""Solve gcpose's exported bundle-adjustment problem with Ceres (through pycolmap 4.2.1,
DENSE_SCHUR) and compare the final cost and RMS with gcpose's.

    cargo run --release --example export_ba_problem -- problem.json [huber:5]
    python3 paper-repro/ceres_ba.py problem.json result.json [threads]

Model: SIMPLE_PINHOLE (one focal per camera free, principal point fixed, no distortion), the
same as gcpose's default intrinsics. Gauge: pycolmap's TWO_CAMS_FROM_WORLD (gcpose holds camera
0's pose and the camera 0-1 baseline); the optimal cost does not depend on the gauge choice.
"""
import json
import sys
import time

import numpy as np
import pycolmap


def main():
    src, dst = sys.argv[1], sys.argv[2]
    threads = int(sys.argv[3]) if len(sys.argv) > 3 else 1
    doc = json.load(open(src))
    obs = doc["observations"]
    rec = pycolmap.Reconstruction()
    per_cam = [[] for _ in doc["cameras"]]
    for k, (p, c, u, v) in enumerate(obs):
        per_cam[c].append((p, u, v))
    point_track = [[] for _ in doc["points"]]
    for i, c in enumerate(doc["cameras"]):
        cam = pycolmap.Camera(model="SIMPLE_PINHOLE", width=int(c["width"]), height=int(c["height"]),
                              params=[c["f"], c["cx"], c["cy"]], camera_id=i + 1)
        rec.add_camera_with_trivial_rig(cam)
        kps = np.array([[u, v] for (_, u, v) in per_cam[i]], dtype=np.float64)
        img = pycolmap.Image(name=c["name"], keypoints=kps, camera_id=i + 1, image_id=i + 1)
        pose = pycolmap.Rigid3d(pycolmap.Rotation3d(np.array(c["R"])), np.array(c["t"]))
        rec.add_image_with_trivial_frame(img, pose)
        for k, (p, _, _) in enumerate(per_cam[i]):
            point_track[p].append(pycolmap.TrackElement(i + 1, k))
    for p, xyz in enumerate(doc["points"]):
        rec.add_point3D(np.array(xyz), pycolmap.Track(point_track[p]))

    opts = pycolmap.BundleAdjustmentOptions()
    opts.refine_focal_length = True
    opts.refine_principal_point = False
    opts.refine_extra_params = False
    opts.ceres.auto_select_solver_type = False
    if doc["loss"].startswith("huber"):
        opts.ceres.loss_function_type = pycolmap.LossFunctionType.HUBER
        opts.ceres.loss_function_scale = float(doc["loss"].split(":")[1])
    so = opts.ceres.solver_options
    so.linear_solver_type = type(so.linear_solver_type).DENSE_SCHUR
    so.num_threads = threads
    so.function_tolerance = 1e-6
    so.gradient_tolerance = 1e-10
    so.parameter_tolerance = 1e-8
    so.max_num_iterations = 100
    so.minimizer_progress_to_stdout = False
    opts.ceres.min_num_residuals_for_cpu_multi_threading = 1
    config = pycolmap.BundleAdjustmentConfig()
    for i in range(len(doc["cameras"])):
        config.add_image(i + 1)
    config.fix_gauge(pycolmap.BundleAdjustmentGauge.TWO_CAMS_FROM_WORLD)
    ba = pycolmap.create_default_bundle_adjuster(opts, config, rec)
    t0 = time.perf_counter()
    summary = ba.solve().ceres_summary
    wall = time.perf_counter() - t0
    n = len(obs)
    # Cost recomputed from the refined reconstruction, 0.5 * sum ||r||^2 (Ceres' convention).
    sq = []
    for img in rec.images.values():
        cam = rec.cameras[img.camera_id]
        for p2 in img.points2D:
            if p2.has_point3D():
                uv = cam.img_from_cam(img.cam_from_world() * rec.points3D[p2.point3D_id].xyz)
                sq.append(float(np.sum((uv - p2.xy) ** 2)))
    sq = np.array(sq)
    ours = doc["gcpose"]
    out = {
        "pycolmap": pycolmap.__version__,
        "loss": doc["loss"],
        "threads": threads,
        "ceres_initial_cost": summary.initial_cost,
        "ceres_final_cost": summary.final_cost,
        "ceres_iterations": summary.num_successful_steps + summary.num_unsuccessful_steps,
        "ceres_time_s": summary.total_time_in_seconds,
        "ceres_wall_s": wall,
        "ceres_termination": str(summary.termination_type),
        "ceres_report": summary.BriefReport(),
        "unrobust_rms_px_after_ceres": float(np.sqrt(sq.mean())),
        "ceres_final_rms_px": float(np.sqrt(2.0 * summary.final_cost / n)),
        "gcpose_final_cost": ours["final_cost"],
        "gcpose_final_rms_px": ours["final_rms_px"],
        "gcpose_iterations": ours["iterations"],
        "gcpose_time_s": ours["time_s"],
    }
    out["rms_difference_px"] = out["ceres_final_rms_px"] - out["gcpose_final_rms_px"]
    json.dump(out, open(dst, "w"), indent=1)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
