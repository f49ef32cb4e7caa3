"""gcpose: a camera rig (K, distortion, R, t) and 3D human poses from the 2D keypoints of several
synchronized, uncalibrated cameras. Python bindings of the gcpose Rust crate.

Arrays are numpy float64. Keypoints are ``[C, F, J, 3]`` (camera, frame, keypoint; x, y, confidence
in distorted pixels), or ``[C, F, P, J, 3]`` with up to P people per camera and frame. A missing
keypoint is NaN (or confidence 0, as OpenPose writes it); a person whose every value is NaN is no
detection. Bad input raises ``ValueError`` with the Rust message (``OSError`` for a file that
cannot be read); a diagnosis (a static subject, too few views, a rig its own report shows to be
wrong) raises :class:`CalibrationError`, whose ``report`` holds the report up to the stage that
stopped. Every solve releases the GIL, so threads can calibrate in parallel.

    import gcpose
    kp = gcpose.read_openpose("data/pose2sim-demo/pose", "body25b", people="all")
    cal = gcpose.calibrate(kp, "body25b", (1088, 1920))
    cal.to_toml("calibration.toml")          # Pose2Sim / Anipose schema
    print(cal.report["final_reprojection"]["overall_median_px"])

Cameras recorded at different frame rates go on one timeline with one rate per camera, and
calibrate at the timeline's rate (``gcpose calibrate --fps 60,60,30,30``)::

    kp, info = gcpose.read_openpose("pose", "coco17", fps=[60, 60, 30, 30], return_info=True)
    cal = gcpose.calibrate(kp, "coco17", (1280, 720), fps=info["fps"])
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any, Optional, Sequence

import numpy as np

from . import _gcpose
from ._gcpose import CalibrationError, RefineDivergedError

__all__ = [
    "Calibration",
    "CalibrationError",
    "RefineDivergedError",
    "calibrate",
    "check",
    "estimate_fundamental",
    "read_openpose",
    "refine",
    "synth",
    "triangulate",
    "write_openpose",
    "__version__",
]

__version__ = _gcpose.version()


def _f64(a: Any) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(a, dtype=np.float64))


@dataclass
class Calibration:
    """A camera rig, and the 3D joints and report of the run that made it (when one did).

    ``K [C, 3, 3]``, ``dist [C, 5]`` (OpenCV k1 k2 p1 p2 k3), ``R [C, 3, 3]`` and ``t [C, 3]``
    (world to camera, ``x_cam = R X + t``, metres), ``names``, ``image_sizes [C, 2]`` (width,
    height, px); ``points3d [F, J, 3]`` (NaN where a joint was not reconstructed) and ``report``
    (a dict, as the CLI's report.json) or None.
    """

    names: list
    image_sizes: np.ndarray
    K: np.ndarray
    dist: np.ndarray
    R: np.ndarray
    t: np.ndarray
    points3d: Optional[np.ndarray] = None
    report: Optional[dict] = field(default=None, repr=False)

    def __post_init__(self) -> None:
        self.names = [str(n) for n in self.names]
        self.image_sizes = _f64(self.image_sizes)
        self.K = _f64(self.K)
        self.dist = _f64(self.dist)
        self.R = _f64(self.R)
        self.t = _f64(self.t)
        if self.points3d is not None:
            self.points3d = _f64(self.points3d)

    @classmethod
    def _from_dict(cls, d: dict) -> "Calibration":
        return cls(**d)

    def __len__(self) -> int:
        return len(self.names)

    def to_toml(self, path: "os.PathLike[str] | str") -> None:
        """Writes the rig as Pose2Sim/Anipose calibration TOML (atomically: a failure leaves an
        existing file as it was)."""
        _gcpose.write_calibration(self, os.fspath(path))

    @classmethod
    def from_toml(cls, path: "os.PathLike[str] | str") -> "Calibration":
        """Reads a Pose2Sim/Anipose calibration TOML (cameras in the order of its tables)."""
        return cls._from_dict(_gcpose.read_calibration(os.fspath(path)))

    def project(self, points: Any) -> np.ndarray:
        """Projects points ``[..., 3]`` into every camera, distortion included: ``[C, ..., 2]``
        pixels (NaN behind a camera or for a NaN point)."""
        return _gcpose.project(self, _f64(points))


def _rates(fps: Any) -> Optional[list]:
    """``read_openpose``'s ``fps`` as a list of floats (one for every camera, or one per camera),
    or None."""
    if fps is None:
        return None
    given = [fps] if np.ndim(fps) == 0 else list(np.asarray(fps, dtype=object).ravel())
    rates = []
    for r in given:
        try:
            rates.append(float(r))
        except (TypeError, ValueError):
            raise ValueError(f"fps: `{r}` is not a frame rate in Hz (for example 30)") from None
    return rates


def read_openpose(
    dir: "os.PathLike[str] | str",
    layout: Optional[str] = None,
    *,
    people: str = "best",
    fps: "float | Sequence[float] | None" = None,
    return_info: bool = False,
):
    """Reads a folder of per-camera OpenPose JSON folders (cameras sorted by name; at one rate the
    frames every camera has). ``people="best"``: ``[C, F, J, 3]``, per camera and frame its most
    confident person; ``people="all"``: ``[C, F, P, J, 3]``, every person (what ``calibrate``
    needs to match ``gcpose calibrate`` on multi-person data). With ``return_info``, also a dict
    with ``names`` (camera folders less ``_json``), ``frames`` (frame numbers), ``notes``,
    ``fps`` and ``timeline``.

    ``fps`` is ``gcpose calibrate --fps``: None or one rate (Hz) reads as above; one rate per
    camera (a list as long as the cameras, in their sorted order) puts cameras recorded at
    different rates on one timeline, the least common multiple of the rates (60, 60, 30, 30 Hz
    share a 60 Hz timeline; a 30 Hz camera's frame ``n`` is timeline frame ``2n``). The array's
    frames are then every timeline frame from the latest camera's first to the earliest
    camera's last, and a camera has NaN (no person) at the timeline frames it does not record;
    ``frames`` are timeline frame numbers. ``info["fps"]`` is the rate of the array's frames
    (the timeline's, or the one rate given; None without ``fps``): give it to
    :func:`calibrate` as ``fps``. ``info["timeline"]`` (None at one rate) is report.json's
    ``frame_rates`` as the CLI writes it: ``timeline_hz``, ``cameras`` (``camera``,
    ``rate_hz``, ``step``, ``frames``), ``span`` (first and last timeline frame), ``frames``,
    ``frames_with_a_camera``, ``multi_camera_frames``, ``pairs`` (``cameras``,
    ``coincident_hz``, ``coincident_frames``), and ``warnings`` (the CLI's: camera pairs that
    share few instants). A list of another length, a rate that is not positive and finite, or
    rates without a common timeline up to 1000 Hz (29.97 and 30) raise ``ValueError`` naming
    ``fps`` and the camera::

        kp, info = gcpose.read_openpose("pose", "coco17", fps=[60, 60, 30, 30], return_info=True)
        cal = gcpose.calibrate(kp, "coco17", (1280, 720), fps=info["fps"])  # 60 Hz timeline
    """
    arr, names, frames, notes, rate, timeline = _gcpose.read_openpose(
        os.fspath(dir), layout, people, _rates(fps)
    )
    if return_info:
        info = {"names": names, "frames": frames, "notes": notes, "fps": rate, "timeline": timeline}
        return arr, info
    return arr


def write_openpose(dir: "os.PathLike[str] | str", keypoints: Any, names: Sequence[str]) -> list:
    """Writes keypoints ``[C, F, J, 3]`` (or ``[C, F, P, J, 3]``) as OpenPose JSON, one
    ``<name>_json`` folder per camera under ``dir``, frames numbered from 0."""
    return _gcpose.write_openpose(os.fspath(dir), _f64(keypoints), [str(n) for n in names])


def _whole(name: str, v: Any) -> int:
    """``v`` as an int, or a ValueError naming ``name`` (not a silent truncation of 2.5)."""
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer, float, np.floating)) \
            or not float(v).is_integer():
        raise ValueError(f"{name}: {v!r} must be a whole number")
    return int(v)


def _names(keypoints: np.ndarray, names: Optional[Sequence[str]]) -> list:
    if names is not None:
        return [str(n) for n in names]
    if keypoints.ndim < 1:
        raise ValueError(f"keypoints: shape {keypoints.shape}; expected [cameras, frames, keypoints, 3]")
    width = max(2, len(str(keypoints.shape[0])))
    return [f"cam_{i + 1:0{width}d}" for i in range(keypoints.shape[0])]


def calibrate(
    keypoints: Any,
    layout: str,
    image_sizes: Any,
    *,
    names: Optional[Sequence[str]] = None,
    confidence: float = 0.3,
    focal_px: Optional[float] = None,
    height: Optional[float] = None,
    loss: str = "soft_l1:5",
    outliers: Sequence[float] = (30.0,),
    gc: Optional[Sequence[int]] = None,
    bone_lengths: bool = False,
    principal_points: Optional[Sequence[Sequence[float]]] = None,
    focal: str = "per-camera",
    principal_point: str = "fixed",
    final_pass: bool = True,
    free_k1: bool = False,
    distortion: str = "none",
    sync: str = "frames",
    max_offset: int = 15,
    fps: float = 60.0,
    smooth: Optional[float] = None,
    motion_pass: bool = True,
    temporal: Optional[str] = None,
    seed: int = 0,
) -> Calibration:
    """Calibrates a rig from keypoints alone, as ``gcpose calibrate`` does (same defaults; each
    option is the CLI flag of the same name, README "gcpose calibrate").

    ``image_sizes``: one ``(width, height)`` for every camera, or one per camera. ``names``:
    the camera names (default ``cam_01``, ...). ``gc``: Gröbner-basis families, e.g. ``[2, 3]``.
    ``principal_points``: ``[(cx, cy), ...]`` per camera. ``temporal``: ``"butterworth"``.
    ``fps``: the keypoints' frame rate, one for every camera (the ms of the sync offsets, the
    smoothness and the Butterworth filter). Cameras of different rates are first put on one
    timeline by :func:`read_openpose` with ``fps=[...]`` (one rate per camera); calibrate its
    array at the timeline's rate, ``info["fps"]``::

        kp, info = gcpose.read_openpose("pose", "coco17", fps=[60, 60, 30, 30], return_info=True)
        cal = gcpose.calibrate(kp, "coco17", (1280, 720), fps=info["fps"])

    ``distortion``: the radial distortion the bundle adjustment estimates per camera (OpenCV's
    model), ``"none"`` (held at 0), ``"k1"``, ``"k1k2"`` or ``"auto"`` (``k1`` kept only where
    the data determine it); ``free_k1=True`` is ``distortion="k1"`` (give one of the two). The
    fitted terms are the rig's ``dist``, each camera's ``k1`` with its σ, or why it was held,
    ``report["distortion"]``.

    ``sync``: the cameras' time offsets against camera 0, ``"frames"`` (whole frames, applied
    by re-indexing; the default, as before), ``"subframe"`` (fractional, applied by
    interpolating the keypoints in time) or ``"none"`` (taken as synchronized; streams that look
    offset raise :class:`CalibrationError`). ``max_offset``: the largest offset searched, frames
    at ``fps`` (at most a third of the frames). The offsets, in frames and ms, are
    ``report["sync"]["cameras"]``. A webcam rig whose streams started at different times::

        cal = gcpose.calibrate(kp, "coco17", (1280, 720), fps=30, sync="subframe",
                               distortion="auto")
        [c["offset_frames"] for c in cal.report["sync"]["cameras"]]  # cameras 1.., vs camera 0

    Returns a :class:`Calibration` with ``points3d [F, J, 3]`` and ``report`` (the CLI's
    report.json as a dict); raises :class:`CalibrationError` (with ``.report``) on a diagnosis,
    ``ValueError`` on bad input, naming the parameter.
    """
    kp = _f64(keypoints)
    if np.ndim(fps) != 0:
        raise ValueError(
            f"fps: {np.ravel(fps).tolist()}: calibrate takes the keypoints' one frame rate; for "
            "cameras of different rates read them with read_openpose(..., fps=[one per camera], "
            "return_info=True) and give calibrate its info[\"fps\"], the timeline's rate"
        )
    sizes = np.asarray(image_sizes, dtype=np.float64)
    if sizes.ndim == 1:
        sizes = sizes[None, :]
    if sizes.ndim != 2 or sizes.shape[1] != 2:
        raise ValueError(f"image_sizes: shape {sizes.shape}; expected (width, height) or [cameras, 2]")
    options = dict(
        confidence=float(confidence),
        focal_px=None if focal_px is None else float(focal_px),
        height=None if height is None else float(height),
        loss=str(loss),
        outliers=[float(v) for v in outliers],
        gc=None if gc is None else [int(k) for k in gc],
        bone_lengths=bool(bone_lengths),
        principal_points=None
        if principal_points is None
        else [(float(x), float(y)) for x, y in principal_points],
        focal=str(focal),
        principal_point=str(principal_point),
        final_pass=bool(final_pass),
        free_k1=bool(free_k1),
        distortion=str(distortion),
        sync=str(sync),
        max_offset=_whole("max_offset", max_offset),
        fps=float(fps),
        smooth=None if smooth is None else float(smooth),
        motion_pass=bool(motion_pass),
        temporal=temporal,
        seed=int(seed),
    )
    d = _gcpose.calibrate(
        kp, str(layout), [tuple(s) for s in sizes.tolist()], _names(kp, names), options
    )
    return Calibration._from_dict(d)


def check(calibration: Calibration, keypoints: Any, *, confidence: float = 0.3) -> dict:
    """How well a rig explains keypoints, as ``gcpose check --json`` reports it (a dict:
    per-camera and per-pair reprojection and Sampson figures)."""
    return _gcpose.check(calibration, _f64(keypoints), float(confidence))


def refine(
    calibration: Calibration,
    keypoints: Any,
    *,
    layout: Optional[str] = None,
    confidence: float = 0.3,
    outliers: Sequence[float] = (30.0,),
    loss: str = "soft_l1:5",
    hold_rig: bool = False,
    bone_lengths: bool = False,
    free: Sequence[str] = ("focal",),
    shared: Sequence[str] = (),
    gc: Sequence[int] = (),
    gc_weight: float = 1.0,
    smooth: Optional[float] = None,
    fps: float = 60.0,
) -> Calibration:
    """Bundle-adjusts a rig and the subject's joints on keypoints, as ``gcpose refine`` does,
    with its defaults (``loss="soft_l1:5"``, one outlier round at 30 px, the focal lengths
    free): per camera and frame the subject is the person the rig agrees with. Returns a new
    :class:`Calibration` with ``points3d`` and the solver's ``report``. ``outliers=()`` is
    the CLI's ``--outliers none``.

    The other keywords are the CLI's flags, checked by the same code
    (``gcpose::eval::divergence::RefineSettings``): ``free`` and ``shared`` (``--free``,
    ``--shared``: intrinsics from ``"focal"``, ``"pp"``, ``"k1"``, ``"k2"`` estimated per
    camera or as one shared update; ``free=()`` holds them), ``gc`` and ``gc_weight`` (the
    GB families 2, 3, 4 beside the reprojection error), ``smooth`` (an acceleration in m/s²
    that costs one pixel; needs ``hold_rig=True`` and ``free=()``) at ``fps`` frames per
    second. Settings that do not fit together raise ``ValueError`` naming them.

    A refinement that is bad by its own figures raises :class:`RefineDivergedError` (a
    :class:`CalibrationError`) and returns nothing, as the CLI exits 3 and writes nothing:
    the median reprojection error grew more than 1.5x, a focal length changed more than 2x,
    a relative rotation jumped more than 10°, or the outlier rounds kept less than half. Its
    ``problems`` lists each failed criterion (``criterion``, ``cameras``, ``message``)."""
    d = _gcpose.refine(
        calibration,
        _f64(keypoints),
        layout,
        float(confidence),
        [float(v) for v in outliers],
        str(loss),
        bool(hold_rig),
        bool(bone_lengths),
        [str(v) for v in free],
        [str(v) for v in shared],
        [int(v) for v in gc],
        float(gc_weight),
        None if smooth is None else float(smooth),
        float(fps),
    )
    return Calibration._from_dict(d)


def triangulate(
    calibration: Calibration, pixels: Any, *, threshold_px: float = 15.0, refine: bool = True
):
    """Robust triangulation of ``pixels [C, N, 2]`` (distorted pixels; NaN where a camera does
    not see the point): every pair of views proposes a point, the one most views agree with
    (within ``threshold_px``) wins and is refined on them. Returns ``(points [N, 3], inliers
    [N, C], errors_px [N, C])``; a point no pair of views agrees on is NaN."""
    return _gcpose.triangulate(calibration, _f64(pixels), float(threshold_px), bool(refine))


def estimate_fundamental(
    x1: Any, x2: Any, threshold: float = 6.0, *, seed: int = 0, max_iterations: int = 10000
):
    """The fundamental matrix ``F`` (``x2^T F x1 = 0``, unit norm) from pixel matches
    ``x1, x2 [N, 2]`` with outliers, by LO-RANSAC on the Sampson distance (``threshold``, px).
    Returns ``(F [3, 3], inliers [N], report)``."""
    return _gcpose.estimate_fundamental(
        _f64(x1), _f64(x2), float(threshold), int(seed), int(max_iterations)
    )


def synth(
    rig: str,
    motion: "os.PathLike[str] | str",
    layout: str,
    frames: int,
    *,
    fps: Optional[float] = None,
    seed: int = 0,
    unit: float = 0.056444,
    noise: Optional[str] = None,
    second_person: bool = False,
    k1: Optional[Sequence[float]] = None,
    k2: Optional[Sequence[float]] = None,
    time_offsets: Optional[Sequence[float]] = None,
):
    """A synthetic capture, as ``gcpose synth`` makes it but in memory: the rig ``rig``
    (``"ring:4"``, ``"h36m"``, ``"dome:8"``, ``"toml:PATH"``, ...), the BVH ``motion`` (CMU
    skeleton; ``unit`` metres per BVH unit) mapped to ``layout``, ``frames`` frames at ``fps``
    (default the BVH's), detector-like noise (``noise``: ``"ideal"`` or ``"key=value,..."`` over
    the defaults, as the CLI's ``--noise``), seeded. Returns ``(keypoints, truth, fps)``:
    keypoints ``[C, F, J, 3]`` (``[C, F, 2, J, 3]`` with ``second_person``; a missing keypoint is
    ``0 0 0``), the true rig as a :class:`Calibration` whose ``points3d`` are the true joints.
    ``k1``, ``k2``: each camera's radial distortion, in rig order, replacing the rig's;
    ``time_offsets``: each camera's time offset in frames at ``fps`` (camera c's frame k is
    exposed at ``(k + offset_c) / fps``; fractions allowed), as the CLI's ``--k1``, ``--k2``
    and ``--time-offsets``."""

    def floats(v):
        return None if v is None else [float(x) for x in v]

    kp, truth, rate = _gcpose.synth(
        str(rig),
        os.fspath(motion),
        str(layout),
        int(frames),
        None if fps is None else float(fps),
        int(seed),
        float(unit),
        noise,
        bool(second_person),
        floats(k1),
        floats(k2),
        floats(time_offsets),
    )
    return kp, Calibration._from_dict(truth), rate
