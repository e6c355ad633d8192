"""TD3 and DDPG on gymnax Pendulum-v1 with the RL Zoo's settings (slow: ``pytest -m slow``).

The zoo reports −151.9 ± 90.2 (TD3) and −152.1 ± 94.3 (DDPG) at 20k env steps; its settings are
qlearn's defaults for both (docs/algorithms/td3.md). Target from issue 10: the greedy mean over
20 episodes at the zoo's level in at least 8 of 10 seeds; "at the level" is ≥ −242, the zoo's
mean minus one of its standard deviations. One jitted program trains the 10 seeds; on the
project's 2-core machine each algorithm takes 20–30 minutes (``benchmarks/pendulum_continuous.py``
is the same run with its numbers written out; docs/reproductions.md has them).
"""

import pytest

import qlearn as ql

pytestmark = pytest.mark.slow
ZOO_LEVEL = -152.0 - 90.0


@pytest.mark.parametrize("algo", ["td3", "ddpg"])
def test_pendulum_zoo_settings_reach_the_zoo_level_in_8_of_10_seeds(algo):
    run = ql.train("Pendulum-v1", algo=algo, steps=20_000, seeds=10, seed=0)
    greedy = ql.evaluate(run, episodes=20)
    assert (greedy >= ZOO_LEVEL).sum() >= 8, greedy
