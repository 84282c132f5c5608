"""experiments/d3rlpy_baselines.py on a tiny dataset (40 transitions) and an untrained autoencoder (16 units).

Needs d3rlpy, which lives in its own venv (it pins gymnasium 1.0.0): ``bash experiments/d3rlpy_setup.sh``, then
``.venv-d3rlpy/bin/python -m pytest tests/test_d3rlpy.py``. Elsewhere the whole file is skipped.
"""

import json
import math
import os
import shutil

from pathlib import Path

import numpy as np
import pytest

d3rlpy = pytest.importorskip("d3rlpy", reason="d3rlpy is not installed: it has its own venv, "
                             "`bash experiments/d3rlpy_setup.sh` (see experiments/README.md)")

import torch  # noqa: E402
from conftest import load_experiment  # noqa: E402
from d3rlpy.dataset import BasicTransitionPicker  # noqa: E402

from singlib.actor_input import ActorInput, training_arrays  # noqa: E402
from singlib.autoencoder import ConvAutoencoder, LatentScaler, save_autoencoder  # noqa: E402
from singlib.config import AutoencoderConfig  # noqa: E402
from singlib.dataset import collect  # noqa: E402
from singlib.env import SingulationEnv  # noqa: E402
from singlib.files import atomic_write_json, file_digest, read_json, verify_digest  # noqa: E402
from singlib.rollout import scene_seeds  # noqa: E402

baselines = load_experiment("d3rlpy_baselines")

TRANSITIONS = 40
BATCH = 16
STEPS_PER_EPOCH = math.ceil(TRANSITIONS / BATCH)   # 3: odd, so TD3's every-2nd-step actor update spans epochs
RUNS = {"td3+bc": "td3+bc_sparse_seed0", "iql": "iql_sparse_seed0", "cql": "cql_sparse_seed0", "bc": "bc_es_seed0"}
"""The tiny run's folder of each algorithm: the sparse reward, and BC on ES's actions."""
RUN_FILES = ("result.json", "progress.json", "policy_epoch001.pt", "policy_epoch002.pt", "model_last.d3")


def tiny(epochs=2, episodes=2, bench_steps=0) -> list[str]:
    """The options of a tiny run: seed 0, 2 epochs of 3 steps, 2 validation scenes, 2 evaluation scenes, no
    benchmark."""
    return ["--seeds", "0", "--epochs", str(epochs), "--batch-size", str(BATCH), "--validation-scenes", "2",
            "--episodes", str(episodes), "--bench-steps", str(bench_steps)]


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    """A `singlib reproduce`-like folder: dataset/ (40 random pushes) and autoencoder.pt (untrained, 16 units)."""
    root = tmp_path_factory.mktemp("d3rlpy_run")
    collect(TRANSITIONS, root / "dataset", seed=3, workers=1, episodes_per_chunk=4, progress=False)
    config = AutoencoderConfig(latent_dim=16)
    rng = np.random.default_rng(0)
    scaler = LatentScaler(rng.normal(size=16).astype(np.float32), rng.uniform(0.5, 2, 16).astype(np.float32))
    save_autoencoder(root / "autoencoder.pt", ConvAutoencoder(config), scaler, config)
    return root


@pytest.fixture(scope="module")
def trained(run_folder, tmp_path_factory):
    """One uninterrupted tiny run of each algorithm (``RUNS``), 2 epochs of 3 steps: its --out."""
    out = tmp_path_factory.mktemp("d3rlpy_out")
    assert baselines.main(["--run", str(run_folder), "--out", str(out), "--algorithms", *RUNS,
                           "--rewards", "sparse", "--imitate", "es", *tiny(bench_steps=2)]) == 0
    return out


def reward_buffer(run_folder, scheme="sparse"):
    dataset, per_state = baselines.load_inputs(run_folder / "dataset", run_folder / "autoencoder.pt")
    return baselines.make_buffer(baselines.episode_rows(dataset, per_state, scheme)), dataset, per_state


