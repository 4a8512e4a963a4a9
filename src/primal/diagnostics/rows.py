"""The rows of the fidelity diagnostic: one change against the pipeline's model each, grouped by cause.

A row (a *spec*) is ``{group, setting, checkpoint, num_steps, spacing, ema, teacher, sampler,
overrides}`` (sampler: the temperature keys of :func:`~primal.rollout.factory.load_generator`;
overrides: :class:`~primal.rollout.generator.RolloutConfig` fields). :func:`settings` lists them from
``diagnostics.fidelity``; :func:`seeds_real` says which rows also seed from still moments of the
data (restarts) and from real clips (the real-seeds diagnostic).
"""
from __future__ import annotations

import json
from pathlib import Path

from omegaconf import DictConfig

from primal.diffusion.settings import SamplerSettings
from primal.rollout.factory import load_generator
from primal.stages.common import relative


def row(group: str, setting: str, checkpoint: Path, num_steps: int, *, spacing: str = SamplerSettings.spacing, ema: bool = True,
        teacher: bool = False, sampler: dict | None = None, **overrides) -> dict:
    """One row: ``checkpoint`` at K = ``num_steps``, with its spacing, weights, temperature and overrides."""
    return {"group": group, "setting": setting, "checkpoint": checkpoint, "num_steps": num_steps,
            "spacing": spacing, "ema": ema, "teacher": teacher, "sampler": {} if sampler is None else sampler,
            "overrides": overrides}


ROW_KINDS = ("training_budget", "sampler_steps", "spacing", "temperature", "post_processing", "seed_velocity",
             "exposure")  # ``diagnostics.fidelity.rows``: which rows follow the pipeline's and the recipes'


def settings(f: DictConfig, model_dir: Path) -> list[dict]:
    """The rows of ``diagnostics.fidelity`` (``f``), checkpoints under ``model_dir``, in table order: the
    pipeline's model, each training recipe, then the kinds of ``f.rows`` (:data:`ROW_KINDS`)."""
    main = model_dir / f.model / "model.ckpt"
    k = int(f.num_steps)
    kinds = list(f.rows)
    unknown = sorted(set(kinds) - set(ROW_KINDS))
    if unknown:
        raise ValueError(f"diagnostics.fidelity.rows: unknown {unknown}; known: {list(ROW_KINDS)}")

    free = temperature_keys(f.sampler)  # the motor model moving on its own (conf/sampler/free_motion.yaml)

    def of(group: str, name: str, **kw) -> dict:  # every row samples as the pipeline's unless it changes that
        return row(group, name, kw.pop("checkpoint", main), kw.pop("num_steps", k), **{"sampler": free, **kw})

    rows = [of("pipeline", f"{f.model} (K={k}, {temperature_label(free)})")]
    for name in f.compare_models:
        rows.append(of("training recipe", f"{name}", checkpoint=model_dir / name / "model.ckpt"))
    if "training_budget" in kinds:
        steps = sorted((model_dir / f.steps_model / "steps").glob("step=*.ckpt"), key=lambda p: int(p.stem.split("=")[1]))
        if f.steps_model == f.model:
            steps = steps[:-1]  # the last one is the evaluated model itself: the pipeline row
        rows += [of("training budget", f"{f.steps_model} after {p.stem.split('=')[1]} steps", checkpoint=p) for p in steps]
        rows.append(of("training budget", "raw weights (no EMA)", ema=False))
    if "sampler_steps" in kinds:
        rows += [of("sampler", f"K={s}", num_steps=int(s)) for s in f.sweep_steps if int(s) != k]
    if "spacing" in kinds:
        rows.append(of("sampler", f"K={f.spacing_steps}, linspace spacing", num_steps=int(f.spacing_steps),
                       spacing="linspace"))
    for hot in map(temperature_keys, f.temperatures if "temperature" in kinds else ()):  # vs the pipeline's
        rows.append(of("temperature", temperature_label(hot), sampler=hot))
    if "post_processing" in kinds:
        rows += [of("post-processing", f"{name} off", **{name: False}) for name in ("reproject", "snap", "inertialize")]
        rows.append(of("post-processing", "inertialization with its velocity term", inertial_velocity=True))
    if "seed_velocity" in kinds:
        rows.append(of("seed velocity", "next seed's velocity from FK differences", seed_velocity="fk"))
    if "exposure" in kinds:
        rows.append(of("exposure", "teacher forcing: every segment seeded from the data", teacher=True))
    return rows


def temperature_keys(sampler) -> dict:
    """The temperature keys of a sampler mapping (:class:`~primal.diffusion.settings.SamplerSettings`'s)."""
    return {key: sampler[key] for key in ("temperature", "temperature_from_t")}


def temperature_label(sampler: dict) -> str:
    """How a row's temperature reads in its setting."""
    if sampler["temperature"] == 1:
        return "plain DDPM (temperature 1)"
    return f"noise x{sampler['temperature']:g} on steps t >= {sampler['temperature_from_t']}"


def measured(report: Path, root: Path) -> list[dict]:
    """The rows a fidelity report measured (its ``fidelity.json``), checkpoints under ``root``: what
    another diagnostic continues when it follows the committed study (``real_seeds``)."""
    try:
        rows = json.loads(Path(report).read_text())["rows"]
        return [row(r["group"], r["setting"], root / r["checkpoint"], int(r["num_steps"]), spacing=r["spacing"],
                    ema=r["ema"], teacher=r["teacher_forcing"], sampler=r["sampler"], **r["overrides"]) for r in rows]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ValueError(f"{report}: not a fidelity report ({type(e).__name__}: {e})") from None


def seeds_real(spec: dict) -> bool:
    """Whether a row also seeds from the data's still moments and from real clips: the pipeline's
    model, each training recipe and the temperature rows."""
    return spec["group"] in ("pipeline", "training recipe", "temperature")


def generator(spec: dict, device: str, runtime: str = "torch"):
    """The rollout of one row on ``device`` and ``runtime``: its checkpoint, K, spacing, weights, temperature
    and overrides."""
    return load_generator(str(spec["checkpoint"]), device, num_steps=spec["num_steps"], ema=spec["ema"],
                          spacing=spec["spacing"], runtime=runtime, **spec["sampler"], **spec["overrides"])


def public(spec: dict, root: Path) -> dict:
    """A row as reported (JSON): its checkpoint relative to the repository root."""
    return {"group": spec["group"], "setting": spec["setting"], "checkpoint": relative(spec["checkpoint"], root),
            "num_steps": spec["num_steps"], "spacing": spec["spacing"], "ema": spec["ema"],
            "sampler": dict(spec["sampler"]), "overrides": dict(spec["overrides"]), "teacher_forcing": spec["teacher"]}
