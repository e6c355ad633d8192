"""``qlearn plot DIR``: redraw a run's learning curve and (grid worlds) Q-value plot."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from qlearn.cli.output import Output, simple_parser
from qlearn.cli.results import draw_plots, load_run
from qlearn.planning.compare import exact_values


def cmd_plot(argv: list[str]) -> int:
    from qlearn.io.rundir import RunDir

    p = simple_parser("qlearn plot", "Redraw a run's plots: learning_curve.png and (grid worlds) q_values.png.")
    p.add_argument("dir", metavar="DIR", help="run directory written by qlearn train")
    args = p.parse_args(argv)
    out = Output(json_mode=args.json)
    run = load_run(args.dir)
    rundir = RunDir(args.dir)
    config = rundir.read_config() if rundir.config_path.is_file() else {}
    env = getattr(run, "env", None)
    env_name = config.get("env") or getattr(env, "name", "env")
    algo = getattr(run, "algo", config.get("algo", "agent"))
    solution = None
    mdp = getattr(run, "mdp", None)
    if mdp is not None:  # the same optimum (and horizon) as qlearn train compared against
        solution = exact_values(mdp, np.asarray(run.greedy_policy()), float(run.config["gamma"]))["solution"]
    paths = draw_plots(Path(args.dir), run, env=env, env_name=env_name, algo=algo, solution=solution)
    for key, path in paths.items():
        out.print(f"{key.replace('_', ' ')}: {path}")
    out.result({"run_dir": args.dir, "paths": paths})
    return 0
