"""The learned agents as policies, the shipped models, and ``make_policy``: any policy by name.

* ``LearnedPolicy``: autoencoder + scaler + actor as a policy ``act(V, info)``.
* ``make_policy(name)``: 'random', 'es', 'les' (``singlib.policies``), a learned 'rl', 'rl-es', 'rl-les' (the
  paper's), or one of the agents beyond the paper, 'bc-es', 'bc-les', 'rl-bc-es', 'rl-bc-les'.
* The reward schemes map to the paper's agents: sparse -> RL, es -> RL-ES, les -> RL-LES
  (``SCHEME_OF_POLICY``). ``AGENT_KINDS`` says how every trained policy learns (reward, method, heuristic
  imitated); a training run of one agent lives in a folder named ``run_name(policy, seed)``.
* ``shipped_model`` / ``ship_models``: the models inside the package (``singlib/models/``).

The names, kinds and paths are importable without torch (``singlib --help``, ``singlib course`` and the world's
notebooks need them on a machine without it); the learning layer is imported where a model is loaded.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from .config import SingulationConfig
from .files import atomic_copy, atomic_torch_save, file_digest, load_torch_file, seal
from .observation import codes_from_visual_state
from .policies import HEURISTIC_POLICIES, HeuristicPolicy, Policy, RandomPolicy

if TYPE_CHECKING:
    from .actor_input import ActorInput

MODEL_DIR = Path(__file__).parent / "models"
"""Where the shipped models live (inside the package)."""
SCHEME_OF_POLICY = {"rl": "sparse", "rl-es": "es", "rl-les": "les"}
"""The reward scheme each of the paper's learned policies is trained with."""
POLICY_OF_SCHEME = {v: k for k, v in SCHEME_OF_POLICY.items()}
LEARNED_POLICIES = tuple(SCHEME_OF_POLICY)
"""The paper's learned policies: DDPG on the sparse, the ES-shaped and the LES-shaped reward."""


class AgentKind(NamedTuple):
    """How a trained policy learns: its reward scheme, ``DDPGConfig.method`` and ``DDPGConfig.imitation``."""

    reward: str
    method: str
    imitation: str


AGENT_KINDS = {
    **{policy: AgentKind(scheme, "ddpg", "none") for policy, scheme in SCHEME_OF_POLICY.items()},
    "bc-es": AgentKind("sparse", "bc", "es"),        # behaviour cloning of ES (the reward is not used)
    "bc-les": AgentKind("sparse", "bc", "les"),
    "rl-bc-es": AgentKind("sparse", "ddpg", "es"),   # DDPG on the sparse reward, regularised toward ES's action
    "rl-bc-les": AgentKind("sparse", "ddpg", "les"),
}
"""Every trained policy: the paper's three and the agents beyond the paper (issue "which use of the heuristic
helps": behaviour cloning, and DDPG+BC whose lambda is ``DDPGConfig.imitation_weight``)."""
BEYOND_POLICIES = tuple(p for p in AGENT_KINDS if p not in SCHEME_OF_POLICY)
"""The agents beyond the paper: 'bc-es', 'bc-les' (behaviour cloning), 'rl-bc-es', 'rl-bc-les' (DDPG+BC)."""
TRAINED_POLICIES = tuple(AGENT_KINDS)
POLICY_NAMES = (*HEURISTIC_POLICIES, *TRAINED_POLICIES)
POLICY_LABELS = {"random": "random", "es": "ES", "les": "LES", "rl": "RL", "rl-es": "RL-ES", "rl-les": "RL-LES",
                 "bc-es": "BC-ES", "bc-les": "BC-LES", "rl-bc-es": "RL+BC-ES", "rl-bc-les": "RL+BC-LES"}
"""How tables and figures name each policy of ``POLICY_NAMES``."""


def policy_of(reward: str, method: str = "ddpg", imitation: str = "none") -> str:
    """The trained policy that learns this way ('rl-es' for the es reward with plain DDPG); behaviour cloning
    ignores the reward. ValueError for a combination no policy names."""
    for policy, kind in AGENT_KINDS.items():
        if (kind.method, kind.imitation) == (method, imitation) and (method == "bc" or kind.reward == reward):
            return policy
    raise ValueError(f"no policy learns with reward {reward!r}, method {method!r} and imitation {imitation!r}; "
                     f"the trained policies are {dict(AGENT_KINDS)}")


def kind_overrides(policy: str) -> dict:
    """The DDPGConfig fields that make a policy's kind: {'method': ..., 'imitation': ...}."""
    if policy not in AGENT_KINDS:
        raise ValueError(f"policy must be one of {list(TRAINED_POLICIES)}, got {policy!r}")
    kind = AGENT_KINDS[policy]
    return {"method": kind.method, "imitation": kind.imitation}

_RUN_NAME = re.compile(r"^(?P<policy>[a-z-]+)_seed(?P<seed>\d+)(_lambda[0-9.e+-]+)?$")


