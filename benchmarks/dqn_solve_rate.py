"""The default DQN's solve rate on CartPole-v1 (issue 31, item 4): ``seeds`` seeds of
``ql.train("CartPole-v1", algo="dqn", steps=50_000, seeds=..., seed=123)`` in one program, each
seed's greedy policy scored by the mean of 20 episodes (``run.evaluate(20)``); solved means ≥ 475.

    python benchmarks/dqn_solve_rate.py [SEEDS=32] [STEPS=50000]

It measures whichever qlearn comes first on ``sys.path``, so the same script measures an older
commit from a worktree of it:

    git worktree add /tmp/pre-compile-once a5a4d75~1   # the commit before deep compile-once (#8)
    PYTHONPATH=/tmp/pre-compile-once/src python benchmarks/dqn_solve_rate.py

Prints one JSON line (the qlearn it ran, the training time, each seed's greedy score, the count
solved); ``benchmarks/results/dqn_solve_rate.md`` holds the two runs side by side.
"""

import json
import sys
import time

import numpy as np

import qlearn as ql


def main() -> None:
    seeds = int(sys.argv[1]) if len(sys.argv) > 1 else 32
    steps = int(sys.argv[2]) if len(sys.argv) > 2 else 50_000
    t = time.time()
    run = ql.train("CartPole-v1", algo="dqn", steps=steps, seeds=seeds, seed=123)
    train_s = time.time() - t
    ev = np.asarray(run.evaluate(20), float)
    ev = ev.mean(1) if ev.ndim == 2 else ev  # before the Run contract, evaluate returned (seeds, episodes)
    print(json.dumps({"qlearn": ql.__file__, "seeds": seeds, "steps": steps, "train_seconds": round(train_s, 1),
                      "greedy": ev.round(1).tolist(), "solved": int(np.sum(ev >= 475))}), flush=True)


if __name__ == "__main__":
    main()
