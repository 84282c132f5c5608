"""Does this checkout's single-agent trainer write the same bytes as another checkout's, on the CPU?

    OMP_NUM_THREADS=1 python benchmarks/same_checkpoint_bytes.py OTHER_CHECKOUT

Trains the same tiny agent (tests/test_ddpg.py's TINY config and data, with a validation callback) with each
checkout's ``singlib.ddpg.train_ddpg`` in a fresh process and prints the SHA-256 of last.pt, best.pt, log.csv,
config.json and the saved actor. The per-epoch ``seconds`` of the log are wall times, so both runs read a fake
clock that counts calls (each call returns the next integer): everything else in the files is what training
wrote. Exit status 0 when every file is byte-identical.
"""

from __future__ import annotations

import hashlib
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]
SCRIPT = """
import itertools, sys, time
root, out = sys.argv[1], sys.argv[2]
sys.path.insert(0, root)
sys.path.insert(0, root + "/tests")
counter = itertools.count()
time.perf_counter = lambda: float(next(counter))      # a clock that counts calls: the log's seconds match
import torch
torch.set_num_threads(1)
import singlib
assert singlib.__file__.startswith(root), singlib.__file__
from test_ddpg import TINY, random_transitions
from singlib.ddpg import save_actor, train_ddpg
agent, _ = train_ddpg(random_transitions(300), TINY, validate=lambda a, e: float(e == 1), checkpoint_dir=out,
                      progress=False)
save_actor(out + "/actor.pt", agent)
"""


def digests(checkout: Path, out: Path) -> dict:
    subprocess.run([sys.executable, "-c", SCRIPT, str(checkout), str(out)], check=True,
                   env={"OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"})
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest()[:16] for p in sorted(out.iterdir())}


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
        print(f"{name:12s} this checkout {ours.get(name)}  {other}: {theirs.get(name)}  {same}")
    return 0 if ours == theirs else 1


if __name__ == "__main__":
    sys.exit(main())
