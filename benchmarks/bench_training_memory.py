"""Measured memory of training one DDPG agent against ``singlib.config.training_memory_bytes``'s estimate.

    python benchmarks/bench_training_memory.py

For each (hidden widths, batch) below, a fresh process builds an agent and its two Adam optimisers and takes two
``ddpg_step``s on a random batch; it prints the growth of its peak resident memory (less that of the smallest
config: torch's own start-up) beside the estimate that ``singlib train``'s memory check uses. The check exists
to refuse configs that ask for tens of gigabytes, each field in its range; an estimate within a factor of about
two is what it needs.
"""

from __future__ import annotations

import subprocess
import sys

CONFIGS = [((16, 16), 32), ((512, 512, 512), 32), ((2048, 2048, 2048), 1024), ((4096, 4096), 32),
           ((512, 512, 512), 8192)]

ONE = """
import resource, sys, torch
from singlib.config import DEFAULT_SIZES, DDPGConfig, training_memory_bytes
from singlib.ddpg import Batch, DDPGAgent, ddpg_step
torch.set_num_threads(1)
hidden, size = tuple(int(x) for x in sys.argv[1].split(",")), int(sys.argv[2])
config = DDPGConfig(hidden=hidden, batch_size=size)
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
agent = DDPGAgent(config)
actor_opt = torch.optim.Adam(agent.actor.parameters(), lr=1e-4)
critic_opt = torch.optim.Adam(agent.critic.parameters(), lr=1e-3)
actor_dim, state_dim = DEFAULT_SIZES.actor_dim, DEFAULT_SIZES.critic_state_dim(config)
batch = Batch(torch.rand(size, actor_dim), torch.rand(size, state_dim), torch.rand(size, 2), torch.rand(size),
              torch.zeros(size), torch.rand(size, actor_dim), torch.rand(size, state_dim), None)
for _ in range(2):
    ddpg_step(agent, actor_opt, critic_opt, batch, config)
grown = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) * 1024   # ru_maxrss: kB on Linux
print(grown, training_memory_bytes(config))
"""


def main() -> None:
    if sys.platform != "linux":
        sys.exit("bench_training_memory: ru_maxrss is in kB on Linux only (bytes on macOS): run it on Linux")
    rows = []
    for hidden, batch in CONFIGS:
        out = subprocess.run([sys.executable, "-c", ONE, ",".join(map(str, hidden)), str(batch)], check=True,
                             capture_output=True, text=True, env={"OMP_NUM_THREADS": "1", **__import__("os").environ})
        grown, estimate = map(int, out.stdout.split())
        rows.append((hidden, batch, grown, estimate))
    start_up = rows[0][2]
    print(f"torch's start-up (the smallest config): {start_up / 1e6:.0f} MB, subtracted below")
    print(f"{'hidden':>20} {'batch':>6} {'measured MB':>12} {'estimate MB':>12} {'estimate/measured':>18}")
    for hidden, batch, grown, estimate in rows[1:]:
        measured = grown - start_up
        print(f"{' '.join(map(str, hidden)):>20} {batch:>6} {measured / 1e6:12.0f} {estimate / 1e6:12.0f} "
              f"{estimate / max(measured, 1):18.2f}")


if __name__ == "__main__":
    main()
