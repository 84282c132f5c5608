"""experiments/compare_runs.py: when two full runs agree within seed noise (the rule results/paper was replaced by)."""

from __future__ import annotations

import shutil

from conftest import load_experiment

from singlib.evaluation import load_results, save_results, summarize
from singlib.files import results_root
from singlib.terminal import Ending

compare_runs = load_experiment("compare_runs")
PAPER = results_root() / "paper"


def _lose_scenes(run, policy: str, scenes: int):
    """Turn the first ``scenes`` singulations of every seed of ``policy`` (best checkpoints) into falls."""
    for path in sorted((run / "evaluations").glob(f"{policy}_[0-9].json")):
        results = load_results(path)
        won = [r for r in results["records"] if r["terminal"] == Ending.SINGULATED][:scenes]
        for record in won:
            record["terminal"] = Ending.FELL
        save_results({**results, **summarize(results["records"])}, path)


def test_a_run_agrees_with_itself_and_not_with_a_copy_that_lost_ten_points(tmp_path):
    rows, agree, sd = compare_runs.compare(PAPER, PAPER)
    assert agree and sd > 0 and all(r["difference"] == 0 for r in rows)
    assert {r["verdict"] for r in rows} == {"the same episodes", "within seed noise"}

    worse = tmp_path / "worse"
    shutil.copytree(PAPER, worse)
    _lose_scenes(worse, "rl", 20)                                   # 10 points on every seed, on 200 scenes
    rows, agree, _ = compare_runs.compare(PAPER, worse)
    verdicts = {(r["policy"], r["checkpoint"]): r["verdict"] for r in rows}
    assert not agree
    assert verdicts.pop(("rl", "best")) == "outside seed noise"
    assert set(verdicts.values()) == {"the same episodes", "within seed noise"}
    text = compare_runs.markdown(rows, PAPER, worse, agree, 0.02, ("first run", "second run"))
    assert "# first run (first) against second run (second)" in text and "do not agree" in text
