"""Env steps per second of tabular Q-learning on FrozenLake 8x8 (slippery), side by side.

    python benchmarks/tabular_speed.py            # writes benchmarks/results/tabular_speed.json

Compares, in one run and on the same MDP and update (ε-greedy with random tie-breaking,
α 0.1, γ 0.99, ε 0.1, Gymnasium's 200-step time limit):

- ``gymnasium-loop``: the plain NumPy + Gymnasium loop of the Gymnasium Q-learning tutorial;
- ``numba``: a hand-written numba kernel of the same update over the same sparse successor
  table — single run, and 256 seeds in parallel over all cores (``prange``);
- ``qlearn``: the jitted engine, single run and 256 seeds, timed per chunk (the kernel rate);
- ``qlearn end-to-end``: ``qlearn.train(...)`` timed from call to returned Run, as a user in a
  notebook or a sweep calls it: a fresh trainer every call, the compiled program reused from the
  first call (other α each call, so nothing is cached but the program).

Each figure is the median of ``--repeats`` timed runs after a warm-up (compilation excluded;
the qlearn compile time is reported separately). The machine is shared and noisy: compare the
ratios within one run, not absolute numbers across runs. Needs the ``bench`` extra (numba).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import qlearn as ql
import jax
from qlearn.train.tabular.trainer import TabularTrainer

ALPHA, GAMMA, EPSILON, LIMIT = 0.1, 0.99, 0.1, 200


def gymnasium_loop(steps: int, seed: int = 0) -> float:
    """The Gymnasium tutorial's loop: env.step per step, NumPy ε-greedy and update."""
    import gymnasium as gym

    env = gym.make("FrozenLake8x8-v1", is_slippery=True)  # TimeLimit 200
    rng = np.random.default_rng(seed)
    q = np.zeros((env.observation_space.n, env.action_space.n))
    obs, _ = env.reset(seed=seed)
    start = time.perf_counter()
    for _ in range(steps):
        if rng.random() < EPSILON:
            a = int(env.action_space.sample())
        else:
            row = q[obs]
            a = int(rng.choice(np.flatnonzero(row == row.max())))
        nxt, r, terminated, truncated, _ = env.step(a)
        target = r + (0.0 if terminated else GAMMA * q[nxt].max())
        q[obs, a] += ALPHA * (target - q[obs, a])
        if terminated or truncated:
            obs, _ = env.reset()
        else:
            obs = nxt
    return steps / (time.perf_counter() - start)


def make_numba(succ):
    import numba

    nxt = succ.next_state.reshape(-1, succ.next_state.shape[2]).astype(np.int64)
    cum = succ.cum_prob.reshape(-1, succ.cum_prob.shape[2]).astype(np.float64)
    rew = succ.reward.reshape(-1, succ.reward.shape[2]).astype(np.float64)
    ter = succ.terminates.reshape(-1, succ.terminates.shape[2])
    A = succ.next_state.shape[1]

    @numba.njit(cache=False, fastmath=False)
    def run_one(q, steps, limit, alpha, gamma, eps):
        S = q.shape[0]
        s, t = 0, 0
        ties = np.empty(A, np.int64)
        for _ in range(steps):
            if np.random.random() < eps:
                a = np.random.randint(A)
            else:
                best = q[s, 0]
                n = 0
                for b in range(A):
                    v = q[s, b]
                    if v > best:
                        best = v
                        n = 0
                    if v == best:
                        ties[n] = b
                        n += 1
                a = ties[np.random.randint(n)]
            sa = s * A + a
            u = np.random.random()
            j = 0
            while j < cum.shape[1] - 1 and cum[sa, j] <= u:
                j += 1
            s2 = nxt[sa, j]
            r = rew[sa, j]
            term = ter[sa, j]
            m = q[s2, 0]
            for b in range(1, A):
                if q[s2, b] > m:
                    m = q[s2, b]
            target = r if term else r + gamma * m
            q[s, a] += alpha * (target - q[s, a])
            t += 1
            if term or t >= limit:
                s, t = 0, 0
            else:
                s = s2
        return q

    @numba.njit(parallel=True)
    def run_many(qs, steps, limit, alpha, gamma, eps):
        for k in numba.prange(qs.shape[0]):
            run_one(qs[k], steps, limit, alpha, gamma, eps)
        return qs

    return run_one, run_many


