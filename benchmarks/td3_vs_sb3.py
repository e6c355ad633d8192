"""qlearn TD3 vs Stable-Baselines3 TD3 on Pendulum-v1 (RL Zoo settings), side by side in one run.

    pip install -e '.[sb3]'                  # torch==2.13.0 + stable-baselines3 (benchmark-only extra)
    python benchmarks/td3_vs_sb3.py          # ≈ 16 min on a 2-core VM; writes benchmarks/results/td3_vs_sb3.json
                                             # and the section of benchmarks/RESULTS_td3.md
    python benchmarks/td3_vs_sb3.py --quick  # ≈ 7 min: 1000-step window, 2 seeds, runs stop at 12k steps (no time to result);
                                             # with --out OUT.json its Markdown goes to OUT.md
    python benchmarks/td3_vs_sb3.py --profile  # ≈ 3 min: where TD3's jitted step goes (benchmarks/results/td3_profile.json)

Both sides run the RL Zoo's ``Pendulum-v1`` entry of ``hyperparams/td3.yml`` (DLR-RM/rl-baselines3-zoo,
read at commit 22e3ff2, 2026-04-23; train_freq 1 / gradient_steps 1 since the zoo's PR #430, Jan
2024 — older zoo versions had train_freq [1, "episode"], gradient_steps -1): learning_rate 1e-3,
buffer_size 200k, learning_starts 10k, gamma 0.98, normal action noise std 0.1, net_arch
[400, 300], n_timesteps 20k; SB3's TD3 defaults for the rest (batch 256, tau 0.005,
policy_delay 2, target_policy_noise 0.2, target_noise_clip 0.5). qlearn trains gymnax's
Pendulum-v1 (jitted, env on the same program); SB3 trains gymnasium's Pendulum-v1 (same dynamics).

Measurements, every (contender, repeat) in a fresh Python process, contenders interleaved repeat by
repeat so that machine load hits them alike; library imports are outside every clock:

1. Throughput: env steps per second over a fixed window of ``--window`` env steps right after
   learning_starts (every step in it trains: one env step + one gradient step, the actor every
   2nd), median over ``--repeats`` repeats. qlearn with 1 seed (one-seed program, one XLA
   thread) and with ``--nseeds`` seeds in one program (qlearn's default layout for an even seed
   count on this machine: one XLA device per core, i.e. it uses both cores), vs SB3 in one
   process with ``--torch-threads`` torch threads. qlearn's compile time is reported
   separately: the extra time of the chunks that compiled over a steady chunk of the random phase.
2. Wall-clock time to the zoo's result, greedy mean over 20 episodes ≥ −242 (the zoo's −152
   minus its ±90) and ≥ −152, evaluated every 1000 env steps past learning_starts with the
   clock paused during evaluation; qlearn's clock includes compilation, SB3's its setup. A run
   stops at the first evaluation ≥ −152 or at ``--max-steps`` (20k, the zoo's budget).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

from _report import fmt, median, median_to_solve, replace_section, versions

ROOT = Path(__file__).resolve().parent
ZOO_SOURCE = ("DLR-RM/rl-baselines3-zoo hyperparams/td3.yml, entry Pendulum-v1, at commit "
              "22e3ff2450fd92033f7f032915e1f64894a09584 (2026-04-23); benchmark.md: TD3 Pendulum-v1 -151.9 +/- 90.2 at 20k steps")
ZOO = dict(learning_rate=1e-3, buffer_size=200_000, learning_starts=10_000, gamma=0.98, train_freq=1, gradient_steps=1,
           noise_type="normal", noise_std=0.1, net_arch=(400, 300))
SB3_DEFAULTS = dict(batch_size=256, tau=0.005, policy_delay=2, target_policy_noise=0.2, target_noise_clip=0.5)
LEVELS = {"zoo_level": -242.0, "zoo_mean": -152.0}  # -152 - 90 and -152
CHUNK = 1000  # qlearn chunk = evaluation period (env steps)
EPISODES = 20


def _marks(evals: list, clock: list) -> dict:
    out = {}
    for name, level in LEVELS.items():
        hit = next((i for i, (_, m) in enumerate(evals) if m >= level), None)
        out[f"{name}_seconds"] = None if hit is None else clock[hit]
        out[f"{name}_step"] = None if hit is None else evals[hit][0]
    return out


def qlearn_run(seed: int, seeds: int, window: int, max_steps: int, evaluate: bool) -> dict:
    from qlearn.backend import prepare_for_deep

    prepare_for_deep(seeds)
    import gymnax  # noqa: F401  (imported before the clock, as torch and SB3 are)
    import jax
    import numpy as np

    import qlearn
    from qlearn.train.deep.trainer import DeepTrainer, evaluate_deep

    start = ZOO["learning_starts"]
    steps = max_steps if evaluate else start + window
    t0 = time.perf_counter()
    trainer = DeepTrainer("Pendulum-v1", "td3", steps=steps, seeds=seeds, seed=seed, chunk_steps=CHUNK, **ZOO, **SB3_DEFAULTS)
    build_seconds = time.perf_counter() - t0  # includes compiling the init program
    paused = 0.0
    chunk_seconds, evals, clock = [], [], []
    while not trainer.done:
        c0 = time.perf_counter()
        trainer.run_chunk()
        chunk_seconds.append(time.perf_counter() - c0)
        if evaluate and trainer.step > start:
            now = time.perf_counter() - t0 - paused
            e0 = time.perf_counter()
            mean = float(np.mean(evaluate_deep(trainer.result(), EPISODES)))
            paused += time.perf_counter() - e0
            evals.append((trainer.step, mean))
            clock.append(now)
            if mean >= LEVELS["zoo_mean"]:
                break
    n_random = start // CHUNK
    random_chunks = chunk_seconds[:n_random]
    steady_random = statistics.median(random_chunks[2:]) if len(random_chunks) > 2 else None
    # the chunk program compiles on the first call and, for this env, once more on the second
    # (gymnax's Pendulum reset gives a weak-typed last_u, the chunk's output a strong one)
    compile_seconds = (random_chunks[0] + random_chunks[1] - 2 * steady_random) if steady_random is not None else None
    n_window = window // CHUNK
    window_seconds = sum(chunk_seconds[n_random:n_random + n_window])
    measured = len(chunk_seconds[n_random:n_random + n_window]) == n_window
    return {
        "seed": seed, "seeds": seeds, "build_seconds": build_seconds, "compile_seconds": compile_seconds,
        "first_chunks_seconds": random_chunks[:2], "steady_random_chunk_seconds": steady_random,
        "window_steps": window * seeds, "window_seconds": window_seconds if measured else None,
        "steps_per_second": window * seeds / window_seconds if measured else None,
        "steps_per_second_per_seed": window / window_seconds if measured else None,
        "train_steps": trainer.step, "train_seconds": time.perf_counter() - t0 - paused,
        "evals": evals, **(_marks(evals, clock) if evaluate else {}),
        "versions": versions("jax", "jaxlib", "gymnax", "flax", "optax"), "qlearn_version": qlearn.__version__,
        "jax_devices": len(jax.devices()), "xla_threads_env": os.environ.get("PJRT_NPROC"),
    }


def sb3_run(seed: int, window: int, max_steps: int, threads: int) -> dict:
    import gymnasium as gym
    import numpy as np
    import torch
    from stable_baselines3 import TD3
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.noise import NormalActionNoise

    torch.set_num_threads(threads)
    start = ZOO["learning_starts"]

    class Clock(BaseCallback):
        def __init__(self):
            super().__init__()
            self.paused, self.evals, self.clock, self.marks = 0.0, [], [], {}

        def _on_step(self):
            n = self.num_timesteps
            if n in (start, start + window):
                self.marks[n] = time.perf_counter() - self.paused
            if n > start and n % CHUNK == 0:
                now = time.perf_counter() - t0 - self.paused
                e0 = time.perf_counter()
                mean, _ = evaluate_policy(self.model, eval_env, n_eval_episodes=EPISODES, deterministic=True)
                self.paused += time.perf_counter() - e0
                self.evals.append((n, float(mean)))
                self.clock.append(now)
                if mean >= LEVELS["zoo_mean"]:
                    return False  # stops learn()
            return True

    t0 = time.perf_counter()
    env, eval_env = gym.make("Pendulum-v1"), gym.make("Pendulum-v1")
    zoo = {k: v for k, v in ZOO.items() if k not in ("noise_type", "noise_std", "net_arch")}
    model = TD3(
        "MlpPolicy", env, action_noise=NormalActionNoise(np.zeros(1), ZOO["noise_std"] * np.ones(1)),
        policy_kwargs=dict(net_arch=list(ZOO["net_arch"])), seed=seed, verbose=0, device="cpu", **zoo, **SB3_DEFAULTS,
    )
    setup_seconds = time.perf_counter() - t0
    cb = Clock()
    model.learn(max_steps, callback=cb)
    measured = start + window in cb.marks
    window_seconds = cb.marks[start + window] - cb.marks[start] if measured else None
    return {
        "seed": seed, "setup_seconds": setup_seconds, "window_steps": window, "window_seconds": window_seconds,
        "steps_per_second": window / window_seconds if measured else None,
        "train_steps": model.num_timesteps, "train_seconds": time.perf_counter() - t0 - cb.paused,
        "evals": cb.evals, **_marks(cb.evals, cb.clock), "torch_threads": torch.get_num_threads(),
        "versions": versions("torch", "stable_baselines3", "gymnasium"),
    }


def profile(rounds: int) -> dict:
    """Where a jitted TD3 step goes (zoo Pendulum settings, one seed, one XLA device and thread):
    ms per gradient step of the learner's update and of parts of it, under XLA option sets, the
    driver's training chunk per env step, and matmul GFLOP/s at the step's largest shape (XLA
    f32 / bf16, torch f32 / bf16 when torch is installed). Everything is compiled first, then
    timed round-robin ``rounds`` times in one process (load hits all alike); min and median."""
    from qlearn.backend import prepare_for_deep

    prepare_for_deep(1)
    import jax
    import jax.numpy as jnp
    import numpy as np

    from qlearn.agents.deep.dqn import ReplayItem
    from qlearn.agents.deep.td3 import TD3Config, make_td3
    from qlearn.train.deep.driver import make_jax_driver
    from qlearn.train.deep.setup import build_agent, resolve_env

    G, B = 50, 256
    handle = resolve_env("Pendulum-v1")
    rng = np.random.default_rng(0)
    normal = lambda *s: jnp.asarray(rng.normal(size=s).astype(np.float32))  # noqa: E731
    batch = ReplayItem(normal(G, B, 3), jnp.clip(normal(G, B, 1), -1, 1), normal(G, B), jnp.full((G, B), 0.98),
                       normal(G, B, 3))
    weights, key, step = jnp.ones((G, B)), jax.random.PRNGKey(1), jnp.int32(0)
    settings = {**ZOO, **SB3_DEFAULTS}
    calls = {}  # name -> (a function of no arguments that blocks, work units per call)

    def add_update(name, options=None, **changes):
        agent = make_td3(TD3Config(**{**settings, **changes}), handle.spec, 20_000)
        state = agent.learner.init(jax.random.PRNGKey(0))
        fn = jax.jit(agent.learner.update, compiler_options=options or {})
        calls[name] = (lambda: jax.block_until_ready(fn(state, batch, weights, key, step)), G)

    add_update("update: TD3 (policy_delay 2)")
    add_update("update: critics only (the actor never moves)", policy_delay=10**9)
    add_update("update: actor every step (policy_delay 1)", policy_delay=1)
    add_update("update: one critic, no smoothing, actor every step (DDPG's work)", n_critics=1, policy_delay=1,
               target_policy_noise=0.0)
    for flag, options in (("xla_cpu_prefer_vector_width=512", {"xla_cpu_prefer_vector_width": 512}),
                          ("xla_cpu_use_xnnpack", {"xla_cpu_use_xnnpack": True}),
                          ("xla_cpu_use_onednn", {"xla_cpu_use_onednn": True})):
        add_update(f"update: TD3 with {flag}", options)

    agent = build_agent("td3", TD3Config(**{**settings, "learning_starts": 300}), handle.spec, 20_000)
    init, run = make_jax_driver(agent, handle.jax_env, handle.jax_params, 1, single_seed=True)
    keys = jax.random.split(jax.random.PRNGKey(0), 1)
    carry, _ = run(init(keys), keys, 0, jnp.int32(0), 300)  # 300 random steps fill the buffer
    calls["driver chunk, per env step (act, env, store, sample, update)"] = (
        lambda: jax.block_until_ready(run(carry, keys, 1, jnp.int32(300), G)), G)

    M, K, N, L = 256, 400, 300, 100
    for dtype in ("float32", "bfloat16"):
        a, b = jnp.ones((M, K), dtype), jnp.ones((K, N), dtype)

        def chain(a, b):  # L dependent matmuls in one program (no dispatch, no hoisting)
            body = lambda c, _: (c + jnp.sum(((a + c.astype(a.dtype)) @ b).astype(jnp.float32)) * 1e-12, None)  # noqa: E731
            return jax.lax.scan(body, jnp.float32(0), None, length=L)[0]

        fn = jax.jit(chain)
        calls[f"matmul {M}x{K}x{N} XLA {dtype}"] = ((lambda fn=fn, a=a, b=b: fn(a, b).block_until_ready()), L)
    try:
        import torch

        torch.set_num_threads(1)
        for dtype in (torch.float32, torch.bfloat16):
            ta, tb = torch.ones(M, K, dtype=dtype), torch.ones(K, N, dtype=dtype)

            def torch_chain(ta=ta, tb=tb):
                for _ in range(L):
                    ta @ tb

            calls[f"matmul {M}x{K}x{N} torch {str(dtype).split('.')[-1]}"] = (torch_chain, L)
    except ImportError:
        pass
    for fn, _ in calls.values():  # compile / warm up
        fn()
    times = {name: [] for name in calls}
    for _ in range(rounds):
        for name, (fn, _) in calls.items():
            t = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t)
    out = {}
    for name, ts in times.items():
        units = calls[name][1]
        if name.startswith("matmul"):
            flop = 2 * M * K * N * units
            out[name] = {"gflops_best": round(flop / min(ts) / 1e9, 1), "gflops_median": round(flop / statistics.median(ts) / 1e9, 1)}
        else:
            out[name] = {"ms_min": round(1e3 * min(ts) / units, 3), "ms_median": round(1e3 * statistics.median(ts) / units, 3)}
    return {"rounds": rounds, "load_average": os.getloadavg(), "uptime": _uptime(), "results": out}


CONTENDERS = {
    "sb3": lambda a, s: sb3_run(s, a.window, a.max_steps, a.torch_threads),
    "qlearn_1": lambda a, s: qlearn_run(s, 1, a.window, a.max_steps, True),
    "qlearn_n": lambda a, s: qlearn_run(s, a.nseeds, a.window, a.max_steps, False),
    # --eigen-contender: qlearn 1 seed with Eigen's matmuls on one thread (XLA_FLAGS below), to
    # measure the backend change proposed in RESULTS_td3.md against the same load
    "qlearn_1_eigen1": lambda a, s: qlearn_run(s, 1, a.window, a.max_steps, True),
}
EIGEN_ONE_THREAD = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"


def _child(name: str, seed: int, args: argparse.Namespace) -> dict:
    cmd = [sys.executable, __file__, "--child", name, "--child-seed", str(seed), "--window", str(args.window),
           "--max-steps", str(args.max_steps), "--nseeds", str(args.nseeds), "--torch-threads", str(args.torch_threads)]
    env = dict(os.environ)
    if name == "qlearn_1_eigen1":
        env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " " + EIGEN_ONE_THREAD).strip()
    out = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if out.returncode != 0:
        raise SystemExit(f"{name} seed {seed} failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def _uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    except OSError:
        return ""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="window 1000 steps, 2 seeds in the N-seed program, stop at 12k steps")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--window", type=int, default=2000, help="env steps past learning_starts timed for throughput (multiple of 1000)")
    ap.add_argument("--max-steps", type=int, default=20_000, help="budget of the time-to-result runs (the zoo's 20k)")
    ap.add_argument("--nseeds", type=int, default=4, help="seeds in qlearn's N-seed program")
    ap.add_argument("--torch-threads", type=int, default=1, help="torch threads for SB3 (set explicitly)")
    ap.add_argument("--skip-sb3", action="store_true")
    ap.add_argument("--eigen-contender", action="store_true",
                    help="also qlearn 1 seed with XLA_FLAGS " + "'--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1'")
    ap.add_argument("--out", default=str(ROOT / "results" / "td3_vs_sb3.json"))
    ap.add_argument("--render", metavar="JSON", help="only rewrite the RESULTS_td3.md section from a saved results file")
    ap.add_argument("--profile", action="store_true", help="only time the parts of TD3's jitted step (see profile()); "
                    "writes benchmarks/results/td3_profile.json")
    ap.add_argument("--rounds", type=int, default=15, help="--profile: round-robin timing rounds")
    ap.add_argument("--child", choices=sorted(CONTENDERS), help=argparse.SUPPRESS)
    ap.add_argument("--child-seed", type=int, default=0, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.quick and not args.child:
        args.window, args.nseeds, args.max_steps = 1000, 2, 12_000
    if args.window % CHUNK or args.window <= 0:
        raise SystemExit(f"--window must be a positive multiple of {CHUNK}")
    if args.child:
        print(json.dumps(CONTENDERS[args.child](args, args.child_seed)))
        return
    if args.profile:
        result = {"command": "python benchmarks/td3_vs_sb3.py " + " ".join(sys.argv[1:]), **profile(args.rounds)}
        (ROOT / "results").mkdir(exist_ok=True)
        (ROOT / "results" / "td3_profile.json").write_text(json.dumps(result, indent=1))
        print(json.dumps(result, indent=1))
        return
    if args.render:
        saved = json.loads(Path(args.render).read_text())
        summarize(saved)  # recomputed from the runs, so an older file gets today's rules
        Path(args.render).write_text(json.dumps(saved, indent=1))
        write_markdown(saved)
        return
    wall0 = time.perf_counter()
    out: dict = {
        "command": "python benchmarks/td3_vs_sb3.py " + " ".join(sys.argv[1:]),
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "python": platform.python_version(),
                    "load_average_before": os.getloadavg(), "uptime_before": _uptime()},
        "zoo_source": ZOO_SOURCE,
        "hyperparameters": {**{k: list(v) if isinstance(v, tuple) else v for k, v in ZOO.items()}, **SB3_DEFAULTS},
        "window": args.window, "max_steps": args.max_steps, "nseeds": args.nseeds, "repeats": args.repeats,
        "torch_threads": args.torch_threads, "levels": LEVELS, "eval_episodes": EPISODES, "eval_every": CHUNK,
    }
    names = [n for n in CONTENDERS if not (args.skip_sb3 and n == "sb3")
             and (args.eigen_contender or n != "qlearn_1_eigen1")]
    runs: dict[str, list] = {n: [] for n in names}
    for r in range(args.repeats):  # interleaved so that machine load hits every contender alike
        for name in names:
            seed = r * args.nseeds if name == "qlearn_n" else r
            runs[name].append(_child(name, seed, args))
            print(name, r, {k: v for k, v in runs[name][-1].items() if k not in ("evals", "versions")}, flush=True)
    out["runs"] = runs
    summarize(out)
    out["versions"] = {**runs["qlearn_1"][0]["versions"], **(runs["sb3"][0]["versions"] if "sb3" in runs else {})}
    out["machine"]["load_average_after"] = os.getloadavg()
    out["machine"]["uptime_after"] = _uptime()
    out["benchmark_wall_seconds"] = time.perf_counter() - wall0
    try:
        out["git_commit"] = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=ROOT).stdout.strip()
    except OSError:
        pass
    path = Path(args.out)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1))
    # the RESULTS_td3.md section only for the default results file (a --quick or custom run writes OUT.md beside its JSON)
    write_markdown(out, ROOT / "RESULTS_td3.md" if path.resolve() == (ROOT / "results" / "td3_vs_sb3.json").resolve()
                   else path.with_suffix(".md"))
    print(json.dumps({k: v for k, v in out.items() if k != "runs"}, indent=1))


TIMES = ("zoo_level_seconds", "zoo_level_step", "zoo_mean_seconds", "zoo_mean_step")


def summarize(out: dict) -> None:
    """Medians over the repeats into ``out["median"]`` and the ratios. Times and steps to a level
    count a run that never reached it as +∞ (``_report.median_to_solve``), so a contender that
    fails some runs cannot look faster by dropping them."""
    runs = out["runs"]
    keys = ("steps_per_second", "steps_per_second_per_seed", "compile_seconds", "build_seconds", "setup_seconds",
            "train_seconds", "train_steps")
    med = {n: {k: median([x.get(k) for x in rs]) for k in keys} for n, rs in runs.items()}
    for n, rs in runs.items():
        for k in TIMES:
            med[n][k] = median_to_solve([x.get(k) for x in rs]) if n != "qlearn_n" else None
        for lv in LEVELS:
            med[n][f"{lv}_runs"] = sum(x.get(f"{lv}_seconds") is not None for x in rs) if n != "qlearn_n" else None
    out["median"] = med
    if "sb3" in med and med["sb3"]["steps_per_second"]:
        ref = med["sb3"]["steps_per_second"]
        out["throughput_ratio"] = {
            "qlearn_1_over_sb3": med["qlearn_1"]["steps_per_second"] / ref,
            "qlearn_n_over_sb3": med["qlearn_n"]["steps_per_second"] / ref,
            "qlearn_n_per_seed_over_sb3": med["qlearn_n"]["steps_per_second_per_seed"] / ref,
        }
        if "qlearn_1_eigen1" in med:
            out["throughput_ratio"]["qlearn_1_eigen1_over_sb3"] = med["qlearn_1_eigen1"]["steps_per_second"] / ref

        def ratio(a, b):
            if a is None or b is None or math.isinf(b):
                return None
            return math.inf if math.isinf(a) else a / b

        out["time_to_result_ratio_sb3_over_qlearn_1"] = {
            lv: ratio(med["sb3"][f"{lv}_seconds"], med["qlearn_1"][f"{lv}_seconds"]) for lv in LEVELS}


def write_markdown(out: dict, path: Path | None = None) -> None:
    med, n = out["median"], out["repeats"]
    m = out["machine"]
    sb3 = "sb3" in med
    lines = [
        "<!-- td3_vs_sb3:start -->",
        "## TD3 vs Stable-Baselines3 TD3 on Pendulum-v1 (RL Zoo settings)",
        "",
        f"Command: `{out['command']}` (commit {out.get('git_commit', '?')[:10]}), {out['benchmark_wall_seconds'] / 60:.1f} min. "
        f"Machine: {m['cpus']} CPUs, {m['platform']}, Python {m['python']}; load average (1 min) before/after "
        f"{m['load_average_before'][0]:.2f} / {m['load_average_after'][0]:.2f} (`uptime` before: `{m['uptime_before']}`; "
        "the machine is shared, absolute rates move with its load). "
        f"Medians over {n} repeats, each a fresh process, contenders interleaved. "
        f"SB3: one process, torch threads set to {out['torch_threads']}. qlearn 1 seed: one XLA device, one thread; "
        + (f"qlearn {out['nseeds']} seeds: one program, qlearn's default layout (seeds split over "
         f"{out['runs']['qlearn_n'][0]['jax_devices']} XLA CPU devices, one per core)." if "qlearn_n" in out["runs"] else ""),
        "",
        "Hyperparameters (both): " + ", ".join(f"{k} {v}" for k, v in out["hyperparameters"].items())
        + f". Source: {out['zoo_source']}.",
        "",
        "Versions: " + ", ".join(f"{k} {v}" for k, v in out.get("versions", {}).items()) + ".",
        "",
        f"Throughput: env steps/s over the {out['window']} env steps right after learning_starts (every step trains). "
        f"Time to result: greedy mean over {out['eval_episodes']} episodes every {out['eval_every']} steps, clock paused "
        f"while evaluating, qlearn's clock includes compilation; runs stop at the first evaluation ≥ −152 or at {out['max_steps']} steps.",
        "",
        "| contender | env steps/s (window) | per seed | compile s | time to ≥ −242 s (step) | time to ≥ −152 s (step) | "
        "runs reaching −242 / −152 |",
        "|---|---|---|---|---|---|---|",
    ]
    rows = [("sb3", f"SB3 TD3 ({out['torch_threads']} torch thread)"), ("qlearn_1", "qlearn TD3, 1 seed"),
            ("qlearn_n", f"qlearn TD3, {out['nseeds']} seeds in one program"),
            ("qlearn_1_eigen1", "qlearn TD3, 1 seed, Eigen on one thread (XLA_FLAGS)")]
    for key, label in rows:
        if key not in med:
            continue
        r = med[key]
        reach = "—" if key == "qlearn_n" else f"{r['zoo_level_runs']}/{n} · {r['zoo_mean_runs']}/{n}"
        per_seed = r["steps_per_second_per_seed"] if key == "qlearn_n" else r["steps_per_second"]
        tt = lambda lv: "not timed" if key == "qlearn_n" else f"{fmt(r[f'{lv}_seconds'])} ({fmt(r[f'{lv}_step'], 0)})"  # noqa: E731
        lines.append(f"| {label} | {fmt(r['steps_per_second'], 0)} | {fmt(per_seed, 0)} | "
                     f"{'—' if key == 'sb3' else fmt(r['compile_seconds'])} | {tt('zoo_level')} | {tt('zoo_mean')} | {reach} |")
    lines.append("")
    if "throughput_ratio" in out:
        t = out["throughput_ratio"]
        met = "met" if max(t["qlearn_1_over_sb3"], t["qlearn_n_over_sb3"]) >= 4 else "**not met**"
        lines.append(f"- Throughput ratio qlearn / SB3: 1 seed **{t['qlearn_1_over_sb3']:.2f}×**, {out['nseeds']} seeds in one program "
                     f"**{t['qlearn_n_over_sb3']:.2f}×** in total ({t['qlearn_n_per_seed_over_sb3']:.2f}× per seed). Target ≥ 4×: {met}.")
        tr = out["time_to_result_ratio_sb3_over_qlearn_1"]
        ratio = lambda x: "—" if x is None else "∞" if math.isinf(x) else f"{x:.2f}×"  # noqa: E731
        lines.append(f"- Time to result, SB3 / qlearn 1 seed (compile included): ≥ −242 **{ratio(tr['zoo_level'])}**, "
                     f"≥ −152 **{ratio(tr['zoo_mean'])}** (medians over all runs, a run that never reached the level "
                     "counting as ∞).")
    per_run = []
    for key, _ in rows:
        if key in out["runs"]:
            per_run.append(f"{key}: " + ", ".join(fmt(x["steps_per_second"], 0) for x in out["runs"][key]))
    lines.append("- Per repeat, env steps/s: " + "; ".join(per_run) + ".")
    lines.append("<!-- td3_vs_sb3:end -->")
    section = "\n".join(lines) + "\n"
    replace_section(ROOT / "RESULTS_td3.md" if path is None else path, "td3_vs_sb3", section, "TD3 benchmark results")


if __name__ == "__main__":
    main()
