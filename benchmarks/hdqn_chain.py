"""Tabular h-DQN against flat Q-learning on Kulkarni et al. (2016)'s stochastic decision process (§4.1, Fig. 3).

    python benchmarks/hdqn_chain.py [--episodes 20000] [--seeds 16] [--every 5000]

``hdqn-chain``: six states, start s2, s1 terminal; reward 1 on reaching s1 after visiting s6,
else 0.01. The exact optimum is value iteration on the 12-state MDP (position and the
visited-s6 bit), undiscounted: V* = 0.208. Learners, ``--seeds`` seeds in one program each:

- ``h-q`` (tabular h-DQN) with its defaults: α 0.1, γ 0.9, the meta-controller's ε₂ from 1 to 0.1
  over the first half of the episodes, each goal's controller ε₁,g annealed by its success;
  it sees the position only, as in the paper;
- ``q-learning`` with ε 0.1 (the library's default) and with the same ε schedule as h-q's
  meta-controller, seeing the full 12-state MDP (position and bit: more than the paper's).

Reported: the mean undiscounted return per block of 1,000 episodes (the paper's Fig. 3 curve,
exploration on); the mean number of visits to s3, s4, s5 and s6 per episode in each block (the
paper's Fig. 3 state-visit panel; a visit is an arrival, counted from the recorded steps), beside
the exact expected visits of the optimal policy (1.4, 1.0, 0.6, 0.2: :func:`expected_visits`);
and every ``--every`` env steps the exact undiscounted value of each seed's greedy policy (h-q's
hierarchical one, on (state, goal) pairs: ``qlearn.planning.goals``).
Writes ``benchmarks/results/hdqn_chain.json`` and ``docs/img/hdqn_chain.png``; the numbers are in
docs/reproductions.md.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import qlearn as ql
from qlearn.train.tabular.trainer import TabularTrainer

HERE = Path(__file__).resolve().parent
RUNS = {
    "h-q": ("h-q", {}),
    "q-learning (ε 0.1)": ("q-learning", {"epsilon": 0.1}),
    "q-learning (ε 1→0.1)": ("q-learning", {"epsilon": "linear:1,0.1,0.5"}),
}
BLOCK = 1000
POSITIONS = 6
SHOWN = (2, 3, 4, 5)  # s3..s6, the states of the paper's visit panel (position 0 is s1)


def visits_per_episode(transitions: dict, episodes: int) -> np.ndarray:
    """(seeds, episodes, 6): arrivals in each position s1..s6 in each of the first ``episodes``
    episodes, from a run's recorded steps (``record_transitions=True``; position = state mod 6)."""
    seeds = transitions["valid"].shape[0]
    out = np.zeros((seeds, episodes, POSITIONS))
    for k in range(seeds):
        keep = transitions["valid"][k] & (transitions["episode"][k] < episodes)
        np.add.at(out[k], (transitions["episode"][k][keep], transitions["next_obs"][k][keep] % POSITIONS), 1.0)
    return out


def expected_visits(mdp, policy: np.ndarray) -> np.ndarray:
    """(6,): exact expected arrivals per episode in each position under a deterministic policy
    (S,) from the start distribution: the absorbing chain's fundamental matrix, undiscounted."""
    S = mdp.num_states
    P = mdp.transitions[np.arange(S), policy] * ~mdp.terminates[np.arange(S), policy]  # (S, S), terminal arrivals cut
    occupancy = np.linalg.solve(np.eye(S) - P.T, mdp.initial)  # expected time in each state, start included
    arrivals = mdp.transitions[np.arange(S), policy].T @ occupancy  # expected arrivals in each state
    return np.bincount(np.arange(S) % POSITIONS, weights=arrivals, minlength=POSITIONS)


