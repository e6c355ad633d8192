"""Deep h-DQN against flat DQN on the sparse-reward key-and-door grid (``key-door-jax``).

    python benchmarks/hdqn_keydoor.py [--steps 100000] [--seeds 4] [--chunk 10000]
    python benchmarks/hdqn_keydoor.py --steps 50000 --seeds 2 --variants one-step,n-step,prioritized,both

9x9 grid, start top left, key bottom left, door top right (reward 1 on entering it with the key),
an exit at (1, 1) that ends the episode with 0.01 (the small nearby reward of the paper's §4.1),
50-step episodes; the optimum (value iteration on the env's exact MDP, 162 states) walks 24
steps: γ^23 = 0.0886 at γ = 0.9, against 0.009 for the exit. Both agents get the same budget and the same DQN machinery and settings
(``SHARED``: Adam 1e-3, uniform replay, batch 64, 8 gradient steps every 16 env steps, hard target
updates every 500 steps, Double DQN targets, a 128x128 LayerNorm MLP, one-step targets, γ 0.9,
ε from 1 to 0.1 over the first half); h-DQN's meta-controller chooses among the five landmark goals
(corners and centre), its controller is rewarded 1 for reaching the chosen one.

Reported per chunk: the mean return of the episodes finished in it (exploring), per seed; at the
end, each seed's greedy policy evaluated exactly on the MDP (h-DQN's own, keeping its goal until
reached: ``qlearn.agents.deep.hdqn.exact_values``; DQN's greedy policy on every state's
observation). Writes ``benchmarks/results/hdqn_keydoor.json`` and ``docs/img/hdqn_keydoor.png``.

``--variants``: h-DQN alone with and without its replay options (``VARIANTS``: 3-step returns for
the controller, 2-goal returns for the meta-controller, prioritized replay for both memories, and
combinations), each a separate run of the same
settings and seeds, merged into ``benchmarks/results/hdqn_keydoor_variants.json``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import qlearn as ql
from qlearn.agents.deep.hdqn import exact_values
from qlearn.envs.jax_keydoor import KeyDoorJax
from qlearn.train.deep.trainer import DeepTrainer

HERE = Path(__file__).resolve().parent
GAMMA = 0.9
SHARED = dict(gamma=GAMMA, learning_rate=1e-3, buffer_size=50_000, batch_size=64, train_freq=16, gradient_steps=8,
              target_update_interval=500, learning_starts=1_000, net_arch=(128, 128), double=True,
              exploration_initial_eps=1.0, exploration_final_eps=0.1, exploration_fraction=0.5, lr_linear_decay=False)
RUNS = {"h-dqn": SHARED, "dqn": {**SHARED, "n_step": 1}}
VARIANTS = {"one-step": {}, "n-step": {"n_step": 3}, "prioritized": {"prioritized": True},
            "both": {"n_step": 3, "prioritized": True}, "meta-n-step": {"meta_n_step": 2},
            "all": {"n_step": 3, "meta_n_step": 2, "prioritized": True}}


def exact(algo: str, run, env: KeyDoorJax) -> list[float]:
    obs = env.state_observations()
    if algo == "h-dqn":
        return exact_values(run, env, obs, GAMMA).tolist()
    mdp = env.to_mdp()
    return [float(ql.planning.evaluate_policy(mdp, run.q_values(obs, seed_index=k).argmax(1), gamma=GAMMA))
            for k in range(run.seeds)]


def curve(algo: str, steps: int, seeds: int, chunk: int, env: KeyDoorJax, extra: dict | None = None) -> dict:
    trainer = DeepTrainer("key-door-jax", algo, steps=steps, seeds=seeds, chunk_steps=chunk, **{**RUNS[algo], **(extra or {})})
    points, returns = [], []
    start = time.perf_counter()
    while not trainer.done:
        m = trainer.run_chunk()
        points.append(m["step"])
        returns.append(m["return_per_seed"])
    seconds = time.perf_counter() - start
    run = trainer.result()
    return {"steps": points, "return_per_seed": returns, "exact_values": exact(algo, run, env),
            "train_seconds": seconds}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--chunk", type=int, default=10_000)
    ap.add_argument("--variants", default="", help=f"comma-separated h-dqn variants ({', '.join(VARIANTS)}) instead")
    args = ap.parse_args()
    env = KeyDoorJax()
    optimum = float(ql.solve(env.to_mdp(), gamma=GAMMA).value)
    if args.variants:
        return variants(args, env, optimum)
    curves = {algo: curve(algo, args.steps, args.seeds, args.chunk, env) for algo in RUNS}
    summary = {algo: {"final_exact_values": c["exact_values"],
                      "seeds_exactly_optimal": int(np.sum(np.abs(np.asarray(c["exact_values"]) - optimum) < 1e-6)),
                      "last_chunk_mean_return": float(np.nanmean(c["return_per_seed"][-1])),
                      "train_seconds": c["train_seconds"]} for algo, c in curves.items()}
    out = {"command": f"python benchmarks/hdqn_keydoor.py --steps {args.steps} --seeds {args.seeds} --chunk {args.chunk}",
           "settings": {k: list(v) if isinstance(v, tuple) else v for k, v in SHARED.items()}, "optimal_value": optimum,
           "curves": curves, "summary": summary}
    path = HERE / "results" / "hdqn_keydoor.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2) + "\n")
    plot(curves, HERE.parent / "docs" / "img" / "hdqn_keydoor.png", args.seeds)
    print(json.dumps({"optimal_value": optimum, **summary}, indent=2))


def variants(args, env: KeyDoorJax, optimum: float) -> None:
    path = HERE / "results" / "hdqn_keydoor_variants.json"
    out = json.loads(path.read_text()) if path.exists() else {"optimal_value": optimum, "runs": {}}
    for name in args.variants.split(","):
        c = curve("h-dqn", args.steps, args.seeds, args.chunk, env, VARIANTS[name])
        out["runs"][name] = {
            "command": f"python benchmarks/hdqn_keydoor.py --steps {args.steps} --seeds {args.seeds} --chunk {args.chunk} "
                       f"--variants {name}",
            "options": VARIANTS[name], "steps": c["steps"], "return_per_seed": c["return_per_seed"],
            "final_exact_values": c["exact_values"],
            "seeds_exactly_optimal": int(np.sum(np.abs(np.asarray(c["exact_values"]) - optimum) < 1e-6)),
            "train_seconds": c["train_seconds"]}
        path.write_text(json.dumps(out, indent=2) + "\n")
        print(name, json.dumps({k: v for k, v in out["runs"][name].items() if k != "command"}), flush=True)


def plot(curves: dict, path: Path, seeds: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    for (algo, c), color in zip(curves.items(), ("#1f77b4", "#d62728")):
        r = np.asarray(c["return_per_seed"], float)  # (chunks, seeds)
        ax.plot(c["steps"], np.nanmean(r, axis=1), color=color, lw=2, label=f"{algo} (mean of {seeds} seeds)")
        ax.fill_between(c["steps"], np.nanmin(r, axis=1), np.nanmax(r, axis=1), color=color, alpha=0.2)
    ax.set_xlabel("env steps")
    ax.set_ylabel("mean return per episode (exploring)")
    ax.set_title("key-door-jax (9x9, exit 0.01 by the start): h-DQN vs DQN, same budget")
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main()
