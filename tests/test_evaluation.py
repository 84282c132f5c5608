"""The evaluation harness: scene sets, Wilson intervals, worker independence, records, JSON, the CLI."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from singlib.agents import ModelNotFoundError, make_policy
from singlib.env import SingulationEnv
from singlib.evaluation import evaluate, load_results, save_results, summarize
from singlib.stats import wilson_interval
from singlib.rollout import run_episode, scene_seeds


def test_scene_sets_are_fixed_and_disjoint():
    evaluation = scene_seeds("evaluation", 200, 1)
    assert evaluation == scene_seeds("evaluation", 200, 1)
    assert evaluation[:50] == scene_seeds("evaluation", 50, 1)
    validation = scene_seeds("validation", 1000, 1)
    assert not set(evaluation) & set(validation)
    assert max(evaluation) < 2 ** 31 <= min(validation)
    assert scene_seeds("evaluation", 200, 2) != evaluation
    with pytest.raises(ValueError, match="scene set"):
        scene_seeds("test", 3)


def test_wilson_interval():
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)
    lo, hi = wilson_interval(198, 200)
    assert lo == pytest.approx(0.9643, abs=1e-3) and hi == pytest.approx(0.9972, abs=1e-3)
    lo, hi = wilson_interval(50, 100)
    assert 0.5 - lo == pytest.approx(hi - 0.5)
    assert wilson_interval(0, 0) == (0.0, 1.0)


def test_summarize_counts_and_pushes():
    records = [{"terminal": t, "pushes": p} for t, p in
               [("singulated", 2), ("singulated", 4), ("fell", 1), ("invalid", 3), ("max_steps", 15)]]
    s = summarize(records)
    assert s["success_rate"] == pytest.approx(0.4)
    assert s["success_rate_code"] == pytest.approx(0.5)      # invalid left out of the denominator
    assert s["fell_rate"] == pytest.approx(0.2)
    assert s["mean_pushes"] == pytest.approx(3.0) and s["std_pushes"] == pytest.approx(math.sqrt(2))
    assert s["terminal_counts"] == {"singulated": 2, "fell": 1, "invalid": 1, "max_steps": 1}


def test_records_hold_heuristic_actions_on_every_visited_state():
    record = run_episode(SingulationEnv(), make_policy("es"), scene_seeds("evaluation", 1)[0])
    assert len(record["actions"]) == len(record["es_actions"]) == len(record["les_actions"]) == record["pushes"]
    np.testing.assert_allclose(record["actions"], record["es_actions"])  # ES's own actions
    assert record["terminal"] in ("singulated", "fell", "invalid", "max_steps")


def test_two_workers_give_the_same_results_as_one():
    one = evaluate("random", episodes=6, workers=1, progress=False)
    two = evaluate("random", episodes=6, workers=2, progress=False)
    assert one["records"] == two["records"]
    assert one["success_rate"] == two["success_rate"]


def test_a_shared_pool_gives_the_same_results_and_stays_open_for_the_next_evaluation():
    from singlib.processes import worker_pool

    alone = evaluate("random", episodes=6, workers=1, progress=False)
    with worker_pool(2) as pool:
        first = evaluate("random", episodes=6, pool=pool, progress=False)
        second = evaluate("es", episodes=2, workers=1, pool=pool, progress=False)    # the pool's two workers
    assert first["records"] == alone["records"] and first["workers"] == second["workers"] == 2
    assert second["records"] == evaluate("es", episodes=2, workers=1, progress=False)["records"]


def test_learned_policies_without_a_model_fail_cleanly():
    with pytest.raises(ModelNotFoundError, match="no trained model for policy 'rl-es'"):
        make_policy("rl-es", model="no/such/actor.pt")
    with pytest.raises(ValueError, match="unknown policy"):
        make_policy("greedy")


def test_save_and_load(tmp_path):
    results = evaluate("es", episodes=3, workers=1, progress=False)
    path = save_results(results, tmp_path / "es.json")
    assert load_results(path)["records"] == json.loads(json.dumps(results["records"]))
    assert not list(tmp_path.glob("*.tmp"))
    (tmp_path / "bad.json").write_text("{not json", encoding="utf-8")
    with pytest.raises(ValueError, match=r"bad\.json"):
        load_results(tmp_path / "bad.json")
    with pytest.raises(FileNotFoundError, match=r"nothing\.json"):
        load_results(tmp_path / "nothing.json")


def test_cli_evaluate_writes_the_documented_json(tmp_path):
    out = tmp_path / "les.json"
    run = subprocess.run([sys.executable, "-m", "singlib.cli", "evaluate", "--policy", "les", "--episodes", "4",
                          "--seed", "3", "--workers", "1", "--out", str(out), "--quiet"],
                         capture_output=True, text=True, check=True)
    assert "success" in run.stdout
    results = json.loads(out.read_text(encoding="utf-8"))
    for key in ("policy", "episodes", "seed", "success_rate", "success_ci", "success_rate_code", "fell_rate",
                "mean_pushes", "std_pushes", "config", "records"):
        assert key in results
    assert results["policy"] == "les" and results["episodes"] == 4 and results["seed"] == 3
    assert 0 <= results["success_rate"] <= 1 and len(results["records"]) == 4
    assert {"scene_seed", "pushes", "terminal", "actions", "es_actions", "les_actions"} <= set(results["records"][0])
    rl = subprocess.run([sys.executable, "-m", "singlib.cli", "evaluate", "--policy", "rl", "--episodes", "2",
                         "--model", str(tmp_path / "missing.pt")], capture_output=True, text=True)
    assert rl.returncode == 2 and "no trained model for policy 'rl'" in rl.stderr


def test_wilson_interval_has_exact_ends():
    assert wilson_interval(10, 10)[1] == 1.0 and wilson_interval(0, 10)[0] == 0.0


def test_a_runs_evaluations_load_by_policy_seed_and_checkpoint(tmp_path):
    import shutil

    from singlib.files import results_root
    from singlib.reproduce import evaluation_file, load_evaluations

    assert evaluation_file(tmp_path, "es").name == "es.json"
    assert evaluation_file(tmp_path, "rl-es", 2).name == "rl-es_2.json"
    assert evaluation_file(tmp_path, "rl-es", 2, "last").name == "rl-es_2_last.json"
    with pytest.raises(ValueError, match="checkpoint must be one of"):
        evaluation_file(tmp_path, "rl", 0, "final")

    committed = results_root() / "cpu-budget" / "evaluations"             # the batch-128 run: best checkpoints only
    runs = load_evaluations(committed)
    assert {p: len(r) for p, r in runs.items()} == {"es": 1, "les": 1, "rl": 3, "rl-es": 3, "rl-les": 3}
    assert all(r["policy"] == p for p, rs in runs.items() for r in rs)
    with pytest.raises(FileNotFoundError, match=r"no last evaluations of rl .*rl_0_last\.json"):
        load_evaluations(committed, "last")

    copy = tmp_path / "evaluations"
    shutil.copytree(committed, copy)
    edited = (copy / "rl_1.json").read_text(encoding="utf-8").replace('"pushes": 1', '"pushes": 2', 1)
    (copy / "rl_1.json").write_text(edited, encoding="utf-8")
    with pytest.raises(ValueError, match=r"rl_1\.json"):
        load_evaluations(copy)


def test_a_reproduction_stage_evaluates_on_one_pool_that_starts_no_process_until_needed(tmp_path):
    import multiprocessing

    from singlib.config import ReproductionConfig
    from singlib.evaluation import evaluation_pool
    from singlib.reproduce import ReproductionRun, evaluate_cached

    run = ReproductionRun(out=tmp_path, config=ReproductionConfig(workers=2, episodes=4), progress=False)
    with evaluation_pool(run.workers) as pool:
        assert pool.workers == 2 and multiprocessing.active_children() == []
        first = evaluate_cached(tmp_path / "es.json", "es", run, pool=pool)
        again = evaluate_cached(tmp_path / "es.json", "es", run, pool=pool)       # read from its file
        random = evaluate_cached(tmp_path / "random.json", "random", run, pool=pool)
    assert first["records"] == again["records"] == evaluate("es", episodes=4, workers=1, progress=False)["records"]
    assert random["records"] == evaluate("random", episodes=4, workers=1, progress=False)["records"]
    with evaluation_pool(1) as pool:
        assert pool is None


def test_an_evaluation_stopped_midway_plays_only_the_rest_and_gives_the_same_records(tmp_path, monkeypatch):
    """The progress file keeps the finished episodes (chunk by chunk); after a stop (here a crash after 8 of 20
    episodes) the same call plays only the episodes it lacks and returns the records of an uninterrupted run; the
    file is gone at the end."""
    import singlib.evaluation as evaluation

    reference = evaluate("es", episodes=20, workers=1, progress=False)
    progress = tmp_path / ".out.json.progress"
    played, original = [], evaluation.run_episode

    def crashing(env, policy, seed):
        if len(played) == 8:
            raise MemoryError("the machine ran out of memory")
        played.append(seed)
        return original(env, policy, seed)

    monkeypatch.setattr(evaluation, "run_episode", crashing)
    with pytest.raises(MemoryError):
        evaluate("es", episodes=20, workers=1, progress=False, keep_progress=progress)
    kept = sum(r is not None for r in json.loads(progress.read_text("utf-8"))["records"])
    assert progress.exists() and 0 < kept <= 8, "the finished chunks of episodes are kept"

    played.clear()
    monkeypatch.setattr(evaluation, "run_episode", lambda env, policy, seed: played.append(seed) or original(
        env, policy, seed))
    resumed = evaluate("es", episodes=20, workers=1, progress=False, keep_progress=progress)
    assert len(played) == 20 - kept, "only the episodes the stopped run had not kept"
    assert json.dumps(resumed["records"]) == json.dumps(reference["records"])
    assert not progress.exists() and not (tmp_path / ".out.json.progress.sha256").exists()


def test_progress_of_another_evaluation_is_not_reused(tmp_path, monkeypatch):
    progress = tmp_path / "p"
    first = evaluate("es", episodes=6, workers=1, progress=False, keep_progress=progress)
    assert not progress.exists()
    # a progress file left by an evaluation of another policy: everything is played again
    from singlib.files import atomic_write_text, json_text

    atomic_write_text(progress, json_text({"identity": {"policy": "les"}, "records": [first["records"][0]] * 6}),
                      digest=True)
    again = evaluate("es", episodes=6, workers=1, progress=False, keep_progress=progress)
    assert json.dumps(again["records"]) == json.dumps(first["records"])
