"""Motion-file readers: AMASS SMPL-X N / SMPL-H ``.npz``, Meshcapade ``.smpl`` and BVH, into one ``Motion``.

Every file is checked member by member (numpy returns raw bytes for a garbage member, and
does not check shapes): any problem raises :class:`MotionFileError` naming the file and reason.
The format is detected from the keys, not the extension. AMASS is Z-up and is converted to the
Y-up world pelvis-aware (``zup_to_yup`` with P(beta) of the betas actually used); ``.smpl`` is
Y-up already. Readers keep the source frame rate; ``primal.data.resample`` resamples.
"""
from __future__ import annotations

import zipfile
from pathlib import Path
from typing import Any, Callable, NoReturn, Sequence

import numpy as np

from primal.body.skeleton import NUM_BETAS  # SMPL-H clips get this many zeros
from primal.data.bvh import read_bvh
from primal.data.clip import Motion
from primal.data.coords import zup_to_yup
from primal.data.errors import MotionFileError

GENDERS = ("neutral", "male", "female")  # the Meshcapade int enum order: 0, 1, 2
MODEL_TYPES = ("smplx", "smplh")
FPS_KEYS = ("mocap_frame_rate", "mocap_framerate", "frameRate")  # SMPL-X N, SMPL-H, .smpl
FPS_RANGE = (1.0, 1000.0)  # a rate outside this is a broken file, not a camera
POSES_WIDTH = {"smplx": 165, "smplh": 156}  # AMASS `poses` columns; root 0:3, body 3:66 in both

PelvisFn = Callable[[np.ndarray], np.ndarray]  # betas (K,) -> P(beta) (3,)


def as_pelvis_fn(body: Any) -> PelvisFn:
    """A ``BodyModel`` (anything with ``pelvis_rest``) or a callable betas -> P(beta), as numpy."""
    if hasattr(body, "pelvis_rest"):
        import torch

        def pelvis(betas: np.ndarray) -> np.ndarray:
            with torch.no_grad():
                return body.pelvis_rest(torch.as_tensor(betas, dtype=torch.float32)).double().numpy()
        return pelvis
    if callable(body):
        return lambda betas: np.asarray(body(betas), np.float64).reshape(3)
    raise TypeError(f"body must be a BodyModel or a callable betas -> pelvis, not {type(body).__name__}")