# --- d3rlpy's transitions are singlib's ----------------------------------------------------------------------------

def test_d3rlpy_transitions_equal_singlibs_training_arrays(run_folder):
    dataset, per_state = baselines.load_inputs(run_folder / "dataset", run_folder / "autoencoder.pt")
    rows = baselines.episode_rows(dataset, per_state, "es")
    ours = training_arrays(dataset, ActorInput(run_folder / "autoencoder.pt"), "es", cache_dir=run_folder / "dataset")
    assert ours["done"].any() and rows["timeouts"].any()     # both kinds of episode end are in the tiny dataset
    buffer = baselines.make_buffer(rows)
    baselines.check_same_transitions(buffer, dataset, per_state, "es")
    pick = BasicTransitionPicker()           # read back independently of the script's check, against singlib's
    picked = [pick(episode, i) for episode in buffer.episodes for i in range(episode.transition_count)]
    assert len(picked) == TRANSITIONS
    np.testing.assert_array_equal(np.stack([t.observation for t in picked]), ours["actor_obs"])
    np.testing.assert_array_equal(np.stack([t.action for t in picked]), ours["action"])
    np.testing.assert_array_equal(np.array([t.reward[0] for t in picked]), ours["reward"])
    np.testing.assert_array_equal(np.array([bool(t.terminal) for t in picked]), ours["done"])
    going_on = ~ours["done"]
    np.testing.assert_array_equal(np.stack([t.next_observation for t in picked])[going_on],
                                  ours["next_actor_obs"][going_on])


def _alter_reward(rows):
    rows["rewards"][0] += 1.0
    return rows


def _alter_action(rows):
    rows["actions"][5] = -rows["actions"][5]
    return rows


def _final_state(rows) -> int:
    """The row of the first cut episode's final state (flagged as a timeout)."""
    return int(np.flatnonzero(rows["timeouts"])[0])


def _alter_final_state(rows):              # the next observation of that episode's last push
    rows["observations"][_final_state(rows)] += 1.0
    return rows


def _cut_taken_as_terminal(rows):          # the final state flagged terminal: d3rlpy trains on it as a push
    final = _final_state(rows)
    rows["terminals"][final], rows["timeouts"][final] = 1.0, 0.0
    return rows


def _no_final_state_row(rows):             # the cut episode's last push flagged instead: it loses that push
    final = _final_state(rows)
    rows = {name: np.delete(column, final, axis=0) for name, column in rows.items()}
    rows["timeouts"][final - 1] = 1.0
    return rows


@pytest.mark.parametrize("alter, message", [
    (_alter_reward, r"d3rlpy's rewards differ from singlib's \(es reward\)"),
    (_alter_action, r"d3rlpy's actions differ"),
    (_alter_final_state, r"d3rlpy's next observations differ"),
    (_cut_taken_as_terminal, rf"d3rlpy sees {TRANSITIONS + 1} transitions, singlib's dataset has {TRANSITIONS}"),
    (_no_final_state_row, rf"d3rlpy sees {TRANSITIONS - 1} transitions, singlib's dataset has {TRANSITIONS}"),
])
def test_transition_check_refuses_an_altered_row(run_folder, alter, message):
    dataset, per_state = baselines.load_inputs(run_folder / "dataset", run_folder / "autoencoder.pt")
    rows = alter(baselines.episode_rows(dataset, per_state, "es"))
    with pytest.raises(AssertionError, match=message):
        baselines.check_same_transitions(baselines.make_buffer(rows), dataset, per_state, "es")


# --- a tiny run: its files, their digests, the best epoch ----------------------------------------------------------