def timed(fn, repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        out.append(fn())
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=4_000_000, help="env steps per timed single run")
    p.add_argument("--seeds", type=int, default=256)
    p.add_argument("--seed-steps", type=int, default=65_536, help="env steps per seed in the many-seed runs")
    p.add_argument("--gym-steps", type=int, default=200_000)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--out", default=str(Path(__file__).parent / "results" / "tabular_speed.json"))
    args = p.parse_args(argv)

    env = ql.make("frozenlake-8x8")
    mdp = env.to_mdp()
    assert mdp.time_limit == LIMIT
    S, A = mdp.num_states, mdp.num_actions
    results: dict[str, dict] = {}

    def report(name, rates, **extra):
        results[name] = {"median_steps_per_s": statistics.median(rates), "runs": rates, **extra}
        print(f"{name:28s} {statistics.median(rates) / 1e6:8.3f} M steps/s  (runs: "
              + ", ".join(f"{r / 1e6:.2f}" for r in rates) + ")", flush=True)

    # qlearn: compile once per configuration, then time whole chunks.
    def qlearn_rate(seeds: int, steps: int) -> tuple[list[float], float]:
        kw = dict(alpha=ALPHA, gamma=GAMMA, epsilon=EPSILON)
        trainer = TabularTrainer(env, "q-learning", steps=steps * (args.repeats + 1), seeds=seeds,
                                 chunk_size=steps, **kw)
        t = time.perf_counter()
        trainer.run_chunk()
        compile_and_first = time.perf_counter() - t
        rates = []
        for _ in range(args.repeats):
            before = int(np.sum(np.asarray(trainer.state.steps)))
            t = time.perf_counter()
            trainer.run_chunk()
            elapsed = time.perf_counter() - t
            # count the steps actually taken (a chunk may be capped below `steps`)
            rates.append((int(np.sum(np.asarray(trainer.state.steps))) - before) / elapsed)
        return rates, compile_and_first

    run_one, run_many = make_numba(mdp.successors)
    q1 = np.zeros((S, A))
    run_one(q1, 1000, LIMIT, ALPHA, GAMMA, EPSILON)
    qs = np.zeros((args.seeds, S, A))
    run_many(qs, 1000, LIMIT, ALPHA, GAMMA, EPSILON)

    def numba_one():
        t = time.perf_counter()
        run_one(np.zeros((S, A)), args.steps, LIMIT, ALPHA, GAMMA, EPSILON)
        return args.steps / (time.perf_counter() - t)

    def numba_many():
        t = time.perf_counter()
        run_many(np.zeros((args.seeds, S, A)), args.seed_steps, LIMIT, ALPHA, GAMMA, EPSILON)
        return args.seeds * args.seed_steps / (time.perf_counter() - t)

    report("gymnasium-loop (1 run)", timed(lambda: gymnasium_loop(args.gym_steps), min(3, args.repeats)))
    report("numba (1 run)", timed(numba_one, args.repeats))
    rates, compile_s = qlearn_rate(1, args.steps)
    report("qlearn (1 run)", rates, compile_and_first_chunk_s=compile_s)
    import numba

    report(f"numba ({args.seeds} seeds, {numba.get_num_threads()} threads)", timed(numba_many, args.repeats))
    rates, compile_s = qlearn_rate(args.seeds, args.seed_steps)
    report(f"qlearn ({args.seeds} seeds)", rates, compile_and_first_chunk_s=compile_s)

    def end_to_end(seeds: int, steps: int) -> list[float]:
        alphas = iter(np.linspace(0.05, 0.15, args.repeats + 1))

        def once():
            t = time.perf_counter()
            run = ql.train(env, algo="q-learning", steps=steps, seeds=seeds, alpha=float(next(alphas)),
                           gamma=GAMMA, epsilon=EPSILON)
            elapsed = time.perf_counter() - t
            assert run.steps == steps
            return seeds * steps / elapsed

        once()  # compiles (the chunk program of this shape may already exist from above)
        return timed(once, args.repeats)

    report("qlearn end-to-end (1 run)", end_to_end(1, args.steps))
    report(f"qlearn end-to-end ({args.seeds} seeds)", end_to_end(args.seeds, args.seed_steps))

    med = {k: v["median_steps_per_s"] for k, v in results.items()}
    numba_many_key = next(k for k in med if k.startswith("numba (") and "seeds" in k)
    ratios = {
        "qlearn_single_vs_numba_single": med["qlearn (1 run)"] / med["numba (1 run)"],
        "qlearn_many_vs_numba_parallel": med[f"qlearn ({args.seeds} seeds)"] / med[numba_many_key],
        "end_to_end_single_vs_numba_single": med["qlearn end-to-end (1 run)"] / med["numba (1 run)"],
        "end_to_end_many_vs_numba_parallel": med[f"qlearn end-to-end ({args.seeds} seeds)"] / med[numba_many_key],
        "qlearn_single_vs_gymnasium_loop": med["qlearn (1 run)"] / med["gymnasium-loop (1 run)"],
        "qlearn_many_vs_gymnasium_loop": med[f"qlearn ({args.seeds} seeds)"] / med["gymnasium-loop (1 run)"],
    }
    for k, v in ratios.items():
        print(f"{k:36s} {v:7.2f}x")
    record = {
        "benchmark": "tabular_speed",
        "command": "python benchmarks/tabular_speed.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "env": "frozenlake-8x8 (slippery, time limit 200)",
        "hyperparameters": {"alpha": ALPHA, "gamma": GAMMA, "epsilon": EPSILON},
        "results": results,
        "ratios": ratios,
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version(),
                    "jax": jax.__version__, "numba": numba.__version__, "xla_devices": len(jax.devices()),
                    "load_average": os.getloadavg()},
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(record, indent=1))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
