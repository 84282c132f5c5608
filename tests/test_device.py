"""--device: auto picks CUDA only where torch sees it; CPU results and files do not depend on devices."""

import subprocess
import sys
from pathlib import Path

import pytest
import torch

from singlib.ddpg_training import train_ddpg
from singlib.device import resolve_device, to_cpu
from singlib.ensemble import train_ensemble

from test_ddpg import TINY, random_transitions

ROOT = Path(__file__).resolve().parents[1]
CUDA = torch.cuda.is_available()


def test_resolve_device():
    assert resolve_device("cpu") == torch.device("cpu")
    assert resolve_device("auto") == torch.device("cuda" if CUDA else "cpu")
    with pytest.raises(ValueError, match="device must be one of"):
        resolve_device("tpu")
    if not CUDA:
        with pytest.raises(ValueError, match="torch sees no CUDA GPU"):
            resolve_device("cuda")


def test_to_cpu_keeps_cpu_objects_as_they_are():
    state = {"state": {0: {"step": torch.tensor(1.0)}}, "param_groups": [{"betas": (0.9, 0.999)}]}
    assert to_cpu(state) is state                          # nothing to move: the same object, the same bytes saved


@pytest.mark.skipif(CUDA, reason="checks the message of a machine without CUDA")
def test_the_gpu_benchmark_says_there_is_no_gpu_and_exits_0():
    run = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_gpu.py")], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-2000:]
    assert "no CUDA GPU" in run.stdout


@pytest.mark.skipif(not CUDA, reason="needs a CUDA GPU")
def test_cuda_training_matches_the_cpu_and_saves_cpu_tensors(tmp_path):
    data = random_transitions(128)
    cpu_agent, _ = train_ddpg(data, TINY, progress=False)
    gpu_agent, _ = train_ddpg(data, TINY, progress=False, device="cuda", checkpoint_dir=tmp_path / "single")
    (member, _), = train_ensemble(data, [TINY], progress=False, device="cuda", checkpoint_dirs=[tmp_path / "ens"])
    for agent in (gpu_agent, member):
        for net_cpu, net_gpu in zip(cpu_agent.state_dict().values(), agent.state_dict().values(), strict=True):
            for a, b in zip(net_cpu.values(), net_gpu.values(), strict=True):
                assert b.device.type == "cpu"
                torch.testing.assert_close(a, b, rtol=0, atol=1e-4)
    saved = torch.load(tmp_path / "single" / "last.pt", weights_only=True)
    assert all(v.device.type == "cpu" for net in saved["networks"].values() for v in net.values())


def test_the_reproduction_evaluates_its_learned_policies_on_its_own_device(tmp_path, monkeypatch):
    from singlib import reproduce as reproduce_module

    seen = {}

    def fake_evaluate(policy, **kwargs):
        seen.update(kwargs, policy=policy)
        raise RuntimeError("stop before saving")

    monkeypatch.setattr(reproduce_module, "evaluate", fake_evaluate)
    run = reproduce_module.ReproductionRun(out=tmp_path, device="auto")
    with pytest.raises(RuntimeError, match="stop before saving"):
        reproduce_module.evaluate_cached(tmp_path / "rl_0.json", "rl", run, model=tmp_path / "actor.pt")
    assert seen["policy"] == "rl" and seen["device"] == "auto"


def test_both_trainers_flush_denormals_while_they_train_and_only_then():
    """Adam's moments fill with denormal floats, which the CPU computes slowly: both trainers flush them to zero."""
    from singlib.device import flushed_denormals

    tiny = torch.tensor([1e-40], dtype=torch.float32)            # a denormal float32
    seen = []

    def validate(agent, epoch):
        seen.append(float((tiny * 1.0).item()))
        return 0.5

    data = random_transitions(64)
    train_ddpg(data, TINY, validate=validate, progress=False)
    train_ensemble(data, [TINY], validates=[validate], progress=False)
    assert seen == [0.0] * (2 * TINY.epochs), "flushed to zero inside both trainers"
    assert float((tiny * 1.0).item()) > 0, "torch's default (no flushing) is back afterwards"
    with pytest.raises(RuntimeError, match="inside"), flushed_denormals():
        raise RuntimeError("inside")
    assert float((tiny * 1.0).item()) > 0, "restored after an exception too"
