"""vmap against lax.map over seeds in the marl chunk: QMIX on two-step, 8 seeds, 2,000-step chunks.

    python benchmarks/marl_seed_axis.py

Prints the first call (compile and run) and the best of 3 later chunks for each; the numbers in
docs/design.md came from this script.
"""

from __future__ import annotations

import time


def main() -> None:
    from qlearn.train.marl.trainer import prepare_for_marl

    prepare_for_marl(8)  # before JAX's backend starts
    import jax

    import qlearn as ql
    from qlearn.agents.marl.learner import MarlLearner, Problem, QMIXConfig
    from qlearn.envs.coop import CoopJaxEnv
    from qlearn.train.marl import trainer as marl

    env = CoopJaxEnv(ql.make("two-step"))
    learner = MarlLearner(QMIXConfig(), Problem(2, 2, 3, 3), 20_000)
    keys_init, keys_run = marl.derive_keys(0, 8)
    for axis in ("vmap", "map"):
        init, run = marl.make_jax_driver(learner, env, seed_axis=axis)
        carry = init(keys_init)
        t = time.perf_counter()
        carry, _ = run(carry, keys_run, {}, 0, 0, 2000)
        jax.block_until_ready(carry)
        first = time.perf_counter() - t
        times = []
        for i in range(1, 4):
            t = time.perf_counter()
            carry, _ = run(carry, keys_run, {}, i, 2000 * i, 2000)
            jax.block_until_ready(carry)
            times.append(time.perf_counter() - t)
        best = min(times)
        print(f"{axis}: first call (compile + run) {first:.1f} s; per 2,000-step chunk of 8 seeds {best:.3f} s "
              f"best of 3 ({16_000 / best:,.0f} seed-steps/s)")


if __name__ == "__main__":
    main()
