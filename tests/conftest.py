"""Shared test setup: one torch thread (two threads on two cores stall torch), headless matplotlib."""

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

try:
    import torch

    torch.set_num_threads(1)
except ImportError:  # torch is only needed by the learning tests
    pass
