"""The offline dataset as a Minari dataset (Farama's standard format of offline-RL data), and an expert one.

``export_minari(dataset_dir, dataset_id, observation, autoencoder)`` writes the transitions of a folder of
``singlib collect`` into a local Minari dataset; ``export_expert(policy, episodes, dataset_id, ...)`` first runs
ES or LES episodes on fresh scenes and writes those. Both need ``pip install "singlib[minari]"``.

What an episode holds (T pushes; Minari's layout: T + 1 observations, the last one the state the episode ended in):

* ``observations``: ``"latent"``, float32 (T + 1, L + 4): the paper's actor input (``singlib.actor_input``:
  the autoencoder's standardised latent + the 4 edge distances), exactly what singlib's DDPG trains on; or
  ``"image"``: the env's default observation, ``{"visual_state": uint8 (T + 1, 1, 128, 128) (table 0,
  target 128, obstacle 255), "edge_distances": float32 (T + 1, 4)}``, stored losslessly (no JPEG);
* ``actions``: float32 (T, 2) in [-1, 1] (theta = pi a0, d = 0.02 + (a1 + 1) / 2 * 0.08 m);
* ``rewards``: the **sparse** reward (the paper's RL); the shaped ones are in the infos;
* ``terminations``: singulated, fell or invalid; ``truncations``: the 15th push when it does not terminate (the
  env's time limit). Never both on one step: a terminal push is not a time-out, which is what d3rlpy's
  ``get_minari`` asserts (the env itself, like Gymnasium's ``TimeLimit``, reports both when the 15th push also
  ends the episode). The random-push export's last episode, cut where the dataset's N transitions end, ends
  truncated;
* ``infos``, in Minari's convention (entry 0 is what ``reset`` gave, entry t + 1 what push t gave, so (T + 1, ...)):
  ``full_state`` float32 (144,), the privileged state the paper's critic sees; ``es_theta`` and ``les_theta``
  (rad), the ES and LES push directions **in that state** (NaN where the target has left the picture: only ever a
  final state); ``reward_es`` and ``reward_les``, the RL-ES and RL-LES rewards of the push that led to that state
  (NaN at entry 0); ``terminal``, the ending's code (``singlib.dataset.TERMINAL_CODES``, 0 = going on);
* each episode's ``seed`` is its scene seed: ``env.reset(seed=episode's seed)`` gives the scene it started from;
* the dataset's reference scores, for ``minari.get_normalized_score``: ``ref_min_score`` the mean sparse return of
  random pushes, ``ref_max_score`` LES's, on the 200 evaluation scenes (``reference_scores``, from the committed
  evaluations; the description says so).

The dataset's env spec is ``singlib/Singulation-v0`` (sparse reward, image observation), for ``"latent"``
``singlib/SingulationLatent-v0`` of the same autoencoder file (its absolute path), so
``minari.load_dataset(id).recover_environment()`` gives an env whose observations are the ones exported
(``recover_environment(reward="es")`` one with a shaped reward). That autoencoder file must still be there.

Where: Minari's datasets folder, ``MINARI_DATASETS_PATH`` or ``~/.minari/datasets``; ``root`` overrides both for
one call. An id that already exists there is refused (Minari never overwrites); an export that fails part-way
removes what it had written, so no half dataset loads.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path

import gymnasium as gym
import numpy as np

from .agents import shipped_model
from .config import REPRODUCTION, SingulationConfig, __version__
from .dataset import Dataset, EpisodeRecorder, chunk_path, read_chunk, load_dataset
from .env import SingulationEnv
from .files import describe_os_error, file_digest, output_lock, pid_alive, read_json, results_root
from .observation import visual_image, visual_state_from_codes
from .rewards import sparse_reward
from .rollout import scene_seeds

ENV_ID, LATENT_ENV_ID = "singlib/Singulation-v0", "singlib/SingulationLatent-v0"
"""The envs an export's spec names: ``singlib.ENV_ID`` and ``singlib.LATENT_ENV_ID`` (the package root is above
every layer, so they are spelt here too; a test checks they agree)."""
OBSERVATIONS = ("latent", "image")
"""What an exported episode's observations are (see the module docstring)."""
EXPERT_POLICIES = ("es", "les")
RANDOM_PUSHES_ID = "singlib/random-pushes-v0"
"""The default id of the export of a random-push dataset; experts: ``singlib/<policy>-v0`` (``expert_id``)."""
EXPERT_SCENE_SEED = 0xE7
"""Seeds the scene seeds of the expert episodes (never an evaluation or validation scene: those are skipped)."""
CONTACT = "https://github.com/singlib/singlib/issues"
"""Who to ask about an exported dataset (Minari's author_email: a contact, not necessarily an email)."""
INSTALL_HINT = 'Minari is not installed: pip install "singlib[minari]"'
REFERENCE_POLICIES = {"ref_min_score": "random", "ref_max_score": "les"}
"""The policies whose mean episode return (sparse reward) on the 200 evaluation scenes is the dataset's reference
score for ``minari.get_normalized_score``: 0 is random pushes, 1 is LES (``reference_scores``)."""


