"""MinAtar (Young & Tian 2019, arXiv:1903.03176) with the conv torso: PQN and DQN learning curves over seeds.

    python benchmarks/minatar.py --games Breakout Asterix --algos pqn dqn --steps N --seeds K [--dqn-steps M --dqn-seeds J]

The committed results (``benchmarks/RESULTS_dqn.md``, "MinAtar") came from
``--algos pqn --steps 1048576 --eval-every 65536 --seeds 4 --split`` (``results/minatar.json``) and
``--algos dqn --dqn-steps 25000 --dqn-seeds 2 --out benchmarks/results/minatar_dqn.json``; the figure from
``--plot benchmarks/results/minatar.json benchmarks/results/minatar_dqn.json``.

gymnax's MinAtar games (``Breakout-MinAtar``, ``Asterix-MinAtar``, ...), qlearn's conv torso
(one 3×3×16 conv, VALID, then the MLP head). Every ``--eval-every`` env steps each seed's network
plays ``--eval-episodes`` greedy episodes (``evaluate_deep``); the clock excludes evaluation. All
seeds of a (game, algo) pair train in one jitted program (``DeepTrainer``, ``seeds=K``).

Hyperparameters:

- PQN: PureJaxQL's ``config/alg/pqn_minatar.yaml`` (Gallici et al. 2024's code, commit 47af6d7):
  128 envs × 32 steps per rollout, 2 epochs × 32 minibatches, RAdam lr 5e-4 decayed linearly,
  ε 1 → 0.05 over the first 10 % of the run, γ 0.99, λ 0.65, gradient norm 10, LayerNorm, one
  hidden layer of 128. What qlearn's ``PQNConfig`` cannot express: PureJaxQL also puts a LayerNorm
  after the conv, uses He-normal initialisation, divides the binary frames by 255, and decays ε and
  the learning rate over 10M steps whatever the run's length (here: over the run).
- DQN: the MinAtar paper's (``examples/dqn.py`` of kenjyoung/MinAtar): replay 100k, batch 32, one
  update per env step, target copied every 1000 steps, 5000 steps before learning (random actions),
  ε 1 → 0.1 over the first 100k steps, γ 0.99, Huber loss, lr 2.5e-4, plain DQN (no double, one
  step), one hidden layer of 128, no LayerNorm, PyTorch initialisation. Not expressible: the paper's
  centred RMSProp (qlearn's DQN uses Adam).

``--split`` times one seed's PQN rollout apart: the env steps alone, the acting forward passes alone
and the learner round alone, and counts the network's multiply-adds from the shapes.

Writes ``benchmarks/results/minatar.json`` after every evaluation (a stopped run keeps its numbers)
and ``benchmarks/results/minatar.png`` at the end, and prints the table of
``benchmarks/RESULTS_dqn.md`` (MinAtar); ``--plot`` redraws both from the JSON.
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

import numpy as np

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT))
from _report import versions  # noqa: E402

PQN_MINATAR = dict(num_envs=128, num_steps=32, num_epochs=2, num_minibatches=32, learning_rate=5e-4,
                   lr_linear_decay=True, exploration_initial_eps=1.0, exploration_final_eps=0.05,
                   exploration_fraction=0.1, gamma=0.99, q_lambda=0.65, max_grad_norm=10.0, layer_norm=True,
                   net_arch=(128,), torso="conv")
DQN_MINATAR = dict(buffer_size=100_000, batch_size=32, train_freq=1, gradient_steps=1, target_update_interval=1000,
                   tau=1.0, learning_starts=5000, random_warmup=True, exploration_initial_eps=1.0,
                   exploration_final_eps=0.1, gamma=0.99, loss="huber", learning_rate=2.5e-4, lr_linear_decay=False,
                   max_grad_norm=0.0, double=False, n_step=1, net_arch=(128,), layer_norm=False, torch_init=True,
                   torso="conv")
DQN_EPS_STEPS = 100_000  # the paper's ε decays over the first 100k frames

# Read off the MinAtar paper's learning curves (kenjyoung/MinAtar README, img/learning_curves.gif:
# DQN with replay and target net; moving average of the returns of 100 training episodes, ε-greedy
# with ε = 0.1 after 100k frames; 30 runs), at the centre of the blue line's pixels against the axis
# ticks: (frames, return). Breakout ± 0.5; Asterix ± 1 at 1M, where the curve rises steeply.
PUBLISHED_DQN = {"Breakout": [(100_000, 4.2), (250_000, 6.7), (500_000, 8.3), (1_000_000, 9.2), (2_000_000, 9.6),
                              (5_000_000, 10.0)],
                 "Asterix": [(250_000, 0.8), (500_000, 1.0), (800_000, 2.6), (1_000_000, 7.3), (1_300_000, 12.0),
                             (2_000_000, 14.3), (5_000_000, 17.2)]}


def hyperparameters(algo: str, steps: int) -> dict:
    if algo == "pqn":
        return dict(PQN_MINATAR)
    return dict(DQN_MINATAR, exploration_fraction=min(1.0, DQN_EPS_STEPS / steps))


def run_pair(game: str, algo: str, steps: int, seeds: int, eval_every: int, episodes: int, record: dict,
             save, seed: int = 0) -> None:
    from qlearn.train.deep.trainer import DeepTrainer, evaluate_deep

    hp = hyperparameters(algo, steps)
    t0 = time.perf_counter()
    trainer = DeepTrainer(f"{game}-MinAtar", algo, steps=steps, seeds=seeds, seed=seed, chunk_steps=eval_every, **hp)
    setup = time.perf_counter() - t0
    record.update(game=game, algo=algo, steps=steps, seeds=seeds, seed=seed, hyperparameters={k: list(v) if isinstance(v, tuple)
                  else v for k, v in hp.items()}, setup_seconds=setup, evals=[])
    train_seconds = setup
    while not trainer.done:
        c0 = time.perf_counter()
        metrics = trainer.run_chunk()
        train_seconds += time.perf_counter() - c0
        e0 = time.perf_counter()
        greedy = evaluate_deep(trainer.result(), episodes).mean(axis=1)  # (seeds,)
        record["evals"].append({"step": trainer.step, "train_seconds": train_seconds,
                                "eval_seconds": time.perf_counter() - e0,
                                "greedy_per_seed": [float(g) for g in greedy],
                                "training_return_per_seed": metrics.get("return_per_seed"),
                                "epsilon": metrics.get("epsilon")})
        record["train_seconds"] = train_seconds
        record["steps_per_second_per_seed"] = trainer.step / train_seconds
        first = record["evals"][0]
        if len(record["evals"]) > 1:  # rate after the chunk that compiled
            record["steady_steps_per_second_per_seed"] = (trainer.step - first["step"]) / (train_seconds - first["train_seconds"])
        print(f"{game} {algo} step {trainer.step}: greedy {np.round(greedy, 2).tolist()} "
              f"train {train_seconds:.0f}s", flush=True)
        save()


def timing_split(game: str, repeats: int = 5) -> dict:
    """One seed, PQN_MINATAR shapes: seconds per rollout for env steps only, acting forwards only,
    the learner round only; and the network's multiply-adds per observation."""
    import gymnax
    import jax
    import jax.numpy as jnp
    import optax

    from qlearn.backend import prepare_for_deep
    from qlearn.core.networks import QNetwork

    prepare_for_deep(1)
    env, params = gymnax.make(f"{game}-MinAtar")
    n_envs, n_steps = PQN_MINATAR["num_envs"], PQN_MINATAR["num_steps"]
    batch = n_envs * n_steps // PQN_MINATAR["num_minibatches"]
    key = jax.random.PRNGKey(0)
    obs, state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(key, n_envs), params)
    net = QNetwork(env.num_actions, net_arch=PQN_MINATAR["net_arch"], layer_norm=True, conv=True, obs_ndim=3)
    weights = net.init(key, obs[0])
    tx = optax.chain(optax.clip_by_global_norm(10.0), optax.radam(5e-4))
    opt = tx.init(weights)

    @jax.jit
    def env_rollout(state, key):
        def step(carry, k):
            s = carry
            ka, ks = jax.random.split(k)
            a = jax.random.randint(ka, (n_envs,), 0, env.num_actions)
            s = jax.vmap(env.step, in_axes=(0, 0, 0, None))(jax.random.split(ks, n_envs), s, a, params)[1]
            return s, None
        return jax.lax.scan(step, state, jax.random.split(key, n_steps))[0]

    @jax.jit
    def act_rollout(weights, obs):
        def step(o, _):
            q = net.apply(weights, o)
            return o + 0.0 * q.sum(), None  # one forward per vector step, dependent so none is dropped
        return jax.lax.scan(step, obs.astype(jnp.float32), None, length=n_steps)[0]

    data = jnp.tile(obs.astype(jnp.float32), (n_steps, 1, 1, 1))  # (n_envs·n_steps, 10, 10, C)
    targets = jnp.zeros(data.shape[0])

    @jax.jit
    def learn_round(weights, opt):
        def loss(w, x, y):
            return 0.5 * jnp.mean((net.apply(w, x)[:, 0] - y) ** 2)

        def minibatch(carry, i):
            w, o = carry
            x = jax.lax.dynamic_slice_in_dim(data, i * batch, batch)
            y = jax.lax.dynamic_slice_in_dim(targets, i * batch, batch)
            g = jax.grad(loss)(w, x, y)
            upd, o = tx.update(g, o, w)
            return (optax.apply_updates(w, upd), o), None
        idx = jnp.tile(jnp.arange(PQN_MINATAR["num_minibatches"]), PQN_MINATAR["num_epochs"])
        return jax.lax.scan(minibatch, (weights, opt), idx)[0]

    def best(fn):
        jax.block_until_ready(fn())  # compile
        times = []
        for _ in range(repeats):
            t = time.perf_counter()
            jax.block_until_ready(fn())
            times.append(time.perf_counter() - t)
        return min(times)

    out = {"env_seconds_per_rollout": best(lambda: env_rollout(state, key)),
           "act_seconds_per_rollout": best(lambda: act_rollout(weights, obs)),
           "learn_seconds_per_rollout": best(lambda: learn_round(weights, opt)),
           "rollout_env_steps": n_envs * n_steps, "minibatch": batch}
    h, w, c = obs.shape[1:]
    conv_out = (h - 2) * (w - 2) * 16
    macs = {"conv": conv_out * 9 * c, "dense": conv_out * 128, "head": 128 * env.num_actions}
    out["macs_per_observation"] = macs
    out["parameters"] = int(sum(x.size for x in jax.tree_util.tree_leaves(weights)))
    # forward per acting step, forward + backward (≈ 3 forwards) per transition per epoch, and the
    # Q(λ) pass over the rollout's next observations (one forward)
    forwards = 1 + 3 * PQN_MINATAR["num_epochs"] + 1
    out["flops_per_env_step"] = 2 * sum(macs.values()) * forwards
    return out


