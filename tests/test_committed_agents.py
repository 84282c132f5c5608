"""The reported agents' actors committed beside their records (results/<run>/agents/) play from a clone as they did
in the run: behind the run's autoencoder, committed as results/paper/autoencoder.pt, found by the digest the actor
records (singlib.agents.default_autoencoder), not by the run's folder, which a clone does not have."""

import shutil
from pathlib import Path

import numpy as np
import pytest

import singlib.ddpg_training
from singlib.agents import RECORDS_AUTOENCODER, LearnedPolicy, default_autoencoder, shipped_model
from singlib.env import SingulationEnv
from singlib.evaluation import load_results

ROOT = Path(__file__).resolve().parents[1]
ACTORS = sorted((ROOT / "results").glob("*/agents/*/actor.pt"))


@pytest.fixture
def elsewhere(tmp_path, monkeypatch):
    """As in a clone on another machine: the run folder each actor records (an absolute path) is not there."""
    load_actor = singlib.ddpg_training.load_actor

    def load_without_the_run(path, *args, **kwargs):
        actor, config, extra = load_actor(path, *args, **kwargs)
        return actor, config, {**extra, "autoencoder_path": str(tmp_path / "runs" / "paper" / "autoencoder.pt")}

    monkeypatch.setattr(singlib.ddpg_training, "load_actor", load_without_the_run)
    monkeypatch.chdir(tmp_path)
    return load_without_the_run


def test_there_are_committed_actors_and_the_runs_autoencoder():
    assert len(ACTORS) >= 10
    assert (ROOT / "results" / "paper" / RECORDS_AUTOENCODER).is_file()


@pytest.mark.parametrize("actor", ACTORS, ids=lambda p: p.parent.name)
def test_a_committed_actor_plays_its_recorded_first_push_without_the_runs_folder(actor, elsewhere):
    policy = LearnedPolicy.load(actor)
    assert policy.actor_input.path.resolve() == (ROOT / "results" / "paper" / RECORDS_AUTOENCODER).resolve()
    run, seed = actor.parents[2], actor.parent.name.split("_seed")[1].split("_")[0]
    record = load_results(run / "evaluations" / f"{actor.parent.name.split('_seed')[0]}_{seed}.json")["records"][0]
    _, info = SingulationEnv().reset(seed=record["scene_seed"])
    action = np.asarray(policy.act(info["visual_state"], info), np.float32)
    assert action.tolist() == record["actions"][0]


def test_an_autoencoder_with_another_digest_beside_the_records_is_not_taken(elsewhere, tmp_path):
    agent = tmp_path / "results" / "paper" / "agents" / ACTORS[0].parent.name
    agent.mkdir(parents=True)
    for name in ("actor.pt", "SHA256SUMS"):
        shutil.copyfile(ACTORS[0].parent / name, agent / name)
    shutil.copyfile(shipped_model("autoencoder"), tmp_path / "results" / "paper" / RECORDS_AUTOENCODER)
    _, _, extra = elsewhere(agent / "actor.pt")
    assert default_autoencoder(agent / "actor.pt", extra) == shipped_model("autoencoder")
    with pytest.raises(ValueError, match="was trained with another autoencoder"):
        LearnedPolicy.load(agent / "actor.pt")
