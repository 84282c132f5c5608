"""The Minari export: a round trip against the chunks, the recovered env, the expert export and one-line errors."""

import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

minari = pytest.importorskip("minari", reason='Minari is not installed (pip install "singlib[minari]")')

import singlib  # noqa: E402
from singlib.agents import shipped_model  # noqa: E402
from singlib.autoencoder import ConvAutoencoder, LatentScaler, save_autoencoder  # noqa: E402
from singlib.cli import main  # noqa: E402
from singlib.config import AutoencoderConfig  # noqa: E402
from singlib.dataset import TERMINAL_CODES, chunk_path, read_chunk, collect  # noqa: E402
from singlib.minari_export import (ENV_ID, LATENT_ENV_ID, export_expert, export_minari,  # noqa: E402
                                   expert_scene_seeds, minari_root)
from singlib.rollout import scene_seeds  # noqa: E402
from singlib.terminal import Ending  # noqa: E402

TRANSITIONS = 40
SHAPED = {"es", "les"}


@pytest.fixture(scope="module")
def small_dataset(tmp_path_factory):
    folder = tmp_path_factory.mktemp("minari") / "data"
    collect(TRANSITIONS, folder, seed=3, workers=1, episodes_per_chunk=4, progress=False)
    return folder


@pytest.fixture(scope="module")
def tiny_autoencoder(tmp_path_factory):
    config = AutoencoderConfig(latent_dim=16)
    rng = np.random.default_rng(0)
    scaler = LatentScaler(rng.normal(size=16).astype(np.float32), rng.uniform(0.5, 2, 16).astype(np.float32))
    return save_autoencoder(tmp_path_factory.mktemp("ae") / "ae.pt", ConvAutoencoder(config), scaler, config)


@pytest.fixture(scope="module")
def exported(small_dataset, tiny_autoencoder, tmp_path_factory):
    root = tmp_path_factory.mktemp("minari_root")
    latent = export_minari(small_dataset, "test/pushes-latent-v0", "latent", tiny_autoencoder, root=root)
    image = export_minari(small_dataset, "test/pushes-image-v0", "image", root=root)
    return root, latent, image


def chunk_episodes(folder):
    """The singlib chunks' transitions grouped by episode, read straight from the files: {episode: arrays}."""
    episodes, k = {}, 0
    while chunk_path(folder, k).exists():
        chunk = read_chunk(chunk_path(folder, k))
        for number, seed in zip(np.unique(chunk["episode"]), chunk["scene_seed"], strict=False):
            moves = chunk["episode"] == number
            states = np.r_[chunk["state"][moves][0], chunk["next_state"][moves]]
            episodes[int(number)] = {"v": chunk["v"][states], "full_state": chunk["full_state"][states],
                                     "es_theta": chunk["es_theta"][states], "action": chunk["action"][moves],
                                     "terminal": chunk["terminal"][moves], "step": chunk["step"][moves],
                                     "scene_seed": int(seed)}
        k += 1
    return [episodes[n] for n in sorted(episodes)]


def test_the_spec_names_the_package_envs():
    assert (ENV_ID, LATENT_ENV_ID) == (singlib.ENV_ID, singlib.LATENT_ENV_ID)


def test_round_trip_equals_the_chunks(small_dataset, exported):
    _, latent, image = exported
    chunks = chunk_episodes(small_dataset)
    loaded = list(image.iterate_episodes())
    assert image.total_steps == latent.total_steps == TRANSITIONS
    assert len(loaded) == latent.total_episodes
    seeds = [m["seed"] for m in image.storage.get_episode_metadata(range(len(loaded)))]
    max_steps = singlib.SingulationConfig().max_steps
    for episode, chunk, seed in zip(loaded, chunks, seeds, strict=False):
        n = len(episode)
        assert seed == chunk["scene_seed"]
        np.testing.assert_array_equal(episode.actions, chunk["action"][:n])
        visual = episode.observations["visual_state"][:, 0]
        np.testing.assert_array_equal(visual, np.array([0, 128, 255], np.uint8)[chunk["v"][:n + 1]])
        np.testing.assert_array_equal(episode.observations["edge_distances"], chunk["full_state"][:n + 1, -4:])
        np.testing.assert_array_equal(episode.infos["full_state"], chunk["full_state"][:n + 1])
        np.testing.assert_array_equal(episode.infos["es_theta"], chunk["es_theta"][:n + 1])
        singulated = chunk["terminal"][:n] == TERMINAL_CODES[Ending.SINGULATED]
        fell = chunk["terminal"][:n] == TERMINAL_CODES[Ending.FELL]
        expected_sparse = np.where(singulated, 1.0, np.where(fell, -1.0, -1.0 / max_steps))
        np.testing.assert_allclose(episode.rewards, expected_sparse, rtol=1e-6)
        ended = np.isin(chunk["terminal"][:n], [TERMINAL_CODES[e] for e in Ending if e.terminated])
        np.testing.assert_array_equal(episode.terminations, ended)
        expected_truncations = (chunk["step"][:n] + 1 >= max_steps) & ~ended     # a terminal push is no time-out
        if n < len(chunk["action"]):                   # the episode the dataset's N cut: ends truncated
            expected_truncations[-1] = True
        np.testing.assert_array_equal(episode.truncations, expected_truncations)
        assert episode.terminations[-1] or episode.truncations[-1]
        assert not (episode.terminations & episode.truncations).any(), "d3rlpy's get_minari refuses both on a step"
        assert not (episode.terminations[:-1] | episode.truncations[:-1]).any()
        # shaped rewards, Minari's info convention: entry t + 1 belongs to push t
        assert np.isnan(episode.infos["reward_es"][0])
        assert np.all(episode.infos["reward_es"][1:][~(singulated | fell)] < 0)


