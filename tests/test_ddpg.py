"""Offline asymmetric DDPG: target, penalty, polyak direction, training files, resume, a bandit."""

import ast
import csv
import dataclasses
import math
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

from singlib import ddpg, ddpg_training
from singlib.figures import plot_learning_curves
from singlib.files import write_digest
from singlib.ddpg import DDPGAgent, DDPGConfig, critic_target, preactivation_penalty, soft_update
from singlib.config import DEFAULT_SIZES, NetworkSizes
from singlib.ddpg_training import (check_data, data_sizes, load_actor, load_agent, read_saved_config, save_actor,
                                  train_ddpg)

torch.set_num_threads(1)

ACTOR_DIM = 12
TINY = DDPGConfig(hidden=(32, 32), epochs=2, batch_size=32, seed=5)
TINY_SIZES = NetworkSizes(actor_dim=ACTOR_DIM, full_state_dim=144, action_dim=2)
"""The sizes of ``random_transitions``' data."""


def random_transitions(n: int = 200, seed: int = 0, actor_dim: int = ACTOR_DIM) -> dict:
    rng = np.random.default_rng(seed)
    f32 = np.float32
    return {
        "actor_obs": rng.normal(size=(n, actor_dim)).astype(f32),
        "full_state": rng.normal(size=(n, 144)).astype(f32),
        "action": rng.uniform(-1, 1, (n, 2)).astype(f32),
        "reward": rng.normal(size=n).astype(f32),
        "done": rng.random(n) < 0.3,
        "next_actor_obs": rng.normal(size=(n, actor_dim)).astype(f32),
        "next_full_state": rng.normal(size=(n, 144)).astype(f32),
    }


def same_weights(a: nn.Module, b: nn.Module) -> bool:
    return all(torch.equal(x, y) for x, y in zip(a.state_dict().values(), b.state_dict().values(), strict=True))


def same_agent(a: DDPGAgent, b: DDPGAgent) -> bool:
    return all(same_weights(x, y) for x, y in zip(a.networks().values(), b.networks().values(), strict=True))


# --- the pieces ----------------------------------------------------------------------------------

@pytest.mark.parametrize("convention, polyak, fraction", [("conventional", 0.999, 0.001), ("authors", 0.999, 0.999),
                                                          ("conventional", 0.9, 0.1), ("authors", 0.9, 0.9)])
def test_soft_update_moves_by_exactly_the_fraction(convention, polyak, fraction):
    torch.manual_seed(0)
    target, online = nn.Linear(5, 3), nn.Linear(5, 3)
    old = [p.detach().clone().double() for p in target.parameters()]
    online_before = [p.detach().clone() for p in online.parameters()]
    assert soft_update(target, online, polyak, convention) == pytest.approx(fraction)
    for t, o, before, o0 in zip(target.parameters(), online.parameters(), old, online_before, strict=True):
        torch.testing.assert_close(t.detach().double(), before + fraction * (o.detach().double() - before),
                                   rtol=0, atol=1e-7)
        assert torch.equal(o.detach(), o0)                  # the online network is not touched
    with pytest.raises(ValueError, match="convention"):
        soft_update(target, online, polyak, "other")


def test_soft_update_gives_the_bits_of_the_private_foreach_call_it_replaced():
    """soft_update is a loop of the public ``Tensor.lerp_``; until this split it was one ``torch._foreach_lerp_``
    call, and the checkpoints of before and after are the same bytes (benchmarks/same_checkpoint_bytes.py)."""
    torch.manual_seed(0)
    target, online = nn.Linear(7, 5), nn.Linear(7, 5)
    expected = [t.detach().clone() for t in target.parameters()]
    if hasattr(torch, "_foreach_lerp_"):                 # the private reference, where this torch still has it
        torch._foreach_lerp_(expected, [o.detach() for o in online.parameters()], 0.001)
    else:
        expected = [torch.lerp(t, o.detach(), 0.001) for t, o in zip(expected, online.parameters(), strict=True)]
    soft_update(target, online, 0.999)
    for t, e in zip(target.parameters(), expected, strict=True):
        assert torch.equal(t.detach(), e)


