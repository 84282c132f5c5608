"""The compiled step (``--compile``, singlib.compiled_step) is ``ddpg_step``'s arithmetic: one step of each agrees to
float rounding, a tiny run chooses the same best epochs, and two runs in one process give the same bits.

Tolerances, and why. The compiled step sums the same products in another order (inductor fuses the pointwise work
around the matrix multiplies, and reduces in its own order), so the gradients agree to float32 rounding of sums of
32-146 terms: relative 1e-4 of each tensor's largest gradient. Adam's first step moves a weight by lr * g / (|g| +
eps), about lr = 1e-3 for every gradient far above eps = 1e-8, so the weights after one step agree to rounding of
lr (1e-7 relative), except where a gradient is itself as small as eps, where a rounding-size change of g moves the
step by a fraction of lr: the weights are compared at 1e-5 (1 % of lr), the statistics at rtol 1e-5.
Where inductor cannot compile (no C++ compiler), every test here is skipped, saying why.
"""

import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from singlib import compiled_step
from singlib.compiled_step import CompiledStep, check_compilable, compile_problem
from singlib.ddpg import IMITATION_KEY, Batch, DDPGAgent, ddpg_step, make_optimizers, to_tensors
from singlib.ddpg_training import train_ddpg
from singlib.ensemble import EnsembleNetworks, StackedData, train_ensemble

from test_ddpg import TINY, TINY_SIZES, random_transitions

torch.set_num_threads(1)

GRADIENT_RTOL = 1e-4
"""Gradients: relative to each tensor's largest |gradient| (float32 sums in another order)."""
WEIGHT_ATOL = 1e-5
"""Weights after one Adam step (lr 1e-3): 1 % of a step."""
STAT_RTOL = 1e-5

KINDS = {"ddpg": {}, "ddpg+bc": {"imitation": "es", "imitation_weight": 2.5},
         "bc": {"method": "bc", "imitation": "es", "imitation_weight": 0.0}}
"""Plain DDPG, DDPG with the imitation term, behaviour cloning (the actor half alone)."""


@pytest.fixture(autouse=True, scope="module")
def compiler():
    problem = compile_problem()
    if problem is not None:
        pytest.skip(f"torch.compile's inductor backend cannot compile here: {problem}")
    torch._dynamo.reset()                        # this module's graphs only, each compiled (never run eagerly)
    with torch._dynamo.config.patch(fail_on_recompile_limit_hit=True):
        yield
    torch._dynamo.reset()


def with_heuristic(data: dict, seed: int = 3) -> dict:
    return {**data, IMITATION_KEY: np.random.default_rng(seed).uniform(-1, 1, (len(data["reward"]), 2))
            .astype(np.float32)}


def assert_close_gradients(compiled_params, eager_params, what: str):
    for i, (c, e) in enumerate(zip(compiled_params, eager_params, strict=True)):
        if e.grad is None:
            assert c.grad is None, f"{what} {i}"
            continue
        assert c.grad.stride() == c.stride(), f"{what} {i}: the gradient's layout is not its parameter's"
        scale = e.grad.abs().max().item()
        torch.testing.assert_close(c.grad, e.grad, rtol=0, atol=GRADIENT_RTOL * scale + 1e-12, msg=f"{what} {i}")


def assert_close_networks(compiled_nets, eager_nets):
    for name in ("actor", "critic", "actor_target", "critic_target"):
        for c, e in zip(getattr(compiled_nets, name).parameters(), getattr(eager_nets, name).parameters(),
                        strict=True):
            torch.testing.assert_close(c, e, rtol=0, atol=WEIGHT_ATOL, msg=name)


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_one_step_of_one_agent_is_ddpg_steps_to_rounding(kind):
    config = replace(TINY, **KINDS[kind])
    data = with_heuristic(random_transitions(64))
    batch = Batch(*(t[:32] for t in to_tensors(data)))
    eager, compiled = DDPGAgent(config, TINY_SIZES), DDPGAgent(config, TINY_SIZES)
    eager_opts, compiled_opts = make_optimizers(eager), make_optimizers(compiled)
    step = CompiledStep(compiled, *compiled_opts, config, stacked=False)
    for _ in range(2):                                    # the second step: Adam with moments
        expected = ddpg_step(eager, *eager_opts, batch, config)
        got = step(batch)
        np.testing.assert_allclose(got.numpy(), expected.numpy(), rtol=STAT_RTOL, atol=1e-7)
        assert [math.isnan(v) for v in got.tolist()] == [math.isnan(v) for v in expected.tolist()]
        for name in ("actor", "critic"):
            assert_close_gradients(list(getattr(compiled, name).parameters()),
                                   list(getattr(eager, name).parameters()), name)
        assert_close_networks(compiled, eager)
    if kind == "bc":                                      # no critic, no target moves
        assert all(torch.equal(t, o) for t, o in zip(compiled.actor_target.parameters(),
                                                     DDPGAgent(config, TINY_SIZES).actor.parameters(), strict=True))


