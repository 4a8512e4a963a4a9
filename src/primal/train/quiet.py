"""A quiet training log: Lightning's lines that no user of the training stages can act on go.

- the tips advertising Lightning's cloud services (litlogger, litmodels): the stages log to CSV
  and MLflow by design;
- torch's deprecation of ``LeafSpec``, which Lightning itself still uses
  (``lightning/pytorch/utilities/_pytree.py``): only a Lightning release can act on it.

Lightning's other lines stay (the devices it found, why training stopped), and so do the warnings
that say what to do. The warnings a stage expects by design are silenced around its fit only
(:func:`primal.stages.training.fit`).
"""
from __future__ import annotations

import logging
import warnings

RANK_ZERO_LOGGER = "lightning.pytorch.utilities.rank_zero"  # where Lightning's rank_zero_info lines go


class _DropTips(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return not str(record.msg).startswith("💡 Tip:")


def quiet_lightning() -> None:
    """Install the filters above (once per process; calling again adds nothing)."""
    logger = logging.getLogger(RANK_ZERO_LOGGER)
    if not any(isinstance(f, _DropTips) for f in logger.filters):
        logger.addFilter(_DropTips())
    warnings.filterwarnings("ignore", message=r"`isinstance\(treespec, LeafSpec\)` is deprecated",
                            category=FutureWarning)
