"""The batched trainer: K stacked agents are the K agents of the single-agent trainer, to float rounding."""

import csv
import shutil
from dataclasses import replace

import numpy as np
import pytest
import torch

from singlib.ddpg import STAT_NAMES, Batch, DDPGAgent, make_optimizers, to_tensors, update
from singlib.ddpg_training import epoch_order, load_agent, train_ddpg
from singlib.ensemble import EnsembleNetworks, StackedData, train_ensemble
from singlib.files import verify_digest

from test_ddpg import TINY, TINY_SIZES, random_transitions

torch.set_num_threads(1)

N = 160
CONFIGS = [replace(TINY, seed=s) for s in (5, 6, 7)]
TOLERANCE = 1e-6
"""Max abs weight difference allowed between a stacked member and its single agent (tiny nets, a few steps)."""


def member_rewards(data: dict) -> list:
    other = np.random.default_rng(9).normal(size=len(data["reward"])).astype(np.float32)
    return [data["reward"], other, data["reward"]]                     # two rewards, members 0 and 2 share one


def max_difference(a: DDPGAgent, b: DDPGAgent) -> float:
    worst = 0.0
    for net_a, net_b in zip(a.state_dict().values(), b.state_dict().values(), strict=True):
        for x, y in zip(net_a.values(), net_b.values(), strict=True):
            worst = max(worst, (x - y).abs().max().item())
    return worst


def test_members_start_as_the_single_trainer_agents_and_step_like_them():
    data = random_transitions(N)
    rewards = member_rewards(data)
    nets = EnsembleNetworks(CONFIGS, TINY_SIZES)
    stacked = StackedData(data, rewards, CONFIGS[0], "cpu")
    singles = []
    for config, reward in zip(CONFIGS, rewards, strict=True):
        agent = DDPGAgent(config, TINY_SIZES)
        singles.append((agent, *make_optimizers(agent), to_tensors({**data, "reward": reward})))
    for k, (agent, *_) in enumerate(singles):
        assert max_difference(nets.sync_member(k), agent) == 0.0     # the same initial weights, bit for bit
    orders = torch.from_numpy(np.stack([epoch_order(c, N, 1) for c in CONFIGS]))
    for step in range(5):
        idx = orders[:, 32 * step:32 * (step + 1)]
        stats = nets.update(stacked.batch(idx))
        for k, (agent, actor_opt, critic_opt, tensors) in enumerate(singles):
            rows = Batch(*(t.index_select(0, idx[k]) for t in tensors if t is not None))
            single = update(agent, actor_opt, critic_opt, rows)
            np.testing.assert_allclose(stats[k].numpy(), [single[n] for n in STAT_NAMES], rtol=1e-5, atol=1e-6)
        differences = [max_difference(nets.sync_member(k), singles[k][0]) for k in range(len(CONFIGS))]
        assert max(differences) < TOLERANCE, f"after step {step + 1}: {differences}"
    # the members really differ from one another (seeds and rewards are not ignored)
    assert max_difference(nets.sync_member(0), nets.sync_member(1)) > 0.01


def test_fused_adam_equals_the_for_loop_adam_on_the_stacked_parameters():
    data = random_transitions(N)
    stacked = StackedData(data, member_rewards(data), CONFIGS[0], "cpu")
    fused, loop = EnsembleNetworks(CONFIGS, TINY_SIZES, fused=True), EnsembleNetworks(CONFIGS, TINY_SIZES, fused=False)
    assert loop.actor_opt.defaults["fused"] is False and fused.actor_opt.defaults["fused"] is True
    orders = torch.from_numpy(np.stack([epoch_order(c, N, 1) for c in CONFIGS]))
    for step in range(5):
        batch = stacked.batch(orders[:, 32 * step:32 * (step + 1)])
        fused.update(batch)
        loop.update(batch)
    for a, b in zip([*fused.actor.parameters(), *fused.critic.parameters()],
                    [*loop.actor.parameters(), *loop.critic.parameters()], strict=True):
        assert a.grad is not None and a.grad.stride() == a.stride()    # autograd's gradients keep the strides
        torch.testing.assert_close(a, b, rtol=0, atol=1e-6)