def test_one_step_of_stacked_members_is_ddpg_steps_to_rounding():
    """K = 3 members with their own imitation weights, through the batched networks."""
    configs = [replace(TINY, seed=s, imitation="es", imitation_weight=w) for s, w in ((5, 0.5), (6, 2.0), (7, 8.0))]
    data = with_heuristic(random_transitions(96))
    rewards = [data["reward"], -data["reward"], data["reward"]]
    stacked = StackedData(data, rewards, configs[0], "cpu", heuristic_actions=[data[IMITATION_KEY]] * 3)
    eager = EnsembleNetworks(configs, TINY_SIZES)
    compiled = EnsembleNetworks(configs, TINY_SIZES, compile_step=True)
    idx = torch.arange(96).reshape(3, 32)
    for _ in range(2):
        batch = stacked.batch(idx)
        np.testing.assert_allclose(compiled.update(batch).numpy(), eager.update(batch).numpy(), rtol=STAT_RTOL,
                                   atol=1e-7)
        for name in ("actor", "critic"):
            assert_close_gradients(list(getattr(compiled, name).parameters()),
                                   list(getattr(eager, name).parameters()), name)
        assert_close_networks(compiled, eager)


def scores(agent: DDPGAgent, epoch: int) -> float:
    """A validation score that moves with the weights: the mean first action on fixed observations, rounded to
    0.001 (far coarser than the two steps' rounding differences, far finer than an epoch's change)."""
    obs = np.random.default_rng(11).normal(size=(64, TINY_SIZES.actor_dim)).astype(np.float32)
    return round(float(agent.act(obs)[:, 0].mean()), 3)


def test_a_tiny_run_chooses_the_same_epochs_and_repeats_its_bits(tmp_path):
    """300 rows, batch 32: nine full batches and a last one of 12 (a second compiled shape), 6 epochs."""
    config = replace(TINY, epochs=6)
    data = random_transitions(300)
    runs = {}
    for name, compile_step in (("eager", False), ("compiled", True), ("compiled again", True)):
        if name == "compiled again":
            torch._dynamo.reset()                      # compiled anew (inductor may read its code from its cache)
        agent, history = train_ddpg(data, config, validate=scores, checkpoint_dir=tmp_path / name, progress=False,
                                    compile_step=compile_step)
        runs[name] = (agent, history)
    (eager, eager_history), (compiled, history), (again, again_history) = runs.values()
    assert history["validation"] == eager_history["validation"]
    assert int(np.argmax(history["validation"])) == int(np.argmax(eager_history["validation"]))
    assert len(set(history["validation"])) > 2, "the score does not move: the test would prove nothing"
    np.testing.assert_allclose(history["critic_loss"], eager_history["critic_loss"], rtol=1e-4)
    for name in ("actor", "critic"):
        for c, e in zip(getattr(compiled, name).parameters(), getattr(eager, name).parameters(), strict=True):
            torch.testing.assert_close(c, e, rtol=0, atol=1e-4)
    # determinism: the same run compiled again in this process gives the same bits
    assert all(torch.equal(x, y) for net in ("actor", "critic", "actor_target", "critic_target")
               for x, y in zip(getattr(compiled, net).parameters(), getattr(again, net).parameters(), strict=True))
    for key in history:
        if key != "seconds":                           # wall time
            np.testing.assert_array_equal(history[key], again_history[key], err_msg=key)   # NaN equals NaN


def test_an_ensemble_run_chooses_the_same_epochs_and_repeats_its_bits():
    configs = [replace(TINY, seed=s, epochs=5) for s in (5, 6, 7)]
    data = random_transitions(300)
    other = np.random.default_rng(9).normal(size=300).astype(np.float32)
    rewards = [data["reward"], other, other]
    runs = [train_ensemble(data, configs, rewards=rewards, validates=[scores] * 3, progress=False,
                           compile_step=compile_step) for compile_step in (False, True, True)]
    eager, compiled, again = ([history["validation"] for _, history in run] for run in runs)
    assert compiled == eager == again
    assert any(len(set(v)) > 2 for v in eager), "the score does not move: the test would prove nothing"
    for (a, _), (b, _) in zip(runs[1], runs[2], strict=True):
        assert all(torch.equal(x, y) for net in ("actor", "critic", "actor_target", "critic_target")
                   for x, y in zip(getattr(a, net).parameters(), getattr(b, net).parameters(), strict=True))


def no_compiler(device_type: str) -> str:
    return "InvalidCxxCompiler: No working C++ compiler found"


def test_without_a_compiler_compile_fails_in_one_line(monkeypatch):
    monkeypatch.setattr(compiled_step, "compile_problem", no_compiler)
    with pytest.raises(ValueError, match=r"^--compile needs torch.compile's inductor backend") as error:
        check_compilable()
    assert "\n" not in str(error.value)
    with pytest.raises(ValueError, match="No working C\\+\\+ compiler"):
        train_ensemble(random_transitions(64), [TINY], progress=False, compile_step=True)


def test_the_command_refuses_compile_in_one_line_without_a_compiler(tmp_path, monkeypatch, capsys):
    from singlib.cli import main

    monkeypatch.setattr(compiled_step, "compile_problem", no_compiler)
    code = main(["train", "--reward", "es", "--dataset", str(tmp_path / "data"), "--autoencoder",
                 str(tmp_path / "ae.pt"), "--out", str(tmp_path / "agent"), "--compile", "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert err.startswith("singlib train: --compile needs torch.compile's inductor backend"), err
