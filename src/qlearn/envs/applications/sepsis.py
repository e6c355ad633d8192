"""``icu-sepsis``: the sepsis-treatment MDP of Choudhary, Gupta & Thomas 2024 (ICU-Sepsis, a
benchmark MDP built from MIMIC-III records), loaded from the ``icu-sepsis`` package's shipped
dynamics (``pip install "qlearn[apps]"``).

716 states: 713 clusters of a patient's physiology, then death (713), survival (714) and an
absorbing end state (715), all three terminal; 25 actions: the IV fluid and vasopressor doses,
five levels each, flattened as the package flattens its two action dimensions, action
a = (a // 5, a % 5) (the package does not say which dimension is which drug). The reward is 1 on reaching
survival, else 0, and γ = 1, so a policy's value is its probability of survival. The package
marks some actions inadmissible in some states and by default (its ``mean`` strategy) lets
them act with the dynamics it ships for them; so does this env: every action is allowed.

Baselines: ``random`` (uniform over the 25 actions) and ``expert`` (the clinicians' policy the
package ships, a distribution over actions per state). The paper's values: random 0.78, expert
0.78, optimal 0.88; here 0.7801, 0.7818 and 0.8751 (``tests/envs/applications/test_sepsis.py``).

Only the package's data files are read (``dynamics.npz``); its Python module, which needs the
legacy ``gym``, is not imported.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

from qlearn.envs.applications.base import ApplicationEnv
from qlearn.envs.tabular import TabularMDP
from qlearn.errors import QLearnError, check_range

DEATH, SURVIVAL, END = 713, 714, 715


def sepsis_assets() -> Path:
    """The directory of the icu-sepsis package's data, or one sentence saying how to get it."""
    spec = importlib.util.find_spec("icu_sepsis")
    if spec is None or not spec.submodule_search_locations:
        raise QLearnError("env 'icu-sepsis' needs the icu-sepsis package's data: pip install \"qlearn[apps]\".")
    path = Path(list(spec.submodule_search_locations)[0]) / "envs" / "assets"
    if not (path / "dynamics.npz").is_file():
        raise QLearnError(f"the icu-sepsis package at {path.parent.parent} has no envs/assets/dynamics.npz; "
                          "reinstall it: pip install --force-reinstall icu-sepsis.")
    return path


class ICUSepsis(ApplicationEnv):
    """ICU-Sepsis (the module docstring has the model)."""

    action_names = tuple(f"doses ({a // 5},{a % 5})" for a in range(25))

    def __init__(self, time_limit: int | None = None):
        if time_limit is not None:
            time_limit = int(check_range("time_limit", time_limit, 1, None, integer=True))
        with np.load(sepsis_assets() / "dynamics.npz", allow_pickle=False) as data:
            P, R, start = data["tx_mat"], data["r_mat"], data["d_0"]
            self.expert_policy = np.asarray(data["expert_policy"], np.float64)
            self.sofa_scores = np.asarray(data["sofa_scores"], np.float64)
        terminal = np.zeros(P.shape[0], bool)
        terminal[[DEATH, SURVIVAL, END]] = True
        self.state_names = tuple(str(s) for s in range(DEATH)) + ("death", "survival", "end")
        mdp = TabularMDP(P, R, terminal=terminal, initial=start / start.sum(), time_limit=time_limit,
                         name="icu-sepsis")
        super().__init__(mdp, "icu-sepsis", {"time_limit": time_limit}, 1.0)

    def baselines(self) -> dict[str, np.ndarray]:
        expert = self.expert_policy / np.maximum(self.expert_policy.sum(1, keepdims=True), 1e-300)
        expert[self.expert_policy.sum(1) == 0] = 1.0 / self.num_actions  # terminal rows: any
        return {"random": np.full((self.num_states, self.num_actions), 1.0 / self.num_actions), "expert": expert}