def expert_id(policy: str) -> str:
    """The default id of an expert export: ``singlib/es-v0`` or ``singlib/les-v0``."""
    return f"singlib/{policy}-v0"


def _minari():
    try:
        import minari  # an optional extra: imported only when an export runs
    except ImportError:
        raise ImportError(INSTALL_HINT) from None
    return minari


@contextlib.contextmanager
def minari_root(root=None):
    """Within it Minari reads and writes under ``root`` (its ``MINARI_DATASETS_PATH``); None: Minari's default."""
    if root is None:
        yield
        return
    before = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(Path(root).expanduser().resolve())
    try:
        yield
    finally:
        if before is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = before


def environment_spec(observation: str, autoencoder=None) -> gym.envs.registration.EnvSpec:
    """The env spec an export records: ``singlib/Singulation-v0`` for "image", ``singlib/SingulationLatent-v0`` of
    the file ``autoencoder`` (its absolute path) for "latent"; the sparse reward."""
    env_id, kwargs = ENV_ID, {"reward": "sparse", "observation": "image"}
    if observation == "latent":
        env_id, kwargs = LATENT_ENV_ID, {"reward": "sparse", "autoencoder_path": str(Path(autoencoder).resolve())}
    registered = gym.spec(env_id)
    return gym.envs.registration.EnvSpec(id=env_id, entry_point=registered.entry_point,
                                         max_episode_steps=registered.max_episode_steps, kwargs=kwargs)


def latent_autoencoder(observation: str, autoencoder):
    """The autoencoder of a latent export: the one given, else the shipped one (``singlib/models``), said in one
    line; None for an image export."""
    if observation != "latent" or autoencoder is not None:
        return autoencoder
    shipped = shipped_model("autoencoder")
    print(f"[export-minari] no autoencoder given: the latent observation uses the shipped one ({shipped})",
          flush=True)
    return shipped


def _check_request(dataset_id: str, observation: str, autoencoder) -> None:
    """One-line errors before any work: the observation, the autoencoder, an id that exists."""
    minari = _minari()
    if observation not in OBSERVATIONS:
        raise ValueError(f"observation must be one of {OBSERVATIONS}, got {observation!r}")
    if observation == "latent" and not Path(autoencoder).is_file():
        raise FileNotFoundError(f"no autoencoder at {autoencoder} (a model written by `singlib train-ae`)")
    from minari.dataset.minari_dataset import parse_dataset_id  # an optional extra (after _minari's check)

    try:
        parse_dataset_id(dataset_id)
    except Exception as error:           # Minari's own id check: say which id and why, in one line
        raise ValueError(f"{dataset_id!r} is not a Minari dataset id ([namespace/]name-v<version>): {error}") from None
    path = minari.storage.get_dataset_path(dataset_id)
    if Path(path).exists():
        raise FileExistsError(f"a Minari dataset {dataset_id!r} already exists at {path}; choose another id "
                              "(or version) or delete it (`minari delete ID`)")


