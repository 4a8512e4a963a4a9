"""The embedded few-shot action data: SYNTHETIC labelled clips of jump, kick, punch, run and walk.

THESE DATA ARE SYNTHETIC (procedural, not motion capture), like :mod:`primal.data.synthetic`
whose motion machinery they reuse; they stand in for the paper's ~3 minutes of personal mocap in 5
classes so that adaptation runs anywhere. ``adapt.data_root=/path`` reads one's own labelled mocap
from the same layout instead.

Layout: ``<out_dir>/<label>/<label>_<idx>.npz`` (AMASS SMPL-X N members, Z-up, 30 fps) and
``synthetic_actions_manifest.json`` (every clip's label, subject, length; ``synthetic: true``).

How each class is made (every clip from its own seeded numpy stream, so the same seed gives the
same files; the pretraining generator's functions and streams are untouched):
- walk / run / jump: a clip of that kind from :func:`primal.data.synthetic.generate_sequence`,
  cropped to its walking / running / jumping segments (0.4 s margins: no idle lead-in or stop);
- kick / punch: an idle standing clip of the same generator with keyframed strikes overlaid on
  the local joint rotations: kicks (one leg per clip: chamber = hip flexed 60 deg and knee 90 deg,
  extension = hip 80 deg and knee 10 deg, arms raised for balance, trunk leaning back) every
  1.3-1.7 s; punches (fists up in a guard, alternating straight punches with shoulder flexion
  to 85 deg, the elbow straightened and the trunk twisting into the punch) every 0.55-0.75 s.
  The overlay only lifts a leg or moves the arms, so the standing foot stays pinned and nothing
  goes through the floor.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from primal.body.models import BodyModel, MannequinBody
from primal.body.rotations import aa_to_mat, mat_to_aa
from primal.data.synthetic import SyntheticSequence, amass_arrays, generate_sequence, sample_betas
from primal.io_utils import atomic_path
from primal.motion.layout import FPS

ACTIONS: tuple[str, ...] = ("jump", "kick", "punch", "run", "walk")  # alphabetical: label index order
MANIFEST_NAME = "synthetic_actions_manifest.json"
MARGIN = 0.4  # s cut off each side of a cropped segment run (the planner's smoothing)
_DEG = np.pi / 180.0
# SMPL-X body joints (0-based, the root is 0)
L_HIP, R_HIP, L_KNEE, R_KNEE, SPINE1, SPINE2, SPINE3 = 1, 2, 4, 5, 3, 6, 9
L_SHOULDER, R_SHOULDER, L_ELBOW, R_ELBOW = 16, 17, 18, 19


@dataclass(frozen=True)
class ActionProfile:
    clips_per_label: int
    seconds: float      # generated length before cropping (clips come out ~2/3 of it)
    subjects: int


PROFILES = {
    "smoke": ActionProfile(2, 7.0, 2),
    # 5 x 6 clips of ~6 s: ~3 minutes, as the paper's personal mocap
    "cpu": ActionProfile(6, 9.5, 3),
}


def _rot(axis: int, deg: np.ndarray) -> np.ndarray:
    """(T,) degrees -> (T, 3, 3) rotations about the x (0), y (1) or z (2) axis."""
    aa = np.zeros(deg.shape + (3,))
    aa[..., axis] = deg * _DEG
    return aa_to_mat(torch.from_numpy(aa)).numpy()


def _keyed(t: np.ndarray, starts: np.ndarray, keys: np.ndarray, values) -> np.ndarray:
    """Sum over strikes starting at ``starts`` of a piecewise-linear curve (keys s, values deg)."""
    out = np.zeros_like(t)
    for s in starts:
        out += np.interp(t - s, keys, np.asarray(values, float), left=0.0, right=0.0)
    return out


def _overlay(seq: SyntheticSequence, deltas: dict[int, list[tuple[int, np.ndarray]]]) -> SyntheticSequence:
    """Add deg (T,) to joint j's angle about ``axis`` for each (axis, deg) in deltas[j].

    The generator composes R = Rx(x) Rz(z) Ry(y): an x term is multiplied on the left, a y term
    on the right; z terms (right) are only used on joints without y (the shoulders). So the
    strikes stay inside the generator's joint-angle parameterisation: no rotation channel that
    is constant in the pretraining data varies here (a base model normalised on those data
    would see it as hundreds of standard deviations off).
    """
    rot = aa_to_mat(torch.from_numpy(seq.body_pose)).numpy()  # (T, 21, 3, 3), joints 1..21
    for j, terms in deltas.items():
        for axis, deg in terms:
            r = _rot(axis, deg)
            rot[:, j - 1] = r @ rot[:, j - 1] if axis == 0 else rot[:, j - 1] @ r
    seq.body_pose = mat_to_aa(torch.from_numpy(rot)).numpy()
    return seq


def _kicks(seq: SyntheticSequence, rng: np.random.Generator) -> SyntheticSequence:
    t = np.arange(seq.num_frames) / seq.fps
    starts = np.arange(0.5, t[-1] - 1.0, rng.uniform(1.3, 1.7))
    keys = np.array([0.0, 0.25, 0.45, 0.65, 1.0])
    hip = _keyed(t, starts, keys, [0, 60, 80, 60, 0])
    knee = _keyed(t, starts, keys, [0, 90, 10, 90, 0])
    arms = _keyed(t, starts, keys, [0, 25, 35, 25, 0])
    hip_j, knee_j = (R_HIP, R_KNEE) if rng.random() < 0.5 else (L_HIP, L_KNEE)
    return _overlay(seq, {hip_j: [(0, -hip)], knee_j: [(0, knee)], SPINE1: [(0, -0.12 * hip)],
                          L_SHOULDER: [(0, -arms)], R_SHOULDER: [(0, -arms)],
                          L_ELBOW: [(1, -1.5 * arms)], R_ELBOW: [(1, 1.5 * arms)]})


def _punches(seq: SyntheticSequence, rng: np.random.Generator) -> SyntheticSequence:
    t = np.arange(seq.num_frames) / seq.fps
    guard = np.clip(t / 0.4, 0.0, 1.0)  # fists come up over the first 0.4 s and stay up
    starts = np.arange(0.5, t[-1] - 0.6, rng.uniform(0.55, 0.75))
    left, right = starts[0::2], starts[1::2]
    if rng.random() < 0.5:
        left, right = right, left
    keys = np.array([0.0, 0.18, 0.45])
    reach_l, reach_r = _keyed(t, left, keys, [0, 1, 0]), _keyed(t, right, keys, [0, 1, 0])
    deltas = {}
    for shoulder, elbow, reach, sign in ((L_SHOULDER, L_ELBOW, reach_l, -1.0), (R_SHOULDER, R_ELBOW, reach_r, 1.0)):
        flex = 45.0 * guard + 40.0 * reach  # shoulder flexion (deg): guard 45, punch 85
        bend = 110.0 * guard - 105.0 * reach  # elbow flexion: guard 110, punch 5
        deltas[shoulder] = [(0, -flex), (2, sign * -30.0 * reach)]  # flex forward, raise towards horizontal
        deltas[elbow] = [(1, sign * bend)]
    twist = 12.0 * (reach_r - reach_l)  # the trunk turns into the punch
    deltas.update({SPINE1: [(1, 0.4 * twist)], SPINE2: [(1, 0.3 * twist)], SPINE3: [(1, 0.3 * twist)]})
    return _overlay(seq, deltas)


def _crop(seq: SyntheticSequence, kinds: tuple[str, ...]) -> SyntheticSequence:
    """Frames from the first to the last planned segment of ``kinds``, MARGIN seconds inside."""
    segs = [s for s in seq.segments if s.type in kinds]
    a = int(round((segs[0].start + (0.0 if segs[0].start == 0 else MARGIN)) * seq.fps))
    b = int(round((segs[-1].end - MARGIN) * seq.fps))
    return SyntheticSequence(kind=seq.kind, fps=seq.fps, betas=seq.betas, transl=seq.transl[a:b].copy(),
                             root_orient=seq.root_orient[a:b].copy(), body_pose=seq.body_pose[a:b].copy(),
                             segments=[])


def generate_action_clip(label: str, seconds: float, betas: np.ndarray, rng: np.random.Generator,
                         body: BodyModel, style_rng: np.random.Generator, cache: dict) -> SyntheticSequence:
    """One labelled clip (see the module docstring), Y-up, 30 fps."""
    if label not in ACTIONS:
        raise ValueError(f"unknown synthetic action {label!r}; known: {', '.join(ACTIONS)}")
    base_kind = {"kick": "idle", "punch": "idle"}.get(label, label)
    seq = generate_sequence(base_kind, seconds, FPS, betas, rng, body=body, style_rng=style_rng, _cache=cache)
    seq = _crop(seq, ("idle",) if base_kind == "idle" else (label,))
    if label == "kick":
        seq = _kicks(seq, rng)
    elif label == "punch":
        seq = _punches(seq, rng)
    seq.kind = label
    return seq


def generate_action_dataset(out_dir: str | Path, profile: str | ActionProfile = "cpu", seed: int = 0,
                            body: BodyModel | None = None) -> dict:
    """Write the labelled synthetic clips under ``out_dir`` (replaced atomically); return the manifest."""
    if isinstance(profile, str):
        if profile not in PROFILES:
            raise ValueError(f"unknown action data profile {profile!r}; known: {', '.join(PROFILES)}")
        profile = PROFILES[profile]
    body = body if body is not None else MannequinBody()
    subjects = [sample_betas(np.random.default_rng(np.random.SeedSequence([seed, 2_000_000 + k])))
                for k in range(profile.subjects)]
    cache, files = {}, []
    with atomic_path(out_dir) as tmp:
        tmp.mkdir()
        for li, label in enumerate(ACTIONS):
            for i in range(profile.clips_per_label):
                subj = i % len(subjects)
                rng = np.random.default_rng(np.random.SeedSequence([seed, 3_000_000 + li, i]))
                style_rng = np.random.default_rng(np.random.SeedSequence([seed, 2_000_000 + subj, 7]))
                seq = generate_action_clip(label, profile.seconds, subjects[subj], rng, body, style_rng, cache)
                rel = Path(label) / f"{label}_{i:02d}.npz"
                (tmp / label).mkdir(exist_ok=True)
                np.savez_compressed(tmp / rel, **amass_arrays(seq, body))
                files.append({"path": rel.as_posix(), "label": label, "subject": f"subject_{subj + 1:02d}",
                              "frames": seq.num_frames, "seconds": seq.num_frames / FPS})
        manifest = {"generator": "primal.data.synthetic_actions", "synthetic": True,
                    "note": "procedural labelled clips so adaptation runs anywhere; not motion capture",
                    "seed": int(seed), "labels": list(ACTIONS), "fps": FPS, "num_files": len(files),
                    "total_seconds": float(sum(f["seconds"] for f in files)), "files": files}
        (tmp / MANIFEST_NAME).write_text(json.dumps(manifest, indent=1) + "\n")
    return manifest
