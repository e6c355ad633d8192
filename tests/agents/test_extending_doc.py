"""docs/extending.md's example learner runs as written and is Q-learning, bit for bit."""

import re
from pathlib import Path

import numpy as np

import qlearn as ql
from qlearn.agents import registry


def test_the_documented_learner_is_q_learning_bit_for_bit():
    text = (Path(__file__).parents[2] / "docs" / "extending.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    try:
        exec(compile(code, "docs/extending.md", "exec"), {})
        mine = ql.train("frozenlake-4x4", algo="my-q", episodes=200, seeds=3, seed=4, alpha="poly:0.8")
    finally:
        registry._ALGOS.pop("my-q", None)
    builtin = ql.train("frozenlake-4x4", algo="q-learning", episodes=200, seeds=3, seed=4, alpha="poly:0.8")
    np.testing.assert_array_equal(mine.q, builtin.q)
    assert np.any(mine.q != 0)
