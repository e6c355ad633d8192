"""Run directories written before ``train/`` became one subpackage per family still resume.

``fixtures/premove`` holds, for each family (tabular Q-learning, SMDP-Q over options, Minimax-Q
on a matrix game, DQN on gymnax CartPole, VDN on the two-step game), the run directory that
``qlearn train ... --out DIR`` left after a Ctrl-C at the end of chunk 1, written at commit
2fbb21e by ``fixtures/make_premove_rundirs.py``, and ``expected.npz``: the final checkpoint
arrays of the same runs uninterrupted. ``config.json`` there names the trainer by its old
module path (``qlearn.train.tabular.trainer:TabularTrainer``), which no longer exists: ``--resume``
finds the trainer through the family the checkpoint records.

Resumed, every run must end with the uninterrupted run's arrays, and with those of the same
command run afresh by today's code, bit for bit on one machine. Against the fixture's own
numbers floats get a relative 1e-5 (XLA's CPU code differs between processors in the last
bits; tests/deep/test_checkpoint_compat.py), integers none."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from qlearn.io.checkpoint import load_checkpoint

FIXTURES = Path(__file__).parent / "fixtures" / "premove"
NAMES = ["tabular", "smdp", "games", "deep", "marl"]
CROSS_MACHINE = dict(rtol=1e-5, atol=1e-6)


@pytest.fixture(scope="module")
def expected():
    with np.load(FIXTURES / "expected.npz") as data:
        return {k: data[k] for k in data.files}


def _command(name: str) -> list[str]:
    """The fixture's own ``qlearn train`` arguments, from its config.json (without --out)."""
    argv = json.loads((FIXTURES / name / "config.json").read_text())["command"].split()[2:]
    return argv[:argv.index("--out")]


@pytest.mark.parametrize("name", NAMES)
def test_a_premove_run_directory_resumes_to_the_uninterrupted_run(name, expected, cli, monkeypatch):
    old = json.loads((FIXTURES / name / "config.json").read_text())["trainer"]
    assert old.startswith("qlearn.train.") and old.count(".") == 2  # a flat module of the old layout
    shutil.copytree(FIXTURES / name, name)
    before = json.loads(Path(name, "checkpoint.json").read_text())["meta"]["step"]
    r = cli("train", "--resume", name, "--quiet", "--json", "--no-plots")
    assert r.code == 0, r.err
    assert r.json()["resumed_from_step"] == before > 0
    _, resumed = load_checkpoint(name)
    mine = {k[len(name) + 1:]: v for k, v in expected.items() if k.startswith(f"{name}/")}
    assert resumed.keys() == mine.keys()
    for key, want in mine.items():
        if np.issubdtype(want.dtype, np.floating):
            np.testing.assert_allclose(resumed[key], want, **CROSS_MACHINE, err_msg=key)
        else:
            np.testing.assert_array_equal(resumed[key], want, err_msg=key)

    # today's code, the same command uninterrupted: the resumed run equals it bit for bit
    from qlearn.train.tabular import trainer as tabular_trainer

    monkeypatch.setattr(tabular_trainer, "CHUNK_SEED_STEPS", 0)  # the fixtures' chunks of 10,000 steps
    assert cli("train", *_command(name), "--out", "fresh").code == 0
    _, fresh = load_checkpoint("fresh")
    assert fresh.keys() == resumed.keys()
    for key in fresh:
        np.testing.assert_array_equal(resumed[key], fresh[key], err_msg=key)