def run_name(policy: str, seed: int) -> str:
    """The folder name of one agent's training run: ``<policy>_seed<seed>``, e.g. ``rl-es_seed2``."""
    if policy not in TRAINED_POLICIES:
        raise ValueError(f"policy must be one of {list(TRAINED_POLICIES)}, got {policy!r}")
    return f"{policy}_seed{int(seed)}"


def parse_run_name(name: str) -> tuple[str, int]:
    """Inverse of ``run_name``: 'rl-es_seed2' -> ('rl-es', 2), and 'rl-bc-es_seed0_lambda0.1' (a DDPG+BC agent of
    its own lambda, ``singlib.training.Member.folder_name``) -> ('rl-bc-es', 0); ValueError for any other name."""
    match = _RUN_NAME.match(Path(name).name)
    if not match or match["policy"] not in TRAINED_POLICIES:
        raise ValueError(f"{name!r} is not a run folder name <policy>_seed<k> with policy in {list(TRAINED_POLICIES)}")
    return match["policy"], int(match["seed"])


def shipped_model(name: str) -> Path:
    """Path of a shipped model: 'autoencoder' or a policy name 'rl', 'rl-es', 'rl-les'."""
    return MODEL_DIR / ("autoencoder.pt" if name == "autoencoder" else f"actor_{name}.pt")


class ModelNotFoundError(FileNotFoundError):
    """A learned policy was asked for but no trained model exists (yet)."""


class LearnedPolicy(Policy):
    """A trained actor behind the autoencoder: V -> latent -> standardised -> + edges -> actor -> action."""

    def __init__(self, actor, actor_input: ActorInput, name: str = "rl"):
        self.actor = actor
        self.actor_input = actor_input
        self.name = name

    @classmethod
    def load(cls, actor_path, autoencoder_path=None, name: str = "rl", device="cpu") -> LearnedPolicy:
        """From files; the autoencoder defaults to the one the actor file names, else the shipped one.
        device: where the autoencoder and the actor run ('cpu', 'cuda', 'auto').

        ValueError (one line) if the autoencoder is not the one the actor was trained with (by digest)."""
        # the learning layer (torch), imported only where a model is loaded
        from .actor_input import ActorInput
        from .ddpg_training import load_actor                  # torch
        from .device import resolve_device            # torch

        actor, _, extra = load_actor(actor_path)
        actor.to(resolve_device(device))
        recorded = extra.get("autoencoder_path")
        if autoencoder_path is None:
            autoencoder_path = default_autoencoder(actor_path, extra)
        actor_input = ActorInput(autoencoder_path, device)
        expected = extra.get("autoencoder_digest")
        if expected and expected != file_digest(autoencoder_path):
            where = (f"the one it records, {recorded}, is not there" if recorded and not Path(recorded).exists()
                     else f"it records {recorded}" if recorded else "it records no path")
            raise ValueError(f"actor {actor_path} was trained with another autoencoder than {autoencoder_path} "
                             f"(digest {expected}; {where}); give the autoencoder it was trained with "
                             "(`singlib evaluate --autoencoder FILE`, or LearnedPolicy.load(actor, FILE))")
        return cls(actor, actor_input, name)

    def act(self, visual_state, info):
        codes = codes_from_visual_state(visual_state)[None]
        obs = self.actor_input(codes, np.asarray(info["edge_distances"])[None])
        return self.actor.act(obs[0])


RECORDS_AUTOENCODER = "autoencoder.pt"
"""The autoencoder of a committed run, beside its records: ``results/paper/autoencoder.pt`` for the actors of
``results/paper/agents/`` and of ``results/beyond/agents/`` (trained on the paper run's data); the run folder an
actor records is not in a clone."""


def committed_autoencoder(digest: str | None, results) -> Path | None:
    """A committed run's autoencoder (``results/<run>/autoencoder.pt``) whose short digest (``file_digest``) is
    ``digest``, or None. Two files of one digest are the same bytes, so which one is found does not matter."""
    if not digest:
        return None
    for candidate in sorted(Path(results).glob(f"*/{RECORDS_AUTOENCODER}")):
        if file_digest(candidate) == digest:
            return candidate
    return None


def default_autoencoder(actor_path, extra: dict) -> Path:
    """The autoencoder an actor is played behind when none is given: the one it records if that file is there;
    else the committed run's with the digest the actor records (``committed_autoencoder`` in the folder of the
    actor's run folder: ``results/`` for ``results/<run>/agents/<agent>/actor.pt``); else the shipped one.
    ``extra``: the actor file's extras (``load_actor``)."""
    recorded = extra.get("autoencoder_path")
    if recorded and Path(recorded).exists():
        return Path(recorded)
    results = Path(actor_path).resolve().parents[3]
    return committed_autoencoder(extra.get("autoencoder_digest"), results) or shipped_model("autoencoder")


def recorded_policy(actor_path) -> str | None:
    """The trained policy an actor file was trained as ('rl', 'rl-es', 'bc-les', ...: from the reward its training
    report records and the method and imitation of its config), or None if it records no reward."""
    from .ddpg_training import load_actor             # the learning layer (torch): only where a model is loaded

    _, config, extra = load_actor(actor_path)
    reward = extra.get("reward")
    if reward is None:
        return None
    try:
        return policy_of(reward, config.method, config.imitation)
    except ValueError:
        return f"unknown (reward {reward}, method {config.method}, imitation {config.imitation})"