def test_tiny_run_writes_every_file_with_its_digest(trained):
    for name in ("summary.json", "summary.md", "bench.json"):
        verify_digest(trained / name, name)
    summary = read_json(trained / "summary.json", "summary")
    assert summary["gradient_steps"] == 2 * STEPS_PER_EPOCH and summary["transitions"] == TRANSITIONS
    assert sorted(summary["runs"]) == ["bc/es", "cql/sparse", "iql/sparse", "td3+bc/sparse"]
    for algorithm, run in RUNS.items():
        key = f"{algorithm}/{'es' if algorithm == 'bc' else 'sparse'}"
        for name in RUN_FILES:
            verify_digest(trained / run / name, name)
        result = read_json(trained / run / "result.json", "result")
        assert result["epochs_done"] == 2 and result["settings"]["steps_per_epoch"] == STEPS_PER_EPOCH
        scores = result["validation"]
        assert len(scores) == 2 and set(scores) <= {0.0, 0.5, 1.0}        # 2 validation scenes
        assert result["best_epoch"] == 1 + scores.index(max(scores))      # the earliest best
        best, last = result["evaluation"]["best"], result["evaluation"]["last"]
        assert (best["epoch"], last["epoch"]) == (result["best_epoch"], 2)
        assert best["episodes"] == last["episodes"] == len(best["records"]) == 2
        assert result["policy_digests"]["last"] == file_digest(trained / run / "policy_epoch002.pt")
        row = summary["runs"][key]
        assert row["seeds"] == [0] and row["best"]["epochs"] == [result["best_epoch"]]
        assert row["best"]["success_rates"] == [best["success_rate"]]
        assert row["last"]["success_rates"] == [last["success_rate"]]
        assert f"| {key} | 1 | {100 * best['success_rate']:.1f} " in (trained / "summary.md").read_text("utf-8")
    bench = read_json(trained / "bench.json", "bench")
    assert {"singlib-ddpg", *RUNS} <= set(bench["seconds_per_step"])
    assert bench["ratio_to_singlib_ddpg"]["singlib-ddpg"] == 1.0


@pytest.mark.parametrize("scores, best_epoch", [([0.0, 0.5], 2), ([0.5, 0.5], 1)])
def test_best_epoch_is_the_earliest_best_validation(run_folder, trained, tmp_path, scores, best_epoch):
    """The trained run's folder with other validation scores (written as the script writes them) and no result:
    the next call only evaluates, and picks the earliest best epoch."""
    shutil.copytree(trained / "td3+bc_sparse_seed0", tmp_path / "td3+bc_sparse_seed0")
    (tmp_path / "td3+bc_sparse_seed0" / "result.json").unlink()
    progress_path = tmp_path / "td3+bc_sparse_seed0" / "progress.json"
    atomic_write_json(progress_path, {**read_json(progress_path, "progress"), "validation": scores}, digest=True)
    assert baselines.main(["--run", str(run_folder), "--out", str(tmp_path), "--algorithms", "td3+bc",
                           "--rewards", "sparse", *tiny(episodes=1)]) == 0
    result = read_json(tmp_path / "td3+bc_sparse_seed0" / "result.json", "result")
    assert result["best_epoch"] == result["evaluation"]["best"]["epoch"] == best_epoch
    assert read_json(tmp_path / "summary.json", "summary")["runs"]["td3+bc/sparse"]["best"]["epochs"] == [best_epoch]


def test_other_evaluation_scenes_evaluate_again_without_training(run_folder, trained, tmp_path):
    shutil.copytree(trained / "td3+bc_sparse_seed0", tmp_path / "td3+bc_sparse_seed0")
    trained_for = read_json(trained / "td3+bc_sparse_seed0" / "progress.json", "progress")["seconds_training"]
    assert baselines.main(["--run", str(run_folder), "--out", str(tmp_path), "--algorithms", "td3+bc",
                           "--rewards", "sparse", *tiny(episodes=1)]) == 0
    result = read_json(tmp_path / "td3+bc_sparse_seed0" / "result.json", "result")
    assert result["evaluation"]["best"]["episodes"] == result["evaluation"]["last"]["episodes"] == 1
    assert read_json(tmp_path / "summary.json", "summary")["episodes"] == 1
    assert result["epochs_done"] == 2 and result["seconds_training"] == trained_for      # not trained again


