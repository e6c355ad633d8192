"""An algorithm from a separately installed package: its entry point in the group
``qlearn.algorithms`` adds it to ``qlearn.train``, ``qlearn list`` and ``qlearn train --algo``;
a plugin that fails to load is one warning, and a name taken twice is one sentence."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import qlearn as ql
from qlearn.agents import registry

DOC = Path(__file__).parents[2] / "docs" / "extending.md"


def _install(site: Path, package: str, dist: str, code: str, entry: str) -> None:
    """``package`` on ``site`` as pip leaves an installed distribution: the module and its
    ``.dist-info`` with the entry point ``entry`` (``name = value``)."""
    (site / package).mkdir(parents=True)
    (site / package / "__init__.py").write_text(code)
    info = site / f"{dist}-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[{registry.ENTRY_POINT_GROUP}]\n{entry}\n")


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    site = tmp_path_factory.mktemp("site")
    code = re.search(r"```python\n(.*?)```", DOC.read_text(), re.S).group(1)  # the documented learner
    _install(site, "my_q_plugin", "my_q_plugin", code, "my-q = my_q_plugin")
    _install(site, "broken_plugin", "broken_plugin", "raise RuntimeError('no luck')\n", "broken = broken_plugin")
    return site


def _qlearn(site: Path, cwd: Path, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, "-m", "qlearn", *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=300)


@pytest.mark.heavy
def test_an_installed_package_adds_an_algorithm_to_the_cli(site, tmp_path):
    listing = _qlearn(site, tmp_path, "list")
    assert listing.returncode == 0, listing.stderr
    assert re.search(r"^\s*my-q\s", listing.stdout, re.M), listing.stdout
    # the broken plugin is one warning line naming it; everything else still works
    warned = [line for line in listing.stderr.splitlines() if "warning" in line]
    assert len(warned) == 1 and "'broken'" in warned[0] and "no luck" in warned[0]

    r = _qlearn(site, tmp_path, "train", "--algo", "my-q", "--episodes", "300", "--seeds", "2", "--seed", "4",
                "--no-plots", "--json", "--out", "run")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["algo"] == "my-q" and summary["optimal_value"] == pytest.approx(0.81)
    # the plugin is Q-learning: the same seeds give the built-in learner's greedy values
    builtin = ql.train("gridworld", algo="q-learning", episodes=300, seeds=2, seed=4)
    assert summary["greedy_value"] == pytest.approx(builtin.evaluate(exact=True).tolist())


def test_a_name_registered_twice_is_one_sentence():
    entry = registry.get_algo("q-learning")
    with pytest.raises(ql.QLearnError, match="algorithm name 'q-learning' is already registered"):
        registry.register_algo("q-learning", int, "another", entry.family, int)
    registry.register_algo("q-learning", entry.config_cls, entry.description, entry.family, entry.learner)  # again: fine
    assert registry.get_algo("q-learning") == entry
