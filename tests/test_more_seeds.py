"""experiments/more_seeds.py: new seeds of a finished run land in the committed records beside seeds 0-2, each file
with its digest, the report's paths relative (no machine's absolute path), the evaluations under their seed's place
in the seed list; and the plan is the one the issue asks for (RL and RL+BC-ES first)."""

import json

import pytest

from conftest import load_experiment
from singlib.evaluation import load_results, save_results
from singlib.files import atomic_write_bytes, atomic_write_json, atomic_write_text, read_json, verify_digest
from singlib.training import Member


@pytest.fixture(scope="module")
def more_seeds():
    return load_experiment("more_seeds")


def test_rl_and_rl_bc_es_train_first(more_seeds):
    assert more_seeds.AGENTS[0] == ("paper", ("rl",)) and more_seeds.AGENTS[1] == ("beyond", ("rl-bc-es",))
    assert more_seeds.COMMITTED_SEEDS == (0, 1, 2)


def finished_agent(run, report: dict):
    """A finished RL seed-3 agent in ``run``: its files (each with a digest), ``report`` and both evaluations."""
    agent = run / "agents" / "rl_seed3"
    agent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(agent / "config.json", {"config": {"epochs": 50}}, digest=True)
    atomic_write_text(agent / "log.csv", "epoch,validation\n1,0.9\n", digest=True)
    for name in ("actor.pt", "actor_last.pt"):
        atomic_write_bytes(agent / name, name.encode(), digest=True)
    atomic_write_text(agent / "report.json", json.dumps({"policy": "rl", "seed": 3, **report}), digest=True)
    for suffix in ("", "_last"):
        evaluation = {"policy": "rl", "episodes": 2, "success_rate": 0.5, "records": [],
                      "model": f"runs/paper/agents/rl_seed3/actor{suffix}.pt"}
        save_results(evaluation, run / "evaluations" / f"rl_3{suffix}.json")


def test_a_finished_agent_is_published_beside_the_committed_seeds(more_seeds, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    run, records = tmp_path / "runs" / "paper", tmp_path / "results" / "paper"
    finished_agent(run, {"dataset": str(run / "dataset"), "autoencoder_path": str(run / "autoencoder.pt")})
    (records / "evaluations").mkdir(parents=True)
    seed_zero = {"policy": "rl", "episodes": 2, "success_rate": 1.0, "records": []}
    save_results(seed_zero, records / "evaluations" / "rl_0.json")
    before = (records / "evaluations" / "rl_0.json").read_bytes()

    more_seeds.publish(run, records, [Member("rl", 3)], [0, 1, 2, 3, 4])

    target = records / "agents" / "rl_seed3"
    for name in ("config.json", "log.csv", "actor.pt", "actor_last.pt", "report.json"):
        verify_digest(target / name, name)                  # copied with a sidecar that matches
    report = read_json(target / "report.json", "report")
    assert (report["dataset"], report["autoencoder_path"]) == ("runs/paper/dataset", "runs/paper/autoencoder.pt")
    assert load_results(records / "evaluations" / "rl_3_last.json")["model"].endswith("rl_seed3/actor_last.pt")
    assert (records / "evaluations" / "rl_0.json").read_bytes() == before, "seed 0's record is untouched"


def test_publishing_a_resumed_agent_again_keeps_the_training_calls_time(more_seeds, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    run, records = tmp_path / "runs" / "paper", tmp_path / "results" / "paper"

    def publish_with(report: dict) -> dict:
        finished_agent(run, {"dataset": "d", "autoencoder_path": "a", **report})
        more_seeds.publish(run, records, [Member("rl", 3)], [0, 1, 2, 3, 4])
        return read_json(records / "agents" / "rl_seed3" / "report.json", "report")

    assert publish_with({"best_epoch": 7, "call_seconds": 4000.0})["call_seconds"] == 4000.0
    assert publish_with({"best_epoch": 7, "call_seconds": 3.0})["call_seconds"] == 4000.0, "a re-finish keeps it"
    changed = publish_with({"best_epoch": 9, "call_seconds": 5.0})
    assert (changed["best_epoch"], changed["call_seconds"]) == (9, 5.0), "a report that changed is the new one"


def test_a_path_outside_the_working_folder_is_kept_as_it_is(more_seeds, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert more_seeds.relative_to_here(str(tmp_path / "runs" / "x")) == "runs/x"
    outside = str(tmp_path.parent / "elsewhere")
    assert more_seeds.relative_to_here(outside) == outside
