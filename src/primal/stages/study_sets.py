"""DVC stages `videos@<protocol>` (realism | impulses): the perceptual-study sets (docs/study.md).

    python pipelines/videos.py profile=cpu study.protocol=realism
    python pipelines/videos.py profile=cpu study.protocol=impulses

For each baseline of ``study.baselines``, pairs of ``study.ours`` and that baseline rolled out from
the same initial state, betas and seed, drawn from the evaluation protocol's initial states
(Tab. 1 / Tab. 2, conf/eval), rendered side by side with neutral labels A / B into
``<study.out_dir>/<protocol>/`` (videos, manifest.json, manifest.js, the study page) and the key
into ``<study.key_dir>/<protocol>.json``. Sizes: ``study.realism`` / ``study.impulses`` / ``study.render`` (the profile's).
"""
from __future__ import annotations

import importlib
import time
from pathlib import Path
from types import SimpleNamespace

import torch
from omegaconf import DictConfig, OmegaConf

from primal.data.store import MotionStore
from primal.eval.protocols import load_models, select_initial_states
from primal.report.tables import data_label
from primal.rollout.factory import torch_device
from primal.rollout.impulses import load_impulses
from primal.stages.common import relative, tracked
from primal.stages.evaluation import settings_from_cfg
from primal.study.motions import study_pairs
from primal.study.sets import build_study_set

STUDY_PROTOCOLS = ("realism", "impulses")


def renderer(cfg: DictConfig):
    """The pair renderer ``study.renderer`` ('module:function') and its settings (the module's
    ``RenderSettings`` when it has one)."""
    module, _, func = str(cfg.study.renderer).partition(":")
    mod = importlib.import_module(module)
    if not callable(getattr(mod, func, None)):
        raise ImportError(f"study.renderer={cfg.study.renderer}: {module} has no function {func!r} "
                          f"(install the renderer: pip install -e '.[render]')")
    values = OmegaConf.to_container(cfg.study.render, resolve=True)
    make = getattr(mod, "RenderSettings", None)
    return getattr(mod, func), (make(**values) if make else SimpleNamespace(**values))


def run(cfg: DictConfig, root: Path) -> None:
    """Stage ``videos@<study.protocol>``: one study set and its key."""
    s, e = cfg.study, cfg.eval
    protocol = str(s.protocol)
    if protocol not in STUDY_PROTOCOLS:
        raise ValueError(f"study.protocol must be one of {', '.join(STUDY_PROTOCOLS)}, got {protocol!r}")
    baselines = [str(b) for b in s.baselines]
    bad = [b for b in baselines if b not in e.models or b == s.ours]
    if bad or not baselines:
        raise ValueError(f"study.baselines {baselines}: each must be one of eval.models {list(e.models)} "
                         f"other than study.ours={s.ours!r}")
    size = cfg.study
    torch_device(str(e.device))
    torch.manual_seed(int(e.seed))
    settings = settings_from_cfg(cfg, protocol)
    states = select_initial_states(MotionStore(root / e.store_dir / "test"), settings.subsets, settings.chunk,
                                   settings.seed, settings.selection)
    models, _ = load_models([str(s.ours), *baselines], root / e.model_dir, str(e.device), e.num_steps,
                            OmegaConf.to_container(e.model_num_steps), e.spacing, e.ema,
                            OmegaConf.to_container(e.rollout_overrides), skip_missing=False, runtime=str(e.runtime))
    impulses = load_impulses(root / e.impulses.file) if protocol == "impulses" else None
    num_frames = int(size[protocol].num_frames or settings.num_frames)
    count = int(size[protocol].pairs_per_baseline if protocol == "realism" else size[protocol].pairs_per_impulse)
    render, render_settings = renderer(cfg)

    info = {"profile": cfg.profile_name, "data": data_label(root / e.data_report), "runtime": str(e.runtime),
            "num_frames": num_frames,
            "initial_states": {"subsets": dict(settings.subsets), "chunk_frames": settings.chunk,
                               "selection": settings.selection},
            **({"impulses": list(settings.impulse_names)} if protocol == "impulses" else {})}
    with tracked(cfg, f"videos/{protocol}", protocol=protocol) as run:
        t0 = time.perf_counter()
        pairs = study_pairs(models[0], models[1:], states, settings, count, num_frames, impulses)
        t1 = time.perf_counter()
        key = build_study_set(pairs, root / s.out_dir / protocol, root / s.key_dir / f"{protocol}.json", protocol,
                              str(s.ours), int(s.seed), render, render_settings, info,
                              {"models": {m.name: {"checkpoint": relative(m.checkpoint, root), "num_steps": m.num_steps}
                                          for m in models}})
        t2 = time.perf_counter()
        run.log_metrics({"pairs": len(pairs), "rollout_s": t1 - t0, "render_s": t2 - t1,
                         "pair_frames_per_s": len(pairs) * num_frames / max(t2 - t1, 1e-9)})
        run.set_tags({"manifest_sha256": key["manifest_sha256"]})
    print(f"study set {protocol}: {len(pairs)} pairs of {num_frames} frames ({len(baselines)} baselines) in "
          f"{s.out_dir}/{protocol}/ (key {s.key_dir}/{protocol}.json, manifest sha256 {key['manifest_sha256'][:12]}); "
          f"rollouts {t1 - t0:.1f} s, rendering {t2 - t1:.1f} s ({len(pairs) * num_frames / max(t2 - t1, 1e-9):.1f} "
          f"pair frames/s)")
