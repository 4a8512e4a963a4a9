"""Study sets and scoring (docs/study.md): balanced, reproducible sides; no method name in the
page's files; every bad-answers case gives its one-line error and writes nothing; Wilson BPR."""
from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

from study_fakes import fake_motion, write_pair_video
from primal.study.cli import main as study_main
from primal.study.scoring import AnswersError, load_set, score_answers, wilson_interval
from primal.io_utils import file_sha256
from primal.study.sets import PAGE_FILES, StudyPair, assign_sides, build_study_set, pair_ids

METHOD_NAMES = ("incontext", "adaln", "dip", "dart", "baseline", "ours", "primal")


def _pairs(per_baseline: int = 5, baselines=("dip", "dart")) -> list[StudyPair]:
    return [StudyPair(b, fake_motion(i), fake_motion(100 + i + 10 * j),
                      {"subset": "SFU", "sequence": f"seq{i}", "start": 30 * i}, 0, {"impulse": "left_kick"})
            for j, b in enumerate(baselines) for i in range(per_baseline)]


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    root = tmp_path_factory.mktemp("study")
    key = build_study_set(_pairs(), root / "impulses", root / "keys" / "impulses.json", "impulses", "incontext_15f",
                          seed=7, render_pair=write_pair_video, info={"profile": "smoke"}, progress=False)
    return root / "impulses", key


@pytest.mark.parametrize("n", [1, 4, 7, 50])
def test_sides_are_balanced_per_baseline_and_reproducible(n):
    names = ["dip"] * n + ["dart"] * (n + 1)
    for seed in range(5):
        left = assign_sides(names, seed)
        for b in ("dip", "dart"):
            m = np.array([x == b for x in names])
            assert abs(int(left[m].sum()) - int((~left[m]).sum())) <= 1
        assert np.array_equal(left, assign_sides(names, seed))
    draws = {tuple(assign_sides(names, s)) for s in range(10)}
    assert n < 4 or len(draws) > 1  # the seed changes the order
    ids = pair_ids(30, 1)
    assert sorted(ids) == [f"pair{k:03d}" for k in range(1, 31)] and ids != sorted(ids) and ids == pair_ids(30, 1)


def test_set_layout_checksums_and_key(study):
    set_dir, key = study
    manifest_bytes = (set_dir / "manifest.json").read_bytes()
    manifest = json.loads(manifest_bytes)
    import hashlib

    assert key["manifest_sha256"] == hashlib.sha256(manifest_bytes).hexdigest()
    assert f'"{key["manifest_sha256"]}"' in (set_dir / "manifest.js").read_text()
    assert manifest["protocol"] == "impulses" and manifest["labels"] == ["A", "B"] and len(manifest["pairs"]) == 10
    for p in manifest["pairs"]:
        assert file_sha256(set_dir / p["video"]) == p["sha256"] and p["video"] == f"{p['id']}.mp4"
        assert p["initial_state"]["subset"] == "SFU" and p["seed"] == 0 and p["condition"] == {"impulse": "left_kick"}
    for b in ("dip", "dart"):
        ours_left = [k["A"] == "incontext_15f" for k in key["pairs"].values() if k["baseline"] == b]
        assert len(ours_left) == 5 and sum(ours_left) in (2, 3)
        assert all({k["A"], k["B"]} == {"incontext_15f", b} for k in key["pairs"].values() if k["baseline"] == b)
    assert not (set_dir / "key.json").exists() and set(key["pairs"]) == {p["id"] for p in manifest["pairs"]}
    # the same seed gives the same set, byte for byte (videos included)
    other = set_dir.parent / "again"
    key2 = build_study_set(_pairs(), other, set_dir.parent / "keys2" / "impulses.json", "impulses", "incontext_15f",
                           seed=7, render_pair=write_pair_video, info={"profile": "smoke"}, progress=False)
    assert key2 == key and (other / "manifest.json").read_bytes() == manifest_bytes


