"""Rollout fidelity measures (primal.diagnostics.measures) and the velocity-aware inertialization."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from primal.diagnostics.measures import (fidelity_stats, joint_angles_deg, meets_targets, pace_by_seed, pace_outcomes,
                                         seed_parts, segment_transitions, skating_breakdown, still_seed_frames,
                                         summarize_fidelity, unseen_joints, window_key)
from primal.rollout.postprocess import inertialize


def walk(frames: int, speed: float, wobble: float = 0.0) -> np.ndarray:
    """(1, T, 22, 3): every joint moves along +z at ``speed`` m/s; ``wobble`` adds a 1 cm, 5 Hz shake."""
    t = np.arange(frames) / 30.0
    j = np.zeros((1, frames, 22, 3))
    j[..., 2] = (speed * t)[None, :, None]
    j[..., 1] = 0.5
    j[..., 0] += wobble * 0.01 * np.sin(2 * math.pi * 5 * t)[None, :, None]
    return j


def test_speed_windows_and_zero_jitter_for_uniform_motion():
    s = fidelity_stats(walk(240, 1.2))
    assert s[window_key((0.0, 2.0))][0] == pytest.approx(1.2)
    assert s[window_key((6.0, 8.0))][0] == pytest.approx(1.2)
    assert s["jitter_pelvis"][0] == pytest.approx(0.0, abs=1e-9)
    assert s["stopped"][0] == 0.0


def test_jitter_grows_with_a_shake_and_breaks_remove_seams():
    calm, shaky = fidelity_stats(walk(240, 1.0)), fidelity_stats(walk(240, 1.0, wobble=1.0))
    assert shaky["jitter_feet"][0] > 5.0 > calm["jitter_feet"][0]
    jumpy = walk(240, 1.0)
    for k in range(14, 240, 14):
        jumpy[:, k:, :, 2] += 0.3  # a 30 cm jump at every seam
    assert fidelity_stats(jumpy)["jitter_pelvis"][0] > 10
    assert fidelity_stats(jumpy)["peak_speed"][0] == pytest.approx(0.3 * 30 + 1.0)  # m/s at the seam
    assert summarize_fidelity(fidelity_stats(np.concatenate([walk(240, 1.0), jumpy])))["peak_speed_max"] > 9
    cut = fidelity_stats(jumpy, breaks=range(0, 240, 14))
    assert cut["jitter_pelvis"][0] == pytest.approx(0.0, abs=1e-9)
    assert cut[window_key((6.0, 8.0))][0] == pytest.approx(1.0)


def test_short_motions_give_nan_windows_counted_as_non_finite():
    s = fidelity_stats(walk(60, 1.0))
    assert np.isnan(s[window_key((6.0, 8.0))][0])
    summary = summarize_fidelity(s)
    assert summary["non_finite"] == 1 and summary[window_key((6.0, 8.0))] is None


def test_targets_against_a_reference():
    ref = summarize_fidelity(fidelity_stats(walk(240, 1.2, wobble=1.0)))
    slow = summarize_fidelity(fidelity_stats(walk(240, 0.5, wobble=1.0)), ref)
    same = summarize_fidelity(fidelity_stats(walk(240, 1.2, wobble=1.0)), ref)
    assert slow["speed_ratio"] == pytest.approx(0.5 / 1.2, rel=0.15)
    assert meets_targets(slow, ref)["speed"] is False
    assert meets_targets(same, ref) == {"speed": True, "jitter": True, "asr": True}


def test_velocity_aware_inertialization_matches_the_arrival_rate():
    g = torch.Generator().manual_seed(0)
    x = torch.randn(4, 15, 267, generator=g).cumsum(1) * 0.01
    seed = torch.randn(4, 267, generator=g) * 0.01
    rate = torch.randn(4, 267, generator=g) * 0.01
    plain, aware = inertialize(x, seed), inertialize(x, seed, seed_rate=rate)
    torch.testing.assert_close(aware[:, 0], seed)
    err = lambda y: ((y[:, 1] - y[:, 0]) - rate).abs().mean()  # noqa: E731
    assert err(aware) < 0.4 * err(plain)  # (exact in continuous time; one frame of discretisation)
    torch.testing.assert_close(aware[:, -1], x[:, -1], atol=0.02, rtol=0)  # the correction has faded


def test_pace_outcomes_split_continuations_into_stopped_at_pace_and_runaway():
    out = pace_outcomes(np.array([0.05, 0.1, 0.9, 1.1, 1.4, 3.5, np.nan]), clip_speed=1.0)
    assert out == {"stopped": pytest.approx(2 / 6), "at_pace": pytest.approx(3 / 6), "runs_away": pytest.approx(1 / 6)}
    assert all(math.isnan(v) for v in pace_outcomes(np.array([np.nan]), 1.0).values())


def test_unseen_joints_are_those_rotating_beyond_the_training_range_in_most_frames():
    training = np.zeros((50, 22, 3))
    training[:, 4, 0] = np.radians(np.linspace(0, 60, 50))  # left knee up to 60 deg; everything else still
    top = joint_angles_deg(training).max(0)
    assert top.shape == (21,) and top[3] == pytest.approx(60.0)  # index 3 = joint 4 (the pelvis is not a body joint)
    clip = np.zeros((10, 22, 3))
    clip[:, 4, 0] = np.radians(50.0)      # within the knee's range
    clip[:, 9, 1] = np.radians(20.0)      # spine3 bent: never seen
    clip[:3, 20, 2] = np.radians(30.0)    # left wrist in 3 of 10 frames only
    clip[:, 0, 1] = np.radians(170.0)     # the root's heading is not a body pose
    assert unseen_joints(clip, top) == ["spine3"]
    assert unseen_joints(clip, top, share=0.2) == ["spine3", "left_wrist"]


def test_skating_breakdown_locates_a_slide_by_speed_band_and_segment_position():
    j = walk(29, 0.0)
    j[..., 1] = 0.01                              # every joint (feet included) on the floor
    slide = np.zeros(29)
    slide[15:22] = 0.4 / 30 * np.arange(1, 8)     # frames 15..21 glide at 0.4 m/s, feet down
    slide[22:] = slide[21]
    j[..., 2] += slide[None, :, None]
    out = skating_breakdown(j, frames_per_segment=14)
    band = {(r["low"], r["high"]): r for r in out["speed"]}
    assert band[(0.3, 0.6)]["rate"] == pytest.approx(1.0) and band[(0.3, 0.6)]["share"] == pytest.approx(1.0)
    assert band[(0.0, 0.1)]["rate"] == 0.0
    assert sum(r["frames"] for r in out["speed"]) == pytest.approx(1.0)
    pos = {r["position"]: r for r in out["position"]}
    assert [p for p, r in pos.items() if r["rate"]] == [1, 2, 3, 4, 5, 6, 7]  # the steps into frames 15..21
    assert "position" not in skating_breakdown(j)


def stand_then_walk(windows: list[bool], speed: float = 1.0) -> np.ndarray:
    """(1, 14 w + 1, 22, 3): per 14-frame window, standing (False) or walking at ``speed`` (True)."""
    v = np.repeat([speed if w else 0.0 for w in windows], 14) / 30.0
    j = walk(len(v) + 1, 0.0)
    j[..., 2] += np.concatenate([[0.0], np.cumsum(v)])[None, :, None]
    return j


def test_segment_transitions_count_starts_and_stops_per_window():
    # stand stand walk walk walk stand: 2 standing windows followed (1 start), 3 walking (1 stop)
    out = segment_transitions(stand_then_walk([False, False, True, True, True, False]))
    assert (out["standing"], out["moving"]) == (2, 3)
    assert out["start"] == pytest.approx(0.5) and out["stop"] == pytest.approx(1 / 3)
    assert out["moving_share"] == pytest.approx(0.5 / (0.5 + 1 / 3))
    # sequences of different lengths pool their windows; a model that never restarts ends standing
    never = segment_transitions([stand_then_walk([True, False, False, False])[0], stand_then_walk([False] * 3)[0]])
    assert never["start"] == 0.0 and never["stop"] == 1.0 and never["moving_share"] == 0.0
    assert segment_transitions(stand_then_walk([True, True]))["start"] is None  # nothing stood: no estimate


def test_still_seed_frames_are_still_moments_with_what_the_data_did_next():
    v = np.r_[np.zeros(40), np.full(40, 1.2)]      # stands 40 frames, then walks
    found = still_seed_frames([v], stride=1)
    assert [f for _, f, _ in found] == list(range(15, 41))   # 14 still frames before, still at the seed
    assert found[0][2] == 0.0 and found[-1][2] == pytest.approx(1.2)  # the last ones start walking
    assert still_seed_frames([np.full(80, 1.2)]) == []


def test_pace_by_seed_splits_the_last_window_by_where_the_rollouts_start():
    # the data: a sequence's opening (stands 1 segment, then walks at 1.5 m/s), a stand elsewhere, a walk at 0.8 m/s
    data = np.concatenate([stand_then_walk([False] + [True] * 17, 1.5)[:, :241], walk(241, 0.0), walk(241, 0.8)])
    # the model: from the opening it only shuffles at 0.3 m/s, it stands too, the walk speeds up to 1.2 m/s
    model = np.concatenate([stand_then_walk([False] + [True] * 17, 0.3)[:, :241], walk(241, 0.0), walk(241, 1.2)])
    out = pace_by_seed(model, data, seed_parts(data, openings=[True, False, True]))
    assert [out[k]["seeds"] for k in ("all", "opening", "standing", "moving")] == [3, 1, 1, 1]
    assert out["opening"]["data"] == pytest.approx(1.5) and out["opening"]["model"] == pytest.approx(0.3)
    assert (out["opening"]["data_brisk"], out["opening"]["model_brisk"]) == (1.0, 0.0)   # never gets going
    assert out["standing"]["model"] == 0.0 and out["standing"]["ratio"] is None            # the data stands too
    assert out["moving"]["ratio"] == pytest.approx(1.5) and out["moving"]["data_brisk"] == 0.0
    assert out["all"]["ratio"] == pytest.approx((0.3 + 1.2) / (1.5 + 0.8))                 # the pooled pace
    assert seed_parts(data)["opening"].sum() == 0                                          # no openings given
    short = pace_by_seed(walk(100, 1.0), walk(100, 1.0), seed_parts(walk(100, 1.0)))["all"]  # ends before 6 s
    assert short["seeds"] == 1 and short["model"] is None