def make_policy(name: str, config: SingulationConfig = SingulationConfig(), seed: int = 0,
                model: str | None = None, device="cpu", autoencoder: str | None = None) -> Policy:
    """A policy by name: 'random', 'es', 'les', or a trained one ('rl', 'rl-es', 'rl-les', or beyond the paper
    'bc-es', 'bc-les', 'rl-bc-es', 'rl-bc-les'; from ``model``, with ``autoencoder`` (default: the one the actor
    records), run on ``device``). Only the paper's three are shipped: the others need ``model``.

    A model trained as another policy than ``name`` is refused (ValueError): an actor trained on the sparse
    reward must not be reported as RL-LES, nor a cloned ES as RL."""
    if name == "random":
        return RandomPolicy(seed)
    if name in ("es", "les"):
        return HeuristicPolicy(name == "les", config)
    if name in TRAINED_POLICIES:
        path = Path(model) if model else shipped_model(name)
        if not path.exists():
            raise ModelNotFoundError(f"no trained model for policy {name!r} at {path}: train one with "
                                     "`singlib train` and pass --model, or regenerate the shipped ones")
        trained_as = recorded_policy(path)
        if trained_as is not None and trained_as != name:
            raise ValueError(f"{path}: this actor was trained as {trained_as} "
                             f"({AGENT_KINDS.get(trained_as, '?')}), not as {name} ({AGENT_KINDS[name]}); use "
                             f"--policy {trained_as} or another --model")
        return LearnedPolicy.load(path, autoencoder, name=name, device=device)
    raise ValueError(f"unknown policy {name!r}; choose from {list(POLICY_NAMES)}")


def ship_models(autoencoder_path, actors: dict, logs: dict | None = None, model_dir=MODEL_DIR) -> dict:
    """Copy a trained autoencoder and actors into the package, their weights stored as float16.

    actors: {policy name ('rl', 'rl-es', 'rl-les'): actor file}; logs: {policy: log.csv}.
    Half precision halves the files (the autoencoder's two 8192 x 256 layers
    dominate) and loads back into float32 networks; the shipped actors are
    re-tied to the shipped autoencoder's digest. The folder is then sealed (``singlib.files.seal``: one SHA256SUMS
    in place of the sidecars, as it is committed and shipped in the wheel). Returns {name: bytes}.
    """
    # the learning layer (torch), imported only where a model is loaded
    from .autoencoder import AUTOENCODER_FORMAT, REGENERATE_AUTOENCODER
    from .ddpg_training import ACTOR_FORMAT, REGENERATE_ACTOR, load_actor      # torch

    model_dir = Path(model_dir)
    for name, path in [("autoencoder", autoencoder_path), *((f"{p} actor", a) for p, a in actors.items()),
                       *((f"{p} training log", log) for p, log in (logs or {}).items())]:
        if not Path(path).is_file():      # before anything is written: a half-shipped set would mix two runs
            raise FileNotFoundError(f"no {name} to ship at {path} (is the run folder the --out of a full "
                                    "`singlib reproduce`?)")
    for policy, path in actors.items():      # before anything is written, too
        trained_as = recorded_policy(path)
        if trained_as is not None and trained_as != policy:
            raise ValueError(f"{path}: this actor was trained as {trained_as}, not as {policy}: it cannot be shipped "
                             f"as actor_{policy}.pt")
    model_dir.mkdir(parents=True, exist_ok=True)

    def halved(state: dict) -> dict:
        return {k: v.half() if v.is_floating_point() else v for k, v in state.items()}

    payload = load_torch_file(autoencoder_path, AUTOENCODER_FORMAT, "autoencoder", REGENERATE_AUTOENCODER)
    payload["state_dict"] = halved(payload["state_dict"])
    payload["extra"] = {**payload.get("extra", {}), "shipped_from": str(autoencoder_path), "stored_as": "float16"}
    payload["extra"].pop("history", None)
    ae_target = model_dir / "autoencoder.pt"
    atomic_torch_save(payload, ae_target)
    sizes = {"autoencoder.pt": ae_target.stat().st_size}
    digest = file_digest(ae_target)
    for policy, path in actors.items():
        load_actor(path)                     # the checks of loading: digest, format, weights fit the config
        actor_payload = load_torch_file(path, ACTOR_FORMAT, "actor", REGENERATE_ACTOR)
        actor_payload["actor"] = halved(actor_payload["actor"])
        actor_payload["extra"] = {**actor_payload.get("extra", {}), "shipped_from": str(path),
                                  "autoencoder_path": None, "autoencoder_digest": digest, "stored_as": "float16"}
        target = model_dir / f"actor_{policy}.pt"
        atomic_torch_save(actor_payload, target)
        sizes[target.name] = target.stat().st_size
    for policy, log in (logs or {}).items():
        atomic_copy(log, model_dir / f"log_{policy}.csv")
    seal(model_dir, recursive=False)
    return sizes