def test_latent_observations_are_the_trainers_actor_inputs(small_dataset, tiny_autoencoder, exported):
    from singlib.actor_input import ActorInput, training_arrays
    from singlib.dataset import load_dataset

    _, latent, _ = exported
    arrays = training_arrays(load_dataset(small_dataset), ActorInput(tiny_autoencoder), "les")
    episodes = list(latent.iterate_episodes())
    np.testing.assert_array_equal(np.concatenate([e.observations[:-1] for e in episodes]), arrays["actor_obs"])
    np.testing.assert_array_equal(np.concatenate([e.observations[1:] for e in episodes]), arrays["next_actor_obs"])
    np.testing.assert_array_equal(np.concatenate([e.infos["reward_les"][1:] for e in episodes]), arrays["reward"])
    np.testing.assert_array_equal(np.concatenate([e.terminations for e in episodes]), arrays["done"])


@pytest.mark.parametrize("kind", ["latent", "image"])
def test_the_recovered_env_replays_an_episode(exported, kind):
    root, latent, image = exported
    dataset_id = latent.spec.dataset_id if kind == "latent" else image.spec.dataset_id
    with minari_root(root):
        loaded = minari.load_dataset(dataset_id)
    env = loaded.recover_environment()
    assert env.spec.id == (LATENT_ENV_ID if kind == "latent" else ENV_ID)
    assert env.observation_space == loaded.observation_space
    episode = next(iter(loaded.iterate_episodes()))
    seed = next(iter(loaded.storage.get_episode_metadata([0])))["seed"]
    observation, _ = env.reset(seed=int(seed))
    for t in range(len(episode)):
        if kind == "latent":
            np.testing.assert_allclose(observation, episode.observations[t], atol=1e-5)
        else:
            np.testing.assert_array_equal(observation["visual_state"], episode.observations["visual_state"][t])
        observation, reward, terminated, truncated, _ = env.step(episode.actions[t])
        assert reward == pytest.approx(episode.rewards[t], abs=1e-6)
        assert (terminated, truncated) == (episode.terminations[t], episode.truncations[t]) or t == len(episode) - 1
    shaped = loaded.recover_environment(reward="les")
    assert shaped.unwrapped.reward_scheme == "les"


def test_an_expert_export_holds_the_heuristics_episodes(tiny_autoencoder, tmp_path):
    exported = export_expert("es", 3, "test/es-v0", "latent", tiny_autoencoder, root=tmp_path)
    episodes = list(exported.iterate_episodes())
    assert len(episodes) == 3
    seeds = [m["seed"] for m in exported.storage.get_episode_metadata(range(3))]
    assert seeds == expert_scene_seeds(3)
    assert not set(seeds) & (set(scene_seeds("evaluation", 200)) | set(scene_seeds("validation", 200)))
    for episode in episodes:
        # the expert's push is along its own direction: a0 = theta_ES / pi in every state it pushed from
        np.testing.assert_allclose(np.pi * episode.actions[:, 0], episode.infos["es_theta"][:-1], atol=1e-5)
        assert episode.terminations[-1] or episode.truncations[-1]


def test_bad_input_gets_one_line_and_exit_2(small_dataset, tiny_autoencoder, tmp_path, capsys):
    root = tmp_path / "root"
    base = ["export-minari", "--root", str(root)]
    cases = [
        ([*base, "--dataset", str(tmp_path), "--autoencoder", str(tiny_autoencoder)], "manifest.json is missing"),
        ([*base, "--dataset", str(small_dataset), "--autoencoder", str(tmp_path / "no.pt")], "no autoencoder at"),
        ([*base, "--dataset", str(small_dataset), "--observation", "image", "--id", "not an id"], "not a Minari"),
        ([*base, "--observation", "image"], "either --dataset"),
    ]
    for argv, message in cases:
        assert main(argv) == 2
        error = capsys.readouterr().err
        assert message in error and len(error.strip().splitlines()) == 1, error
    assert main([*base, "--dataset", str(small_dataset), "--id", "test/shipped-v0"]) == 0   # latent, no --autoencoder
    out = capsys.readouterr().out
    assert "no autoencoder given: the latent observation uses the shipped one" in out
    with minari_root(root):
        shipped = minari.load_dataset("test/shipped-v0")
        assert shipped.spec.env_spec.kwargs["autoencoder_path"] == str(shipped_model("autoencoder").resolve())
    good = [*base, "--dataset", str(small_dataset), "--observation", "image", "--id", "test/once-v0"]
    assert main(good) == 0
    capsys.readouterr()
    assert main(good) == 2                                    # the id exists now: refused, the first one kept
    error = capsys.readouterr().err
    assert "already exists" in error and len(error.strip().splitlines()) == 1
    with minari_root(root):
        assert minari.load_dataset("test/once-v0").total_steps == TRANSITIONS


