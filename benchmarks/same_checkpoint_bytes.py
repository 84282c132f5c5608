"""Do this checkout's trainers write the same bytes as another checkout's, on the CPU?

    OMP_NUM_THREADS=1 python benchmarks/same_checkpoint_bytes.py OTHER_CHECKOUT

Trains the same tiny agent (tests/test_ddpg.py's TINY config and data, with a validation callback) with each
checkout's ``singlib.ddpg_training.train_ddpg``, and three such agents (seeds 5, 6, 7, two rewards) with its
``singlib.ensemble.train_ensemble``, in a fresh process, and prints the SHA-256 of every file written: last.pt,
best.pt, log.csv, config.json and the saved actor of each. The per-epoch ``seconds`` of the log are wall times,
so both runs read a frozen clock (``time.perf_counter`` returns 0): everything else in the files is what
training wrote. Exit status 0 when every file is byte-identical; where files differ, the largest weight
difference between the two checkouts' last.pt is printed too.
"""

from __future__ import annotations

import hashlib
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]
SCRIPT = """
import sys, time
from dataclasses import replace
root, out = sys.argv[1], sys.argv[2]
sys.path.insert(0, root)
sys.path.insert(0, root + "/tests")
time.perf_counter = lambda: 0.0                        # a frozen clock: the log's seconds match
import numpy as np
import torch
torch.set_num_threads(1)
import singlib
assert singlib.__file__.startswith(root), singlib.__file__
from test_ddpg import TINY, random_transitions
try:                                                   # the trainer's module since the split of singlib.ddpg
    from singlib.ddpg_training import save_actor, train_ddpg
except ModuleNotFoundError:                            # a checkout from before it
    from singlib.ddpg import save_actor, train_ddpg
agent, _ = train_ddpg(random_transitions(300), TINY, validate=lambda a, e: float(e == 1), checkpoint_dir=out,
                      progress=False)
save_actor(out + "/actor.pt", agent)
from singlib.ensemble import train_ensemble
data = random_transitions(300)
other = np.random.default_rng(9).normal(size=300).astype(np.float32)
results = train_ensemble(data, [replace(TINY, seed=s) for s in (5, 6, 7)], rewards=[data["reward"], other, other],
                         validates=[lambda a, e: float(e == 1)] * 3,
                         checkpoint_dirs=[out + f"/ensemble_{k}" for k in range(3)], progress=False)
"""


def digests(checkout: Path, out: Path) -> dict:
    subprocess.run([sys.executable, "-c", SCRIPT, str(checkout), str(out)], check=True,
                   env={"OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"})
    return {str(p.relative_to(out)): hashlib.sha256(p.read_bytes()).hexdigest()[:16]
            for p in sorted(out.rglob("*")) if p.is_file()}


def largest_difference(a: Path, b: Path) -> float:
    """max |difference| over the four networks' weights of two last.pt files."""
    import torch                                       # only when files differ

    x, y = (torch.load(p, map_location="cpu", weights_only=True)["networks"] for p in (a, b))
    return max((x[n][k] - y[n][k]).abs().max().item() for n in x for k in x[n])


def main() -> int:
    if len(sys.argv) != 2 or not (Path(sys.argv[1]) / "singlib" / "ddpg.py").is_file():
        print("usage: python benchmarks/same_checkpoint_bytes.py OTHER_CHECKOUT (a folder with singlib/ddpg.py)",
              file=sys.stderr)
        return 2
    other = Path(sys.argv[1]).resolve()
    with tempfile.TemporaryDirectory() as tmp:
        ours, theirs = digests(HERE, Path(tmp) / "ours"), digests(other, Path(tmp) / "theirs")
        for name in sorted(set(ours) | set(theirs)):
            same = "same" if ours.get(name) == theirs.get(name) else "DIFFERENT"
            if same != "same" and name.endswith("last.pt") and name in ours and name in theirs:
                gap = largest_difference(Path(tmp) / "ours" / name, Path(tmp) / "theirs" / name)
                same += f" (largest weight difference {gap:.1e})"
            print(f"{name:30s} this checkout {ours.get(name)}  other: {theirs.get(name)}  {same}")
    return 0 if ours == theirs else 1


if __name__ == "__main__":
    sys.exit(main())
