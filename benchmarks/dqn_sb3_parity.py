"""Issue #13: the RL Zoo's CartPole-v1 DQN entry, as SB3's plain DQN, on 8 seeds, SB3 vs qlearn.

    pip install -e '.[sb3]'
    python benchmarks/dqn_sb3_parity.py             # writes benchmarks/results/dqn_sb3_parity.json and a section of RESULTS_dqn.md
    python benchmarks/dqn_sb3_parity.py --only qlearn_sb3_jax,qlearn_sb3_host

Contenders (each its own process; 50k env steps; 20 greedy episodes every 5k steps):

- ``sb3``: ``stable_baselines3.DQN("MlpPolicy", ...)`` with the zoo entry, one process per seed.
- ``qlearn_plain_*``: the zoo entry with qlearn's extras switched off by hand (double=False,
  n_step=1, layer_norm=False, lr_linear_decay=False): what issue #13 ran.
- ``qlearn_sb3_*``: the zoo entry on ``preset="sb3"`` (SB3's defaults for everything the entry
  does not list: the plain algorithm, torch initialisation, uniform warm-up actions).

``*_jax``: the jitted driver (gymnax CartPole, all seeds in one program, ``seed=100, seeds=8``);
``*_host``: the Gymnasium host loop (``gymnasium:CartPole-v1``). A seed "solves" when its final
greedy return is ≥ 475; the table also gives the evaluations ≥ 475 among the last five (30k–50k),
which a single final evaluation reads too noisily.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

from _report import replace_section, versions

ROOT = Path(__file__).resolve().parent
ZOO_ENTRY = dict(  # rl-baselines3-zoo hyperparams/dqn.yml, CartPole-v1 (n_timesteps 5e4, MlpPolicy)
    learning_rate=2.3e-3, batch_size=64, buffer_size=100_000, learning_starts=1000, gamma=0.99,
    target_update_interval=10, train_freq=256, gradient_steps=128, exploration_fraction=0.16,
    exploration_final_eps=0.04, policy_kwargs="dict(net_arch=[256, 256])",
)
PLAIN = dict(double=False, n_step=1, layer_norm=False, lr_linear_decay=False)
STEPS, EVAL_EVERY, SOLVED = 50_000, 5_000, 475.0
SEED0, SEEDS = 100, 8


def sb3_run(seed: int) -> list[float]:
    import gymnasium as gym
    import torch
    from stable_baselines3 import DQN
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.evaluation import evaluate_policy

    torch.set_num_threads(1)
    eval_env, evals = gym.make("CartPole-v1"), []

    class Eval(BaseCallback):
        def _on_step(self):
            if self.num_timesteps % EVAL_EVERY == 0:
                evals.append(float(evaluate_policy(self.model, eval_env, n_eval_episodes=20, deterministic=True)[0]))
            return True

    hp = dict(ZOO_ENTRY, policy_kwargs=dict(net_arch=[256, 256]))
    DQN("MlpPolicy", gym.make("CartPole-v1"), seed=seed, device="cpu", **hp).learn(STEPS, callback=Eval())
    return evals


def qlearn_run(env: str, hp: dict) -> list[list[float]]:
    from qlearn.backend import prepare_for_deep

    prepare_for_deep(SEEDS)
    from qlearn.train.deep.trainer import evaluate_deep, train_deep

    evals: list = []
    callback = lambda trainer, _: evals.append(evaluate_deep(trainer.result(), 20).mean(axis=1).tolist())  # noqa: E731
    train_deep(env, "dqn", steps=STEPS, seeds=SEEDS, seed=SEED0, chunk_steps=EVAL_EVERY, callback=callback, **hp)
    return [list(x) for x in zip(*evals)]  # per seed


CONTENDERS = {
    "sb3": ("SB3 DQN", "RL Zoo entry", None),
    "qlearn_plain_jax": ("qlearn DQN, jitted", "zoo entry + extras off (issue #13)", ("CartPole-v1", dict(ZOO_ENTRY, **PLAIN))),
    "qlearn_sb3_jax": ("qlearn DQN, jitted", 'zoo entry on preset="sb3"', ("CartPole-v1", dict(ZOO_ENTRY, preset="sb3"))),
    "qlearn_plain_host": ("qlearn DQN, host loop", "zoo entry + extras off (issue #13)",
                          ("gymnasium:CartPole-v1", dict(ZOO_ENTRY, **PLAIN))),
    "qlearn_sb3_host": ("qlearn DQN, host loop", 'zoo entry on preset="sb3"',
                        ("gymnasium:CartPole-v1", dict(ZOO_ENTRY, preset="sb3"))),
}


def child(name: str, seed: int) -> dict:
    t0 = time.perf_counter()
    if name == "sb3":
        evals = [sb3_run(seed)]
    else:
        evals = qlearn_run(*CONTENDERS[name][2])
    return {"evals": evals, "seconds": time.perf_counter() - t0}


def summarise(evals: list[list[float]]) -> dict:
    final = [e[-1] for e in evals]
    last5 = [x for e in evals for x in e[-5:]]
    return {"final": final, "solved": sum(f >= SOLVED for f in final), "seeds": len(final),
            "last5_solved": sum(x >= SOLVED for x in last5), "last5_count": len(last5),
            "last5_mean": sum(last5) / len(last5)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", default=",".join(CONTENDERS), help="comma-separated contenders")
    ap.add_argument("--render", action="store_true", help="only rewrite the RESULTS_dqn.md section from the saved results")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--child-seed", type=int, default=0, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(child(args.child, args.child_seed)))
        return
    path = ROOT / "results" / "dqn_sb3_parity.json"
    if args.render:
        write_markdown(json.loads(path.read_text()))
        return
    out = json.loads(path.read_text()) if path.exists() else {"contenders": {}}
    for name in args.only.split(","):
        runs = []
        for seed in (range(SEED0, SEED0 + SEEDS) if name == "sb3" else [SEED0]):
            cmd = [sys.executable, __file__, "--child", name, "--child-seed", str(seed)]
            res = subprocess.run(cmd, capture_output=True, text=True)
            if res.returncode != 0:
                raise SystemExit(f"{name} seed {seed} failed:\n{res.stderr[-3000:]}")
            runs.append(json.loads(res.stdout.strip().splitlines()[-1]))
        evals = [e for r in runs for e in r["evals"]]
        out["contenders"][name] = {"evals": evals, "seconds": sum(r["seconds"] for r in runs), **summarise(evals)}
        print(name, {k: v for k, v in out["contenders"][name].items() if k != "evals"}, flush=True)
        save(out, path)  # after every contender: an interrupted run keeps what it measured


def save(out: dict, path: Path) -> None:
    out.update(
        command="python benchmarks/dqn_sb3_parity.py " + " ".join(sys.argv[1:]),  # the last command that ran
        machine={"platform": platform.platform(), "cpus": os.cpu_count(), "load_average": os.getloadavg()},
        versions=versions("jax", "jaxlib", "gymnax", "flax", "optax", "torch", "stable_baselines3", "gymnasium"),
        zoo_entry=ZOO_ENTRY,
        git_commit=subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=ROOT).stdout.strip(),
    )
    path.parent.mkdir(exist_ok=True)
    path.write_text(json.dumps(out, indent=1))
    write_markdown(out)


def write_markdown(out: dict) -> None:
    lines = [
        "<!-- dqn_sb3_parity:start -->",
        "## Issue #13: the RL Zoo CartPole-v1 entry as SB3's plain DQN, 8 seeds",
        "",
        f"Command: `{out['command']}` (last run; commit {out['git_commit'][:10]}). Machine: {out['machine']['cpus']} CPUs, "
        f"{out['machine']['platform']} (shared). Versions: " + ", ".join(f"{k} {v}" for k, v in out["versions"].items()) + ". "
        f"50k env steps; greedy mean return over 20 episodes every 5k steps; SB3 seeds {SEED0}–{SEED0 + SEEDS - 1}, "
        f"qlearn `seed={SEED0}, seeds={SEEDS}` (one program).",
        "",
        "| contender | config | final ≥ 475 | final greedy return per seed | evals ≥ 475 in the last five (30k–50k) | mean of those evals |",
        "|---|---|---|---|---|---|",
    ]
    for name, (who, cfg, _) in CONTENDERS.items():
        c = out["contenders"].get(name)
        if c:
            lines.append(f"| {who} | {cfg} | **{c['solved']}/{c['seeds']}** | {', '.join(f'{x:.0f}' for x in c['final'])} | "
                         f"{c['last5_solved']}/{c['last5_count']} | {c['last5_mean']:.0f} |")
    lines.append("<!-- dqn_sb3_parity:end -->")
    replace_section(ROOT / "RESULTS_dqn.md", "dqn_sb3_parity", "\n".join(lines) + "\n", "Deep Q-learning benchmark results")


if __name__ == "__main__":
    main()
