"""Every key of every composed config is read by something: a key nobody reads fails with its dotted path.

The root configs (conf/config.yaml under each profile, and conf/{adaptation,classifier,generate,demo}.yaml)
are composed with Hydra's compose API (unresolved). Two kinds of checks:

- blocks that are settings dataclasses: each key must be one of the dataclass's fields (and, where the
  code reads a field by attribute, the field must be there): the sampler (:class:`SamplerSettings`),
  the protocol blocks of ``eval`` (:data:`primal.eval.protocols.SETTINGS`, plus the keys their stages
  read), the metric thresholds (:class:`MetricConfig`), the rollout switches (:class:`RolloutConfig`)
  and the goals (:class:`GuidanceSettings` and the goal keys).
- every other leaf key: the code of src/ or pipelines/ must name it as an attribute (``cfg.x.key``)
  or a string literal (``cfg.get("key")``; comments and docstrings do not count), or another key
  must interpolate it (``${group.key}`` anywhere under conf/). Each top-level group names its
  reader in :data:`READERS`; the keys nothing reads, and why they stay, are :data:`KNOWN_UNREAD`.
"""
from __future__ import annotations

import fnmatch
import io
import re
import tokenize
from dataclasses import fields
from functools import lru_cache
from pathlib import Path

import pytest

from primal.demo.controls import Settings as DemoSettings
from primal.diffusion.settings import SamplerSettings
from primal.eval.metrics import MetricConfig
from primal.eval.protocols.settings import SETTINGS, ProtocolSettings
from primal.rollout.generator import RolloutConfig
from primal.rollout.goals import GOAL_KEYS
from primal.rollout.guidance import GuidanceTarget
from primal.rollout.settings import GuidanceSettings

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "conf"

# root config -> the override sets it is composed with
ROOT_CONFIGS = {
    "config": (("profile=smoke",), ("profile=cpu",), ("profile=paper",)),
    "adaptation": ((), ("profile=smoke",)),
    "classifier": ((), ("profile=smoke",)),
    "generate": ((),),
    "demo": ((),),
}

# top-level key of a root config -> who reads it (a path under the repository root)
READERS = {
    "config": {
        "data": "src/primal/stages/data.py", "body": "src/primal/stages/common.py", "bvh": "src/primal/stages/common.py",
        "model": "src/primal/stages/pretraining.py", "diffusion": "src/primal/stages/pretraining.py",
        "train": "src/primal/stages/training.py", "sampler": "src/primal/diffusion/settings.py",
        "eval": "src/primal/stages/evaluation.py", "diagnostics": "src/primal/diagnostics",
        "study": "src/primal/stages/study_sets.py", "tracking": "src/primal/stages/common.py",
        "baselines": "conf/model", "adapt": "src/primal/stages/adaptation.py",
        "classifier": "src/primal/stages/classifier.py", "profile_name": "src/primal/stages",
        "seed": "src/primal/stages", "device": "src/primal/stages", "experiment": "src/primal/stages/common.py",
        "run_name": "src/primal/stages/common.py",  # recorded only: KNOWN_UNREAD
    },
    "generate": {"*": "src/primal/cli.py"},
    "demo": {"*": "src/primal/demo/cli.py", "adaptor_cfg": "src/primal/demo/adaptor_controls.py"},
}
READERS["adaptation"] = READERS["classifier"] = READERS["config"]

# dotted paths (fnmatch) whose children are names of data (subsets, models, impulses), not settings
DATA_MAPS = ("*.subsets", "eval.model_num_steps", "control.impulses", "adapt.batch", "adapt.steps")

# the keys of the protocol blocks that are not settings fields: read by the protocol's stage
SHARED_BLOCK_KEYS = ("subsets", "num_frames", "chunk_frames")  # read into the shared ProtocolSettings fields
STAGE_KEYS = {
    "impulses": ("file",),                                       # primal.stages.evaluation
    "action": ("methods", "base", "adaptor_dir", "classifier", "store_dir", "data_report", "per_label",
               "sweep_gammas", "sweep_methods", "sweep_dir"),    # primal.stages.adapt_evaluation, diagnostics
    "target": ("methods", "base", "adaptor_dir"),                # primal.stages.adapt_evaluation
}