def test_an_episode_return_is_the_sum_of_the_env_rewards():
    """episode_return from a record's pushes and ending is what the env's sparse rewards add up to."""
    from singlib.minari_export import episode_return

    env = singlib.SingulationEnv()
    rng = np.random.default_rng(5)
    for seed in range(6):
        env.reset(seed=seed)
        total, pushes, done = 0.0, 0, False
        while not done:
            _, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, 2))
            total, pushes, done = total + reward, pushes + 1, terminated or truncated
        record = {"pushes": pushes, "terminal": info["terminal"]}
        assert episode_return(record, env.config.max_steps) == pytest.approx(total, abs=1e-9), record


def test_the_reference_scores_put_random_pushes_at_0_and_les_at_1(exported):
    from singlib.files import read_json, results_root
    from singlib.minari_export import episode_return, reference_scores

    _, latent, _ = exported
    references = reference_scores()
    evaluations = results_root() / "paper" / "evaluations"
    for key, policy in (("ref_min_score", "random"), ("ref_max_score", "les")):
        records = read_json(evaluations / f"{policy}.json", policy)["records"]
        assert len(records) == 200
        assert references[key] == pytest.approx(np.mean([episode_return(r, 15) for r in records]))
    assert references["ref_min_score"] < references["ref_max_score"]
    scores = minari.get_normalized_score(latent, np.array([references["ref_min_score"], references["ref_max_score"]]))
    np.testing.assert_allclose(scores, [0.0, 1.0], atol=1e-9)
    assert "Reference scores" in latent.storage.metadata["description"]


def test_an_empty_id_is_refused(small_dataset, tmp_path, capsys):
    assert main(["export-minari", "--root", str(tmp_path), "--dataset", str(small_dataset), "--observation",
                 "image", "--id", " "]) == 2
    error = capsys.readouterr().err
    assert "--id is empty" in error and len(error.strip().splitlines()) == 1


def test_a_failed_write_leaves_nothing_and_says_so_in_one_line(small_dataset, tmp_path, monkeypatch, capsys):
    """A full disk while Minari writes: one line naming the dataset, and no dataset (Minari lists nothing)."""
    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device", "main_data.hdf5")

    monkeypatch.setattr(minari, "create_dataset_from_buffers", full_disk)
    root = tmp_path / "root"
    assert main(["export-minari", "--root", str(root), "--dataset", str(small_dataset), "--observation", "image",
                 "--id", "test/full-v0"]) == 1
    error = capsys.readouterr().err
    assert "could not be written" in error and "No space left" in error and len(error.strip().splitlines()) == 1
    with minari_root(root):
        assert "test/full-v0" not in minari.list_local_datasets()
    assert not list(tmp_path.glob(".singlib-minari-partial-*")), "the staging folder is removed"


def test_an_export_killed_midway_leaves_no_dataset_and_the_next_one_succeeds(small_dataset, tmp_path):
    """SIGKILL while episodes are being written: Minari lists nothing under the id, a rerun of the same command
    writes it, and the dead writer's staging folder is cleaned up."""
    if sys.platform == "win32":
        pytest.skip("SIGKILL is POSIX")
    root, flag = tmp_path / "root", tmp_path / "writing"
    script = textwrap.dedent(f"""
        import time
        from pathlib import Path
        import singlib.minari_export as me
        original = me.episode_buffers

        def slow(*args, **kwargs):
            for k, buffer in enumerate(original(*args, **kwargs)):
                yield buffer
                if k == 2:
                    Path({str(flag)!r}).touch()
                    time.sleep(60)

        me.episode_buffers = slow
        me.export_minari({str(small_dataset)!r}, "test/killed-v0", "image", root={str(root)!r})
    """)
    writer = subprocess.Popen([sys.executable, "-c", script])
    try:
        deadline = time.time() + 120
        while not flag.exists() and time.time() < deadline and writer.poll() is None:
            time.sleep(0.1)
        assert flag.exists(), "the writer never got to its episodes"
        staged = list(tmp_path.glob(".singlib-minari-partial-*"))
        assert staged, "the writer stages beside Minari's folder"
        writer.kill()
        writer.wait()
    finally:
        if writer.poll() is None:
            writer.kill()
    with minari_root(root):
        assert "test/killed-v0" not in minari.list_local_datasets()
    again = export_minari(small_dataset, "test/killed-v0", "image", root=root)
    assert again.total_steps == TRANSITIONS
    assert not any(p.exists() for p in staged), "the dead writer's staging folder is gone"
