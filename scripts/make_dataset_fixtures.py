#!/usr/bin/env python3
"""Writes the small dataset fixtures under tests/fixtures/datasets/ that the gcpose readers are
tested on. Requires numpy (`python3 -m pip install numpy`). Run from the repository root:

    python3 scripts/make_dataset_fixtures.py

Every number is a simple formula so that the Rust tests can recompute it (the formulas are
repeated in the doc comment of each test):

* Human3.6M, VideoPose3D's preprocessed form (`prepare_data_h36m.py`): `data_3d_h36m.npz` holds
  `positions_3d`, a dict {subject: {action: float32 (frames, 32, 3)}} saved with
  `np.savez_compressed(..., positions_3d=output)`. Subjects SUBJECTS, actions ACTIONS (indices s,
  a), frames(s, a) = 3 + a + s, value[f, j, k] = 100 s + 10 a + f + j / 64 + k / 256 (exact in
  float32).
* `data_2d_h36m_gt.npz` as VideoPose3D's `prepare_data_2d_h36m_gt.py` writes it:
  `positions_2d` = {subject: {action: [float32 (frames, 17, 2) for each of the 4 cameras]}} and
  `metadata` = {'layout_name': 'h36m', 'num_joints': 17, 'keypoints_symmetry': [...]}, value
  [f, j, k] of camera c = 1000 c + 100 s + 10 a + f + j / 64 + k / 256.
* `data_3d_h36m_numpy1.npz`: the same content as data_3d_h36m.npz, pickled as numpy 1.x did
  (pickle protocol 3, `numpy.core.multiarray._reconstruct`), as in the files distributed in 2019.
* `data_3d_h36m_bad_shape.npz`: one action with 31 joints (the reader must refuse it).
* `arrays.npz`: plain arrays: `a` float64 (2, 3) C order = arange(6) / 4, `b` float32 (2, 3)
  Fortran order = arange(6).reshape(2, 3) + 0.5, `c` big-endian float64 (unsupported).
* `h36m_projection.json`: pixels of a few world points in the Human3.6M cameras of S1 and S9,
  computed here with 3d-pose-baseline's `project_point_radial` (transcribed below) from
  `center_world_m` and the listed `R_world_to_cam`, f, c, k, p: an independent check of the
  crate's H36M distortion model and of the rig reader.
* CMU Panoptic: `panoptic/calibration_fixture.json` (3 HD, 1 VGA and 1 Kinect camera, t in cm)
  and `panoptic/hdPose3d_stage1_coco19/body3DScene_<8 digits>.json` for frames 120, 121, 122
  with 1, 2 and 0 bodies: joints19[j] of body id b in frame index i (0, 1, 2) = (x, y, z, conf)
  with x = 100 (b + 1) + 10 i + j, y = x + 0.25, z = x + 0.5 (centimetres), conf = (j + 1) / 20.
"""

import io
import json
import os
import pickle
import zipfile

import numpy as np

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
OUT = os.path.join(ROOT, "tests", "fixtures", "datasets")
SUBJECTS = ["S1", "S9"]
ACTIONS = ["Directions", "Walking 1"]
CAMERAS = 4
METADATA = {
    "layout_name": "h36m",
    "num_joints": 17,
    "keypoints_symmetry": [[4, 5, 6, 11, 12, 13], [1, 2, 3, 14, 15, 16]],
}


def frames(s, a):
    return 3 + a + s


def value_grid(n_frames, n_joints, n_axes, base):
    f = np.arange(n_frames, dtype=np.float64)[:, None, None]
    j = np.arange(n_joints, dtype=np.float64)[None, :, None]
    k = np.arange(n_axes, dtype=np.float64)[None, None, :]
    return (base + f + j / 64.0 + k / 256.0).astype(np.float32)


def positions_3d(n_joints_override=None):
    out = {}
    for s, subject in enumerate(SUBJECTS):
        out[subject] = {}
        for a, action in enumerate(ACTIONS):
            n_joints = 32
            if n_joints_override is not None and (s, a) == (1, 1):
                n_joints = n_joints_override
            out[subject][action] = value_grid(frames(s, a), n_joints, 3, 100 * s + 10 * a)
    return out


def positions_2d():
    out = {}
    for s, subject in enumerate(SUBJECTS):
        out[subject] = {}
        for a, action in enumerate(ACTIONS):
            out[subject][action] = [
                value_grid(frames(s, a), 17, 2, 1000 * c + 100 * s + 10 * a) for c in range(CAMERAS)
            ]
    return out


def npy_bytes_numpy1(obj):
    """An object .npy as numpy 1.x wrote it: format 1.0 header, pickle protocol 3 with
    `numpy.core.multiarray` (protocol 3 names globals as newline-terminated text, so the module
    can be renamed in place)."""
    arr = np.empty((), dtype=object)
    arr[()] = obj
    buf = io.BytesIO()
    header = "{'descr': '|O', 'fortran_order': False, 'shape': (), }"
    header += " " * (64 - (10 + len(header) + 1) % 64) + "\n"
    buf.write(b"\x93NUMPY\x01\x00" + len(header).to_bytes(2, "little") + header.encode("latin1"))
    data = pickle.dumps(arr, protocol=3)
    data = data.replace(b"numpy._core.multiarray\n", b"numpy.core.multiarray\n")
    data = data.replace(b"numpy._core.numeric\n", b"numpy.core.numeric\n")
    buf.write(data)
    return buf.getvalue()