def per_state_observations(dataset: Dataset, observation: str, autoencoder=None, cache_dir=None):
    """Every state's observation: float32 (n_states, L + 4) for "latent" (cached like the trainer's, in
    ``cache_dir``), or {"visual_state": uint8 (n_states, 1, 128, 128), "edge_distances": (n_states, 4)}."""
    if observation == "latent":
        from .actor_input import ActorInput, actor_inputs_per_state     # the learning layer (torch): latent only

        return actor_inputs_per_state(dataset, ActorInput(autoencoder), cache_dir=cache_dir)
    image_of_code = visual_image(visual_state_from_codes(np.arange(3, dtype=np.uint8)))[0]   # [0, 128, 255]
    return {"visual_state": image_of_code[dataset.v][:, None],
            "edge_distances": dataset.full_state[:, -4:].astype(np.float32)}


def episode_buffers(dataset: Dataset, observations, scene_seeds_of_episodes: dict):
    """The Minari EpisodeBuffers of a dataset's episodes, in order (see the module docstring for each field).

    observations: ``per_state_observations``'s result; scene_seeds_of_episodes: {episode number: scene seed}.
    """
    from minari.data_collector import EpisodeBuffer  # an optional extra: imported where it is needed

    rewards = {scheme: dataset.rewards(scheme) for scheme in ("sparse", "es", "les")}
    terminated = dataset.done()
    starts = np.flatnonzero(np.r_[True, dataset.episode[1:] != dataset.episode[:-1]])
    ends = np.r_[starts[1:], len(dataset)]
    max_steps = dataset.config.max_steps

    def pick(indices):
        if isinstance(observations, dict):
            return {name: values[indices] for name, values in observations.items()}
        return observations[indices]

    for number, (start, end) in enumerate(zip(starts, ends, strict=True)):
        moves = slice(start, end)
        states = np.r_[dataset.state[start], dataset.next_state[moves]]
        # A terminal push is not a time-out (Minari's and d3rlpy's loaders refuse both flags on one step), although
        # the env itself, like Gymnasium's TimeLimit, reports both when the 15th push also ends the episode.
        truncated = (dataset.step[moves].astype(np.int64) + 1 >= max_steps) & ~terminated[moves]
        if end == len(dataset) and not (terminated[end - 1] or truncated[-1]):
            truncated[-1] = True        # the episode the dataset's N cuts: a time-limit cut, so truncated
        after = np.full(1, np.nan, np.float32)
        infos = {"full_state": dataset.full_state[states], "es_theta": dataset.es_theta[states],
                 "les_theta": dataset.les_theta[states],
                 "reward_es": np.r_[after, rewards["es"][moves]], "reward_les": np.r_[after, rewards["les"][moves]],
                 "terminal": np.r_[0, dataset.terminal[moves]].astype(np.int8)}
        yield EpisodeBuffer(id=number, seed=int(scene_seeds_of_episodes[int(dataset.episode[start])]),
                            observations=pick(states), actions=dataset.action[moves],
                            rewards=rewards["sparse"][moves], terminations=terminated[moves], truncations=truncated,
                            infos=infos)


def episode_return(record: dict, max_steps: int) -> float:
    """The sparse-reward return of one evaluation episode record (its pushes and ending): every push before the last
    earns the step reward, the last one its ending's reward (``singlib.rewards.sparse_reward``)."""
    return (record["pushes"] - 1) * sparse_reward(None, max_steps) + sparse_reward(record["terminal"], max_steps)


def reference_scores(evaluations=None, max_steps: int | None = None) -> dict:
    """{"ref_min_score", "ref_max_score"}: the mean sparse return of random pushes and of LES over their committed
    evaluations (``evaluations``: default results/paper/evaluations, ``random.json`` and ``les.json``)."""
    evaluations = Path(evaluations) if evaluations is not None else results_root() / "paper" / "evaluations"
    max_steps = max_steps or SingulationConfig().max_steps
    scores = {}
    for key, policy in REFERENCE_POLICIES.items():
        records = read_json(evaluations / f"{policy}.json", f"the {policy} evaluation")["records"]
        scores[key] = float(np.mean([episode_return(r, max_steps) for r in records]))
    return scores


