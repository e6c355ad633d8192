"""What a finished run leaves and shows: the saved Run, per-episode metrics, summary, plots and
the printed result (for ``qlearn train``), plots again (``qlearn plot``), and loading a run."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from qlearn.cli.flags import layout_of
from qlearn.cli.output import Output
from qlearn.errors import QLearnError
from qlearn.planning.compare import first_step, optimal_length, optimal_return, stationary_q


def load_run(directory: str) -> Any:
    """The Run saved in a run directory (for an interrupted run: as of its last checkpoint)."""
    import qlearn as ql

    if not Path(directory).is_dir():
        raise QLearnError(f"run directory '{directory}' does not exist.")
    return ql.load(directory)


def finish_run(rundir, run: Any, *, env: Any, env_name: str, algo: str, log, out: Output,
               plots: bool = True) -> dict[str, Any]:
    """Save the finished Run, log per-episode aggregates, draw the plots, print the result; return the summary."""
    from qlearn.io.checkpoint import META_NAME
    from qlearn.io.rundir import os_error_sentence
    from qlearn.train.stats import episode_records

    returns = np.atleast_2d(np.asarray(run.episode_returns, dtype=float))
    lengths = getattr(run, "episode_lengths", None)
    log.log_many(episode_records(returns, lengths), step_key="episode")
    try:
        run.save(rundir.path)
    except OSError as e:
        raise os_error_sentence("save the run to", rundir.path, e) from None
    summary: dict[str, Any] = {"status": "complete", **run.summary(), "env": env_name, "algo": algo,
                               "run_dir": str(rundir.path)}
    trainer = getattr(run, "trainer", None)
    if bool(getattr(trainer, "budget_exhausted", False)):
        summary["budget_exhausted"] = True
        out.note(f"note: some seeds hit the step limit ({getattr(trainer, 'max_steps', '?')} steps) before finishing "
                 "their episodes; their curves are shorter.")
    _, extra_lines = run.summary_extra()
    exact = run.exact_summary() if getattr(run, "mdp", None) is not None else None
    paths = {"run_dir": str(rundir.path), "config": str(rundir.config_path), "metrics": str(rundir.metrics_path),
             "summary": str(rundir.summary_path), "checkpoint": str(rundir.checkpoint_path / META_NAME)}
    if plots:
        paths.update(draw_plots(rundir.path, run, env=env, env_name=env_name, algo=algo,
                                solution=exact["solution"] if exact else None))
    summary["paths"] = paths
    _print_train_result(out, run, env, env_name, algo, summary, exact, extra_lines)
    return summary


def draw_plots(directory: Path, run: Any, *, env: Any, env_name: str, algo: str, solution: Any = None) -> dict[str, str]:
    from qlearn.io.rundir import LEARNING_CURVE, Q_VALUES, os_error_sentence
    from qlearn.viz.plots import plot_learning_curve, plot_q_values

    paths = {}
    returns = np.atleast_2d(np.asarray(run.episode_returns, dtype=float))
    seeds = returns.shape[0]
    try:
        if returns.shape[1] > 0:
            paths["learning_curve"] = str(plot_learning_curve(
                returns, Path(directory) / LEARNING_CURVE, episode_lengths=getattr(run, "episode_lengths", None),
                title=f"{algo} on {env_name}: {seeds} seed{'s' * (seeds > 1)}",
                reference_return=optimal_return(getattr(run, "mdp", None), solution),
                reference_length=optimal_length(getattr(run, "mdp", None), solution),
                reference_label="optimal policy's expected"))
        layout = layout_of(env)
        q = getattr(run, "q", None)
        if layout is not None and q is not None:
            q0 = np.asarray(q)[0]
            q0 = q0[0] if q0.ndim == 3 else q0  # UCB-Q: (H, S, A), draw the first step
            policy = first_step(np.asarray(run.greedy_policy())[0])
            ref_q = stationary_q(solution) if solution is not None else None
            ref_policy = first_step(np.asarray(solution.policy)) if solution is not None else None
            paths["q_values"] = str(plot_q_values(
                layout, q0, Path(directory) / Q_VALUES, policy=policy, reference_q=ref_q, reference_policy=ref_policy,
                title=f"{algo}, seed 0: max_a Q and greedy action"))
        paths.update(run.family_plots(directory))  # continuous actions: Q(s, ·) curves and the state map
    except OSError as e:
        raise os_error_sentence("write plots to", directory, e) from None
    return paths


def _print_train_result(out: Output, run, env, env_name: str, algo: str, summary: dict, exact: dict | None,
                        extra_lines: list[str] = ()) -> None:
    from qlearn.viz.text import render_baselines, render_policy, render_policy_table

    seeds = summary["seeds"]
    eps = summary["episodes"]
    budget = f"{eps[0]} episodes" if len(set(eps)) == 1 else f"{min(eps)}–{max(eps)} episodes"
    out.print(f"{algo} on {env_name}: {seeds} seed{'s' * (seeds > 1)}, {budget} each")
    if getattr(run, "mdp", None) is not None:  # a table of actions to show
        policy = first_step(np.atleast_2d(np.asarray(run.greedy_policy()))[0])  # UCB-Q: its first step
        layout = layout_of(env)
        out.print("")
        if layout is not None:
            out.print(render_policy(layout, policy, title="Learned greedy policy (seed 0):",
                                    arrows=getattr(env, "action_arrows", None)))
        elif len(policy) <= 200:
            out.print("Learned greedy policy (seed 0), state: action")
            out.print(render_policy_table(policy, action_names=getattr(env, "action_names", None),
                                          state_names=getattr(env, "state_names", None)))
    if exact is not None:
        out.print("")
        v0 = exact["greedy_value"][0]
        out.print(f"Exact value of this policy from the start: {v0:.4f}   optimal: {exact['optimal_value']:.4f}"
                  f"   (γ = {exact['gamma']:g}, value iteration)")
        out.print(f"Greedy policy is optimal in {exact['seeds_optimal']} of {seeds} seeds"
                  f" (mean value {exact['greedy_value_mean']:.4f}).")
        if exact.get("baselines"):
            out.print("")
            out.print(render_baselines(exact["baselines"], exact["optimal_value"],
                                       learned={f"{algo} (mean over seeds)": exact["greedy_value_mean"]},
                                       title="Beside the field's policies (exact values from the start):"))
    for line in extra_lines:
        out.print("")
        out.print(line)
    if summary.get("final_return_mean") is not None:
        out.print(f"Mean return over each seed's last 10% of episodes: {summary['final_return_mean']:.3f}")
    out.print("")
    out.print(f"Run written to {summary['run_dir']}/")
    for key, label in (("learning_curve", "learning curve"), ("q_values", "Q-values")):
        if key in summary.get("paths", {}):
            out.print(f"  {label:<15} {summary['paths'][key]}")
    exact_flag = " --exact" if exact is not None else ""
    out.print(f"Next: qlearn eval {summary['run_dir']}{exact_flag}   |   qlearn train --help")