def test_the_network_sizes_come_from_the_data_not_the_config():
    """actor_dim, full_state_dim and action_dim are the data's widths: DDPGConfig has no such field, and the
    default sizes are those of the default data (the paper's world through the default autoencoder)."""
    from singlib.config import AutoencoderConfig, SingulationConfig
    from singlib.env import SingulationEnv

    assert not {"actor_dim", "full_state_dim", "action_dim"} & {f.name for f in dataclasses.fields(DDPGConfig)}
    assert data_sizes(random_transitions(20, actor_dim=7)) == NetworkSizes(7, 144, 2)
    env = SingulationEnv(SingulationConfig())
    _, info = env.reset(seed=0)
    assert (AutoencoderConfig().latent_dim + len(info["edge_distances"]), len(info["full_state"]),
            env.action_space.shape[0]) == DEFAULT_SIZES
    agent, _ = train_ddpg(random_transitions(64, actor_dim=7), replace(TINY, epochs=1), progress=False)
    assert agent.sizes == (7, 144, 2) and agent.actor.net[0].in_features == 7
    with pytest.raises(ValueError, match=r"next_actor_obs.*must have shape \(20, 12\)"):
        check_data({**random_transitions(20), "next_actor_obs": np.zeros((20, 5), np.float32)}, TINY)


def test_a_file_saved_with_the_sizes_in_its_config_loads_as_the_same_agent(tmp_path):
    """Agent files, actors and checkpoints keep the sizes in their config, the keys and order DDPGConfig's fields
    had: a file written before the sizes left DDPGConfig loads to the same agent, and a run resumes from it."""
    data = random_transitions(64)
    agent, _ = train_ddpg(data, replace(TINY, epochs=1), checkpoint_dir=tmp_path, progress=False)
    saved = torch.load(tmp_path / "best.pt", weights_only=True)["config"]
    assert list(saved)[:4] == ["actor_dim", "full_state_dim", "action_dim", "hidden"]
    assert read_saved_config(saved) == (replace(TINY, epochs=1), TINY_SIZES)
    assert same_agent(load_agent(tmp_path / "best.pt"), agent)
    assert load_actor(tmp_path / "best.pt").actor.net[0].in_features == ACTOR_DIM
    _, history = train_ddpg(data, replace(TINY, epochs=2), checkpoint_dir=tmp_path, progress=False)
    assert history["epoch"] == [1, 2]


def test_the_algorithm_module_is_torch_and_the_config_alone():
    """singlib.ddpg is what a learner reads beside notebook 06: no checkpoint, file or loop code, no private torch
    API, and short enough to read in one sitting."""
    source = Path(ddpg.__file__).read_text(encoding="utf-8")
    imported = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            imported |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            imported.add(("." if node.level else "") + node.module.split(".")[0])
    assert imported <= {"__future__", "copy", "math", "typing", "numpy", "torch", ".config"}, imported
    assert "torch._" not in source
    assert len(source.splitlines()) < 450


def test_done_transitions_are_not_bootstrapped_and_time_limits_are():
    agent = DDPGAgent(TINY, TINY_SIZES)
    with torch.no_grad():                                   # make Q' = 5 everywhere
        last = agent.critic_target.net[-1]
        last.weight.zero_()
        last.bias.fill_(5.0)
    reward = torch.tensor([1.0, 2.0, -0.5])
    done = torch.tensor([1.0, 0.0, 0.0])                    # row 0: real terminal; rows 1-2: e.g. time limit
    next_obs, next_full = torch.randn(3, ACTOR_DIM), torch.randn(3, 144)
    y = critic_target(reward, done, next_obs, next_full, agent.actor_target, agent.critic_target, gamma=0.9)
    torch.testing.assert_close(y, torch.tensor([1.0, 2.0 + 0.9 * 5.0, -0.5 + 0.9 * 5.0]))
    assert not y.requires_grad