def project_point_radial(p_world, cam):
    """3d-pose-baseline's cameras.project_point_radial, for one point."""
    r = np.array(cam["R_world_to_cam"])
    c_world = np.array(cam["center_world_m"])
    f = np.array(cam["f"])
    c = np.array(cam["c"])
    k = np.array(cam["k"])
    p = np.array(cam["p"])
    x = r @ (np.asarray(p_world) - c_world)
    xx = x[:2] / x[2]
    r2 = xx[0] ** 2 + xx[1] ** 2
    radial = 1 + k[0] * r2 + k[1] * r2**2 + k[2] * r2**3
    tan = p[0] * xx[1] + p[1] * xx[0]
    xxx = xx * (radial + tan) + np.array([p[1], p[0]]) * r2
    return (f * xxx + c).tolist()


def rodrigues(w):
    theta = np.linalg.norm(w)
    k = np.asarray(w) / theta
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(theta) * kx + (1 - np.cos(theta)) * kx @ kx


def panoptic_calibration():
    cams = []
    specs = [
        ("00_00", "hd", [1920, 1080], 0, 0),
        ("00_03", "hd", [1920, 1080], 0, 3),
        ("00_16", "hd", [1920, 1080], 0, 16),
        ("01_01", "vga", [640, 480], 1, 1),
        ("50_01", "kinect-color", [1920, 1080], 50, 1),
    ]
    for i, (name, kind, res, panel, node) in enumerate(specs):
        r = rodrigues([0.3 + 0.1 * i, -1.2 + 0.7 * i, 0.2])
        k = [[1395.0 + 10 * i, 0.0, 950.0 + i], [0.0, 1392.0 + 10 * i, 540.0 - i], [0.0, 0.0, 1.0]]
        cams.append(
            {
                "name": name,
                "type": kind,
                "resolution": res,
                "panel": panel,
                "node": node,
                "K": k,
                "distCoef": [-0.22 + 0.01 * i, 0.18, 0.0003, -0.0002, -0.03],
                "R": r.tolist(),
                "t": [[10.0 * i - 20.0], [150.0 + i], [280.0 + 5.0 * i]],
            }
        )
    return {"calibDataSource": "fixture_written_by_make_dataset_fixtures", "cameras": cams}


def panoptic_frame(index_in_sequence, body_ids):
    bodies = []
    for b in body_ids:
        joints = []
        for j in range(19):
            x = 100.0 * (b + 1) + 10.0 * index_in_sequence + j
            joints += [x, x + 0.25, x + 0.5, (j + 1) / 20.0]
        bodies.append({"id": b, "joints19": joints})
    return {
        "version": 0.7,
        "univTime": 14346.297 + index_in_sequence / 29.97,
        "fpsType": "hd_29_97",
        "vgaVideoTime": 0.0,
        "bodies": bodies,
    }


def main():
    os.makedirs(OUT, exist_ok=True)
    np.savez_compressed(os.path.join(OUT, "data_3d_h36m.npz"), positions_3d=positions_3d())
    np.savez_compressed(
        os.path.join(OUT, "data_2d_h36m_gt.npz"), positions_2d=positions_2d(), metadata=METADATA
    )
    with zipfile.ZipFile(
        os.path.join(OUT, "data_3d_h36m_numpy1.npz"), "w", compression=zipfile.ZIP_DEFLATED
    ) as z:
        z.writestr("positions_3d.npy", npy_bytes_numpy1(positions_3d()))
    np.savez_compressed(
        os.path.join(OUT, "data_3d_h36m_bad_shape.npz"), positions_3d=positions_3d(31)
    )
    np.savez_compressed(
        os.path.join(OUT, "arrays.npz"),
        a=np.arange(6, dtype=np.float64).reshape(2, 3) / 4.0,
        b=np.asfortranarray(np.arange(6, dtype=np.float32).reshape(2, 3) + 0.5),
        c=np.arange(3, dtype=">f8"),
    )

    rig = json.load(open(os.path.join(ROOT, "data", "rigs", "h36m_cameras.json")))
    points = [[0.3, -0.2, 1.0], [-0.5, 0.4, 0.2], [0.0, 0.0, 1.7]]
    projections = {"points_world_m": points, "pixels": {}}
    for subject in ["S1", "S9"]:
        projections["pixels"][subject] = {
            cam["id"]: [project_point_radial(p, cam) for p in points]
            for cam in rig["subjects"][subject]
        }
    with open(os.path.join(OUT, "h36m_projection.json"), "w") as f:
        json.dump(projections, f, indent=1)

    pan = os.path.join(OUT, "panoptic")
    poses = os.path.join(pan, "hdPose3d_stage1_coco19")
    os.makedirs(poses, exist_ok=True)
    with open(os.path.join(pan, "calibration_fixture.json"), "w") as f:
        json.dump(panoptic_calibration(), f, indent=1)
    for i, ids in enumerate([[0], [0, 3], []]):
        with open(os.path.join(poses, "body3DScene_%08d.json" % (120 + i)), "w") as f:
            json.dump(panoptic_frame(i, ids), f)


if __name__ == "__main__":
    main()