def plot(out: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    games = sorted({r["game"] for r in out["runs"]})
    fig, axes = plt.subplots(1, len(games), figsize=(5.5 * len(games), 4), squeeze=False)
    colours = {"pqn": "tab:green", "dqn": "tab:blue"}
    for ax, game in zip(axes[0], games):
        for r in (r for r in out["runs"] if r["game"] == game and r["evals"]):
            steps = np.array([e["step"] for e in r["evals"]])
            g = np.array([e["greedy_per_seed"] for e in r["evals"]])  # (evals, seeds)
            mean, se = g.mean(1), g.std(1, ddof=1) / np.sqrt(g.shape[1]) if g.shape[1] > 1 else 0 * g.mean(1)
            c = colours.get(r["algo"], None)
            ax.plot(steps, mean, color=c, label=f"qlearn {r['algo'].upper()} greedy, {g.shape[1]} seeds (± s.e.)")
            ax.fill_between(steps, mean - se, mean + se, color=c, alpha=0.2)
            for s in range(g.shape[1]):
                ax.plot(steps, g[:, s], color=c, alpha=0.25, lw=0.7)
            train = [np.nanmean([np.nan if x is None else x for x in e["training_return_per_seed"] or [None]])
                     for e in r["evals"]]
            ax.plot(steps, train, color=c, ls="--", lw=1, label=f"qlearn {r['algo'].upper()} ε-greedy training episodes")
        pub = PUBLISHED_DQN.get(game)
        if pub:
            xmax = max(r["steps"] for r in out["runs"] if r["game"] == game)
            pts = [(x, y) for x, y in pub if x <= xmax * 1.05]
            if pts:
                ax.plot(*zip(*pts), "k*", ms=9, label="Young & Tian 2019 DQN (read off, ε-greedy training)")
        ax.set_title(f"{game}-MinAtar")
        ax.set_xlabel("env steps per seed")
        ax.set_ylabel("return")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def merge_runs(runs: list[dict]) -> list[dict]:
    """Runs of one game and algo with the same steps, hyperparameters and evaluation steps, from
    different ``--seed`` values, become one run whose seeds are all of theirs (per-seed lists
    concatenated; seconds and rates are the first run's, as its program ran them alone)."""
    merged: list[dict] = []
    for r in runs:
        key = (r["game"], r["algo"], r["steps"], json.dumps(r["hyperparameters"], sort_keys=True),
               [e["step"] for e in r["evals"]])
        for m in merged:
            if m["_key"] == key and r.get("seed", 0) not in m["seed_list"]:
                m["seeds"] += r["seeds"]
                m["seed_list"].append(r.get("seed", 0))
                for e, f in zip(m["evals"], r["evals"]):
                    e["greedy_per_seed"] = e["greedy_per_seed"] + f["greedy_per_seed"]
                    e["training_return_per_seed"] = (e["training_return_per_seed"] or []) + (f["training_return_per_seed"] or [])
                break
        else:
            merged.append(dict(r, _key=key, seed_list=[r.get("seed", 0)],
                               evals=[dict(e) for e in r["evals"]]))
    for m in merged:
        del m["_key"]
    return merged


def mean_se(values) -> tuple[float, float]:
    v = np.asarray(values, float)
    return float(v.mean()), float(v.std(ddof=1) / np.sqrt(v.size)) if v.size > 1 else 0.0


def published_at(game: str, step: int) -> tuple[int, float] | None:
    """The read-off published DQN point nearest to ``step`` (frames, return)."""
    pts = PUBLISHED_DQN.get(game)
    return min(pts, key=lambda p: abs(np.log(p[0] / step))) if pts else None


def table(out: dict) -> str:
    """Markdown rows: final greedy return (mean ± s.e. over seeds), best evaluation, published DQN."""
    lines = ["| game | algo | env steps per seed | seeds | final greedy return (mean ± s.e.) | per seed | "
             "best evaluation (step) | training return, last chunk | Young & Tian DQN, nearest budget (read off) | "
             "train s (incl. compile) | env steps/s per seed (all seeds: ×seeds) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in out["runs"]:
        if not r.get("evals"):
            continue
        last = r["evals"][-1]
        m, se = mean_se(last["greedy_per_seed"])
        means = [np.mean(e["greedy_per_seed"]) for e in r["evals"]]
        best = int(np.argmax(means))
        train = [x for x in (last["training_return_per_seed"] or []) if x is not None]
        pub = published_at(r["game"], last["step"])
        lines.append(
            f"| {r['game']} | {r['algo'].upper()} | {last['step']:,} | {r['seeds']} | {m:.2f} ± {se:.2f} | "
            + ", ".join(f"{g:.1f}" for g in last["greedy_per_seed"])
            + f" | {means[best]:.2f} ({r['evals'][best]['step']:,}) | "
            + (f"{np.mean(train):.2f}" if train else "—")
            + f" | {pub[1]} at {pub[0]:,}" + " | "
            + f"{last['train_seconds']:.0f} | {r['steps_per_second_per_seed']:.0f} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--games", nargs="+", default=["Breakout", "Asterix"])
    ap.add_argument("--algos", nargs="+", default=["pqn", "dqn"], choices=["pqn", "dqn"])
    ap.add_argument("--steps", type=int, default=1_000_000, help="env steps per seed for PQN")
    ap.add_argument("--dqn-steps", type=int, default=None, help="env steps per seed for DQN (default: --steps)")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--dqn-seeds", type=int, default=None, help="seeds for DQN (default: --seeds)")
    ap.add_argument("--eval-every", type=int, default=None, help="env steps between evaluations (default: steps / 15; DQN with --dqn-steps: dqn-steps / 10)")
    ap.add_argument("--eval-episodes", type=int, default=32)
    ap.add_argument("--seed", type=int, default=0,
                    help="the run's seed: its seeds are split(PRNGKey(seed), K); another --seed adds independent seeds "
                         "to a saved run (--plot merges runs of the same game, algo and settings)")
    ap.add_argument("--split", action="store_true", help="also time env steps / acting / learning apart (one seed)")
    ap.add_argument("--out", default=str(ROOT / "results" / "minatar.json"))
    ap.add_argument("--plot", nargs="+", metavar="JSON",
                    help="only redraw the figure (next to the first file) and the table from saved runs")
    args = ap.parse_args()
    path = Path(args.out)
    if args.plot:
        saved = [json.loads(Path(f).read_text()) for f in args.plot]
        out = dict(saved[0], runs=merge_runs([r for o in saved for r in o["runs"]]))
        plot(out, Path(args.plot[0]).with_suffix(".png"))
        print(table(out))
        return
    import jax

    import qlearn

    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=ROOT).stdout.strip()
    except OSError:
        commit = None
    out = {"command": "python benchmarks/minatar.py " + " ".join(sys.argv[1:]), "git_commit": commit,
           "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "python": platform.python_version(),
                       "jax_devices": [str(d) for d in jax.devices()], "load_average_before": os.getloadavg()},
           "versions": {"qlearn": qlearn.__version__, **versions("jax", "jaxlib", "gymnax", "flax", "optax")},
           "published_dqn_read_off": PUBLISHED_DQN, "runs": []}
    path.parent.mkdir(parents=True, exist_ok=True)

    def save():
        out["machine"]["load_average_now"] = os.getloadavg()
        path.write_text(json.dumps(out, indent=1))

    if args.split:
        out["timing_split"] = {g: timing_split(g) for g in args.games}
        print(json.dumps(out["timing_split"], indent=1), flush=True)
        save()
    for algo in args.algos:
        steps = args.steps if algo == "pqn" or args.dqn_steps is None else args.dqn_steps
        every = args.eval_every or max(1, steps // 15)
        if algo == "dqn" and args.dqn_steps is not None:
            every = max(1, steps // 10)
        for game in args.games:
            record: dict = {}
            out["runs"].append(record)
            seeds = args.dqn_seeds if algo == "dqn" and args.dqn_seeds else args.seeds
            run_pair(game, algo, steps, seeds, every, args.eval_episodes, record, save, seed=args.seed)
    save()
    plot(out, path.with_suffix(".png"))
    print(table(out))


if __name__ == "__main__":
    main()
