"""Initial states: chunks of real motion that rollouts start from and are compared with.

One loader for every consumer: the evaluation protocols draw many chunks from the test split
(:func:`select_initial_states`), ``primal generate``, the demo and the studies take one chunk of a
stored sequence (:func:`initial_state_from_store`) or of any readable motion file
(:func:`initial_state_from_file`). All of them are :class:`InitialStates`: params, FK joints and
the motion's own betas (padded / cut to ``NUM_BETAS``) at 30 fps.
"""
from __future__ import annotations

import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from primal.body.rotations import aa_to_mat
from primal.body.skeleton import NUM_BETAS
from primal.data.loading import load_motion
from primal.data.clip import Motion
from primal.data.store import MotionStore
from primal.motion.layout import FPS


class InitialStateError(ValueError):
    """An initial state that cannot be taken; ``what`` is ``"start"`` or ``"index"``, the bad argument."""

    def __init__(self, message: str, what: str) -> None:
        super().__init__(message)
        self.what = what


@dataclass
class InitialStates:
    """N real chunks of the test split: params, FK joints and own betas, plus where they came from."""

    transl: np.ndarray          # (N, L, 3) world, Y-up
    pose: np.ndarray            # (N, L, 22, 3) axis-angle (root, then 21 body joints)
    joints: np.ndarray          # (N, L, 22, 3) FK joints of those params
    betas: np.ndarray           # (N, 16) the sequences' own betas (ground-truth rows)
    subsets: list[str]
    names: list[str]
    starts: list[int]
    chunk_frames: int
    counts: dict[str, dict[str, int]]

    def __len__(self) -> int:
        return len(self.names)

    def init_frames(self, frames: int, device: str | torch.device = "cpu") -> tuple[torch.Tensor, torch.Tensor]:
        """The first ``frames`` frames of every chunk: transl (N, H, 3), rotmats (N, H, 22, 3, 3)."""
        if frames > self.chunk_frames:
            raise ValueError(f"a generator needs {frames} initial frames, but chunks have {self.chunk_frames}")
        transl = torch.from_numpy(np.ascontiguousarray(self.transl[:, :frames])).float().to(device)
        rot = aa_to_mat(torch.from_numpy(np.ascontiguousarray(self.pose[:, :frames])).float()).to(device)
        return transl, rot

    def describe(self, i: int = 0) -> str:
        """Where state ``i`` comes from: ``<name> frames <first>-<last>``."""
        return f"{self.names[i]} frames {self.starts[i]}-{self.starts[i] + self.chunk_frames - 1}"


def _chunk_starts(length: int, chunk: int) -> range:
    return range(0, length - chunk + 1, chunk)


def select_initial_states(store: MotionStore, subsets: Mapping[str, int], chunk_frames: int, seed: int = 0,
                          selection: str = "random") -> InitialStates:
    """Initial states from non-overlapping chunks of ``chunk_frames`` frames per test subset.

    ``subsets``: {subset: count}, in the order the states are returned. A subset with fewer chunks
    than asked gives all it has (recorded in ``counts``); ``selection='random'`` draws ``count``
    chunks without replacement with a generator seeded by (seed, subset name), ``'first'`` takes
    the first ones in store order. Raises ``ValueError`` when no subset yields any chunk."""
    if chunk_frames < 2:
        raise ValueError(f"chunk_frames must be >= 2, got {chunk_frames}")
    store_subsets = list(store.meta["subsets"])
    lengths = store.lengths
    picks: list[tuple[str, int, int]] = []
    counts: dict[str, dict[str, int]] = {}
    for subset, want in subsets.items():
        want = int(want)
        chunks = [(i, s) for i, sub in enumerate(store_subsets) if sub == subset
                  for s in _chunk_starts(int(lengths[i]), chunk_frames)]
        if want >= len(chunks):
            chosen = chunks
        elif selection == "first":
            chosen = chunks[:want]
        else:
            rng = np.random.default_rng([int(seed), zlib.crc32(subset.encode())])
            chosen = [chunks[k] for k in np.sort(rng.choice(len(chunks), size=want, replace=False))]
        counts[subset] = {"requested": want, "available": len(chunks), "selected": len(chosen)}
        picks.extend((subset, i, s) for i, s in chosen)
    if not picks:
        raise ValueError(f"{store.root}: no chunk of {chunk_frames} frames in subsets {list(subsets)} "
                         f"(the split holds {sorted(set(store_subsets))}; shorten chunk_frames or add data)")
    off = store.offsets
    take = lambda arr, i, s: np.asarray(arr[int(off[i]) + s: int(off[i]) + s + chunk_frames])  # noqa: E731
    return InitialStates(
        transl=np.stack([take(store.transl, i, s) for _, i, s in picks]).astype(np.float32),
        pose=np.stack([take(store.pose, i, s) for _, i, s in picks]).astype(np.float32),
        joints=np.stack([take(store.joints, i, s) for _, i, s in picks]).astype(np.float32),
        betas=np.stack([np.asarray(store.betas[i]) for _, i, _ in picks]).astype(np.float32),
        subsets=[sub for sub, _, _ in picks], names=[store.meta["names"][i] for _, i, _ in picks],
        starts=[int(s) for _, _, s in picks], chunk_frames=int(chunk_frames), counts=counts)