# --- resuming ------------------------------------------------------------------------------------------------------

class Stopped(Exception):
    """Stands for the process being killed."""


@pytest.mark.parametrize("algorithm", ["td3+bc", "cql"])
def test_a_run_stopped_after_epoch_1_and_resumed_equals_an_uninterrupted_one(run_folder, trained, tmp_path,
                                                                            monkeypatch, capsys, algorithm):
    """TD3+BC updates its actor and targets on every 2nd step of d3rlpy's step counter (3 steps an epoch here);
    CQL draws actions from torch's random generator at every step."""
    write = baselines.atomic_write_json

    def write_then_stop_after_epoch_1(path, content, **options):
        write(path, content, **options)
        if path.name == "progress.json" and content["epochs_done"] == 1:
            raise Stopped

    args = ["--run", str(run_folder), "--out", str(tmp_path), "--algorithms", algorithm, "--rewards", "sparse",
            *tiny()]
    with monkeypatch.context() as patch:
        patch.setattr(baselines, "atomic_write_json", write_then_stop_after_epoch_1)
        with pytest.raises(Stopped):
            baselines.main(args)
    run, reference = tmp_path / RUNS[algorithm], trained / RUNS[algorithm]
    assert not (run / "policy_epoch002.pt").exists()
    first_policy = file_digest(run / "policy_epoch001.pt")
    capsys.readouterr()
    assert baselines.main(args) == 0
    printed = capsys.readouterr().out
    assert "epoch 2/2" in printed and "epoch 1/2" not in printed        # it went on, it did not start again
    assert file_digest(run / "policy_epoch001.pt") == first_policy
    resumed = read_json(run / "result.json", "result")
    uninterrupted = read_json(reference / "result.json", "result")
    assert resumed["validation"] == uninterrupted["validation"]
    assert read_json(run / "progress.json", "progress")["validation"] == uninterrupted["validation"]
    for which in ("best", "last"):
        assert resumed["evaluation"][which]["records"] == uninterrupted["evaluation"][which]["records"]
    _, _, per_state = reward_buffer(run_folder)
    observations = torch.from_numpy(per_state)
    with torch.no_grad():
        actions = [torch.jit.load(str(folder / "policy_epoch002.pt"))(observations).numpy()
                   for folder in (run, reference)]
    np.testing.assert_array_equal(*actions)


# --- the adapter: a saved d3rlpy policy as a singlib policy --------------------------------------------------------

def visited_states(n=3):
    """n (visual state, info) pairs of one episode of random pushes on an evaluation scene."""
    env = SingulationEnv()
    _, info = env.reset(seed=scene_seeds("evaluation", 1)[0])
    rng = np.random.default_rng(0)
    states = []
    while len(states) < n:
        states.append((info["visual_state"], info))
        _, _, terminated, truncated, info = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        if terminated or truncated:
            _, info = env.reset(seed=scene_seeds("evaluation", 2)[1])
    return states


@pytest.mark.parametrize("algorithm", RUNS)
def test_policy_adapter_acts_as_d3rlpy_predicts(run_folder, trained, algorithm):
    run = RUNS[algorithm]
    actor_input = ActorInput(run_folder / "autoencoder.pt")
    policy = baselines.D3rlpyPolicy(trained / run / "policy_epoch002.pt", actor_input, algorithm)
    again = baselines.D3rlpyPolicy(trained / run / "policy_epoch002.pt", actor_input, algorithm)
    model = baselines.make_algorithm(algorithm, BATCH)
    model.build_with_dataset(reward_buffer(run_folder)[0])
    model.load_model(str(trained / run / "model_last.d3"))
    for visual_state, info in visited_states():
        action = policy.act(visual_state, info)
        assert action.shape == (2,) and action.dtype == np.float32 and np.all(np.abs(action) <= 1)
        np.testing.assert_array_equal(action, policy.act(visual_state, info))
        np.testing.assert_array_equal(action, again.act(visual_state, info))
        obs = actor_input(baselines.codes_from_visual_state(visual_state)[None],
                          np.asarray(info["edge_distances"])[None])
        np.testing.assert_allclose(action, model.predict(obs)[0], rtol=0, atol=1e-6)


