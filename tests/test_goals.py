"""User goals -> guidance schedules: semantics, relative and absolute directions, bad goals."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from primal.rollout.goals import GoalError, guidance_schedule, yaw_deg, yaw_direction


def test_guidance_schedule_semantics():
    sched = guidance_schedule({"speed": 2.0, "direction": 90.0, "facing": None, "face_movement": True,
                               "schedule": [{"frame": 28, "speed": 0.5}, {"frame": 56, "direction": 180.0}]},
                              heading_deg=0.0)
    t0, t1, t2 = sched(0, 0), sched(2, 28), sched(4, 56)
    np.testing.assert_allclose(t0.velocity.numpy(), [2.0, 0.0, 0.0], atol=1e-6)  # 90 deg = +x
    np.testing.assert_allclose(t0.facing.numpy(), [1.0, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(t1.velocity.numpy(), [0.5, 0.0, 0.0], atol=1e-6)  # speed overridden only
    np.testing.assert_allclose(t2.velocity.numpy(), [0.0, 0.0, -2.0], atol=1e-6)  # last entry counts
    only_speed = guidance_schedule({"speed": 1.0}, heading_deg=-90.0)(0, 0)
    np.testing.assert_allclose(only_speed.velocity.numpy(), [-1.0, 0.0, 0.0], atol=1e-6)  # initial heading
    assert only_speed.facing is None
    assert guidance_schedule({"speed": None, "direction": None, "schedule": []}, 0.0) is None
    with pytest.raises(GoalError, match="schedule"):
        guidance_schedule({"schedule": [{"speed": 1.0}]}, 0.0)


def test_goal_turn_is_relative_to_the_initial_facing_and_direction_is_absolute():
    rel = guidance_schedule({"speed": 1.0, "turn": 90.0}, heading_deg=30.0)(0, 0)
    absolute = guidance_schedule({"speed": 1.0, "direction": 120.0}, heading_deg=30.0)(0, 0)
    torch.testing.assert_close(rel.velocity, yaw_direction(120.0))
    torch.testing.assert_close(rel.facing, absolute.facing)
    assert guidance_schedule({"speed": 1.0, "turn": 90.0, "mode": "projection"}, 0.0)(0, 0).mode == "projection"
    with pytest.raises(GoalError, match="exclusive"):
        guidance_schedule({"speed": 1.0, "turn": 90.0, "direction": 0.0}, 0.0)(0, 0)
    with pytest.raises(GoalError, match="goal.mode"):
        guidance_schedule({"speed": 1.0, "mode": "magic"}, 0.0)


def test_yaw_deg_inverts_yaw_direction():
    for deg in (-170.0, -90.0, 0.0, 45.0, 90.0, 179.0):
        d = yaw_direction(deg)
        assert abs(yaw_deg(d[0], d[2]) - deg) < 1e-5


def test_one_guidance_default_read_everywhere():
    from dataclasses import fields

    from primal.demo.controls import GoalWeights
    from primal.eval.protocols import CbgSettings
    from primal.rollout.goals import goal_guidance
    from primal.rollout.guidance import GuidanceTarget, ProjectionGuidance
    from primal.rollout.settings import GUIDANCE, GuidanceSettings

    assert GUIDANCE.mode == "projection"  # what the pipeline uses (conf/eval cbg, params.yaml demo)
    target = GuidanceTarget()
    assert all(getattr(target, f.name) == getattr(GUIDANCE, f.name) for f in fields(GuidanceSettings))
    cbg = CbgSettings(subsets={"SFU": 1}, num_frames=40)
    assert cbg.guidance == GUIDANCE and cbg.guidance_mode == GUIDANCE.mode and cbg.max_dv == GUIDANCE.max_dv
    assert GoalWeights() == GUIDANCE and goal_guidance({}) == GUIDANCE
    proj = ProjectionGuidance(torch.zeros(1, 3))
    assert proj.final == GUIDANCE.final and proj.max_turn == pytest.approx(np.radians(GUIDANCE.max_turn_deg))
    # a goal mapping's guidance keys, as their types; the rest of the goal is not guidance
    g = goal_guidance({"speed": 1.0, "mode": "gradient", "w_move": 10, "horizontal": 1})
    assert g == GuidanceSettings(mode="gradient", w_move=10.0, horizontal=True)
    assert isinstance(g.w_move, float) and g.horizontal is True
    t = guidance_schedule({"speed": 1.0, "max_turn_deg": 10.0}, 0.0)(0, 0)
    assert t.mode == GUIDANCE.mode and t.max_turn_deg == 10.0
    with pytest.raises(ValueError, match="guidance mode"):
        GuidanceSettings(mode="magic")
