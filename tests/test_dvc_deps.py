"""dvc.yaml's code dependencies cannot go stale: every stage depends on each file of its entry
point's import closure (computed here from the source, with ``ast``), and on the config tree it
composes and records (``conf``). docs/pipeline.md#dependencies says why."""
from __future__ import annotations

import ast
import re
import shlex
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
CONF_MODULE = re.compile(r"\bprimal(?:\.\w+)+")  # modules a config names (Hydra _target_, 'module:function')
FILE_LEVEL = ("stages", "diagnostics")  # listed file by file: one stage's glue re-runs only that stage
CONFIG_PLUGINS = [("videos", "conf/study")]  # (stage, config group naming modules it imports by name)


def module_file(name: str) -> Path | None:
    """The source file of module ``primal.x.y`` (a module or a package's __init__), or None."""
    base = SRC.joinpath(*name.split("."))
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.is_file():
            return path
    return None


def imported_modules(path: Path) -> set[str]:
    """Every ``primal`` module ``path`` imports, at any depth of the file (lazy imports included);
    ``from primal.x import y`` counts ``primal.x.y`` too when y is a module."""
    names: set[str] = set()
    package = ".".join(path.relative_to(SRC).with_suffix("").parts[:-1]) if path.is_relative_to(SRC) else ""
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: from the file's package, one level up per extra dot
                parts = package.split(".")
                parts = parts[: len(parts) - (node.level - 1)]
                base = ".".join([*parts, base] if base else parts)
            names.add(base)
            names.update(f"{base}.{a.name}" for a in node.names)
    return {n for n in names if n == "primal" or n.startswith("primal.")}


def with_parents(name: str) -> list[str]:
    parts = name.split(".")
    return [".".join(parts[: i + 1]) for i in range(len(parts))]


def import_closure(entry: Path, extra_modules: set[str]) -> set[Path]:
    """The files ``entry`` runs: itself and every primal module it imports, transitively (each
    module's parent packages included: importing primal.x.y runs primal/__init__ and primal/x/__init__)."""
    files, todo = {entry}, [entry]
    pending = set(extra_modules)
    while todo or pending:
        if todo:
            pending |= imported_modules(todo.pop())
        for name in list(pending):
            pending.discard(name)
            for parent in with_parents(name):
                f = module_file(parent)
                if f is not None and f not in files:
                    files.add(f)
                    todo.append(f)
    return files


def config_modules(stage: str) -> set[str]:
    """The modules a stage's config names: the root config's (every run: its Hydra callbacks) and
    those of the config groups that name plugins of this stage (the videos' renderer)."""
    files = [ROOT / "conf" / "config.yaml", *[ROOT / g for s, g in CONFIG_PLUGINS if stage.startswith(s)]]
    return {m for f in files for p in ([f] if f.is_file() else f.rglob("*.yaml"))
            for m in CONF_MODULE.findall(p.read_text())}


def stage_entry(cmd: str) -> Path:
    words = shlex.split(cmd)
    if words[0] == "python":
        return ROOT / words[1]
    if words[0] == "primal":
        return SRC / "primal" / "cli.py"
    raise AssertionError(f"stage command {cmd!r}: no entry point this test knows")


def stages():
    from dvc.repo import Repo

    with Repo(str(ROOT)) as repo:
        return [(s.addressing, s.cmd, [d.def_path for d in s.deps]) for s in repo.index.stages]


STAGES = stages()


def covered(path: Path, deps: list[str]) -> bool:
    rel = path.relative_to(ROOT).as_posix()
    return any(rel == d.rstrip("/") or rel.startswith(d.rstrip("/") + "/") for d in deps)


def code_deps(closure: set[Path]) -> list[str]:
    """The dvc.yaml code deps that cover ``closure``: the entry point, the library's top-level
    modules and the stages' glue (FILE_LEVEL) as files, its other subpackages as folders."""
    deps = set()
    for f in closure:
        rel = f.relative_to(ROOT)
        whole = rel.parts[0] != "src" or len(rel.parts) == 3 or rel.parts[2] in FILE_LEVEL
        deps.add(rel.as_posix() if whole else "/".join(rel.parts[:3]))
    return sorted(deps)


@pytest.mark.parametrize("name,cmd,deps", STAGES, ids=[s[0] for s in STAGES])
def test_every_stage_depends_on_the_code_it_imports_and_the_config_it_records(name, cmd, deps):
    entry = stage_entry(cmd)
    closure = import_closure(entry, config_modules(name))
    missing = sorted(f.relative_to(ROOT).as_posix() for f in closure if not covered(f, deps))
    assert not missing, (f"stage {name}: dvc.yaml does not list the code it imports: {missing}; "
                         f"its code deps are {code_deps(closure)}")
    if entry.parent.name == "pipelines":
        assert "conf" in deps, f"stage {name}: composes and records the whole config but does not depend on conf"
    for d in deps:
        assert (ROOT / d).exists() or not (d.startswith("src/") or d.startswith("pipelines/")), \
            f"stage {name}: code dependency {d} does not exist"


def test_the_closure_follows_lazy_relative_and_package_imports():
    closure = {f.relative_to(ROOT).as_posix() for f in import_closure(ROOT / "pipelines" / "evaluate.py", set())}
    assert "src/primal/__init__.py" in closure and "src/primal/stages/evaluation.py" in closure
    assert "src/primal/stages/common.py" in closure and "src/primal/tracking.py" in closure
    assert any(p.startswith("src/primal/eval/protocols/") and not p.endswith("__init__.py") for p in closure)