def test_critic_target_uses_the_target_actor_in_the_full_state():
    agent = DDPGAgent(TINY, TINY_SIZES)
    next_obs, next_full = torch.randn(4, ACTOR_DIM), torch.randn(4, 144)
    y = critic_target(torch.zeros(4), torch.zeros(4), next_obs, next_full, agent.actor_target,
                      agent.critic_target, gamma=0.5)
    with torch.no_grad():
        expected = 0.5 * agent.critic_target(next_full, agent.actor_target(next_obs))
    torch.testing.assert_close(y, expected)
    assert y.shape == (4,)


def test_targets_start_as_exact_copies():
    agent = DDPGAgent(TINY, TINY_SIZES)
    assert same_weights(agent.actor, agent.actor_target) and same_weights(agent.critic, agent.critic_target)
    assert agent.actor_target.net[0].weight is not agent.actor.net[0].weight
    assert same_agent(agent, DDPGAgent(TINY, TINY_SIZES))              # seeded init


def test_preactivation_penalty():
    small = torch.tensor([[0.5, -1.1], [0.9, -0.7]])       # mean |z| = 0.8
    assert preactivation_penalty(small).item() == 0.0
    edge = torch.tensor([[1.0, -1.0]])                      # mean |z| = 1 exactly: still 0
    assert preactivation_penalty(edge).item() == 0.0
    big = torch.tensor([[2.0, -1.0], [1.0, -2.0]], requires_grad=True)   # mean |z| = 1.5
    p = preactivation_penalty(big, weight=0.05)
    assert p.item() == pytest.approx(0.05 * 0.5 ** 2)
    p.backward()
    assert (big.grad.abs() > 0).all()


def test_agent_act_and_q_value_shapes():
    agent = DDPGAgent(TINY, TINY_SIZES)
    obs = np.random.default_rng(0).normal(size=(7, ACTOR_DIM)).astype(np.float32)
    a = agent.act(obs)
    assert a.shape == (7, 2) and a.dtype == np.float32 and np.all(np.abs(a) < 1)
    assert agent.act(obs[0]).shape == (2,)
    np.testing.assert_allclose(agent.act(obs[0]), a[0], rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(agent.act(obs), agent.act(obs))      # deterministic, no noise
    assert agent.q_value(np.zeros((7, 144)), a).shape == (7,)
    assert agent.q_value(np.zeros(144), a[0]).shape == ()
    with pytest.raises(ValueError, match="actor_obs"):
        agent.act(np.zeros(ACTOR_DIM + 1))


def test_check_data_rejects_bad_datasets():
    good = random_transitions(20)
    assert ddpg_training.check_data(good, TINY) == 20
    with pytest.raises(ValueError, match="missing"):
        ddpg_training.check_data({k: v for k, v in good.items() if k != "done"}, TINY)
    with pytest.raises(ValueError, match="shape"):
        ddpg_training.check_data({**good, "full_state": good["full_state"][:, :100]}, TINY)
    with pytest.raises(ValueError, match=r"\[-1, 1\]"):
        ddpg_training.check_data({**good, "action": good["action"] * 3}, TINY)
    with pytest.raises(ValueError, match="done"):
        ddpg_training.check_data({**good, "done": np.full(20, 0.5)}, TINY)
    bad = good["reward"].copy()
    bad[3] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        ddpg_training.check_data({**good, "reward": bad}, TINY)


# --- training, files, resume ---------------------------------------------------------------------

def test_tiny_run_writes_its_files(tmp_path):
    data = random_transitions()
    scores = {1: 0.5, 2: 0.3}                                # epoch 1 is the best
    agent, history = train_ddpg(data, TINY, validate=lambda agent, epoch: scores[epoch],
                                checkpoint_dir=tmp_path, progress=False)
    names = ["best.pt", "config.json", "last.pt", "log.csv"]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(names + [n + ".sha256" for n in names])
    assert history["epoch"] == [1, 2] and history["validation"] == [0.5, 0.3]
    assert all(np.isfinite(history[k]).all() for k in ("critic_loss", "actor_loss", "mean_q"))

    with open(tmp_path / "log.csv", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["epoch"]) for r in rows] == [1, 2]
    assert {"epoch", "critic_loss", "actor_loss", "mean_q", "validation", "seconds"} <= set(rows[0])
    saved = json.loads((tmp_path / "config.json").read_text(encoding="utf-8"))
    assert saved["seed"] == TINY.seed and read_saved_config(saved["config"]) == (TINY, TINY_SIZES)

    best = load_agent(tmp_path / "best.pt")
    assert best.extra == {"epoch": 1, "validation": 0.5}
    one_epoch, _ = train_ddpg(data, DDPGConfig(**{**TINY.to_dict(), "epochs": 1}), progress=False)
    assert same_agent(best, one_epoch)                      # best.pt is the epoch-1 agent, exactly
    assert same_weights(load_actor(tmp_path / "best.pt").actor, one_epoch.actor)
    assert not same_weights(agent.actor, one_epoch.actor)

    fig = plot_learning_curves(tmp_path / "log.csv")
    assert len(fig.axes) == 3
    assert len(plot_learning_curves(history).axes) == 3