def test_no_method_name_in_the_pages_files(study):
    set_dir, key = study
    names = set(METHOD_NAMES) | {key["ours"], *key["baselines"]}
    files = [set_dir / f for f in (*PAGE_FILES, "manifest.json", "manifest.js")]
    files += sorted(set_dir.glob("*.mp4"))
    assert {p.name for p in set_dir.iterdir()} == {p.name for p in files}  # nothing else in the set
    for f in files:
        text = f.read_bytes().decode("latin-1").lower()
        # in compressed video a 3-4 letter name can occur by chance (e.g. "Dip" in an H.264 stream):
        # there only names of 5+ letters are looked for (metadata would hold whole names)
        for name in names if f.suffix != ".mp4" else [n for n in names if len(n) >= 5]:
            assert name.lower() not in text, (f.name, name)
    page = (set_dir / "index.html").read_text()
    assert "manifest.js" in page and "key" not in page.lower()
    assert "http://" not in page and "https://" not in page  # no CDN, no network


def test_page_and_scorer_agree_on_versions_and_formats():
    from primal.study.scoring import ANSWERS_FORMAT, PAGE_VERSIONS
    from primal.study.sets import PAGE_DIR, PAGE_VERSION

    js = (PAGE_DIR / "study.js").read_text()
    assert f'var PAGE_VERSION = "{PAGE_VERSION}";' in js and PAGE_VERSION in PAGE_VERSIONS
    assert f'var ANSWERS_FORMAT = "{ANSWERS_FORMAT}";' in js
    with pytest.raises(ValueError, match="with itself"):
        build_study_set(_pairs(1, ("dip",)), Path("unused"), Path("unused.json"), "realism", "dip")


def test_wilson_interval():
    assert wilson_interval(0, 0) == (None, None)
    lo, hi = wilson_interval(5, 10)
    assert lo == pytest.approx(0.2366, abs=1e-4) and hi == pytest.approx(0.7634, abs=1e-4)
    lo, hi = wilson_interval(0, 20)
    assert lo == 0.0 and hi == pytest.approx(0.1611, abs=1e-4)
    lo, hi = wilson_interval(20, 20)
    assert hi == 1.0 and math.isclose(lo, 1 - 0.1611, abs_tol=1e-4)


def _answers(key, choose, participant="p1", **over) -> dict:
    obj = {"format": "motion-study-answers/1", "page_version": "1", "participant": participant,
           "manifest_sha256": key["manifest_sha256"],
           "answers": [{"pair": pid, "choice": choose(k), "response_ms": 1000 + i}
                       for i, (pid, k) in enumerate(sorted(key["pairs"].items()))]}
    obj.update(over)
    return obj


def _write(path: Path, obj) -> Path:
    path.write_text(obj if isinstance(obj, str) else json.dumps(obj))
    return path


def test_scoring_joins_with_the_key(study, tmp_path):
    set_dir, key = study
    prefer_dip = lambda k: "A" if k["A"] == "dip" else "B" if k["B"] == "dip" else "A"  # noqa: E731
    ours_always = lambda k: "A" if k["A"] == "incontext_15f" else "B"  # noqa: E731
    files = [_write(tmp_path / "a.json", _answers(key, prefer_dip, "p1")),
             _write(tmp_path / "b.json", _answers(key, ours_always, "p2"))]
    s = score_answers(files, [load_set(set_dir)])["impulses"]
    assert s["participants"] == 2 and s["answers"] == 20 and s["reason"] is None
    dip, dart = s["baselines"]["dip"], s["baselines"]["dart"]
    assert (dip["prefer_baseline"], dip["answers"], dip["participants"]) == (5, 10, 2) and dip["bpr"] == 0.5
    # p1 answers A for every dart pair: dart is preferred where it is A
    dart_a = sum(k["A"] == "dart" for k in key["pairs"].values())
    assert dart["prefer_baseline"] == dart_a and dart["bpr"] == pytest.approx(dart_a / 10)
    assert dip["ci95"] == pytest.approx(list(wilson_interval(5, 10)))
    empty = score_answers([], [load_set(set_dir)])["impulses"]
    assert empty["reason"] == "no answers" and empty["baselines"]["dip"]["bpr"] is None
    assert empty["baselines"]["dip"]["pairs"] == 5


