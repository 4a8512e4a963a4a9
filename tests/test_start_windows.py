"""Training windows that start moving and those of a steady slow walk, drawn more often (train.start_windows,
train.slow_walk_windows, primal.data.dataset.window_weights): which windows count, how often they are drawn,
and that the uniform default draws exactly the windows it always did."""
from __future__ import annotations

import numpy as np
import pytest

from primal.data.dataset import WindowDataset, window_weights
from primal.data.store import MotionStore, SequenceRecord, write_split

START = 60  # the frame where the sequence starts walking


def stand_then_walk(frames: int = 120, speed: float = 1.0, sequence: int = 0) -> SequenceRecord:
    """Still until frame START, then walking along +x at ``speed`` m/s (Y up); z names the frame
    (``sequence`` + frame x 1e-5 m: too slow to count as motion)."""
    x = np.where(np.arange(frames) < START, 0.0, (np.arange(frames) - START) * speed / 30.0)
    transl = np.stack([x, np.full(frames, 0.9), sequence + np.arange(frames) * 1e-5], 1)
    zeros = np.zeros((frames, 22, 3))
    return SequenceRecord("walk", "test", transl, zeros, zeros, np.zeros(10), 30.0)


@pytest.fixture()
def store(tmp_path):
    write_split(tmp_path / "train", [stand_then_walk(), stand_then_walk(90, sequence=1)])
    return MotionStore(tmp_path / "train")


def test_the_windows_that_start_moving_are_those_whose_past_stands_and_future_moves(store):
    w = window_weights(store, window=16, start=5.0, speed=0.2, frames=14)
    assert len(w) == (120 - 15) + (90 - 15)
    marked = np.flatnonzero(w[:105] == 5.0)  # first sequence: windows by their first frame
    # past steps (f-14 .. f-1) average below 0.2 m/s: f <= START + 2; own steps average >= 0.2 m/s: f >= START - 11
    assert marked.tolist() == list(range(START - 11, START + 3))
    assert set(np.unique(w)) == {1.0, 5.0}


def test_start_windows_are_drawn_factor_times_as_often(store):
    w = window_weights(store, 16, 4.0)
    ds = WindowDataset(store, 15, seed=0, weights=w)
    drawn = []
    for i in range(4000):
        z = float(ds[i]["transl"][0, 2])  # the window's first frame, named by z
        seq, frame = int(z), int(round((z - int(z)) / 1e-5))
        drawn.append(frame + (120 - 15) * seq)  # the window's index in store order
    on_start = np.mean(w[drawn] == 4.0)
    expected = 4.0 * (w == 4.0).sum() / w.sum()
    assert (w == 4.0).sum() / len(w) < 0.2 < expected  # rare among the windows, common among the draws
    assert abs(on_start - expected) < 0.04


def test_uniform_default_draws_the_windows_it_always_did(store):
    """Without weights, item i is the window numbered by the seeded integer draw of (seed, i), as before
    the option existed (so the pipeline's runs are unchanged)."""
    ds = WindowDataset(store, 15, seed=3)
    for i in range(50):
        k = int(np.random.default_rng((3, i)).integers((120 - 15) + (90 - 15)))
        seq, frame = (0, k) if k < 105 else (1, k - 105)
        assert np.array_equal(ds[i]["transl"], np.asarray(store.transl[store.offsets[seq] + frame:][:16]))
    with pytest.raises(ValueError, match="window weights for"):
        WindowDataset(store, 15, weights=np.ones(3))
    with pytest.raises(ValueError, match="must be positive"):
        window_weights(store, 16, 0.0)
    with pytest.raises(ValueError, match="slow_walk_windows must be positive"):
        window_weights(store, 16, slow_walk=-1.0)


def test_slow_walk_windows_are_those_of_a_steady_slow_pace_not_of_a_change_of_pace(tmp_path):
    frames = np.arange(120)
    steady = stand_then_walk(120, 0.6)
    steady.transl[:, 0] = frames * 0.6 / 30.0                   # 0.6 m/s throughout
    ramp = stand_then_walk(120, sequence=1)
    ramp.transl[:, 0] = 1.8 / 120 * frames ** 2 / 2 / 30.0       # from 0 to 1.8 m/s: through the slow paces, never steady
    write_split(tmp_path / "train", [steady, ramp])
    w = window_weights(MotionStore(tmp_path / "train"), 16, start=5.0, slow_walk=3.0)
    # every window with 14 steps before and 14 of its own: the 14 before average 0.6 m/s, the next within 15 %
    assert np.flatnonzero(w[:105] == 3.0).tolist() == list(range(14, 105))
    assert not (w[105:] == 3.0).any() and (w[105:] == 5.0).any()   # the ramp starts moving, it is no slow walk
    assert np.array_equal(window_weights(MotionStore(tmp_path / "train"), 16, start=5.0), np.where(w == 3.0, 1.0, w))


def test_speed_up_windows_are_those_that_speed_up_from_a_slow_walk(tmp_path):
    frames = np.arange(120)
    steady = stand_then_walk(120, 0.6)
    steady.transl[:, 0] = frames * 0.6 / 30.0                   # 0.6 m/s throughout: never speeds up
    ramp = stand_then_walk(120, sequence=1)
    ramp.transl[:, 0] = 1.8 / 120 * frames ** 2 / 2 / 30.0       # from 0 to 1.8 m/s, the speed at frame f: 1.8 f / 120
    write_split(tmp_path / "train", [steady, ramp])
    w = window_weights(MotionStore(tmp_path / "train"), 16, start=5.0, slow_walk=3.0, speed_up=2.0)
    marked = np.flatnonzero(w[105:] == 2.0)
    # the 14 steps before average 1.8 (f - 7) / 120 m/s and the window's own 1.8 (f + 7) / 120: at least 0.2 m/s
    # (f >= 21), below 0.9 m/s (f < 67) and 30 % faster ((f + 7) > 1.3 (f - 7): f < 53.7)
    assert marked.tolist() == list(range(21, 54))
    assert not (w[:105] == 2.0).any() and (w[105:] == 5.0).any() and (w[:105] == 3.0).any()
    with pytest.raises(ValueError, match="speed_up_windows must be positive"):
        window_weights(MotionStore(tmp_path / "train"), 16, speed_up=0.0)