class Overshooting(torch.nn.Module):
    """A policy whose first action leaves [-1, 1]: (2, -0.5) whatever it sees."""

    def forward(self, observations):
        return torch.tensor([[2.0, -0.5]]).expand(observations.shape[0], 2)


def test_policy_adapter_clips_to_the_action_box(run_folder, tmp_path):
    torch.jit.script(Overshooting()).save(str(tmp_path / "overshooting.pt"))
    policy = baselines.D3rlpyPolicy(tmp_path / "overshooting.pt", ActorInput(run_folder / "autoencoder.pt"), "big")
    for visual_state, info in visited_states():
        action = policy.act(visual_state, info)
        assert action.dtype == np.float32
        np.testing.assert_array_equal(action, [1.0, -0.5])


# --- bad input: one line naming the file ---------------------------------------------------------------------------

def one_line_error(capsys, argv) -> str:
    assert baselines.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


def test_a_run_folder_without_a_dataset_is_one_line(tmp_path, capsys):
    err = one_line_error(capsys, ["--run", str(tmp_path), "--out", str(tmp_path / "out")])
    assert str(tmp_path / "dataset") in err


@pytest.mark.parametrize("content", [None, b"not a torch file"])
def test_a_missing_or_corrupt_autoencoder_is_one_line(run_folder, tmp_path, capsys, content):
    autoencoder = tmp_path / "autoencoder.pt"
    if content is not None:
        autoencoder.write_bytes(content)
    err = one_line_error(capsys, ["--dataset", str(run_folder / "dataset"), "--autoencoder", str(autoencoder),
                                  "--out", str(tmp_path / "out")])
    assert str(autoencoder) in err


def test_going_on_with_other_settings_is_one_line(run_folder, trained, tmp_path, capsys):
    shutil.copytree(trained / "td3+bc_sparse_seed0", tmp_path / "td3+bc_sparse_seed0")
    err = one_line_error(capsys, ["--run", str(run_folder), "--out", str(tmp_path), "--algorithms", "td3+bc",
                                  "--rewards", "sparse", *tiny(epochs=3)])
    assert str(tmp_path / "td3+bc_sparse_seed0") in err and "other settings" in err


def test_a_corrupt_progress_file_is_one_line(run_folder, trained, tmp_path, capsys):
    shutil.copytree(trained / "td3+bc_sparse_seed0", tmp_path / "td3+bc_sparse_seed0")
    (tmp_path / "td3+bc_sparse_seed0" / "result.json").unlink()
    progress = tmp_path / "td3+bc_sparse_seed0" / "progress.json"
    progress.write_text(json.dumps({"epochs_done": 7}), encoding="utf-8")       # edited: its digest no longer fits
    err = one_line_error(capsys, ["--run", str(run_folder), "--out", str(tmp_path), "--algorithms", "td3+bc",
                                  "--rewards", "sparse", *tiny()])
    assert str(progress) in err


@pytest.mark.parametrize("option, value", [("--epochs", "0"), ("--batch-size", "0"), ("--episodes", "0"),
                                           ("--validation-scenes", "-1"), ("--bench-steps", "-1")])
def test_a_count_out_of_range_is_refused(tmp_path, capsys, option, value):
    with pytest.raises(SystemExit) as stopped:
        baselines.main(["--run", str(tmp_path), "--out", str(tmp_path / "out"), option, value])
    assert stopped.value.code == 2 and option in capsys.readouterr().err


def test_labels_bc_cannot_have_are_one_line(run_folder, tmp_path, capsys, monkeypatch):
    """singlib's heuristic_actions refuses a state without a target (or angles of another heuristic config)."""
    def refuse(*args, **kwargs):
        raise ValueError("the dataset has a push from a state without a visible target")

    monkeypatch.setattr(baselines, "heuristic_actions", refuse)
    err = one_line_error(capsys, ["--run", str(run_folder), "--out", str(tmp_path / "out"), "--algorithms", "bc",
                                  "--imitate", "es", *tiny()])
    assert str(run_folder / "dataset") in err and "without a visible target" in err