def _bad_cases(key, good):
    other = dict(good, manifest_sha256="0" * 64)
    unknown = json.loads(json.dumps(good))
    unknown["answers"][0]["pair"] = "pair999"
    twice = json.loads(json.dumps(good))
    twice["answers"][1]["pair"] = twice["answers"][0]["pair"]
    bad_choice = json.loads(json.dumps(good))
    bad_choice["answers"][2]["choice"] = "left"
    bad_time = json.loads(json.dumps(good))
    bad_time["answers"][0]["response_ms"] = -5
    return {
        "wrong set": (other, "answers for another study set"),
        "unknown pair": (unknown, "pair pair999 is not in the impulses set"),
        "pair twice": (twice, "is answered twice"),
        "bad choice": (bad_choice, "choice 'left' is not one of A, B"),
        "bad time": (bad_time, "response_ms -5 is not a time"),
        "not json": ("{answers: [", "the answer file is not valid JSON"),
        "not an object": ([1, 2], "a JSON object expected"),
        "no participant": (dict(good, participant=""), "missing or invalid participant id"),
        "no answers": (dict(good, answers=[]), "no answers"),
        "unknown page": (dict(good, page_version="99"), "page version '99'"),
        "other format": (dict(good, format="something"), "not an answer file"),
    }


def test_each_bad_answers_case_gives_its_error_and_writes_nothing(study, tmp_path, capsys):
    set_dir, key = study
    good = _answers(key, lambda k: "A")
    ok = _write(tmp_path / "ok.json", good)
    out = tmp_path / "bpr.json"
    for name, (obj, message) in _bad_cases(key, good).items():
        bad = _write(tmp_path / f"bad_{name.replace(' ', '_')}.json", obj)
        with pytest.raises(AnswersError, match=message.replace("(", r"\(").replace(")", r"\)")) as err:
            score_answers([ok, bad], [load_set(set_dir)])
        assert str(err.value).startswith(str(bad)) and "\n" not in str(err.value), name
        assert study_main(["score", str(ok), str(bad), "--set", str(set_dir), "--out", str(out)]) == 1, name
        msg = capsys.readouterr().err.strip()
        assert msg.count("\n") == 0 and str(bad) in msg and message.split("(")[0].strip() in msg, name
        assert not out.exists(), name
        bad.unlink()
    dup = _write(tmp_path / "dup.json", good)
    with pytest.raises(AnswersError, match=f"participant 'p1' already answered this set in {ok}"):
        score_answers([ok, dup], [load_set(set_dir)])
    with pytest.raises(AnswersError, match="the same answer file is given twice"):
        score_answers([ok, ok], [load_set(set_dir)])
    stale = _write(tmp_path / "stale.json", dict(good, manifest_sha256="1" * 64, protocol="impulses"))
    with pytest.raises(AnswersError, match="the impulses set was re-rendered since these answers were collected"):
        score_answers([stale], [load_set(set_dir)])
    missing = tmp_path / "missing.json"
    with pytest.raises(AnswersError, match="cannot read the answer file"):
        score_answers([missing], [load_set(set_dir)])


def test_a_key_of_another_set_is_refused(study, tmp_path):
    set_dir, key = study
    stale = _write(tmp_path / "stale.json", dict(key, manifest_sha256="f" * 64))
    with pytest.raises(AnswersError, match="the key belongs to another version"):
        load_set(set_dir, stale)
    with pytest.raises(AnswersError, match="manifest.json: cannot read the study manifest"):
        load_set(tmp_path)
    _write(tmp_path / "manifest.json", {"pairs": "none"})
    with pytest.raises(AnswersError, match="not a study manifest"):
        load_set(tmp_path)



