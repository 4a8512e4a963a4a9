"""Trace figures (primal.report.figures.plot_traces): one panel per part or per goal speed."""
from __future__ import annotations

import numpy as np

import primal.report.figures as figures


def drawn(monkeypatch, tmp_path, curves, **kwargs):
    """The figure plot_traces draws (not saved)."""
    out = {}
    monkeypatch.setattr(figures, "_save", lambda fig, path: out.setdefault("fig", fig))
    figures.plot_traces(curves, "speed", tmp_path / "speed.png", **kwargs)
    return out["fig"]


def test_panels_draw_each_part_and_never_the_pooled_truth_in_its_place(monkeypatch, tmp_path):
    curves = {"ground_truth": {"speed": np.ones(30), "speed@a": np.zeros(30)},
              "model": {"speed": np.ones(30), "speed@a": np.ones(30), "speed@b": np.ones(30)}}
    fig = drawn(monkeypatch, tmp_path, curves, panels={"a": "from a", "b": "from b"})
    assert [ax.get_title() for ax in fig.axes] == ["from a", "from b"]
    assert [len(ax.lines) for ax in fig.axes] == [2, 1]   # the data has no part b: no line, not its pooled one


def test_goal_panels_share_the_unguided_truth_and_draw_the_goal(monkeypatch, tmp_path):
    curves = {"ground_truth": {"speed": np.ones(30)}, "model": {"speed@1": np.ones(30), "speed@2": np.ones(30)}}
    fig = drawn(monkeypatch, tmp_path, curves, goals=[1.0, 2.0])
    assert [ax.get_title() for ax in fig.axes] == ["goal speed 1 m/s", "goal speed 2 m/s"]
    assert [len(ax.lines) for ax in fig.axes] == [3, 3]   # truth, model, goal line
    assert len(drawn(monkeypatch, tmp_path, curves).axes) == 1   # no parts, no goals: one panel
