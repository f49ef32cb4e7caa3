#!/usr/bin/env python3
"""Independent reference for `gcpose check` (numpy + OpenCV), written without the Rust code.

Reads a Pose2Sim/Anipose calibration TOML and a folder of per-camera OpenPose JSON folders,
and writes the per-camera median reprojection errors and per-pair median Sampson distances,
with the settings used, as a JSON fixture for tests/check_cli.rs.

Usage (from the repository root; needs `python3 -m pip install numpy opencv-python-headless`):
    python3 scripts/reference_check.py \
        --calibration data/pose2sim-demo/calibration/Calib_qualisys.toml \
        --keypoints data/pose2sim-demo/pose \
        --out tests/fixtures/pose2sim_demo_check_reference.json

Method (the same settings and rules as `gcpose check`, see src/check.rs):
- a keypoint is used when its confidence is > THRESHOLD (0.3);
- cameras are the calibration's tables in file order ([metadata] skipped), matched in order to
  the keypoint subfolders sorted by name; frames are the last number of each JSON file name,
  and only the frames that every camera has are used;
- pixels are undistorted with cv2.undistortPoints (P = K, iterated to 1e-12 instead of
  OpenCV's default fixed 5 iterations);
- F = K2^-T [t]x R K1^-1 with (R, t) the pose of camera 2 relative to camera 1; the Sampson
  distance (x2'Fx1)^2 / ((Fx1)_1^2 + (Fx1)_2^2 + (F'x2)_1^2 + (F'x2)_2^2), square-rooted, px;
- subject selection: in each frame the anchor of each camera is its most confident person
  (largest mean over keypoints of c * [c > THRESHOLD], first on ties, none if that is 0); a
  camera with one person takes it; with several, each candidate's score is the median Sampson
  distance to the anchors of the other cameras over the joints confident in both, +inf with
  fewer than MIN_CORRESPONDENCES; the subject is the smallest score (first on ties), or the
  anchor when all scores are +inf;
- DLT: for each frame and joint, the views where the subject's joint is confident (>= 2); rows
  u P3 - P1 and v P3 - P2 of the undistorted pixel, each scaled to unit norm; the right singular
  vector of the smallest singular value (numpy SVD), dehomogenized;
- reprojection with cv2.projectPoints (distortion included), Euclidean distance to the raw
  detection; medians are numpy medians.
"""

import argparse
import itertools
import json
import pathlib
import re
import sys
import tomllib

import cv2
import numpy as np

THRESHOLD = 0.3
MIN_CORRESPONDENCES = 3


def load_calibration(path):
    with open(path, "rb") as f:
        data = tomllib.load(f)
    cams = []
    for key, t in data.items():
        if key == "metadata":
            continue
        k = np.array(t["matrix"], dtype=float)
        dist = np.array(t["distortions"], dtype=float)
        if dist.size == 4:
            dist = np.concatenate([dist, [0.0]])
        rvec = np.array(t["rotation"], dtype=float)
        tvec = np.array(t["translation"], dtype=float)
        rot, _ = cv2.Rodrigues(rvec)
        size = [float(v) for v in t["size"]]
        cams.append(dict(name=t.get("name", key), K=k, dist=dist, rvec=rvec, tvec=tvec, R=rot, size=size))
    return cams


def frame_number(name):
    stem = name.rsplit(".", 1)[0]
    return int(re.findall(r"\d+", stem)[-1])


def load_keypoints(folder):
    cams = sorted(p for p in pathlib.Path(folder).iterdir() if p.is_dir() and not p.name.startswith("."))
    per_cam = []
    for c in cams:
        frames = {}
        for f in sorted(c.glob("*.json")):
            with open(f) as fh:
                people = json.load(fh)["people"]
            frames[frame_number(f.name)] = [
                np.array(p["pose_keypoints_2d"], dtype=float).reshape(-1, 3) for p in people
            ]
        per_cam.append(frames)
    union = set().union(*[set(f) for f in per_cam])
    common = sorted(set.intersection(*[set(f) for f in per_cam]))
    return [c.name for c in cams], per_cam, common, len(union) - len(common)