def test_tables_show_bpr_when_answers_exist_else_a_dash_and_the_reason(study, tmp_path):
    import pandas as pd
    from test_tables import metric_files

    from primal.report.tables import render_tables

    set_dir, key = study
    prefer_dart = lambda k: "A" if k["A"] == "dart" else "B" if k["B"] == "dart" else "A"  # noqa: E731
    files = [_write(tmp_path / f"{p}.json", _answers(key, prefer_dart, p)) for p in ("p1", "p2", "p3")]
    bpr = score_answers(files, [load_set(set_dir)])
    metrics = metric_files()
    render_tables(metrics, tmp_path / "with", data="embedded synthetic (not AMASS)", profile="cpu", bpr=bpr)
    render_tables(metrics, tmp_path / "without", data="embedded synthetic (not AMASS)", profile="cpu",
                  bpr_reason="no study scored: reports/study/bpr.json not found")

    def table(d, name="table2_impulses"):
        text = (tmp_path / d / f"{name}.csv").read_text()
        return pd.read_csv(io.StringIO(text), comment="#").set_index("Model"), (tmp_path / d / f"{name}.md").read_text()

    with_t, with_md = table("with")
    assert with_t.loc["DART-style", "BPR % (ours)"] == pytest.approx(100.0)  # every answer preferred it
    assert pd.isna(with_t.loc["InContext", "BPR % (ours)"]) and pd.isna(with_t.loc["InContext-8f", "BPR % (ours)"])
    lo, _ = wilson_interval(15, 15)
    assert "3 participants, 30 answers; 95 % Wilson intervals: DiP-style [" in with_md
    assert f"DART-style [{100 * lo:.1f}, 100.0] % (15/15)" in with_md
    without_t, without_md = table("without")
    assert without_t["BPR % (ours)"].isna().all()
    assert "— (no study scored: reports/study/bpr.json not found;" in without_md
    # the other columns are the same with and without the study
    pd.testing.assert_frame_equal(with_t.drop(columns="BPR % (ours)"), without_t.drop(columns="BPR % (ours)"))
    t1, md1 = table("with", "table1_realism")  # the study scored impulses only
    assert t1["BPR % (ours)"].isna().all() and "no realism study set was scored" in md1