# keys no code reads, with the reason they stay (the resolved config is itself a DVC output)
KNOWN_UNREAD = {
    "study.score.answers_dir": "stage study_score takes params.yaml study_answers on its command line",
    "run_name": "only recorded (config.yaml, MLflow params): tracked() names runs <experiment>/<stage>",
}

INTERPOLATION = re.compile(r"\$\{([A-Za-z_][\w.]*)\}")


def names(cls) -> set[str]:
    return {f.name for f in fields(cls)}


@lru_cache(maxsize=None)
def composed() -> dict[str, list[dict]]:
    """{root config: [its composed, unresolved containers]}."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import OmegaConf

    GlobalHydra.instance().clear()
    out = {}
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        for name, variants in ROOT_CONFIGS.items():
            out[name] = [OmegaConf.to_container(compose(name, overrides=list(ov)), resolve=False) for ov in variants]
    GlobalHydra.instance().clear()
    return out


def nodes(cfg: dict, path: tuple = ()):
    """(dotted path, value) of every key, descending into mappings except the data maps."""
    for k, v in cfg.items():
        p = path + (str(k),)
        yield ".".join(p), v
        if isinstance(v, dict) and not any(fnmatch.fnmatch(".".join(p), m) for m in DATA_MAPS):
            yield from nodes(v, p)


def leaves(cfg: dict):
    return [(p, v) for p, v in nodes(cfg) if not (isinstance(v, dict) and v)
            or any(fnmatch.fnmatch(p, m) for m in DATA_MAPS)]


def block(cfg: dict, dotted: str) -> dict | None:
    for k in dotted.split("."):
        if not isinstance(cfg, dict) or k not in cfg:
            return None
        cfg = cfg[k]
    return cfg


@lru_cache(maxsize=None)
def code_names() -> frozenset[str]:
    """What the code under src/ and pipelines/ reads by name: attributes (``x.key``) and string
    literals that are an identifier or a dotted path (their parts), in f-string fields too."""
    found = set()
    for base in ("src", "pipelines"):
        for path in sorted((ROOT / base).rglob("*.py")):
            prev = None
            for tok in tokenize.generate_tokens(io.StringIO(path.read_text()).readline):
                if tok.type == tokenize.NAME and prev is not None and prev.type == tokenize.OP and prev.string == ".":
                    found.add(tok.string)
                elif tok.type == tokenize.STRING:
                    m = re.match(r"([rbfuRBFU]*)('''|\"\"\"|'|\")(.*)\2$", tok.string, re.S)
                    if m is None:
                        continue
                    body = m.group(3)
                    if re.fullmatch(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*", body):
                        found.update(body.split("."))
                    if "f" in m.group(1).lower():
                        for expr in re.findall(r"\{([^{}]*)\}", body):
                            found.update(re.findall(r"\.([A-Za-z_]\w*)", expr))
                if tok.type not in (tokenize.NL, tokenize.NEWLINE, tokenize.COMMENT):
                    prev = tok
    return frozenset(found)


@lru_cache(maxsize=None)
def interpolated() -> frozenset[str]:
    """Dotted paths that some config interpolates (``${a.b}``), in any YAML under conf/."""
    return frozenset(m for p in CONF.rglob("*.yaml") for m in INTERPOLATION.findall(p.read_text()))


# dataclass-backed blocks: (root config, dotted path of the block) -> allowed keys
def allowed_blocks() -> dict[tuple[str, str], set[str]]:
    rollout = names(RolloutConfig)
    goal = names(GuidanceSettings) | set(GOAL_KEYS) | {"face_movement", "schedule"}
    out = {("config", "sampler"): names(SamplerSettings),
           ("config", "eval.metrics"): names(MetricConfig),
           ("config", "eval.rollout_overrides"): rollout | names(SamplerSettings),
           ("generate", "postprocess"): rollout, ("demo", "postprocess"): rollout,
           ("generate", "goal"): goal,
           ("demo", "goal"): names(GuidanceSettings) | (names(DemoSettings) - {"num_steps"})}
    for protocol, cls in SETTINGS.items():
        out[("config", f"eval.{protocol}")] = (set(cls.config_keys().values()) | set(SHARED_BLOCK_KEYS)
                                               | set(STAGE_KEYS.get(protocol, ())))
    for key in list(out):
        if key[0] == "config":
            out[("adaptation", key[1])] = out[("classifier", key[1])] = out[key]
    return out


def test_every_root_config_is_composed():
    roots = {p.stem for p in CONF.glob("*.yaml")}
    assert roots == set(ROOT_CONFIGS), f"root configs not in ROOT_CONFIGS (or gone): {roots ^ set(ROOT_CONFIGS)}"


def test_every_top_level_key_names_its_reader():
    missing, gone = [], []
    for name, cfgs in composed().items():
        readers = READERS[name]
        for cfg in cfgs:
            for key in cfg:
                reader = readers.get(key, readers.get("*"))
                if reader is None:
                    missing.append(f"{name}: {key}")
                elif not (ROOT / reader).exists():
                    gone.append(f"{name}: {key} -> {reader}")
    assert not missing, f"top-level keys without a reader in READERS: {sorted(set(missing))}"
    assert not gone, f"READERS name paths that do not exist: {sorted(set(gone))}"


def test_settings_blocks_hold_only_fields_of_their_dataclass():
    bad = []
    for (name, dotted), allowed in allowed_blocks().items():
        for cfg in composed()[name]:
            b = block(cfg, dotted)
            bad += [f"{name}: {dotted}.{k}" for k in (b or {}) if k not in allowed]
    assert not bad, f"keys that no settings dataclass has (typo, or dead?): {sorted(set(bad))}"


def test_fields_read_by_attribute_are_in_the_config():
    """settings_from_cfg reads the shared fields from ``eval`` and each block's sizes by attribute;
    primal generate exposes every sampler knob (the pipeline's sampler block sets what it changes)."""
    shared = names(ProtocolSettings) - {"protocol", *SHARED_BLOCK_KEYS}
    for cfg in composed()["config"]:
        assert shared <= set(cfg["eval"]), shared - set(cfg["eval"])
        for protocol in SETTINGS:
            need = {"num_frames", "chunk_frames"} | ({"subsets"} if protocol != "action" else set())
            assert need <= set(cfg["eval"][protocol]), (protocol, need - set(cfg["eval"][protocol]))
        assert set(cfg["sampler"]) <= names(SamplerSettings)
    gen = composed()["generate"][0]
    assert names(SamplerSettings) <= set(gen), names(SamplerSettings) - set(gen)


def test_guidance_target_takes_every_guidance_setting():
    assert names(GuidanceTarget) == names(GuidanceSettings) | {"velocity", "facing"}
    defaults = GuidanceTarget()
    assert all(getattr(defaults, k) == getattr(GuidanceSettings(), k) for k in names(GuidanceSettings))


def test_every_other_key_is_read_somewhere():
    covered = allowed_blocks()
    code, interp = code_names(), interpolated()
    unread = set()
    for name, cfgs in composed().items():
        blocks = [d for (n, d) in covered if n == name]
        for cfg in cfgs:
            for path, _ in leaves(cfg):
                if any(path.startswith(d + ".") for d in blocks) or path in KNOWN_UNREAD:
                    continue
                if name == "generate" and path in names(SamplerSettings):
                    continue  # SamplerSettings.pick
                if any(i == path or i.startswith(path + ".") or path.startswith(i + ".") for i in interp):
                    continue
                if path.rsplit(".", 1)[-1] not in code:
                    unread.add(f"{name}: {path}")
    assert not unread, f"keys that nothing in src/ or pipelines/ reads: {sorted(unread)}"


@pytest.mark.parametrize("path", sorted(KNOWN_UNREAD))
def test_known_unread_keys_are_still_there(path):
    """An entry of KNOWN_UNREAD whose key is gone should be dropped from it."""
    assert any(path in dict(nodes(cfg)) for cfgs in composed().values() for cfg in cfgs), \
        f"{path} is no longer in any config"
