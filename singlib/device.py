"""Which torch device the learning stages run on: ``--device auto|cpu|cuda``.

``auto`` picks the first CUDA GPU when torch sees one, else the CPU. Every stage also runs and is tested on the
CPU, and its CPU results do not depend on this module: on the CPU nothing is moved or copied.
Files (checkpoints, agents, actors, the autoencoder) are always written with CPU tensors, so a model trained on
a GPU loads on a machine without one.
"""

from __future__ import annotations

import contextlib

import torch

from .config import DEVICE_CHOICES


def resolve_device(name: str | torch.device = "auto") -> torch.device:
    """'auto' -> cuda if available else cpu; 'cpu'; 'cuda' (or 'cuda:1') -> that GPU, ValueError if torch sees none."""
    if isinstance(name, torch.device):
        name = str(name)
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cpu":
        return torch.device("cpu")
    if name == "cuda" or (isinstance(name, str) and name.startswith("cuda:")):
        if not torch.cuda.is_available():
            raise ValueError(f"device {name!r} asked for, but torch sees no CUDA GPU on this machine "
                             f"(torch {torch.__version__}); use --device cpu or auto")
        return torch.device(name)
    raise ValueError(f"device must be one of {list(DEVICE_CHOICES)} (or 'cuda:N'), got {name!r}")


def to_cpu(value):
    """Nested dicts / lists / tuples with every tensor on the CPU. Whatever holds no tensor off the CPU is returned
    as it is (the same object, not a copy), so a CPU run saves exactly the bytes it saved before devices existed."""
    if isinstance(value, torch.Tensor):
        return value.cpu()
    if isinstance(value, dict):
        moved = {k: to_cpu(v) for k, v in value.items()}
        return value if all(moved[k] is v for k, v in value.items()) else moved
    if isinstance(value, (list, tuple)):
        moved = [to_cpu(v) for v in value]
        if all(m is v for m, v in zip(moved, value, strict=True)):
            return value
        return type(value)(moved)
    return value


@contextlib.contextmanager
def flushed_denormals():
    """Run the block with the CPU's denormal floats flushed to zero, then back to torch's default (off).

    After an epoch of real data, Adam's second moments hold hundreds of thousands of denormal floats (below
    1.2e-38, e.g. the squares of tiny gradients), and the CPU takes a slow path for every operation on one: a
    batch-32 step of the paper's networks then costs several times the CPU time (measured on an epoch-1 checkpoint
    of the paper run with ``benchmarks/bench_denormals.py``: docs/performance-history.md, "Denormal floats").
    Flushing them to zero changes updates of size ~1e-30 and nothing else.
    """
    torch.set_flush_denormal(True)
    try:
        yield
    finally:
        torch.set_flush_denormal(False)