# --- the field's path: d3rlpy's own loader of singlib's Minari export -----------------------------------------------

@pytest.fixture(scope="module")
def minari_export(run_folder, tmp_path_factory):
    """The tiny dataset exported as a Minari dataset (latent observations), under a Minari root of its own:
    (the id, the loaded MinariDataset)."""
    pytest.importorskip("minari", reason='Minari is not in this venv (bash experiments/d3rlpy_setup.sh installs it)')
    from singlib.minari_export import export_minari

    root = tmp_path_factory.mktemp("minari_root")
    dataset_id = "test/d3rlpy-pushes-v0"
    exported = export_minari(run_folder / "dataset", dataset_id, "latent", run_folder / "autoencoder.pt", root=root)
    previous = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    yield dataset_id, exported
    if previous is None:
        os.environ.pop("MINARI_DATASETS_PATH", None)
    else:
        os.environ["MINARI_DATASETS_PATH"] = previous


def test_get_minari_loads_the_export_and_td3_plus_bc_fits_on_it(minari_export, tmp_path, monkeypatch):
    """d3rlpy.datasets.get_minari refused the export before (a step both terminated and truncated); now it loads
    it, recovers the env, and a TD3+BC fit of a few steps runs on it."""
    dataset_id, exported = minari_export
    buffer, env = d3rlpy.datasets.get_minari(dataset_id)
    episodes = list(exported.iterate_episodes())
    assert len(buffer.episodes) == len(episodes)
    assert sum(len(e.actions) for e in buffer.episodes) == sum(len(e.actions) for e in episodes) == exported.total_steps
    assert env.observation_space.shape == episodes[0].observations.shape[1:]
    monkeypatch.chdir(tmp_path)                                        # d3rlpy writes its logs into the folder
    algo = d3rlpy.algos.TD3PlusBCConfig(batch_size=8).create(device="cpu")
    algo.fit(buffer, n_steps=4, n_steps_per_epoch=2, show_progress=False, save_interval=10,
             logger_adapter=d3rlpy.logging.NoopAdapterFactory())
    action = algo.predict(episodes[0].observations[:1].astype(np.float32))
    assert action.shape == (1, 2) and np.all(np.abs(action) <= 1)


def test_get_minari_joins_t_plus_1_observations_with_t_actions(minari_export):
    """What docs/offline-rl.md warns of, measured: Minari keeps T + 1 observations an episode (the last one after the
    last action), get_minari concatenates them with the T actions of every episode, so from the second episode on
    d3rlpy's observation of a step is one earlier step's. experiments/d3rlpy_baselines.py builds its buffer itself
    (observations without the last of each episode), which test_d3rlpy_transitions_equal_singlibs_training_arrays
    checks."""
    dataset_id, exported = minari_export
    buffer, _ = d3rlpy.datasets.get_minari(dataset_id)
    episodes = list(exported.iterate_episodes())
    steps = sum(len(e.actions) for e in episodes)
    stacked = np.concatenate([e.observations for e in episodes])
    assert len(stacked) == steps + len(episodes)                      # the extra row of every episode
    second = buffer.episodes[1]
    first_length = len(episodes[0].actions)
    assert np.array_equal(second.observations[0], stacked[first_length])              # episode 1's final observation
    assert not np.array_equal(second.observations[0], episodes[1].observations[0])    # not episode 2's first
    measured = f"{len(stacked)} observations with {steps} actions over the {len(episodes)} episodes"
    guide = " ".join((Path(__file__).parents[1] / "docs" / "offline-rl.md").read_text(encoding="utf-8").split())
    assert measured in guide, f"docs/offline-rl.md should say what was measured: {measured}"