def curve(algo: str, hp: dict, episodes: int, seeds: int, every: int) -> dict:
    trainer = TabularTrainer("hdqn-chain", algo, episodes=episodes, seeds=seeds, chunk_size=every,
                             record_transitions=True, **hp)
    points, values, seconds = [], [], 0.0
    while not trainer.done:
        t = time.perf_counter()
        trainer.run_chunk()
        seconds += time.perf_counter() - t
        points.append(float(np.mean(np.asarray(trainer.state.ep_count))))
        values.append(trainer.result().evaluate(exact=True, gamma=1.0).tolist())
    run = trainer.result()
    returns = run.episode_returns[:, :episodes]
    blocks = returns[:, : episodes // BLOCK * BLOCK].reshape(seeds, -1, BLOCK)
    visits = visits_per_episode(run.transitions, episodes // BLOCK * BLOCK)[:, :, SHOWN]
    visit_blocks = visits.reshape(seeds, -1, BLOCK, len(SHOWN)).mean(axis=2)  # (seeds, blocks, 4)
    return {"episodes": points, "exact_values": values, "block_mean_return": np.nanmean(blocks, axis=(0, 2)).tolist(),
            "block_mean_return_per_seed": np.nanmean(blocks, axis=2).tolist(),
            "block_mean_visits_s3_s6": visit_blocks.mean(axis=0).tolist(),
            "block_mean_visits_s3_s6_per_seed": visit_blocks.tolist(), "train_seconds": seconds,
            "env_steps_per_seed": run.steps}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=20_000)
    ap.add_argument("--seeds", type=int, default=16)
    ap.add_argument("--every", type=int, default=5_000, help="env steps per seed between exact evaluations")
    args = ap.parse_args()
    solved = ql.solve("hdqn-chain", gamma=1.0)
    optimum = float(solved.value)
    optimal_visits = expected_visits(ql.make("hdqn-chain").to_mdp(), np.asarray(solved.policy))[list(SHOWN)]
    curves = {label: curve(algo, hp, args.episodes, args.seeds, args.every) for label, (algo, hp) in RUNS.items()}
    summary = {}
    for label, c in curves.items():
        final = np.asarray(c["exact_values"][-1])
        summary[label] = {
            "mean_return_last_block": c["block_mean_return"][-1],
            "mean_return_first_block": c["block_mean_return"][0],
            "visits_s3_s6_last_block": c["block_mean_visits_s3_s6"][-1],
            "visits_s3_s6_first_block": c["block_mean_visits_s3_s6"][0],
            "final_exact_value_mean": float(final.mean()),
            "seeds_exactly_optimal": int(np.sum(np.abs(final - optimum) < 1e-6)),
            "train_seconds": c["train_seconds"],
        }
    out = {"command": f"python benchmarks/hdqn_chain.py --episodes {args.episodes} --seeds {args.seeds} "
                      f"--every {args.every}",
           "runs": {label: {"algo": algo, **hp} for label, (algo, hp) in RUNS.items()},
           "optimal_value": optimum, "optimal_policy_visits_s3_s6": optimal_visits.tolist(), "block": BLOCK,
           "curves": curves, "summary": summary}
    path = HERE / "results" / "hdqn_chain.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2) + "\n")
    plot(curves, optimum, optimal_visits, HERE.parent / "docs" / "img" / "hdqn_chain.png", args.seeds)
    print(json.dumps({"optimal_value": optimum, "optimal_policy_visits_s3_s6": optimal_visits.tolist(), **summary},
                     indent=2))


def plot(curves: dict, optimum: float, optimal_visits: np.ndarray, path: Path, seeds: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(12, 7.5))
    grid = fig.add_gridspec(2, 4, height_ratios=(1.3, 1))
    left, right = fig.add_subplot(grid[0, :2]), fig.add_subplot(grid[0, 2:])
    visit_axes = [fig.add_subplot(grid[1, j]) for j in range(len(SHOWN))]
    colors = ("#1f77b4", "#d62728", "#ff7f0e")
    for (label, c), color in zip(curves.items(), colors):
        visits = np.asarray(c["block_mean_visits_s3_s6"])  # (blocks, 4)
        x = (np.arange(len(visits)) + 1) * BLOCK
        for j, ax in enumerate(visit_axes):
            ax.plot(x, visits[:, j], color=color, lw=2, label=label)
        per_seed = np.asarray(c["block_mean_return_per_seed"])
        x = (np.arange(per_seed.shape[1]) + 1) * BLOCK
        left.plot(x, per_seed.mean(axis=0), color=color, lw=2, label=label)
        left.fill_between(x, np.percentile(per_seed, 10, axis=0), np.percentile(per_seed, 90, axis=0), color=color,
                          alpha=0.2)
        v = np.asarray(c["exact_values"])
        right.plot(c["episodes"], v.mean(axis=1), color=color, lw=2, label=label)
        right.fill_between(c["episodes"], v.min(axis=1), v.max(axis=1), color=color, alpha=0.15)
    for ax in (left, right):
        ax.axhline(optimum, color="black", ls="--", lw=1, label=f"optimum {optimum:.3f}")
        ax.set_xlabel("episodes")
        ax.grid(alpha=0.3)
    left.set_ylabel(f"mean return per {BLOCK} episodes (exploring)")
    left.set_title(f"return while learning, mean of {seeds} seeds (10-90%)")
    right.set_ylabel("exact value of the greedy policy")
    right.set_title(f"greedy policy, exact; mean and range over {seeds} seeds")
    right.legend(loc="center right", fontsize=8)
    for j, ax in enumerate(visit_axes):
        ax.axhline(optimal_visits[j], color="black", ls="--", lw=1, label="optimal policy")
        ax.set_title(f"visits to s{SHOWN[j] + 1} per episode")
        ax.set_xlabel("episodes")
        ax.grid(alpha=0.3)
    visit_axes[0].set_ylabel(f"mean per {BLOCK} episodes, {seeds} seeds")
    visit_axes[-1].legend(loc="center right", fontsize=7)
    fig.suptitle("Kulkarni et al. (2016) §4.1: tabular h-DQN vs flat Q-learning")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main()
