"""moglow study analyse: the statistics against scipy's reference functions, the letter
display, rater screening, on simulated ratings with known effects."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import stats

from moglow.formats.atomic import write_json
from moglow.study.analyse import analyse_study, summarise
from moglow.study.answers import ANSWERS, Answers
from moglow.study.manifest import FORMAT_VERSION, MANIFEST
from moglow.study.order import rater_order, williams_rows
from moglow.study.stats import letters, mean_ci, one_way_anova, tukey_hsd


def groups_with_effects(seed=0, sizes=(40, 35, 50, 45), means=(4.4, 3.3, 3.2, 2.0)):
    rng = np.random.default_rng(seed)
    return [np.clip(np.round(rng.normal(m, 0.8, n)), 1, 5) for m, n in zip(means, sizes)]


def test_anova_matches_scipy():
    groups = groups_with_effects()
    ours, ref = one_way_anova(groups), stats.f_oneway(*groups)
    assert ours["F"] == pytest.approx(ref.statistic, rel=1e-10)
    assert ours["p"] == pytest.approx(ref.pvalue, rel=1e-8, abs=1e-300)
    assert (ours["df_between"], ours["df_within"]) == (3, 170 - 4)


def test_tukey_matches_scipy_and_finds_the_known_effects():
    groups = groups_with_effects()
    ref = stats.tukey_hsd(*groups)
    ci = ref.confidence_interval(0.95)
    pairs = tukey_hsd(groups)
    for p in pairs:
        i, j = p["i"], p["j"]
        assert p["difference"] == pytest.approx(ref.statistic[i, j], rel=1e-10)
        assert p["p"] == pytest.approx(ref.pvalue[i, j], rel=1e-4, abs=1e-9)
        assert (p["low"], p["high"]) == pytest.approx((ci.low[i, j], ci.high[i, j]), rel=1e-4)
    significant = {(p["i"], p["j"]) for p in pairs if p["p"] < 0.05}
    assert (1, 2) not in significant  # 3.3 vs 3.2: no real effect
    assert {(0, 1), (0, 2), (0, 3), (1, 3), (2, 3)} <= significant


def test_mean_ci_matches_scipy():
    scores = groups_with_effects()[1]
    mean, low, high = mean_ci(scores)
    ref = stats.t.interval(0.95, scores.size - 1, loc=scores.mean(), scale=stats.sem(scores))
    assert mean == pytest.approx(scores.mean())
    assert (low, high) == pytest.approx(ref)


def test_letters():
    assert letters([4.0, 3.4, 3.3, 2.0], {(0, 1), (0, 2), (0, 3), (1, 3), (2, 3)}) == ["a", "b", "b", "c"]
    assert letters([4.0, 3.0, 2.0], {(0, 2)}) == ["a", "ab", "b"]
    assert letters([1.0, 2.0], set()) == ["a", "a"]


def test_williams_orders_are_balanced():
    for n in (4, 5):
        rows = williams_rows(n)
        assert all(sorted(r) == list(range(n)) for r in rows)
        assert all(sorted(col) == sorted(list(range(n)) * (len(rows) // n)) for col in rows.T)  # positions
        follows = {}
        for r in rows:
            for a, b in zip(r[:-1], r[1:]):
                follows[(a, b)] = follows.get((a, b), 0) + 1
        assert len(set(follows.values())) == 1 and len(follows) == n * (n - 1)  # carry-over
    ids = [f"v{k}" for k in range(6)]
    assert rater_order(ids, 3, seed=1) == rater_order(ids, 3, seed=1) != rater_order(ids, 4, seed=1)


def simulated_study(tmp_path, seed=0):
    """A manifest with GT, MG, LSTM (true means 4.2, 3.4, 2.5) and a bottom line, and ratings
    of 12 raters, of whom 3 score the bottom line 4 or 5 (and rate at random)."""
    conditions = ["GT", "MG", "LSTM", "BL-MG"]
    stimuli = [
        {"id": f"v{k:03d}", "condition": c, "segment": f"s{k % 4:02d}", "bottom_line": c == "BL-MG"}
        for k, c in enumerate(c for c in conditions for _ in range(4))
    ]
    manifest = {
        "format_version": FORMAT_VERSION,
        "conditions": conditions,
        "bottom_line_conditions": ["BL-MG"],
        "stimuli": stimuli,
        "question": {
            "text": "How human-like does the gesture motion appear?",
            "low": "not at all",
            "high": "completely",
        },
    }
    write_json(tmp_path / MANIFEST, manifest)
    truth = {"GT": 4.2, "MG": 3.4, "LSTM": 2.5, "BL-MG": 1.3}
    rng = np.random.default_rng(seed)
    answers = Answers(tmp_path / ANSWERS)
    careless = set()
    for r in range(12):
        rater, _ = answers.new_rater()
        bad = r % 4 == 3
        if bad:
            careless.add(rater)
        for position, s in enumerate(stimuli):
            mean = 3.0 if bad else truth[s["condition"]]
            score = int(np.clip(np.round(rng.normal(mean, 0.7)), 1, 5))
            if bad and s["condition"] == "BL-MG" and position == 12:
                score = 5
            answers.add(rater, s["id"], "main", position, score)
        answers.add(rater, stimuli[0]["id"], "training", 0, 5)  # practice: never analysed
    answers.close()
    return manifest, careless


def test_analysis_screens_raters_and_reports(tmp_path):
    manifest, careless = simulated_study(tmp_path)
    report = analyse_study(tmp_path)
    result = summarise(manifest, Answers(tmp_path / ANSWERS).ratings())
    assert set(result["excluded_raters"]) >= careless
    assert result["judgements"] == 12 * 16
    assert result["excluded_fraction"] == pytest.approx(len(result["excluded_raters"]) / 12)
    assert result["tested_conditions"] == ["GT", "MG", "LSTM"]
    assert result["raters_complete"] == 12
    assert result["ratings_per_stimulus"] == {
        "min": 12 - len(result["excluded_raters"]),
        "median": 12.0 - len(result["excluded_raters"]),
        "max": 12 - len(result["excluded_raters"]),
    }
    kept = [s for r, sid, s in Answers(tmp_path / ANSWERS).ratings() if r not in result["excluded_raters"]]
    assert sum(c["ratings"] for c in result["conditions"].values()) == len(kept)
    assert all(v["ratings"] == 12 - len(result["excluded_raters"]) for v in result["per_stimulus"].values())
    gt, mg, lstm = (result["conditions"][c]["mean"] for c in ("GT", "MG", "LSTM"))
    assert gt > mg > lstm
    assert result["letters"] == {"GT": "a", "MG": "b", "LSTM": "c"}
    assert result["anova"]["p"] < 1e-6
    text = report.read_text()
    assert (
        "12 raters rated every stimulus" in text
        and "F(2, " in text
        and "| GT |" in text
        and (tmp_path / "analysis" / "figure3.png").stat().st_size > 1000
    )
    # the threshold is the paper's rule: raters scoring any bottom line above 3 go
    lenient = summarise(manifest, Answers(tmp_path / ANSWERS).ratings(), threshold=5)
    assert lenient["excluded_raters"] == []


def test_analyse_needs_ratings(tmp_path, capsys):
    from moglow.cli import main

    simulated_study(tmp_path)
    (tmp_path / ANSWERS).unlink()
    assert main(["study", "analyse", str(tmp_path)]) == 2
    assert "no answers.sqlite yet; collect ratings with `moglow study serve" in capsys.readouterr().err
    Answers(tmp_path / ANSWERS).close()
    assert main(["study", "analyse", str(tmp_path)]) == 2
    assert "holds no ratings yet" in capsys.readouterr().err


def test_questions():
    from moglow.errors import ConfigError
    from moglow.study.manifest import question

    assert question("appropriateness")["text"] == "How appropriate are the gestures for the speech?"
    assert question(" How natural is the motion? ")["text"] == "How natural is the motion?"
    with pytest.raises(ConfigError, match="human-likeness or appropriateness"):
        question("naturalness")


def test_one_kept_rater_draws_no_letters_and_writes_strict_json(tmp_path):
    manifest, careless = simulated_study(tmp_path)
    ratings = Answers(tmp_path / ANSWERS).ratings()
    keep = sorted({r for r, _, _ in ratings} - careless)[:1]
    one = [(r, s, score) for r, s, score in ratings if r in keep or r in careless]
    result = summarise(manifest, one)
    assert len(result["excluded_raters"]) == len(careless)
    assert result["anova"] is None and result["tukey"] == [] and result["letters"] == {}
    assert (
        "need ratings from at least 2 kept raters" in result["tests_skipped"]
        and "(1 rater kept)" in result["tests_skipped"]
    )


def test_an_analysis_with_zero_variance_is_valid_json_and_says_the_tests_need_more_raters(tmp_path):
    import sqlite3

    simulated_study(tmp_path)
    db = sqlite3.connect(tmp_path / ANSWERS)
    raters = [r for (r,) in db.execute("SELECT DISTINCT rater FROM ratings ORDER BY rater")]
    db.execute("DELETE FROM ratings WHERE rater != ?", (raters[0],))
    db.execute("UPDATE ratings SET score = 3")
    db.commit()
    db.close()
    report = analyse_study(tmp_path).read_text()

    def refuse(constant):
        raise ValueError(f"{constant} is not JSON")

    json.loads((tmp_path / "analysis" / "analysis.json").read_text(), parse_constant=refuse)
    assert "No significance tests and no letters" in report and "1 rater, " in report and "0 raters excluded" in report
    assert "F(" not in report