def _write(dataset_id: str, dataset: Dataset, observation: str, autoencoder, scene_seeds_of_episodes: dict,
           algorithm: str, description: str, cache_dir=None):
    """Write the Minari dataset; on any failure remove what was written. Returns the MinariDataset."""
    minari = _minari()
    spec = environment_spec(observation, autoencoder)
    observations = per_state_observations(dataset, observation, autoencoder, cache_dir)
    path = Path(minari.storage.get_dataset_path(dataset_id))
    if autoencoder is not None and observation == "latent":
        description += f" Autoencoder: {Path(autoencoder).resolve()} (digest {file_digest(autoencoder)})."
    references = reference_scores(max_steps=dataset.config.max_steps)
    description += (f" Reference scores (mean sparse return on the {REPRODUCTION.episodes} evaluation scenes, seed "
                    f"{REPRODUCTION.evaluation_seed}): random pushes {references['ref_min_score']:.4f}, LES "
                    f"{references['ref_max_score']:.4f}.")
    with output_lock(path, "Minari dataset", folder=False):
        if path.exists():                              # another export of this id finished while we prepared
            raise FileExistsError(f"a Minari dataset {dataset_id!r} already exists at {path}")
        staging = staging_root(path)
        try:
            with minari_root(staging):
                minari.create_dataset_from_buffers(
                    # A generator, not a list: Minari 0.5 iterates the episodes once, so each is copied out only
                    # while it is written.
                    dataset_id, episode_buffers(dataset, observations, scene_seeds_of_episodes), env=spec,
                    eval_env=spec, algorithm_name=algorithm, author="singlib", author_email=CONTACT,
                    code_permalink=CONTACT.removesuffix("/issues"), description=description,
                    requirements=[f"singlib>={__version__}"], data_format="hdf5", **references, jpeg_encoding=False)
                written = Path(minari.storage.get_dataset_path(dataset_id))
            path.parent.mkdir(parents=True, exist_ok=True)
            os.replace(written, path)                  # the whole dataset appears at once, or not at all
        except OSError as error:                       # a full disk, a read-only folder (h5py's errors included)
            raise OSError(f"{path}: the Minari dataset could not be written ({describe_os_error(error)}); nothing "
                          "was left there") from None
        finally:
            shutil.rmtree(staging, ignore_errors=True)
    return minari.load_dataset(dataset_id)


STAGING_PREFIX = ".singlib-minari-partial-"
"""The folder an export writes into before it renames the finished dataset into Minari's: beside Minari's datasets
folder (same disk, so the rename is atomic; outside it, so ``minari list`` never shows a half-written one), named
with the writer's pid so that the next export removes the folders of dead writers."""


def staging_root(path: Path) -> Path:
    """A fresh staging folder for a dataset that will live at ``path``; stale ones of dead writers are removed."""
    datasets = _datasets_folder(path)
    for stale in datasets.parent.glob(f"{STAGING_PREFIX}*"):
        pid = stale.name[len(STAGING_PREFIX):].split("-")[0]
        if pid.isdigit() and not pid_alive(int(pid)):
            shutil.rmtree(stale, ignore_errors=True)
    datasets.parent.mkdir(parents=True, exist_ok=True)
    return Path(tempfile.mkdtemp(prefix=f"{STAGING_PREFIX}{os.getpid()}-", dir=datasets.parent))


def _datasets_folder(path: Path) -> Path:
    """Minari's datasets folder of the dataset folder ``path`` (``<root>/[<namespace>/]<name>-v<k>``)."""
    root = Path(os.environ.get("MINARI_DATASETS_PATH") or Path("~/.minari/datasets")).expanduser().resolve()
    return root if root in path.resolve().parents else path.parent