def test_a_run_equals_separate_runs_and_writes_the_same_files(tmp_path):
    data = random_transitions(N)
    rewards = member_rewards(data)

    def validate(agent, epoch):                   # depends on the weights: the same only if the agents agree
        return round(float(agent.act(data["actor_obs"][:20]).mean()), 2) + epoch % 2

    dirs = [tmp_path / "ensemble" / f"m{k}" for k in range(3)]
    results = train_ensemble(data, CONFIGS, rewards=rewards, validates=[validate] * 3, checkpoint_dirs=dirs,
                             progress=False)
    for k, (config, reward) in enumerate(zip(CONFIGS, rewards, strict=True)):
        single_dir = tmp_path / "single" / f"m{k}"
        agent, history = train_ddpg({**data, "reward": reward}, config, validate=validate, checkpoint_dir=single_dir,
                                    progress=False)
        assert max_difference(results[k][0], agent) < 1e-5
        np.testing.assert_allclose(results[k][1]["critic_loss"], history["critic_loss"], rtol=1e-5)
        assert results[k][1]["validation"] == history["validation"]
        assert sorted(p.name for p in dirs[k].iterdir()) == sorted(p.name for p in single_dir.iterdir())
        with open(dirs[k] / "log.csv", encoding="utf-8") as f:
            assert next(csv.reader(f)) == list(history)
        best, best_single = load_agent(dirs[k] / "best.pt"), load_agent(single_dir / "best.pt")
        assert best.extra["epoch"] == best_single.extra["epoch"]
        ours = torch.load(dirs[k] / "last.pt", weights_only=True)
        theirs = torch.load(single_dir / "last.pt", weights_only=True)
        assert set(ours) == set(theirs)
        for key in ("actor_optimizer", "critic_optimizer"):
            assert ours[key]["param_groups"] == theirs[key]["param_groups"]
            for i, state in theirs[key]["state"].items():
                for name, value in state.items():
                    assert ours[key]["state"][i][name].shape == value.shape
                    assert ours[key]["state"][i][name].dtype == value.dtype
                    torch.testing.assert_close(ours[key]["state"][i][name], value, rtol=0, atol=1e-5)


def test_resume_equals_an_uninterrupted_run_and_either_trainer_continues(tmp_path):
    data = random_transitions(N)
    rewards = member_rewards(data)
    whole = train_ensemble(data, CONFIGS, rewards=rewards, checkpoint_dirs=[tmp_path / "a" / str(k) for k in range(3)],
                           progress=False)
    one = [replace(c, epochs=1) for c in CONFIGS]
    dirs = [tmp_path / "b" / str(k) for k in range(3)]
    train_ensemble(data, one, rewards=rewards, checkpoint_dirs=dirs, progress=False)
    shutil.copytree(dirs[1], tmp_path / "c")                         # member 1 after one epoch, for the single trainer
    resumed = train_ensemble(data, CONFIGS, rewards=rewards, checkpoint_dirs=dirs, progress=False)
    for (a, history_a), (b, history_b) in zip(whole, resumed, strict=True):
        assert max_difference(a, b) == 0.0                          # bit for bit
        assert history_a["critic_loss"] == history_b["critic_loss"]
    single, _ = train_ddpg({**data, "reward": rewards[1]}, CONFIGS[1], checkpoint_dir=tmp_path / "c", progress=False)
    assert max_difference(single, whole[1][0]) < 1e-5


def test_members_at_different_epochs_catch_up(tmp_path):
    data = random_transitions(N)
    rewards = member_rewards(data)
    dirs = [tmp_path / str(k) for k in range(3)]
    train_ensemble(data, [replace(c, epochs=1) for c in CONFIGS], rewards=rewards, checkpoint_dirs=dirs,
                   progress=False)
    shutil.rmtree(dirs[2])                                           # as if the run stopped before member 2's files
    results = train_ensemble(data, CONFIGS, rewards=rewards, checkpoint_dirs=dirs, progress=False)
    reference = train_ensemble(data, CONFIGS, rewards=rewards, progress=False)
    for (agent, history), (ref, _) in zip(results, reference, strict=True):
        assert history["epoch"] == [1, 2]
        assert max_difference(agent, ref) < 1e-5


def test_members_must_share_the_config_and_the_counts_must_match():
    data = random_transitions(N)
    with pytest.raises(ValueError, match="batch_size"):
        train_ensemble(data, [CONFIGS[0], replace(CONFIGS[1], batch_size=16)], progress=False)
    with pytest.raises(ValueError, match="rewards has 1 entries for 2 members"):
        train_ensemble(data, CONFIGS[:2], rewards=[data["reward"]], progress=False)
    with pytest.raises(ValueError, match="at least one"):
        train_ensemble(data, [], progress=False)


def test_training_flushes_denormals_and_restores_the_default():
    data = random_transitions(64)
    tiny = torch.tensor(1e-39)                                       # a denormal float32
    seen = []
    train_ensemble(data, [replace(CONFIGS[0], epochs=1)], validates=[lambda agent, epoch: seen.append(
        (tiny * 1.0).item()) or 0.0], progress=False)
    assert seen == [0.0]                                             # flushed while training
    assert (tiny * 1.0).item() != 0.0                                # torch's default again after