def test_without_validation_best_is_last(tmp_path):
    agent, history = train_ddpg(random_transitions(), TINY, checkpoint_dir=tmp_path, progress=False)
    assert np.isnan(history["validation"]).all()
    assert same_agent(load_agent(tmp_path / "best.pt"), agent)


def test_resume_equals_an_uninterrupted_run(tmp_path):
    data = random_transitions()
    full, full_history = train_ddpg(data, TINY, checkpoint_dir=tmp_path / "full", progress=False)

    train_ddpg(data, DDPGConfig(**{**TINY.to_dict(), "epochs": 1}), checkpoint_dir=tmp_path / "resumed", progress=False)
    resumed, history = train_ddpg(data, TINY, checkpoint_dir=tmp_path / "resumed", progress=False)
    assert history["epoch"] == [1, 2]
    assert same_agent(resumed, full)                        # bit-identical weights and targets
    for k in ("critic_loss", "actor_loss", "mean_q"):
        assert history[k] == full_history[k]
    ck_full = torch.load(tmp_path / "full" / "last.pt", weights_only=True)
    ck_resumed = torch.load(tmp_path / "resumed" / "last.pt", weights_only=True)
    for name in ("actor_optimizer", "critic_optimizer"):
        for s_full, s_res in zip(ck_full[name]["state"].values(), ck_resumed[name]["state"].values(), strict=True):
            assert all(torch.equal(s_full[k], s_res[k]) for k in s_full)
    with open(tmp_path / "resumed" / "log.csv", encoding="utf-8") as f:
        assert len(list(csv.DictReader(f))) == 2

    again, _ = train_ddpg(data, TINY, checkpoint_dir=tmp_path / "resumed", progress=False)
    assert same_agent(again, full)                          # already done: nothing more to train


def test_resume_refuses_another_config_or_data(tmp_path):
    data = random_transitions()
    train_ddpg(data, DDPGConfig(**{**TINY.to_dict(), "epochs": 2}), checkpoint_dir=tmp_path, progress=False)
    with pytest.raises(ValueError, match=r"last\.pt.*gamma"):
        train_ddpg(data, DDPGConfig(**{**TINY.to_dict(), "gamma": 0.5}), checkpoint_dir=tmp_path, progress=False)
    with pytest.raises(ValueError, match=r"last\.pt.*other data"):
        train_ddpg(random_transitions(seed=1), TINY, checkpoint_dir=tmp_path, progress=False)
    with pytest.raises(ValueError, match=r"last\.pt.*more than"):
        train_ddpg(data, DDPGConfig(**{**TINY.to_dict(), "epochs": 1}), checkpoint_dir=tmp_path, progress=False)
    (tmp_path / "last.pt").write_bytes(b"\x00garbage")
    with pytest.raises(ValueError, match=r"last\.pt"):
        train_ddpg(data, TINY, checkpoint_dir=tmp_path, progress=False)


