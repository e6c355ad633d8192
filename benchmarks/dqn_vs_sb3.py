"""qlearn DQN / PQN vs Stable-Baselines3 DQN on CartPole-v1, side by side in one run.

    pip install -e '.[sb3]'          # torch==2.13.0 + stable-baselines3 (benchmark-only extra)
    python benchmarks/dqn_vs_sb3.py  # writes benchmarks/results/dqn_vs_sb3.json and a section of RESULTS_dqn.md

Three measurements, each over ``--seeds`` seeds (medians reported):

1. Throughput at identical hyperparameters (the RL Zoo CartPole-v1 DQN settings, 50k steps):
   env steps per second of training, qlearn (jitted, one seed per program) vs SB3.
2. Wall-clock time to solve (greedy mean return ≥ 475 over 20 episodes), compile included:
   qlearn's default DQN config vs SB3 with the zoo config.
3. PQN's time to solve.

Both libraries are evaluated every ``--eval-every`` env steps with 20 greedy episodes; the clock
is paused during evaluation for both, so "time to solve" is training time (plus compile for
qlearn, plus setup for SB3) until the first evaluation that reaches 475.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path


ROOT = Path(__file__).resolve().parent
ZOO = dict(
    learning_rate=2.3e-3, batch_size=64, buffer_size=100_000, learning_starts=1000, gamma=0.99,
    target_update_interval=10, train_freq=256, gradient_steps=128, exploration_fraction=0.16,
    exploration_final_eps=0.04, net_arch=(256, 256),
)
# qlearn's defaults add Double DQN, 3-step returns and LayerNorm; switch them off for the
# identical-hyperparameter comparison.
PLAIN_DQN = dict(double=False, n_step=1, layer_norm=False)
STEPS = 50_000
SOLVED = 475.0


def qlearn_run(algo: str, seed: int, steps: int, eval_every: int, stop_when_solved: bool, **hp) -> dict:
    from qlearn.train.deep import DeepTrainer, evaluate_deep

    t0 = time.perf_counter()
    paused = 0.0
    trainer = DeepTrainer("CartPole-v1", algo, steps=steps, seed=seed, chunk_steps=eval_every, **hp)
    solved_at = solved_step = None
    evals = []
    first_chunk = None
    while not trainer.done:
        c0 = time.perf_counter()
        trainer.run_chunk()
        if first_chunk is None:
            first_chunk = time.perf_counter() - c0
        e0 = time.perf_counter()
        mean = float(evaluate_deep(trainer.result(), 20).mean())
        paused += time.perf_counter() - e0
        evals.append((trainer.step, mean))
        if mean >= SOLVED and solved_at is None:
            solved_at = time.perf_counter() - t0 - paused
            solved_step = trainer.step
            if stop_when_solved:
                break
    total = time.perf_counter() - t0 - paused
    steady = trainer.wall_seconds - first_chunk  # chunks after the one that compiled
    steady_steps = trainer.step - min(eval_every, trainer.step)
    return {
        "seed": seed, "train_seconds": total, "steps": trainer.step, "first_chunk_seconds": first_chunk,
        "steady_steps_per_second": steady_steps / steady if steady > 0 else None,
        "steps_per_second": trainer.step / total, "solved_seconds": solved_at, "solved_step": solved_step,
        "final_eval": evals[-1][1], "evals": evals,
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
            self.evals = []
            self.solved_at = self.solved_step = None

        def _on_step(self):
            if self.num_timesteps % eval_every == 0:
                e0 = time.perf_counter()
                mean, _ = evaluate_policy(self.model, eval_env, n_eval_episodes=20, deterministic=True)
                self.paused += time.perf_counter() - e0
                self.evals.append((self.num_timesteps, float(mean)))
                if mean >= SOLVED and self.solved_at is None:
                    self.solved_at = time.perf_counter() - t0 - self.paused
                    self.solved_step = self.num_timesteps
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
        "solved_seconds": cb.solved_at, "solved_step": cb.solved_step, "final_eval": cb.evals[-1][1],
        "evals": cb.evals, "torch_threads": torch.get_num_threads(),
    }


def _median(xs):
    xs = [x for x in xs if x is not None]
    return statistics.median(xs) if xs else None


def _summary(runs: list[dict], key: str):
    return _median([r[key] for r in runs])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--eval-every", type=int, default=5000)
    ap.add_argument("--pqn-steps", type=int, default=500_000)
    ap.add_argument("--skip-sb3", action="store_true")
    ap.add_argument("--torch-threads", type=int, default=1,
                    help="torch threads for SB3 (1 is its fastest setting for these small nets on a shared 2-core machine; 0 = torch's default)")
    args = ap.parse_args()
    seeds = list(range(args.seeds))
    load_before = os.getloadavg()
    out: dict = {
        "command": "python benchmarks/dqn_vs_sb3.py " + " ".join(sys.argv[1:]),
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "python": platform.python_version(),
                    "load_average_before": load_before},
        "zoo_hyperparameters": {k: list(v) if isinstance(v, tuple) else v for k, v in ZOO.items()},
        "seeds": seeds,
    }
    from qlearn.agents.deep.common import config_dict
    from qlearn.agents.deep.dqn import DQNConfig
    from qlearn.agents.deep.pqn import PQNConfig

    out["qlearn_default_dqn_config"] = config_dict(DQNConfig())
    out["qlearn_default_pqn_config"] = config_dict(PQNConfig())

    runs: dict[str, list] = {"sb3_zoo": [], "qlearn_zoo": [], "qlearn_default": [], "qlearn_pqn": []}
    for s in seeds:  # interleaved so that machine load hits every contender alike
        if not args.skip_sb3:
            runs["sb3_zoo"].append(sb3_run(s, STEPS, args.eval_every, args.torch_threads))
            print("sb3 zoo", s, {k: v for k, v in runs["sb3_zoo"][-1].items() if k != "evals"}, flush=True)
        runs["qlearn_zoo"].append(qlearn_run("dqn", s, STEPS, args.eval_every, False, **ZOO, **PLAIN_DQN))
        print("qlearn zoo", s, {k: v for k, v in runs["qlearn_zoo"][-1].items() if k != "evals"}, flush=True)
        runs["qlearn_default"].append(qlearn_run("dqn", s, STEPS, args.eval_every, True))
        print("qlearn default", s, {k: v for k, v in runs["qlearn_default"][-1].items() if k != "evals"}, flush=True)
        runs["qlearn_pqn"].append(qlearn_run("pqn", s, args.pqn_steps, 4 * args.eval_every, True))
        print("qlearn pqn", s, {k: v for k, v in runs["qlearn_pqn"][-1].items() if k != "evals"}, flush=True)
    out["runs"] = runs
    med = {name: {k: _summary(r, k) for k in ("train_seconds", "steps_per_second", "solved_seconds", "final_eval")}
           for name, r in runs.items() if r}
    for name, r in runs.items():
        if r:
            med[name]["solved_runs"] = sum(x["solved_seconds"] is not None for x in r)
    med["qlearn_zoo"]["steady_steps_per_second"] = _summary(runs["qlearn_zoo"], "steady_steps_per_second")
    out["median"] = med
    if runs["sb3_zoo"]:
        out["throughput_ratio_qlearn_over_sb3"] = med["qlearn_zoo"]["steps_per_second"] / med["sb3_zoo"]["steps_per_second"]
        sb3_solve = med["sb3_zoo"]["solved_seconds"]
        for name in ("qlearn_default", "qlearn_pqn"):
            q = med[name]["solved_seconds"]
            out[f"time_to_solve_fraction_{name}_over_sb3"] = q / sb3_solve if q and sb3_solve else None
    out["machine"]["load_average_after"] = os.getloadavg()
    try:
        out["git_commit"] = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=ROOT).stdout.strip()
    except OSError:
        pass
    (ROOT / "results").mkdir(exist_ok=True)
    (ROOT / "results" / "dqn_vs_sb3.json").write_text(json.dumps(out, indent=1))
    write_markdown(out)
    print(json.dumps({k: v for k, v in out.items() if k != "runs"}, indent=1))


def _fmt(x, digits=1):
    return "—" if x is None else f"{x:.{digits}f}"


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
        f"Seeds {out['seeds']}, medians. Evaluation (20 greedy episodes every few thousand steps) is "
        "excluded from every clock."
        + (f" SB3 ran with {out['runs']['sb3_zoo'][0]['torch_threads']} torch thread(s)." if out["runs"].get("sb3_zoo") else ""),
        "",
        "| contender | config | train s (50k steps, incl. compile/setup) | env steps/s | time to solve s | solved runs | final greedy return |",
        "|---|---|---|---|---|---|---|",
    ]
    names = {"sb3_zoo": ("SB3 DQN", "RL Zoo"), "qlearn_zoo": ("qlearn DQN", "RL Zoo (identical)"),
             "qlearn_default": ("qlearn DQN", "qlearn default (stops when solved)"),
             "qlearn_pqn": ("qlearn PQN", "PQN default (stops when solved)")}
    n = len(out["seeds"])
    for key, (who, cfg) in names.items():
        if key in med:
            m = med[key]
            lines.append(
                f"| {who} | {cfg} | {_fmt(m['train_seconds'])} | {_fmt(m['steps_per_second'], 0)} | "
                f"{_fmt(m['solved_seconds'])} | {m['solved_runs']}/{n} | {_fmt(m['final_eval'])} |"
            )
    lines.append("")
    if "throughput_ratio_qlearn_over_sb3" in out:
        lines.append(f"- Throughput at identical hyperparameters: qlearn / SB3 = **{out['throughput_ratio_qlearn_over_sb3']:.2f}×** (target ≥ 4×); "
                     f"qlearn's steady-state rate after compilation: {_fmt(med['qlearn_zoo'].get('steady_steps_per_second'), 0)} steps/s.")
        for name, label in (("qlearn_default", "qlearn default DQN"), ("qlearn_pqn", "PQN")):
            frac = out.get(f"time_to_solve_fraction_{name}_over_sb3")
            lines.append(f"- Time to solve, {label} / SB3 zoo = **{_fmt(frac, 3)}** (target ≤ 1/6 ≈ 0.167).")
    lines.append("<!-- dqn_vs_sb3:end -->")
    section = "\n".join(lines) + "\n"
    path = ROOT / "RESULTS_dqn.md"
    text = path.read_text() if path.exists() else "# Deep Q-learning benchmark results\n\n"
    if "<!-- dqn_vs_sb3:start -->" in text:
        head, rest = text.split("<!-- dqn_vs_sb3:start -->", 1)
        tail = rest.split("<!-- dqn_vs_sb3:end -->", 1)[1].lstrip("\n")
        text = head + section + tail
    else:
        text = text.rstrip("\n") + "\n\n" + section
    path.write_text(text)


if __name__ == "__main__":
    main()
