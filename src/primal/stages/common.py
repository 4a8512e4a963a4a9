"""Glue shared by the stages: config <-> library objects, tracking, paths."""
from __future__ import annotations

import os
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
os.environ.setdefault("DVC_NO_ANALYTICS", "1")

from primal import tracking  # noqa: E402  (after the telemetry defaults)
from primal.body.models import make_body  # noqa: E402
from primal.io_utils import write_text  # noqa: E402


def body_from_cfg(cfg: DictConfig):
    """The body model the config names."""
    return make_body(cfg.body.kind, cfg.body.model_path, cfg.body.num_betas)


def joint_map_from_cfg(cfg: DictConfig) -> tuple[str, ...] | None:
    """The BVH joint map ``bvh.joint_map`` names (:func:`primal.data.bvh.read_joint_map`), or None."""
    from primal.data.bvh import read_joint_map

    path = (cfg.get("bvh") or {}).get("joint_map")
    return read_joint_map(path) if path else None


def resolved(cfg: DictConfig) -> dict:
    """The resolved config as plain containers (hydra's own node dropped)."""
    return OmegaConf.to_container(cfg, resolve=True)


def save_config(cfg: DictConfig, path: str | Path) -> None:
    """Write the resolved config next to a stage's outputs."""
    write_text(path, OmegaConf.to_yaml(cfg, resolve=True))


def relative(path: str | Path, root: Path) -> str:
    """``path`` relative to the repository root when it lies inside it (reports name files portably)."""
    p = Path(path)
    return str(p.relative_to(root)) if p.is_absolute() and p.is_relative_to(root) else str(path)


def beside_pipeline(cfg: DictConfig, inputs: tuple[str, ...], outputs: tuple[str, ...]) -> None:
    """A by-hand run (outside ``dvc repro``, which sets ``DVC_STAGE``) that changes any of a stage's data
    or output settings (dotted keys) writes each output the user did not set under its Hydra run
    directory, never over the stage's DVC outputs; ``cfg`` is changed in place. A by-hand run with the
    stage's own settings writes what the stage writes (docs/pipeline.md#by-hand-runs)."""
    from hydra.core.hydra_config import HydraConfig

    if os.environ.get("DVC_STAGE") or not HydraConfig.initialized():
        return
    hc = HydraConfig.get()
    given = {o.split("=", 1)[0].lstrip("+~") for o in hc.overrides.task}
    changed = sorted(given & {*inputs, *outputs})
    if not changed:
        return
    run_dir = Path(hc.runtime.output_dir).resolve()
    moved = [k for k in outputs if k not in given]
    for key in moved:
        OmegaConf.update(cfg, key, str(run_dir / str(OmegaConf.select(cfg, key))))
    if moved:
        print(f"by hand with {', '.join(changed)} changed: {', '.join(moved)} written under {run_dir} "
              "(the pipeline's outputs stay as they are)", flush=True)


def parent_run_id() -> str | None:
    """In a Hydra multirun, the sweep's parent MLflow run (written by the sweep callback)."""
    try:
        from hydra.core.hydra_config import HydraConfig

        hc = HydraConfig.get()
        marker = Path(hc.sweep.dir) / "mlflow_parent_run_id"
        return marker.read_text().strip() if hc.mode.name == "MULTIRUN" and marker.exists() else None
    except Exception:
        return None


def tracked(cfg: DictConfig, stage: str, **tags):
    """An MLflow run for a stage, named after the experiment and stage, with the resolved config."""
    name = f"{cfg.experiment}/{stage}"
    return tracking.tracked_run(cfg.tracking.uri, cfg.experiment, name, params=resolved(cfg),
                                tags={"primal.stage": stage, "primal.profile": cfg.profile_name, **tags},
                                parent_run_id=parent_run_id(), enabled=cfg.tracking.enabled)
