"""qlearn DQN / PQN vs Stable-Baselines3 DQN on CartPole-v1, side by side in one run.

    pip install -e '.[sb3]'          # torch==2.13.0 + stable-baselines3 (benchmark-only extra)
    python benchmarks/dqn_vs_sb3.py  # writes benchmarks/results/dqn_vs_sb3.json and a section of RESULTS_dqn.md

Three measurements, each over ``--seeds`` seeds (medians reported):

1. Throughput at identical hyperparameters (the RL Zoo CartPole-v1 DQN settings, 50k steps):
   env steps per second of training, compile included, qlearn (jitted, one seed per program)
   vs SB3.
2. Wall-clock time to solve (greedy mean return ≥ 475 over 20 episodes), compile included:
   qlearn's default DQN config vs SB3 with the zoo config.
3. PQN's time to solve.

Every (contender, seed) runs in a fresh Python process, so every qlearn run compiles from
scratch ("cold") and nothing is shared between runs; the contenders are interleaved seed by
seed so that machine load hits them alike. Library imports (torch + SB3, jax + gymnax) happen
before the clock starts, for both. One extra row, ``qlearn default, warm cache``, is what a
second ``qlearn train`` of the same shape sees: JAX's persistent compilation cache
(``qlearn.backend.enable_compile_cache``) filled by an untimed run beforehand.

Both libraries are evaluated every ``--eval-every`` env steps with 20 greedy episodes; the clock
is paused during evaluation for both, so "time to solve" is training time (plus compile for
qlearn, plus setup for SB3) until the first evaluation that reaches 475. Because one good
evaluation can be a spike, the time until two evaluations in a row reach 475 is reported too.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _report import fmt, median, median_to_solve, replace_section, versions


ROOT = Path(__file__).resolve().parent
ZOO = dict(
    learning_rate=2.3e-3, batch_size=64, buffer_size=100_000, learning_starts=1000, gamma=0.99,
    target_update_interval=10, train_freq=256, gradient_steps=128, exploration_fraction=0.16,
    exploration_final_eps=0.04, net_arch=(256, 256),
)
# qlearn's defaults add Double DQN, 3-step returns, LayerNorm and a decaying learning rate: the identical-hyperparameter
# comparison runs the zoo entry on SB3's defaults instead (the plain algorithm, torch init, uniform warm-up; issue #13)
PLAIN_DQN = dict(preset="sb3")
STEPS = 50_000
SOLVED = 475.0


def _solve_marks(evals: list, clock: list) -> dict:
    """First evaluation ≥ 475, and the second of the first two in a row ≥ 475 (time and step)."""
    out = {"solved_seconds": None, "solved_step": None, "stable_seconds": None, "stable_step": None}
    for i, (step, mean) in enumerate(evals):
        if mean >= SOLVED and out["solved_seconds"] is None:
            out["solved_seconds"], out["solved_step"] = clock[i], step
        if i > 0 and mean >= SOLVED and evals[i - 1][1] >= SOLVED:
            out["stable_seconds"], out["stable_step"] = clock[i], step
            break
    return out


def qlearn_run(algo: str, seed: int, steps: int, eval_every: int, stop_when_solved: bool, warm_cache: bool = False,
               **hp) -> dict:
    import qlearn
    from qlearn.backend import enable_compile_cache, prepare_for_deep

    prepare_for_deep()
    if warm_cache:
        enable_compile_cache()
    import gymnax  # noqa: F401  (imports before the clock, as SB3's)
    from qlearn.train.deep.trainer import DeepTrainer, evaluate_deep

    t0 = time.perf_counter()
    paused = 0.0
    trainer = DeepTrainer("CartPole-v1", algo, steps=steps, seed=seed, chunk_steps=eval_every, **hp)
    evals, clock = [], []
    first_chunk = None
    while not trainer.done:
        c0 = time.perf_counter()
        trainer.run_chunk()
        if first_chunk is None:
            first_chunk = time.perf_counter() - c0
        now = time.perf_counter() - t0 - paused
        e0 = time.perf_counter()
        mean = float(evaluate_deep(trainer.result(), 20).mean())
        paused += time.perf_counter() - e0
        evals.append((trainer.step, mean))
        clock.append(now)
        marks = _solve_marks(evals, clock)
        if stop_when_solved and marks["stable_seconds"] is not None:
            break
    total = time.perf_counter() - t0 - paused
    steady = trainer.wall_seconds - first_chunk  # chunks after the one that compiled
    steady_steps = trainer.step - min(eval_every, trainer.step)
    return {
        "seed": seed, "train_seconds": total, "steps": trainer.step, "first_chunk_seconds": first_chunk,
        "steady_steps_per_second": steady_steps / steady if steady > 0 else None,
        "steps_per_second": trainer.step / total, **_solve_marks(evals, clock),
        "final_eval": evals[-1][1], "evals": evals, "versions": versions("jax", "jaxlib", "gymnax", "flax", "optax"),
        "qlearn_version": qlearn.__version__,
    }


def sb3_run(seed: int, steps: int, eval_every: int, threads: int = 0) -> dict:
    import gymnasium as gym
    import torch
    from stable_baselines3 import DQN
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.evaluation import evaluate_policy

    class Eval(BaseCallback):
        def __init__(self):
            super().__init__()
            self.paused = 0.0
            self.evals, self.clock = [], []

        def _on_step(self):
            if self.num_timesteps % eval_every == 0:
                now = time.perf_counter() - t0 - self.paused
                e0 = time.perf_counter()
                mean, _ = evaluate_policy(self.model, eval_env, n_eval_episodes=20, deterministic=True)
                self.paused += time.perf_counter() - e0
                self.evals.append((self.num_timesteps, float(mean)))
                self.clock.append(now)
            return True

    if threads:
        torch.set_num_threads(threads)
    t0 = time.perf_counter()
    eval_env = gym.make("CartPole-v1")
    zoo = {k: v for k, v in ZOO.items() if k != "net_arch"}
    model = DQN(
        "MlpPolicy", gym.make("CartPole-v1"), policy_kwargs=dict(net_arch=list(ZOO["net_arch"])), seed=seed,
        verbose=0, device="cpu", **zoo,
    )
    cb = Eval()
    model.learn(steps, callback=cb)
    total = time.perf_counter() - t0 - cb.paused
    return {
        "seed": seed, "train_seconds": total, "steps": steps, "steps_per_second": steps / total,
        **_solve_marks(cb.evals, cb.clock), "final_eval": cb.evals[-1][1],
        "evals": cb.evals, "torch_threads": torch.get_num_threads(),
        "versions": versions("torch", "stable_baselines3", "gymnasium"),
    }


def _summary(runs: list[dict], key: str):
    """Medians over every run; for the times and steps to solve, a run that never solved counts as +∞."""
    values = [r[key] for r in runs]
    return median_to_solve(values) if key.startswith(("solved_", "stable_")) else median(values)


# (contender, how it runs): every one in its own process, see the module docstring
CONTENDERS = {
    "sb3_zoo": lambda a, s: sb3_run(s, STEPS, a.eval_every, a.torch_threads),
    "qlearn_zoo": lambda a, s: qlearn_run("dqn", s, STEPS, a.eval_every, False, **ZOO, **PLAIN_DQN),
    "qlearn_default": lambda a, s: qlearn_run("dqn", s, STEPS, a.eval_every, True),
    "qlearn_default_warm": lambda a, s: qlearn_run("dqn", s, STEPS, a.eval_every, True, warm_cache=True),
    "qlearn_pqn": lambda a, s: qlearn_run("pqn", s, a.pqn_steps, 4 * a.eval_every, True),
}


def _child(name: str, seed: int, args: argparse.Namespace, env: dict) -> dict:
    cmd = [sys.executable, __file__, "--child", name, "--child-seed", str(seed), "--eval-every", str(args.eval_every),
           "--pqn-steps", str(args.pqn_steps), "--torch-threads", str(args.torch_threads)]
    out = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if out.returncode != 0:
        raise SystemExit(f"{name} seed {seed} failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def summarise(out: dict) -> None:
    """Medians and ratios from ``out["runs"]`` (also ``--render``: from a saved JSON)."""
    runs = out["runs"]
    keys = ("train_seconds", "steps_per_second", "solved_seconds", "solved_step", "stable_seconds", "stable_step", "final_eval")
    med = {name: {k: _summary(r, k) for k in keys} for name, r in runs.items() if r}
    for name, r in runs.items():
        med[name]["solved_runs"] = sum(x["solved_seconds"] is not None for x in r)
        med[name]["stable_runs"] = sum(x["stable_seconds"] is not None for x in r)
    med["qlearn_zoo"]["steady_steps_per_second"] = _summary(runs["qlearn_zoo"], "steady_steps_per_second")
    out["median"] = med
    if runs.get("sb3_zoo"):
        out["throughput_ratio_qlearn_over_sb3"] = med["qlearn_zoo"]["steps_per_second"] / med["sb3_zoo"]["steps_per_second"]
        for metric in ("solved_seconds", "stable_seconds"):
            ref = med["sb3_zoo"][metric]
            for name in ("qlearn_default", "qlearn_default_warm", "qlearn_pqn"):
                q = med[name][metric]
                ok = q is not None and ref and not math.isinf(ref)
                out[f"{metric}_fraction_{name}_over_sb3"] = q / ref if ok else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--eval-every", type=int, default=5000)
    ap.add_argument("--pqn-steps", type=int, default=500_000)
    ap.add_argument("--skip-sb3", action="store_true")
    ap.add_argument("--torch-threads", type=int, default=1,
                    help="torch threads for SB3 (1 is its fastest setting for these small nets on a shared 2-core machine; 0 = torch's default)")
    ap.add_argument("--render", metavar="JSON",
                    help="only recompute the medians of a saved results file and rewrite the RESULTS_dqn.md section")
    ap.add_argument("--child", choices=sorted(CONTENDERS), help=argparse.SUPPRESS)
    ap.add_argument("--child-seed", type=int, default=0, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(CONTENDERS[args.child](args, args.child_seed)))
        return
    if args.render:
        out = json.loads(Path(args.render).read_text())
        summarise(out)
        write_markdown(out)
        return
    seeds = list(range(args.seeds))
    load_before = os.getloadavg()
    out: dict = {
        "command": "python benchmarks/dqn_vs_sb3.py " + " ".join(sys.argv[1:]),
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "python": platform.python_version(),
                    "load_average_before": load_before},
        "zoo_hyperparameters": {k: list(v) if isinstance(v, tuple) else v for k, v in ZOO.items()},
        "qlearn_zoo_extra": PLAIN_DQN,
        "seeds": seeds,
    }
    from qlearn.agents.deep.common import config_dict
    from qlearn.agents.deep.dqn import DQNConfig
    from qlearn.agents.deep.pqn import PQNConfig

    out["qlearn_default_dqn_config"] = config_dict(DQNConfig())
    out["qlearn_default_pqn_config"] = config_dict(PQNConfig())
    names = [n for n in CONTENDERS if not (args.skip_sb3 and n == "sb3_zoo")]
    runs: dict[str, list] = {n: [] for n in names}
    with tempfile.TemporaryDirectory(prefix="qlearn-bench-cache-") as cache:
        env = {k: v for k, v in os.environ.items() if k != "QLEARN_CACHE_DIR"}
        warm_env = dict(env, QLEARN_CACHE_DIR=cache)
        _child("qlearn_default_warm", 0, args, warm_env)  # untimed: fills the cache
        for s in seeds:  # interleaved so that machine load hits every contender alike
            for name in names:
                runs[name].append(_child(name, s, args, warm_env if name.endswith("_warm") else env))
                print(name, s, {k: v for k, v in runs[name][-1].items() if k not in ("evals", "versions")}, flush=True)
    out["runs"] = runs
    out["versions"] = {**runs[names[-1]][0]["versions"], **(runs["sb3_zoo"][0]["versions"] if "sb3_zoo" in runs else {})}
    summarise(out)
    out["machine"]["load_average_after"] = os.getloadavg()
    try:
        out["git_commit"] = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=ROOT).stdout.strip()
    except OSError:
        pass
    (ROOT / "results").mkdir(exist_ok=True)
    (ROOT / "results" / "dqn_vs_sb3.json").write_text(json.dumps(out, indent=1))
    write_markdown(out)
    print(json.dumps({k: v for k, v in out.items() if k != "runs"}, indent=1))


def write_markdown(out: dict) -> None:
    med = out["median"]
    lines = [
        "<!-- dqn_vs_sb3:start -->",
        "## DQN / PQN vs Stable-Baselines3 DQN on CartPole-v1",
        "",
        f"Command: `{out['command']}` (commit {out.get('git_commit', '?')[:10]}). "
        f"Machine: {out['machine']['cpus']} CPUs, {out['machine']['platform']}; load average before/after "
        f"{out['machine']['load_average_before'][0]:.1f} / {out['machine']['load_average_after'][0]:.1f} "
        "(the machine is shared; absolute numbers move with its load, the side-by-side ratios less so). "
        f"Seeds {out['seeds']}, medians over all of them: a run that never reached 475 counts as ∞ in the times and "
        "steps to solve (∞ when half or more failed), and the solve rate stands beside them. Evaluation (20 greedy episodes every few thousand steps) is "
        "excluded from every clock."
        + (f" SB3 ran with {out['runs']['sb3_zoo'][0]['torch_threads']} torch thread(s)." if out["runs"].get("sb3_zoo") else ""),
        "",
        "Every run is a fresh process (cold compile) except the warm-cache row; library imports are "
        "outside every clock. Versions: " + ", ".join(f"{k} {v}" for k, v in out.get("versions", {}).items()) + ".",
        "",
        "| contender | config | train s (50k steps, incl. compile/setup) | env steps/s | time to first ≥ 475 s (step) | "
        "time to two in a row ≥ 475 s (step) | solve rate: first ≥ 475 · two in a row | final greedy return |",
        "|---|---|---|---|---|---|---|---|",
    ]
    zoo_label = ('RL Zoo on preset="sb3" (identical, plain DQN)' if out.get("qlearn_zoo_extra", {}).get("preset") == "sb3"
                 else "RL Zoo, extras off (identical)")  # runs saved before preset="sb3" existed
    names = {"sb3_zoo": ("SB3 DQN", "RL Zoo"), "qlearn_zoo": ("qlearn DQN", zoo_label),
             "qlearn_default": ("qlearn DQN", "qlearn default (stops at two in a row)"),
             "qlearn_default_warm": ("qlearn DQN", "qlearn default, warm compile cache"),
             "qlearn_pqn": ("qlearn PQN", "PQN default (stops at two in a row)")}
    n = len(out["seeds"])
    for key, (who, cfg) in names.items():
        if key in med:
            m = med[key]
            lines.append(
                f"| {who} | {cfg} | {fmt(m['train_seconds'])} | {fmt(m['steps_per_second'], 0)} | "
                f"{fmt(m['solved_seconds'])} ({fmt(m['solved_step'], 0)}) | {fmt(m['stable_seconds'])} ({fmt(m['stable_step'], 0)}) | "
                f"{m['solved_runs']}/{n} · {m['stable_runs']}/{n} | {fmt(m['final_eval'])} |"
            )
    lines.append("")
    if "throughput_ratio_qlearn_over_sb3" in out:
        lines.append(f"- Throughput at identical hyperparameters: qlearn / SB3 = **{out['throughput_ratio_qlearn_over_sb3']:.2f}×** (target ≥ 4×); "
                     f"qlearn's steady-state rate after compilation: {fmt(med['qlearn_zoo'].get('steady_steps_per_second'), 0)} steps/s.")
        for name, label in (("qlearn_default", "qlearn default DQN, cold"), ("qlearn_default_warm", "qlearn default DQN, warm cache"),
                            ("qlearn_pqn", "PQN, cold")):
            first = out.get(f"solved_seconds_fraction_{name}_over_sb3")
            stable = out.get(f"stable_seconds_fraction_{name}_over_sb3")
            lines.append(f"- Time to solve, {label} / SB3 zoo: first ≥ 475 **{fmt(first, 3)}**, two in a row "
                         f"**{fmt(stable, 3)}** (target ≤ 1/6 ≈ 0.167).")
    lines.append("<!-- dqn_vs_sb3:end -->")
    section = "\n".join(lines) + "\n"
    replace_section(ROOT / "RESULTS_dqn.md", "dqn_vs_sb3", section, "Deep Q-learning benchmark results")


if __name__ == "__main__":
    main()