@pytest.mark.slow
def test_videos_pipeline_smoke_with_tiny_models(tmp_path, monkeypatch):
    """pipelines/videos.py on a tiny smoke checkpoint (standing in for ours and both baselines) with
    the fake renderer; then the scoring of an empty answers folder and of one participant."""
    import shutil

    from fakes import fake_workspace, run_pipeline, smoke_checkpoint

    ws = fake_workspace(tmp_path, json.dumps({"data": "embedded synthetic (not AMASS)"}))
    ckpt = smoke_checkpoint(ws, "tiny", 2)
    for name in ("incontext_15f", "dip", "dart"):
        (ws / "models" / name).mkdir(parents=True)
        shutil.copyfile(ckpt, ws / "models" / name / "model.ckpt")
    tests = Path(__file__).resolve().parent
    monkeypatch.setenv("PYTHONPATH", f"{tests}:{tests.parent / 'src'}")
    common = ["profile=smoke", f"data.store_dir={ws}/store", f"data.report_dir={ws}/reports", f"eval.model_dir={ws}/models",
              f"study.out_dir={ws}/study", f"study.key_dir={ws}/study/keys", "study.renderer=study_fakes:write_pair_video",
              f"tracking.uri=sqlite:///{ws}/mlflow.db"]
    for protocol in ("realism", "impulses"):
        out = run_pipeline("videos.py", *common, f"study.protocol={protocol}", f"hydra.run.dir={ws}/hydra/{protocol}")
        assert f"study set {protocol}:" in out
    realism, impulses = (json.loads((ws / "study" / p / "manifest.json").read_text()) for p in ("realism", "impulses"))
    # smoke: 2 states per baseline (of the protocol's 2 SFU states), 1 per impulse (2 impulses) and baseline
    assert len(realism["pairs"]) == 2 * 2 and realism["info"]["num_frames"] == 12
    assert len(impulses["pairs"]) == 2 * 2 * 1 and {p["condition"]["impulse"] for p in impulses["pairs"]} == {
        "left_kick", "run_forward"}
    key = json.loads((ws / "study" / "keys" / "realism.json").read_text())
    assert key["baselines"] == ["dip", "dart"] and set(key["models"]) == {"incontext_15f", "dip", "dart"}
    for p in realism["pairs"]:
        assert p["num_frames"] == 12 and (ws / "study" / "realism" / p["video"]).stat().st_size > 0
    for f in (ws / "study" / "realism").iterdir():
        text = f.read_bytes().decode("latin-1").lower()
        assert not any(n in text for n in ("incontext", *(("dip", "dart") if f.suffix != ".mp4" else ()))), f.name
    answers = tmp_path / "answers"
    answers.mkdir()
    bpr = tmp_path / "bpr.json"
    sets = ["--set", str(ws / "study" / "realism"), "--set", str(ws / "study" / "impulses")]
    from primal.cli import main as primal_main

    assert primal_main(["study", "score", str(answers), *sets, "--out", str(bpr)]) == 0  # `primal study score`
    scores = json.loads(bpr.read_text())
    assert scores["realism"]["reason"] == "no answers" and scores["impulses"]["answers"] == 0
    _write(answers / "p1.json", _answers(json.loads((ws / "study" / "keys" / "impulses.json").read_text()),
                                         lambda k: "A" if k["A"] == k["baseline"] else "B"))
    assert study_main(["score", str(answers), *sets, "--out", str(bpr)]) == 0
    scores = json.loads(bpr.read_text())
    assert scores["impulses"]["baselines"]["dip"]["bpr"] == 1.0 and scores["realism"]["answers"] == 0


def test_a_tiny_set_with_the_real_renderer(tmp_path):
    """The pair renderer of primal.render (the renderer's own tests check its pictures): a real set."""
    render = pytest.importorskip("primal.render", reason="primal.render (the renderer) is not installed here")
    if not hasattr(render, "render_pair"):
        pytest.skip("primal.render has no render_pair yet (the renderer is not in this checkout)")
    import imageio_ffmpeg

    from fakes import smooth_motion
    from primal.data.clip import Motion

    def motion(seed):
        transl, pose, betas = smooth_motion(8, seed)
        return Motion(transl=transl, root_orient=pose[:, 0], body_pose=pose[:, 1:], betas=betas, fps=30.0)

    pairs = [StudyPair(b, motion(1), motion(2 + j), {"subset": "SFU", "sequence": "s", "start": 0}, 0)
             for j, b in enumerate(("dip", "dart"))]
    settings = render.RenderSettings(width=160, height=96)
    key = build_study_set(pairs, tmp_path / "realism", tmp_path / "keys" / "realism.json", "realism", "incontext_15f",
                          render_pair=render.render_pair, settings=settings, progress=False)
    manifest = json.loads((tmp_path / "realism" / "manifest.json").read_text())
    assert manifest["video"]["width"] == 160 and len(manifest["pairs"]) == 2
    for p in manifest["pairs"]:
        video = tmp_path / "realism" / p["video"]
        assert file_sha256(video) == p["sha256"]
        frames, _ = imageio_ffmpeg.count_frames_and_secs(str(video))
        assert frames == 8
        text = video.read_bytes().decode("latin-1").lower()  # 5+ letters: see test_no_method_name_in_the_pages_files
        assert not any(n in text for n in (key["ours"], "incontext", "baseline")), p["video"]
