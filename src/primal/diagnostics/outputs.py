"""How a diagnostic publishes: its whole output folder at once, then the files MLflow keeps."""
from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from primal.io_utils import atomic_path, write_json
from primal.report.tables import Table


def write_outputs(out_dir: Path, run, artifact_dir: str, *, tables: Sequence[Table] = (),
                  documents: Mapping[str, Any] | None = None, extra: Callable[[Path], None] | None = None,
                  log: Sequence[str] = ()) -> None:
    """Replace ``out_dir`` with a folder holding each table (md, csv, tex), each JSON document (by file
    name) and whatever ``extra(folder)`` writes (figures), or leave it as it was if any of that fails;
    then log the files that ``log`` names to the MLflow ``run`` under ``artifact_dir``."""
    with atomic_path(out_dir) as tmp:
        tmp.mkdir()
        for table in tables:
            table.write(tmp)
        for name, document in (documents or {}).items():
            write_json(tmp / name, document)
        if extra is not None:
            extra(tmp)
    for name in log:
        run.log_artifact(out_dir / name, artifact_dir)
