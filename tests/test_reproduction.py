"""primal.report.reproduction: two report trees agree within a tolerance, timings aside."""
import json

from primal.report.reproduction import compare, main


def write(root, rel, value):
    path = root / rel
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(value))


def test_numbers_within_tolerance_agree_and_outside_differ(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    write(a, "eval/realism/metrics.json", {"models": {"adaln": {"ard": 22.648, "asr": 0.219}}, "rollout_s": 3.0,
                                           "data": "SYNTHETIC", "counts": [1, 2]})
    write(b, "eval/realism/metrics.json", {"models": {"adaln": {"ard": 22.149, "asr": 0.210}}, "rollout_s": 9.0,
                                           "data": "SYNTHETIC", "counts": [1, 2]})
    assert compare(a, b) == ([], [])                           # 2.2 % and 4.1 %: within 5 %; timings skipped
    deviations, _ = compare(a, b, rtol=0.01, atol=0.0)
    assert {d.key for d in deviations} == {"models.adaln.ard", "models.adaln.asr"}
    assert main([str(a), str(b), "--exact"]) == 1
    assert "models.adaln.ard: 22.648 vs 22.149" in capsys.readouterr().out


def test_a_missing_file_key_or_changed_text_differs(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    write(a, "x/metrics.json", {"data": "SYNTHETIC", "n": 3})
    write(a, "y/metrics.json", {"n": 1})
    write(b, "x/metrics.json", {"data": "AMASS"})
    deviations, missing = compare(a, b)
    assert missing == ["y/metrics.json"]
    assert {d.key for d in deviations} == {"data", "n"}
    assert main([str(a), str(a), "--exact"]) == 0
