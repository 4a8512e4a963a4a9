"""The one context of a diagnostic run: what every diagnostic takes from the config, made once.

:func:`make_context` seeds torch, checks the device, builds the metric config (``eval.metrics``
plus a diagnostic's own overrides), reads the data label, selects the initial states (test split)
and draws their betas, and when asked builds the pose distance (ARD) and loads the models, in that
order. Everything a diagnostic needs beyond its own settings comes from here.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf

from primal.data.initial_states import InitialStates, select_initial_states
from primal.data.store import MotionStore
from primal.eval.metrics import MetricConfig
from primal.eval.protocols import EvalModel, build_pose_distance, load_models, random_betas
from primal.report.tables import NOT_PAPER, data_label
from primal.rollout.factory import torch_device
from primal.stages.common import relative


def not_paper(data: str) -> list[str]:
    """The NOT-a-reproduction note of a table, unless its data are AMASS."""
    return [NOT_PAPER] if "amass" not in data.lower() or "not amass" in data.lower() else []


@dataclass
class Context:
    """A diagnostic run's shared inputs (:func:`make_context`)."""

    cfg: DictConfig
    root: Path                       # the repository root: relative config paths resolve against it
    device: str
    seed: int
    profile: str
    metric_cfg: MetricConfig
    data: str                        # the data report's label (captions)
    states: InitialStates | None = None   # test-split initial states (None: the diagnostic takes none)
    betas: torch.Tensor | None = None     # (N, num_betas) random betas, one draw per initial state
    pose_distance: Any = None
    models: list[EvalModel] = field(default_factory=list)
    _stores: dict[str, MotionStore] = field(default_factory=dict, repr=False)

    @property
    def notes(self) -> list[str]:
        """The notes of every table of this run (:func:`not_paper`)."""
        return not_paper(self.data)

    def store(self, split: str) -> MotionStore:
        """The prepared store's ``split`` (train | test), opened once."""
        if split not in self._stores:
            self._stores[split] = MotionStore(self.root / self.cfg.eval.store_dir / split)
        return self._stores[split]

    @property
    def runtime(self) -> str:
        """What runs the denoisers (``eval.runtime``: torch | onnx | onnx-int8)."""
        return str(self.cfg.eval.runtime)

    @property
    def setting(self) -> str:
        """The profile and the runtime, as a caption's ``Profile: ...`` part names them."""
        return f"{self.profile}; runtime: {self.runtime}"

    def relative(self, path: str | Path) -> str:
        """``path`` relative to the repository root when inside it (reports name files portably)."""
        return relative(path, self.root)

    def load_models(self, names: Sequence[str], num_steps) -> list[EvalModel]:
        """The generators of ``names`` (``eval.model_dir``, ``eval.spacing``, ``eval.ema``, ``eval.runtime``) at K = ``num_steps``;
        a missing checkpoint is an error."""
        e = self.cfg.eval
        models, _ = load_models(list(names), self.root / e.model_dir, self.device, num_steps,
                                spacing=e.spacing, ema=e.ema, skip_missing=False, runtime=self.runtime)
        return models


def make_context(cfg: DictConfig, root: Path, subsets: Mapping[str, int] | None = None, chunk_frames: int | None = None,
                 *, num_betas: int | None = None, metrics: Mapping[str, Any] | None = None,
                 pose_distance: bool = False, models: Sequence[str] = (), num_steps=None) -> Context:
    """The context of one diagnostic run from ``cfg.eval``: initial states of ``subsets`` in chunks of
    ``chunk_frames`` (none without ``subsets``) with betas of ``num_betas`` (default ``eval.num_betas``),
    the metric config with ``metrics`` overriding ``eval.metrics``, the ARD pose distance when
    ``pose_distance``, and ``models`` loaded at K = ``num_steps``."""
    e = cfg.eval
    device = str(e.device)
    torch_device(device)
    torch.manual_seed(int(e.seed))
    metric_cfg = MetricConfig(**{**OmegaConf.to_container(e.metrics, resolve=True), **dict(metrics or {})})
    ctx = Context(cfg=cfg, root=Path(root), device=device, seed=int(e.seed), profile=str(cfg.profile_name),
                  metric_cfg=metric_cfg, data=data_label(Path(root) / e.data_report))
    if subsets is not None:
        ctx.states = select_initial_states(ctx.store("test"), subsets, int(chunk_frames), ctx.seed, e.selection)
        ctx.betas = random_betas(len(ctx.states), int(num_betas if num_betas is not None else e.num_betas),
                                 float(e.betas_std), ctx.seed)
    if pose_distance:
        a = e.ard
        ctx.pose_distance = build_pose_distance(ctx.store("train"), a.kind, a.max_poses, ctx.seed, a.joint_reduce,
                                                a.candidates, a.nrdf_path, device)
    if models:
        ctx.models = ctx.load_models(models, num_steps)
    return ctx