def export_minari(dataset_dir, dataset_id: str = RANDOM_PUSHES_ID, observation: str = "latent", autoencoder=None,
                  root=None, n_transitions: int | None = None):
    """Write the first ``n_transitions`` (default: the collection's) of a ``singlib collect`` folder as a Minari
    dataset ``dataset_id`` under ``root`` (default: Minari's). Returns the loaded MinariDataset.

    A latent export without ``autoencoder`` uses the shipped one (``latent_autoencoder``). Bad input (a folder that
    is not a dataset, an existing id, a missing autoencoder file) raises a FileNotFoundError, FileExistsError or
    ValueError with one line, before anything is written.
    """
    autoencoder = latent_autoencoder(observation, autoencoder)
    with minari_root(root):
        _check_request(dataset_id, observation, autoencoder)
        dataset = load_dataset(dataset_dir, n_transitions)
        scene_seeds_of_episodes = _scene_seeds_of(Path(dataset_dir), dataset)
        description = (f"singlib {__version__}: {len(dataset)} uniformly random pushes from random scenes (the "
                       f"paper's offline dataset; dataset digest {dataset.digest}). Observations: {observation}. "
                       "rewards: sparse; infos: reward_es, reward_les, es_theta, les_theta, full_state, terminal.")
        return _write(dataset_id, dataset, observation, autoencoder, scene_seeds_of_episodes, "uniformly random",
                      description, cache_dir=dataset_dir)


def _scene_seeds_of(folder: Path, dataset: Dataset) -> dict:
    """{episode number: scene seed} of the chunks the dataset was read from."""
    seeds, k, episodes = {}, 0, set(np.unique(dataset.episode).tolist())
    while not episodes <= set(seeds):
        chunk = read_chunk(chunk_path(folder, k), names=("scene_seed", "episodes_per_chunk"))
        first = k * int(chunk["episodes_per_chunk"])
        seeds.update({first + i: int(s) for i, s in enumerate(chunk["scene_seed"])})
        k += 1
    return seeds


def expert_scene_seeds(episodes: int, seed: int = EXPERT_SCENE_SEED, avoid: int = 1000) -> list[int]:
    """``episodes`` scene seeds for expert episodes, none of them among the first ``avoid`` evaluation or
    validation scenes (of the default scene-set seed)."""
    taken = set(scene_seeds("evaluation", avoid)) | set(scene_seeds("validation", avoid))
    rng = np.random.default_rng([seed, 0xE4])
    chosen = []
    while len(chosen) < episodes:
        candidate = int(rng.integers(0, 2 ** 31))
        if candidate not in taken:
            taken.add(candidate)
            chosen.append(candidate)
    return chosen


def expert_dataset(policy: str, episodes: int, seed: int = EXPERT_SCENE_SEED,
                   config: SingulationConfig | None = None) -> tuple[Dataset, dict]:
    """Run ``episodes`` ES or LES episodes on fresh scenes; returns them as an in-memory ``Dataset`` (the layout
    of ``singlib.dataset``, so they export like the random pushes) and {episode: scene seed}."""
    if policy not in EXPERT_POLICIES:
        raise ValueError(f"policy must be one of {EXPERT_POLICIES}, got {policy!r}")
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    config = config or SingulationConfig()
    recorder = EpisodeRecorder(SingulationEnv(config))
    which = EXPERT_POLICIES.index(policy)
    seeds = expert_scene_seeds(episodes, seed)
    for episode, scene_seed in enumerate(seeds):
        recorder.play(episode, scene_seed, lambda decisions: decisions[which].action.astype(np.float32))
    dataset = Dataset(**recorder.arrays(), config=config)
    return dataset, dict(enumerate(seeds))


def export_expert(policy: str, episodes: int, dataset_id: str | None = None, observation: str = "latent",
                  autoencoder=None, root=None, seed: int = EXPERT_SCENE_SEED):
    """Run ``episodes`` ES or LES episodes on fresh scenes and write them as the Minari dataset ``dataset_id``
    (default ``expert_id(policy)``). Returns the loaded MinariDataset. The same checks as ``export_minari``."""
    dataset_id = dataset_id or expert_id(policy)
    autoencoder = latent_autoencoder(observation, autoencoder)
    with minari_root(root):
        _check_request(dataset_id, observation, autoencoder)
        dataset, seeds = expert_dataset(policy, episodes, seed)
        description = (f"singlib {__version__}: {episodes} episodes of the {policy.upper()} heuristic on fresh "
                       f"scenes (scene-seed seed {seed}). Observations: {observation}. rewards: sparse; infos: "
                       "reward_es, reward_les, es_theta, les_theta, full_state, terminal.")
        return _write(dataset_id, dataset, observation, autoencoder, seeds, policy.upper(), description)
