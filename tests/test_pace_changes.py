"""How a corpus changes pace (primal.data.pace_changes; the data report's "pace" table)."""
from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np

from primal.data.pace_changes import PACE_BANDS, band_label, pace_changes, pace_lines
from primal.data.prepare import build_report, report_markdown
from primal.data.store import SequenceRecord


def walk(speeds: np.ndarray) -> np.ndarray:
    """A root walking along +x at ``speeds`` (m/s per frame step), Y up."""
    x = np.concatenate([[0.0], np.cumsum(speeds / 30.0)])
    return np.stack([x, np.full(len(x), 0.9), np.zeros(len(x))], 1)


def test_steady_walks_keep_their_pace_and_ramps_change_it():
    steady = walk(np.full(300, 0.6))
    ramp = walk(np.linspace(0.0, 2.4, 300))                 # 0 to 2.4 m/s in 10 s: speeding up throughout
    slow, middle, brisk, run = pace_changes([steady], 30.0)
    assert slow["frames"] == 300 - 2 * 15 + 1          # every half second with another after it
    assert (slow["steady"], slow["speeding_up"], slow["slowing_down"]) == (1, 0, 0)
    assert middle["frames"] == 0 and middle["steady"] is None
    bands = pace_changes([ramp, ramp[::-1]], 30.0)          # the same ramp down: slowing down
    for b in bands[:3]:                                     # a 0.12 m/s rise per half second is over 15 % below 0.8 m/s
        assert b["frames"] > 0 and b["steady"] + b["speeding_up"] + b["slowing_down"] == 1.0
    assert bands[0]["steady"] == 0 and bands[0]["speeding_up"] == bands[0]["slowing_down"] == 0.5
    assert [b["speeds"] for b in bands] == [list(b) for b in PACE_BANDS]
    assert pace_changes([walk(np.full(20, 1.0))], 30.0)[1]["frames"] == 0   # shorter than a second: nothing to say


def test_the_data_report_shows_them_before_the_rotation_ranges():
    zeros = np.zeros((301, 22, 3), np.float32)
    rec = SequenceRecord("CMU/a", "CMU", walk(np.full(300, 0.6)).astype(np.float32), zeros, zeros,
                         np.zeros(16, np.float32), 30.0)
    report = build_report(Path("raw"), {"train": [rec], "test": []}, [], Counter(), Counter(), 30.0)
    assert report["corpus"]["paces"] == pace_changes([rec.transl], 30.0)
    md = report_markdown(report)
    assert "| 0.3-0.8 | 271 | 100% | 0% | 0% |" in md and "| >= 2.0 | 0 | — | — | — |" in md
    assert md.index("How it changes pace") < md.index("### Its rotation range per body joint")
    assert pace_lines(report["corpus"]["paces"])[0].startswith("| speed (m/s) |") and band_label(1.2, None) == ">= 1.2"