def undistort(cam, xy):
    pts = xy.reshape(-1, 1, 2).astype(np.float64)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    out = cv2.undistortPoints(pts, cam["K"], cam["dist"], R=np.eye(3), P=cam["K"], criteria=crit)
    return out.reshape(-1, 2)


def skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def fundamental(c1, c2):
    r = c2["R"] @ c1["R"].T
    t = c2["tvec"] - r @ c1["tvec"]
    return np.linalg.inv(c2["K"]).T @ skew(t) @ r @ np.linalg.inv(c1["K"])


def sampson(f, x1, x2):
    """Sampson distances (px) of pixel rows x1 (view 1) and x2 (view 2), x2' F x1 = 0."""
    h1 = np.hstack([x1, np.ones((len(x1), 1))])
    h2 = np.hstack([x2, np.ones((len(x2), 1))])
    fx1 = h1 @ f.T
    ftx2 = h2 @ f
    e = np.sum(h2 * fx1, axis=1)
    d = fx1[:, 0] ** 2 + fx1[:, 1] ** 2 + ftx2[:, 0] ** 2 + ftx2[:, 1] ** 2
    return np.sqrt(e * e / d)


def score(person):
    c = person[:, 2]
    return float(np.sum(np.where(c > THRESHOLD, c, 0.0)) / len(c))


def anchor(people):
    best, best_s = None, 0.0
    for i, p in enumerate(people):
        s = score(p)
        if s > best_s:
            best, best_s = i, s
    return best


def dlt(projections, pixels):
    rows = []
    for p, (u, v) in zip(projections, pixels):
        for r in (u * p[2] - p[0], v * p[2] - p[1]):
            rows.append(r / np.linalg.norm(r))
    _, _, vt = np.linalg.svd(np.array(rows))
    h = vt[-1]
    return h[:3] / h[3]


def image_normalization(cam):
    """N maps the image onto [-1, 1]: s = 2 / max(w, h), centre to 0."""
    w, h = cam["size"]
    s = 2.0 / max(w, h)
    return np.array([[s, 0.0, -s * w / 2], [0.0, s, -s * h / 2], [0.0, 0.0, 1.0]])


def levi_civita():
    e = np.zeros((3, 3, 3))
    for i, j, k, v in [(0, 1, 2, 1), (1, 2, 0, 1), (2, 0, 1, 1), (0, 2, 1, -1), (2, 1, 0, -1), (1, 0, 2, -1)]:
        e[i, j, k] = v
    return e


EPS = levi_civita()


def fundamental_minors(p1, p2):
    """Paper eq. 7: F[b, a] = (-1)^(a+b) det[P1 without row a; P2 without row b]; x2' F x1 = 0."""
    f = np.zeros((3, 3))
    for a_ in range(3):
        for b_ in range(3):
            m = np.vstack([np.delete(p1, a_, axis=0), np.delete(p2, b_, axis=0)])
            f[b_, a_] = (-1) ** (a_ + b_) * np.linalg.det(m)
    return f


def trifocal(p1, p2, p3):
    """Paper eq. 17: T[a, b, c] = (-1)^(a+1) det[P1 without row a; row b of P2; row c of P3]
    (1-based a)."""
    t = np.zeros((3, 3, 3))
    for a_ in range(3):
        for b_ in range(3):
            for c_ in range(3):
                m = np.vstack([np.delete(p1, a_, axis=0), p2[b_], p3[c_]])
                t[a_, b_, c_] = (-1) ** a_ * np.linalg.det(m)
    return t


def trifocal_relations(t, x1, x2, x3):
    """The 9 point-point-point relations [x2]x (sum_i x1_i T_i) [x3]x."""
    return (skew(x2) @ np.einsum("i,ijk->jk", x1, t) @ skew(x3)).reshape(-1)


def quadrifocal(ps):
    """Q[p, q, r, s] = det[row p of P1; row q of P2; row r of P3; row s of P4] (Hartley &
    Zisserman 17.3)."""
    q = np.zeros((3, 3, 3, 3))
    for idx in np.ndindex(3, 3, 3, 3):
        q[idx] = np.linalg.det(np.vstack([ps[v][idx[v]] for v in range(4)]))
    return q


