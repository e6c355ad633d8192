"""``qlearn solve [ENV]``: V*, Q* and an optimal policy of a finite environment (value iteration)."""

from __future__ import annotations

from typing import Any

import numpy as np

from qlearn.cli.flags import DEFAULT_ENV, build_env, is_finite, layout_of
from qlearn.cli.output import Output, simple_parser
from qlearn.errors import QLearnError
from qlearn.planning.compare import first_step


def cmd_solve(argv: list[str]) -> int:
    import qlearn as ql
    from qlearn.errors import check_range
    from qlearn.viz.text import render_policy, render_policy_table, render_q_table, render_values

    p = simple_parser("qlearn solve", "Solve a finite environment exactly (value iteration): V*, Q*, π*.")
    p.add_argument("env", nargs="?", default=DEFAULT_ENV, metavar="ENV", help=f"environment (default: {DEFAULT_ENV})")
    p.add_argument("--gamma", type=float, default=0.9, metavar="X", help="discount factor in [0, 1] (default: 0.9)")
    p.add_argument("--grid", default=None, metavar="GRID|FILE", help="your own grid world (as for qlearn train)")
    p.add_argument("--start", default=None, metavar="ROW,COL", help="start cell of a grid world")
    p.add_argument("--walls", default=None, metavar="R,C;R,C", help="wall cells of a grid world")
    p.add_argument("--env-arg", action="append", default=[], metavar="KEY=VALUE", help="keyword argument for the environment")
    p.add_argument("--plot", default=None, metavar="PNG", help="also draw V* and π* to this PNG (grid worlds)")
    args = p.parse_args(argv)
    out = Output(json_mode=args.json)
    check_range("--gamma", args.gamma, 0.0, 1.0)
    env, env_name = build_env(args)
    if not is_finite(env):
        raise QLearnError(f"'{env_name}' is not a finite environment, so it has no exact solution here.")
    mdp = env.to_mdp()
    solution = ql.solve(mdp, gamma=args.gamma)
    v = np.asarray(solution.v, dtype=float)
    q = np.asarray(solution.q, dtype=float)
    policy = np.asarray(solution.policy)
    start_value = float(solution.value)
    layout = layout_of(env)
    out.print(f"{env_name}: {mdp.num_states} states, {mdp.num_actions} actions, γ = {args.gamma:g}")
    out.print(f"Optimal value from the start: {start_value:.6f}")
    out.print("")
    if layout is not None:
        out.print(render_values(layout, v, title="V* (optimal state values):"))
        out.print("")
        out.print(render_policy(layout, policy, title="An optimal policy π*:", arrows=getattr(env, "action_arrows", None)))
    elif mdp.num_states <= 200:
        out.print("An optimal policy π* (state: action):")
        out.print(render_policy_table(first_step(policy), action_names=getattr(env, "action_names", None)))
    else:
        out.print(f"(π* has {mdp.num_states} states; see --json.)")
    if mdp.num_states <= 64:
        out.print("")
        out.print(render_q_table(q, layout=layout, action_names=getattr(env, "action_names", None),
                                 title="Q* (optimal action values; * = best):"))
    else:
        out.print(f"(Q* has {mdp.num_states} x {mdp.num_actions} entries; see --json.)")
    result: dict[str, Any] = {"env": env_name, "gamma": args.gamma, "num_states": mdp.num_states,
                              "num_actions": mdp.num_actions, "optimal_value": start_value,
                              "v": v.tolist(), "q": q.tolist(), "policy": policy.tolist()}
    if args.plot and layout is not None:
        from qlearn.viz.plots import plot_q_values

        path = plot_q_values(layout, q, args.plot, title=f"{env_name}: V* and an optimal policy (γ = {args.gamma:g})")
        result["plot"] = str(path)
        out.print(f"\nPlot written to {path}")
    out.result(result)
    return 0