def test_actor_file_round_trip_and_errors(tmp_path, monkeypatch):
    agent = DDPGAgent(TINY, TINY_SIZES)
    obs = np.random.default_rng(0).normal(size=(5, ACTOR_DIM)).astype(np.float32)
    path = save_actor(tmp_path / "actor.pt", agent, {"reward": "rl_les", "epoch": np.int64(3)})
    actor, config, extra = load_actor(path)
    assert config == TINY and extra == {"reward": "rl_les", "epoch": 3}
    np.testing.assert_array_equal(actor.act(obs), agent.act(obs))
    assert "critic" not in str(torch.load(path, weights_only=True).keys())

    with pytest.raises(FileNotFoundError, match=r"nope\.pt"):
        load_actor(tmp_path / "nope.pt")
    (tmp_path / "corrupt.pt").write_bytes(np.random.default_rng(1).bytes(3000))
    with pytest.raises(ValueError, match=r"corrupt\.pt"):
        load_actor(tmp_path / "corrupt.pt")
    payload = torch.load(path, weights_only=True)
    torch.save({**payload, "format": "singlib.actor/99"}, tmp_path / "future.pt")
    write_digest(tmp_path / "future.pt")                 # as another singlib version would write it
    with pytest.raises(ValueError, match=r"future\.pt.*format"):
        load_actor(tmp_path / "future.pt")
    torch.save({**payload, "config": {**payload["config"], "hidden": [64, 64]}}, tmp_path / "mismatch.pt")
    write_digest(tmp_path / "mismatch.pt")
    with pytest.raises(ValueError, match=r"mismatch\.pt.*inconsistent"):
        load_actor(tmp_path / "mismatch.pt")

    before = path.read_bytes()

    def crash(obj, f):
        f.write(b"partial")
        raise KeyboardInterrupt

    monkeypatch.setattr(torch, "save", crash)
    with pytest.raises(KeyboardInterrupt):
        save_actor(path, DDPGAgent(DDPGConfig(**{**TINY.to_dict(), "seed": 9}), TINY_SIZES))
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_actor_learns_the_better_action_on_a_bandit():
    """One-step problem (done always True): reward = -|a - a*|_1 whatever the state, so Q is learnt
    from r alone and the actor should climb it to a*. (The full state is constant: with 144 dims of
    noise and 2000 rows the critic mostly fits the noise.)"""
    rng = np.random.default_rng(0)
    n, a_star = 2000, np.array([0.6, -0.5], np.float32)
    action = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
    data = {**random_transitions(n, seed=2), "action": action, "full_state": np.zeros((n, 144), np.float32),
            "reward": -np.abs(action - a_star).sum(1).astype(np.float32), "done": np.ones(n, bool)}
    config = DDPGConfig(**{**TINY.to_dict(), "hidden": (64, 64), "epochs": 8})
    obs = data["actor_obs"][:200]
    before = np.abs(DDPGAgent(config, TINY_SIZES).act(obs) - a_star).sum(1).mean()
    agent, history = train_ddpg(data, config, progress=False)
    after = np.abs(agent.act(obs) - a_star).sum(1).mean()
    assert before > 0.8 and after < 0.2, (before, after)
    assert history["critic_loss"][-1] < history["critic_loss"][0]


def test_epoch_order_shuffles_by_seed_and_epoch_or_keeps_the_stored_order():
    from singlib.ddpg_training import epoch_order

    first, second = epoch_order(TINY, 50, 1), epoch_order(TINY, 50, 2)
    assert sorted(first) == list(range(50)) and not np.array_equal(first, second)
    assert np.array_equal(first, epoch_order(TINY, 50, 1)), "reproducible"
    fixed = DDPGConfig(**{**TINY.to_dict(), "shuffle": False})
    assert np.array_equal(epoch_order(fixed, 50, 1), np.arange(50))
    assert np.array_equal(epoch_order(fixed, 50, 7), np.arange(50))