def _padded_betas(betas) -> np.ndarray:
    b = np.zeros(NUM_BETAS, np.float32)
    src = np.asarray(betas, np.float32).reshape(-1)[:NUM_BETAS]
    b[: src.size] = src
    return b


def _chunks(name: str, transl, pose, joints, betas, starts, frames: int, length: int) -> InitialStates:
    """Chunks of ``frames`` frames from each of ``starts`` of one sequence (of ``length`` frames)."""
    for start in starts:
        if not isinstance(start, int) or isinstance(start, bool) or start < 0:
            raise InitialStateError(f"{name}: the start frame must be a non-negative integer, got {start!r}", "start")
        if start + frames > length:
            raise InitialStateError(f"{name}: an initial state from frame {start} needs frames "
                                    f"{start}..{start + frames - 1}, but it has {length} frames at {FPS:g} fps", "start")
    take = lambda a: np.stack([np.array(a[s:s + frames], np.float32) for s in starts])  # noqa: E731
    n = len(starts)
    return InitialStates(transl=take(transl), pose=take(pose), joints=take(joints),
                         betas=np.repeat(_padded_betas(betas)[None], n, 0), subsets=[""] * n, names=[name] * n,
                         starts=list(starts), chunk_frames=frames, counts={})


def initial_state_from_store(store: MotionStore, index: int, start: int, frames: int) -> InitialStates:
    """Frames ``start .. start + frames - 1`` of stored sequence ``index``; named ``<root>[<i>] (<name>)``."""
    if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < len(store):
        raise InitialStateError(f"{store.root}: no sequence {index!r} (it has {len(store)}: 0..{len(store) - 1})", "index")
    seq = store.sequence(index)
    return _chunks(f"{store.root}[{index}] ({seq['name']})", seq["transl"], seq["pose"], seq["joints"],
                   seq["betas"], [start], frames, len(seq["transl"]))


def initial_state_from_motion(motion: Motion, body: Any, start: int | Sequence[int], frames: int,
                              name: str = "") -> InitialStates:
    """Frames ``start .. start + frames - 1`` of a 30 fps :class:`~primal.data.clip.Motion` (joints by
    FK, once for the clip); ``start`` may be a list of starts: one chunk each."""
    from primal.data.prepare import fk_joints

    starts = [start] if isinstance(start, int) and not isinstance(start, bool) else list(start)
    pose = np.concatenate([motion.root_orient[:, None], motion.body_pose], 1)
    return _chunks(name or motion.source, motion.transl, pose, fk_joints(body, motion), motion.betas, starts,
                   frames, motion.num_frames)


def initial_state_from_file(path: str | Path, body: Any, start: int, frames: int,
                            joint_map: Sequence[str] | None = None) -> InitialStates:
    """Frames ``start ..`` of any readable motion file, resampled to 30 fps (``MotionFileError`` if
    unusable); ``joint_map``: how a BVH skeleton maps onto SMPL-X (:func:`primal.data.bvh.read_joint_map`)."""
    motion = load_motion(path, body, fps=FPS, joint_map=joint_map)
    return initial_state_from_motion(motion, body, start, frames, str(path))