def quadrifocal_relations(q, x1, x2, x3, x4):
    """The 81 relations x1^i x2^j x3^k x4^l eps_ipw eps_jqx eps_kry eps_lsz Q^pqrs."""
    a = np.einsum("i,ipw->pw", x1, EPS)
    b = np.einsum("j,jqx->qx", x2, EPS)
    c = np.einsum("k,kry->ry", x3, EPS)
    d = np.einsum("l,lsz->sz", x4, EPS)
    return np.einsum("pqrs,pw,qx,ry,sz->wxyz", q, a, b, c, d).reshape(-1)


def macaulay_norm(relations, k):
    """Frobenius norm of the Macaulay matrix of multilinear relations in k views: its column for
    the Segre basis vector e_i1 x ... x e_ik is the relations at (e_i1, ..., e_ik)."""
    basis = np.eye(3)
    cols = [relations(*[basis[i] for i in idx]) for idx in np.ndindex(*(3,) * k)]
    return float(np.linalg.norm(np.array(cols)))


def gb_means(cams, proj, obs):
    """Mean per-joint GB-2 (eq. 16 without the det term), GB-3 (eq. 20) and GB-4 (eq. 24) losses
    over all pairs / triples / quadruples and the joints every camera of the subset sees.
    `obs` is a list of (n, 2) arrays of undistorted pixels, NaN where unseen."""
    n = len(cams)
    norm = [image_normalization(c) for c in cams]
    pt = [norm[c] @ proj[c] for c in range(n)]
    seen = np.array([~np.isnan(o[:, 0]) for o in obs])  # (joints, n)
    m = np.array([[norm[c] @ np.array([o[c, 0], o[c, 1], 1.0]) for c in range(n)] for o in obs])
    out = []
    for k in (2, 3, 4):
        total, count = 0.0, 0
        for subset in itertools.combinations(range(n), k):
            sub = [pt[c] for c in subset]
            if k == 2:
                f = fundamental_minors(sub[0], sub[1])
                rel = lambda x1, x2: np.array([x2 @ f @ x1])
                eta2 = float(np.sum(f * f))
            elif k == 3:
                t = trifocal(*sub)
                rel = lambda x1, x2, x3: trifocal_relations(t, x1, x2, x3)
                eta2 = macaulay_norm(rel, 3) ** 2
            else:
                q = quadrifocal(sub)
                rel = lambda x1, x2, x3, x4: quadrifocal_relations(q, x1, x2, x3, x4)
                eta2 = macaulay_norm(rel, 4) ** 2
            for j in np.nonzero(seen[:, list(subset)].all(axis=1))[0]:
                r = rel(*[m[j, c] for c in subset])
                total += float(r @ r) / eta2
                count += 1
        out.append(total / count if count else None)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calibration", required=True)
    ap.add_argument("--keypoints", required=True)
    ap.add_argument("--out", required=True)
    a = ap.parse_args()

    cams = load_calibration(a.calibration)
    folders, per_cam, frames, dropped = load_keypoints(a.keypoints)
    if len(cams) != len(folders):
        sys.exit(f"{a.calibration}: {len(cams)} cameras but {len(folders)} keypoint folders")
    n = len(cams)
    fmat = {(i, j): fundamental(cams[i], cams[j]) for i in range(n) for j in range(n) if i != j}
    proj = [c["K"] @ np.hstack([c["R"], c["tvec"].reshape(3, 1)]) for c in cams]

    pair_err = {(i, j): [] for i in range(n) for j in range(i + 1, n)}
    gb_obs = []
    cam_err = [[] for _ in range(n)]
    for fr in frames:
        people = [per_cam[c][fr] for c in range(n)]
        # Undistorted pixels of every person, NaN where not confident.
        und = []
        for c in range(n):
            rows = []
            for p in people[c]:
                u = undistort(cams[c], p[:, :2])
                u[p[:, 2] <= THRESHOLD] = np.nan
                rows.append(u)
            und.append(rows)
        anchors = [anchor(people[c]) for c in range(n)]
        subj = []
        for c in range(n):
            if len(people[c]) == 0:
                subj.append(None)
                continue
            if len(people[c]) == 1:
                subj.append(0)
                continue
            best, best_s = None, np.inf
            for p in range(len(people[c])):
                errs = []
                for d in range(n):
                    if d == c or anchors[d] is None:
                        continue
                    x1, x2 = und[c][p], und[d][anchors[d]]
                    ok = ~np.isnan(x1[:, 0]) & ~np.isnan(x2[:, 0])
                    errs.extend(sampson(fmat[(c, d)], x1[ok], x2[ok]))
                if len(errs) < MIN_CORRESPONDENCES:
                    continue
                s = float(np.median(errs))
                if s < best_s:
                    best, best_s = p, s
            subj.append(best if best is not None else anchors[c])

        for (i, j), errs in pair_err.items():
            if subj[i] is None or subj[j] is None:
                continue
            x1, x2 = und[i][subj[i]], und[j][subj[j]]
            ok = ~np.isnan(x1[:, 0]) & ~np.isnan(x2[:, 0])
            errs.extend(sampson(fmat[(i, j)], x1[ok], x2[ok]))

        n_joints = max(len(people[c][subj[c]]) for c in range(n) if subj[c] is not None)
        for j in range(n_joints):
            gb_obs.append(np.array([und[c][subj[c]][j] if subj[c] is not None else [np.nan, np.nan] for c in range(n)]))
            views = [c for c in range(n) if subj[c] is not None and not np.isnan(und[c][subj[c]][j, 0])]
            if len(views) < 2:
                continue
            x = dlt([proj[c] for c in views], [und[c][subj[c]][j] for c in views])
            for c in views:
                pr, _ = cv2.projectPoints(x.reshape(1, 1, 3), cams[c]["rvec"], cams[c]["tvec"], cams[c]["K"], cams[c]["dist"])
                raw = people[c][subj[c]][j, :2]
                cam_err[c].append(float(np.linalg.norm(pr.reshape(2) - raw)))

    gb2, gb3, gb4 = gb_means(cams, proj, gb_obs)
    out = {
        "source": "scripts/reference_check.py (numpy + OpenCV, independent of the Rust code)",
        "numpy_version": np.__version__,
        "opencv_version": cv2.__version__,
        "calibration": a.calibration,
        "keypoints": a.keypoints,
        "settings": {
            "confidence_threshold": THRESHOLD,
            "person_selection": "most consistent with the other views' most confident person (median Sampson distance); most confident when undetermined",
            "min_selection_correspondences": MIN_CORRESPONDENCES,
            "triangulation": "unweighted DLT, unit-norm rows, on cv2.undistortPoints pixels (P = K); views with confidence above the threshold, at least 2",
            "reprojection": "cv2.projectPoints with distortion, Euclidean px against the raw detection",
            "sampson": "F = K2^-T [t]x R K1^-1 on undistorted pixels",
            "gb": "mean per-joint loss over all subsets and the joints all their cameras see; "
                  "image points and cameras normalized by N (image onto [-1, 1]); F from eq. 7 "
                  "minors, T from eq. 17, Q from 4x4 row determinants; Macaulay norms from the "
                  "relations at the Segre basis vectors",
        },
        "frames_used": len(frames),
        "frames_dropped": dropped,
        "cameras": [
            {"name": cams[c]["name"], "keypoint_folder": folders[c], "reprojected": len(cam_err[c]),
             "median_reprojection_px": float(np.median(cam_err[c]))}
            for c in range(n)
        ],
        "pairs": [
            {"cameras": [cams[i]["name"], cams[j]["name"]], "correspondences": len(e),
             "median_sampson_px": float(np.median(e))}
            for (i, j), e in pair_err.items()
        ],
        "median_reprojection_px": float(np.median(np.concatenate([np.array(e) for e in cam_err]))),
        "median_sampson_px": float(np.median(np.concatenate([np.array(e) for e in pair_err.values()]))),
        "gb2_mean": gb2,
        "gb3_mean": gb3,
        "gb4_mean": gb4,
    }
    tmp = pathlib.Path(a.out + ".tmp")
    tmp.write_text(json.dumps(out, indent=2) + "\n")
    tmp.replace(a.out)


if __name__ == "__main__":
    main()