def test_unshuffled_training_differs_and_is_deterministic():
    data = random_transitions()
    fixed = DDPGConfig(**{**TINY.to_dict(), "shuffle": False})
    a, _ = train_ddpg(data, fixed, progress=False)
    b, _ = train_ddpg(data, fixed, progress=False)
    shuffled, _ = train_ddpg(data, TINY, progress=False)
    assert same_agent(a, b) and not same_agent(a, shuffled)


def test_critic_on_the_actor_observation_never_looks_at_the_full_state():
    data = random_transitions()
    sees_actor = DDPGConfig(**{**TINY.to_dict(), "critic_input": "actor"})
    assert DDPGAgent(sees_actor, TINY_SIZES).critic.net[0].in_features == ACTOR_DIM + 2
    agent, _ = train_ddpg(data, sees_actor, progress=False)
    scrambled = {**data, "full_state": -data["full_state"], "next_full_state": data["next_full_state"][::-1].copy()}
    again, _ = train_ddpg(scrambled, sees_actor, progress=False)
    assert same_agent(agent, again), "the full state must not matter to this critic"
    assert agent.q_value(np.zeros((3, ACTOR_DIM)), np.zeros((3, 2))).shape == (3,)
    with pytest.raises(ValueError, match="critic state"):
        agent.q_value(np.zeros((3, 144)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="critic_input"):
        DDPGConfig(critic_input="image")


def test_a_checkpoint_from_before_the_new_fields_still_resumes(tmp_path):
    data = random_transitions()
    train_ddpg(data, DDPGConfig(**{**TINY.to_dict(), "epochs": 1}), checkpoint_dir=tmp_path, progress=False)
    checkpoint = torch.load(tmp_path / "last.pt", weights_only=True)
    for field in ("shuffle", "critic_input"):
        del checkpoint["config"][field]                 # as written by an older singlib
    torch.save(checkpoint, tmp_path / "last.pt")
    write_digest(tmp_path / "last.pt")
    _, history = train_ddpg(data, TINY, checkpoint_dir=tmp_path, progress=False)
    assert history["epoch"] == [1, 2]


def test_a_non_finite_loss_stops_training_naming_the_epoch_and_keeps_the_files(tmp_path, monkeypatch):
    data = random_transitions()
    healthy = ddpg.critic_loss
    # A learning rate that blows up is refused when the config is made (DDPGConfig's ranges); a loss that turns
    # non-finite anyway (here patched from the first step) stops the run.
    monkeypatch.setattr(ddpg, "critic_loss", lambda q, y: healthy(q, y) * math.nan)
    with pytest.raises(ddpg_training.DivergedError,
                       match=r"diverged in epoch 1: .*critic_loss is nan.*no epoch") as error:
        train_ddpg(data, TINY, checkpoint_dir=tmp_path / "wild", progress=False)
    assert "\n" not in str(error.value) and str(tmp_path / "wild") in str(error.value)
    assert not (tmp_path / "wild" / "last.pt").exists()
    monkeypatch.setattr(ddpg, "critic_loss", healthy)

    folder = tmp_path / "run"
    train_ddpg(data, DDPGConfig(**{**TINY.to_dict(), "epochs": 1}), checkpoint_dir=folder, progress=False)
    files = {name: (folder / name).read_bytes() for name in ("last.pt", "best.pt", "log.csv")}
    monkeypatch.setattr(ddpg, "critic_loss", lambda q, y: healthy(q, y) * math.nan)    # epoch 2 goes wrong
    with pytest.raises(ValueError, match=r"run: training diverged in epoch 2: .*its files keep epoch 1"):
        train_ddpg(data, TINY, checkpoint_dir=folder, progress=False)
    assert {name: (folder / name).read_bytes() for name in files} == files          # nothing saved was touched
    monkeypatch.setattr(ddpg, "critic_loss", healthy)
    resumed, history = train_ddpg(data, TINY, checkpoint_dir=folder, progress=False)     # and it resumes from there
    whole, _ = train_ddpg(data, TINY, progress=False)
    assert history["epoch"] == [1, 2] and same_agent(resumed, whole)
