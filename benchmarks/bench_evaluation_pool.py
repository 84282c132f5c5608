"""Many evaluations on one worker pool against a pool started for each: the seconds saved per evaluation.

    python benchmarks/bench_evaluation_pool.py [--policy les] [--episodes 40] [--evaluations 4] [--rounds 2]

A spawned worker imports torch and singlib before it runs an episode, a few seconds that every evaluation with
``workers=2`` pays again. ``evaluate(..., pool=pool)`` on one ``evaluation_pool`` pays it once (the shift study, the
reproduction's evaluate stage and ``--beyond``'s do that). Each round times ``--evaluations`` evaluations of
``--episodes`` scenes (a different scene seed each) both ways, one after the other on the same machine, and prints
both times and the seconds saved per evaluation. The two ways give the same episodes (tests/test_evaluation.py).
"""

from __future__ import annotations

import argparse
import time

from singlib.evaluation import evaluate, evaluation_pool


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default="les", help="default: %(default)s")
    parser.add_argument("--episodes", type=int, default=40, help="default: %(default)s")
    parser.add_argument("--evaluations", type=int, default=4, help="default: %(default)s")
    parser.add_argument("--rounds", type=int, default=2, help="default: %(default)s")
    args = parser.parse_args(argv)
    for round_ in range(args.rounds):
        start = time.perf_counter()
        for k in range(args.evaluations):
            evaluate(args.policy, episodes=args.episodes, seed=k, workers=2, progress=False)
        own = time.perf_counter() - start
        start = time.perf_counter()
        with evaluation_pool(2) as pool:
            for k in range(args.evaluations):
                evaluate(args.policy, episodes=args.episodes, seed=k, pool=pool, progress=False)
        shared = time.perf_counter() - start
        print(f"round {round_}: a pool per evaluation {own:.1f} s, one pool {shared:.1f} s, "
              f"saved {(own - shared) / args.evaluations:.1f} s an evaluation", flush=True)


if __name__ == "__main__":
    main()