class _Archive:
    """Checked view of an npz: opening, member reading, dtype/shape/finite checks all fail cleanly."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.exists():
            self.fail("no such file")
        if not self.path.is_file():
            self.fail("not a regular file")
        if self.path.stat().st_size == 0:
            self.fail("empty file (0 bytes)")
        if not zipfile.is_zipfile(self.path):
            self.fail("not an npz archive (not a zip file: truncated or corrupt?)")
        try:
            self.npz = np.load(self.path, allow_pickle=False)
        except Exception as e:  # BadZipFile, OSError, ValueError, EOFError, zlib.error...
            self.fail(f"cannot open npz archive ({type(e).__name__}: {e})")
        if not isinstance(self.npz, np.lib.npyio.NpzFile):
            self.fail("not an npz archive")
        self.keys = set(self.npz.files)

    def __enter__(self) -> "_Archive":
        return self

    def __exit__(self, *exc: object) -> None:
        self.npz.close()

    def fail(self, reason: str) -> NoReturn:
        raise MotionFileError(self.path, reason)

    def member(self, key: str) -> np.ndarray:
        if key not in self.keys:
            self.fail(f"missing key {key!r} (has: {', '.join(sorted(self.keys)) or 'nothing'})")
        try:
            a = self.npz[key]
        except Exception as e:
            self.fail(f"member {key!r} is unreadable ({type(e).__name__}: {e})")
        if not isinstance(a, np.ndarray):
            self.fail(f"member {key!r} is not a numpy array (corrupt member)")
        return a

    def floats(self, key: str, shape: tuple[int | None, ...], a: np.ndarray | None = None) -> np.ndarray:
        """Member ``key`` (or its already-read array ``a``) checked: float, ``shape`` (None = any), finite."""
        a = self.member(key) if a is None else a
        if a.dtype.kind != "f":
            self.fail(f"{key!r} has dtype {a.dtype}, expected floating point")
        if a.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, a.shape)):
            want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
            self.fail(f"{key!r} has shape {a.shape}, expected {want}")
        bad = int(np.size(a) - np.isfinite(a).sum())
        if bad:
            self.fail(f"{key!r} contains {bad} NaN/inf values")
        return a.astype(np.float64)

    def scalar(self, key: str) -> float:
        a = self.member(key)
        if a.size != 1 or a.dtype.kind not in "fiu":
            self.fail(f"{key!r} must be a number, got dtype {a.dtype} shape {a.shape}")
        return float(a.reshape(()))

    def text(self, key: str) -> str | int:
        """A str/bytes scalar as lower-case text, or an int scalar as int."""
        a = self.member(key)
        if a.size != 1 or a.dtype.kind not in "USiu":
            self.fail(f"{key!r} must be a string or an integer, got dtype {a.dtype} shape {a.shape}")
        v = a.reshape(()).item()
        if isinstance(v, bytes):
            v = v.decode("utf-8", errors="replace")
        return v.strip().lower() if isinstance(v, str) else int(v)

    def fps(self, keys: tuple[str, ...] = FPS_KEYS) -> float:
        key = next((k for k in keys if k in self.keys), None)
        if key is None:
            self.fail(f"missing frame rate (none of {', '.join(keys)})")
        fps = self.scalar(key)
        if not np.isfinite(fps) or not FPS_RANGE[0] <= fps <= FPS_RANGE[1]:
            self.fail(f"implausible frame rate {fps!r} fps in {key!r} (expected {FPS_RANGE[0]:g}..{FPS_RANGE[1]:g})")
        return fps

    def gender(self, notes: list[str]) -> str:
        if "gender" not in self.keys:
            notes.append("gender missing; assumed neutral")
            return "neutral"
        g = self.text("gender")
        if isinstance(g, int):
            if not 0 <= g < len(GENDERS):
                self.fail(f"unknown gender enum {g} (0 neutral, 1 male, 2 female)")
            return GENDERS[g]
        if g not in GENDERS:
            self.fail(f"unknown gender {g!r} (expected one of {', '.join(GENDERS)})")
        return g

    def betas(self, key: str) -> np.ndarray:
        a = self.member(key)
        if a.ndim == 2 and a.shape[0] == 1:  # (1, K) occurs in some exports
            a = a[0]
        b = self.floats(key, (None,), a)
        if b.size == 0:
            self.fail(f"{key!r} is empty")
        return b

    def frames(self, **arrays: np.ndarray) -> int:
        counts = {k: a.shape[0] for k, a in arrays.items()}
        if len(set(counts.values())) != 1:
            self.fail("frame counts disagree: " + ", ".join(f"{k} {n}" for k, n in counts.items()))
        t = next(iter(counts.values()))
        if t == 0:
            self.fail("no frames")
        return t


def detect_format(keys: set[str]) -> str | None:
    """'smpl' (Meshcapade), 'amass' (AMASS npz) or None, from the member names."""
    if "smplVersion" in keys or "bodyPose" in keys:
        return "smpl"
    if keys & {"poses", "pose_body", "root_orient", "trans", "surface_model_type", "mocap_framerate",
               "mocap_frame_rate"}:
        return "amass"
    return None


def _amass_model_type(ar: _Archive, poses: np.ndarray | None) -> str:
    if "surface_model_type" in ar.keys:
        m = ar.text("surface_model_type")
        if m not in MODEL_TYPES:
            ar.fail(f"unsupported body model {m!r} (only SMPL-X and SMPL-H, i.e. {', '.join(MODEL_TYPES)})")
        return str(m)
    if poses is not None:
        width = poses.shape[-1] if poses.ndim == 2 else None
        for m, w in POSES_WIDTH.items():
            if width == w:
                return m
        ar.fail(f"cannot tell the body model from poses width {width} "
                f"(SMPL-X has {POSES_WIDTH['smplx']}, SMPL-H {POSES_WIDTH['smplh']}; SMPL/MANO are unsupported)")
    if "mocap_frame_rate" in ar.keys:  # split keys only: the frame-rate spelling tells (SMPL-X N)
        return "smplx"
    if "mocap_framerate" in ar.keys:  # (SMPL-H AMASS)
        return "smplh"
    ar.fail("cannot tell the body model (no surface_model_type and no poses)")


def _read_amass(ar: _Archive, body: Any) -> Motion:
    notes: list[str] = []
    split = "root_orient" in ar.keys and "pose_body" in ar.keys
    raw = ar.member("poses") if "poses" in ar.keys else None                # (T, 165|156)
    model = _amass_model_type(ar, raw)
    fps = ar.fps()
    gender = ar.gender(notes)
    trans = ar.floats("trans", (None, 3))                                   # (T, 3)
    if split:
        root = ar.floats("root_orient", (None, 3))                          # (T, 3)
        pb = ar.member("pose_body")
        pose = ar.floats("pose_body", (None, 21, 3) if pb.ndim == 3 else (None, 63), pb)
    else:
        poses = ar.floats("poses", (None, POSES_WIDTH[model]), raw)
        root, pose = poses[:, :3], poses[:, 3:66]
    t = ar.frames(trans=trans, root_orient=root, pose_body=pose)
    if model == "smplh":
        betas = np.zeros(NUM_BETAS)
        notes.append("SMPL-H betas replaced by zeros (SMPL-H betas are not SMPL-X betas)")
    else:
        betas = ar.betas("betas")
    pelvis = as_pelvis_fn(body)(betas)                                      # (3,) P(beta)
    root, trans = zup_to_yup(root, trans, pelvis)
    notes.append("converted Z-up to Y-up")
    return Motion(trans.astype(np.float32), root.astype(np.float32),
                  pose.reshape(t, 21, 3).astype(np.float32), betas.astype(np.float32),
                  fps=fps, gender=gender, model_type=model, source=str(ar.path), source_fps=fps, notes=notes)


def _read_smpl(ar: _Archive) -> Motion:
    notes: list[str] = []
    version = ar.scalar("smplVersion")
    if version != 2:
        ar.fail(f"unsupported smplVersion {version:g} (only 2 = SMPL-X)")
    fps = ar.fps(("frameRate",))
    gender = ar.gender(notes)
    betas = ar.betas("shapeParameters")
    trans = ar.floats("bodyTranslation", (None, 3))                         # (T, 3)
    pose = ar.floats("bodyPose", (None, 22, 3))                             # (T, 22, 3) root + body
    t = ar.frames(bodyTranslation=trans, bodyPose=pose)
    if "frameCount" in ar.keys and ar.scalar("frameCount") != t:
        ar.fail(f"frameCount {ar.scalar('frameCount'):g} but {t} frames stored")
    return Motion(trans.astype(np.float32), pose[:, 0].astype(np.float32), pose[:, 1:].astype(np.float32),
                  betas.astype(np.float32), fps=fps, gender=gender, model_type="smplx",
                  source=str(ar.path), source_fps=fps, notes=notes)


def read_motion(path: str | Path, body: Any, joint_map: Sequence[str] | None = None) -> Motion:
    """Read and check any supported file -> Y-up ``Motion`` at its source rate.

    ``body``: a ``BodyModel`` or a callable betas (K,) -> P(beta) (3,), for the Z-up conversion
    (a ``.bvh`` file needs the ``BodyModel``: it is retargeted onto it, :mod:`primal.data.bvh`, through
    ``joint_map`` when given: :func:`primal.data.bvh.read_joint_map`).
    """
    if Path(path).suffix.lower() == ".bvh":
        return read_bvh(path, body, joint_map=joint_map)
    with _Archive(path) as ar:
        fmt = detect_format(ar.keys)
        if fmt == "smpl":
            return _read_smpl(ar)
        if fmt == "amass":
            return _read_amass(ar, body)
        ar.fail(f"unrecognised motion file (keys: {', '.join(sorted(ar.keys)) or 'none'})")
