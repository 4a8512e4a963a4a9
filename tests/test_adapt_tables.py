"""Tab. 3 and the target-reaching table: rows, paper numbers, captions that say what they are."""
from __future__ import annotations

from adapt_fakes import action_metrics, target_metrics
from primal.report.adapt_tables import action_table, target_table

DATA = "embedded synthetic action clips (not motion capture)"


def test_action_table_rows_paper_numbers_and_caption():
    t = action_table(action_metrics(), DATA, "cpu", deviations={"controlnet": ["adaptation lr 0.001 (paper 0.0001)"]})
    names = [r[0] for r in t.rows]
    assert names == ["ControlNet (ours)", "Base model (no adaptor)", "Finetuning (not evaluated)",
                     "Ground truth (synthetic test chunks)"]
    cols = t.columns
    assert t.rows[0][cols.index("R-prec. ↑")] == 0.75 and t.rows[0][cols.index("R-prec. (paper)")] == 0.96
    assert t.rows[0][cols.index("R-prec. walk")] == 0.5 and t.rows[2][cols.index("R-prec. (paper)")] == 0.87
    md = t.to_markdown()
    assert "NOT a reproduction" in md and "Profile: cpu" in md and "adaptation lr 0.001 (paper 0.0001)" in md
    assert "ControlNet (ours) 2" in md          # sequences with a NaN metric are counted, not dropped
    assert "only 2 chunks exist" in md and "test accuracy 1.00" in md and "classifier-free guidance scale 1.0" in md
    assert "\\begin{tabular}" in t.to_latex() and t.to_csv().count("\n") > 5


def test_target_table_per_distance_and_no_ground_truth_errors():
    t = target_table(target_metrics(), "embedded synthetic (not AMASS)", "cpu")
    cols = t.columns
    assert cols[1:3] == ["Target err. @1 m ↓", "Target err. @1.5 m ↓"]
    row = t.rows[0]
    assert row[cols.index("Target err. @1.5 m ↓")] == 0.8 and row[cols.index("Reached (all) ↑")] == 0.25
    assert t.rows[-1][cols.index("Target err. (all) ↓")] is None
    md = t.to_markdown()
    assert "within 0.3 m" in md and "relative to the initial facing" in md and "without numbers" in md