def test_a_diverging_member_stops_the_group_naming_that_member(tmp_path):
    data = random_transitions(N)
    huge = np.full(N, 3e38, np.float32)                  # (q - y)^2 overflows: member 1's critic loss is infinite
    dirs = [tmp_path / f"m{k}" for k in range(3)]
    diverged = r"m1: training diverged in epoch 1: the epoch's mean critic_loss is (inf|nan)"
    with pytest.raises(ValueError, match=diverged):
        train_ensemble(data, CONFIGS, rewards=[data["reward"], huge, data["reward"]], checkpoint_dirs=dirs,
                       progress=False)
    assert not any((d / "last.pt").exists() for d in dirs)


class Stop(BaseException):
    """The run stopped here (a kill): raised by a patched step of the epoch's file writing."""


def stop_at(monkeypatch, name: str, epoch: int, member: int, partial=None):
    """Patch singlib.ddpg_training's ``name`` (write_epoch_checkpoint, commit_epoch or replace_pair) to stop the
    run at its call for ``member`` in ``epoch``; ``partial(args)`` does part of that call first."""
    import singlib.ddpg_training as ddpg_training
    real, calls = getattr(ddpg_training, name), []

    def patched(*args, **kwargs):
        calls.append(args)
        if len(calls) == (epoch - 1) * len(CONFIGS) + member + 1:
            if partial:
                partial(args)
            raise Stop
        return real(*args, **kwargs)
    monkeypatch.setattr(ddpg_training, name, patched)


def move_the_file_only(args):
    """replace_pair's first rename without its second: the kill lands between the file and its sidecar."""
    import os
    os.replace(args[0], args[1])


@pytest.mark.parametrize("name, partial", [("write_epoch_checkpoint", None), ("commit_epoch", None),
                                           ("replace_pair", move_the_file_only)],
                         ids=["before-the-last-members-file", "between-two-commits", "inside-a-commit"])
def test_a_run_stopped_between_two_members_files_resumes_bit_for_bit(tmp_path, monkeypatch, name, partial):
    """A member's weights depend on its group, so a group must resume from one epoch: stopped in epoch 2 after
    members 0 and 1 wrote their files and before member 2 did, the run goes on to the very bits of an uninterrupted
    one (member 2 redoing epoch 2 alone comes out ~1e-8 apart, and 50 epochs of the paper's nets make that another
    agent)."""
    data = random_transitions(N)
    rewards = member_rewards(data)
    configs = [replace(c, epochs=3) for c in CONFIGS]
    whole = train_ensemble(data, configs, rewards=rewards, checkpoint_dirs=[tmp_path / "a" / str(k) for k in range(3)],
                           progress=False)
    dirs = [tmp_path / "b" / str(k) for k in range(3)]
    with monkeypatch.context() as patch:
        stop_at(patch, name, epoch=2, member=2, partial=partial)
        with pytest.raises(Stop):
            train_ensemble(data, configs, rewards=rewards, checkpoint_dirs=dirs, progress=False)
    resumed = train_ensemble(data, configs, rewards=rewards, checkpoint_dirs=dirs, progress=False)
    for k, ((a, history_a), (b, history_b)) in enumerate(zip(whole, resumed, strict=True)):
        assert max_difference(a, b) == 0.0, f"member {k}"
        assert history_a["critic_loss"] == history_b["critic_loss"] and history_b["epoch"] == [1, 2, 3]
        with open(dirs[k] / "log.csv", encoding="utf-8") as f:
            assert [row[0] for row in csv.reader(f)][1:] == ["1", "2", "3"]
        assert sorted(p.name for p in dirs[k].iterdir()) == sorted(p.name for p in (tmp_path / "a" / str(k)).iterdir())
        verify_digest(dirs[k] / "last.pt", "DDPG checkpoint")
        assert (dirs[k] / "last.pt.sha256").read_text(encoding="utf-8").endswith("  last.pt\n")   # names its file


def test_a_single_agent_stopped_before_its_commit_resumes_bit_for_bit(tmp_path, monkeypatch):
    data = random_transitions(N)
    config = replace(CONFIGS[0], epochs=2)
    whole, _ = train_ddpg(data, config, checkpoint_dir=tmp_path / "a", progress=False)
    import singlib.ddpg_training as ddpg_training
    real = ddpg_training.commit_epoch

    def stop_at_the_last(folder, history):
        if len(history["epoch"]) == 2:
            raise Stop
        real(folder, history)
    with monkeypatch.context() as patch:
        patch.setattr(ddpg_training, "commit_epoch", stop_at_the_last)
        with pytest.raises(Stop):
            train_ddpg(data, config, checkpoint_dir=tmp_path / "b", progress=False)
    assert (tmp_path / "b" / ddpg_training.PENDING_CHECKPOINT).exists()
    resumed, history = train_ddpg(data, config, checkpoint_dir=tmp_path / "b", progress=False)
    assert max_difference(whole, resumed) == 0.0 and history["epoch"] == [1, 2]
    assert not (tmp_path / "b" / ddpg_training.PENDING_CHECKPOINT).exists()
