"""Ctrl-C checkpoints between chunks; --resume ends bit-identical to an uninterrupted run; a crash
(or kill -9) in the middle of a checkpoint write leaves the previous checkpoint loadable."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

import qlearn as ql
from qlearn.io.checkpoint import load_checkpoint

# 3 chunks of 10,000 steps for each of 2 seeds (chunks of the minimum length, see the fixture).
BUDGET = ("--steps", "30000", "--seeds", "2", "--seed", "7", "--epsilon", "linear:1,0.05,0.5", "--quiet", "--no-plots")


@pytest.fixture(autouse=True)
def _short_chunks(monkeypatch):
    """Chunks of 10,000 steps per seed (the minimum) instead of ~1M seed-steps, so that small
    runs have several chunk boundaries to interrupt at."""
    from qlearn.train.tabular import trainer as tabular

    monkeypatch.setattr(tabular, "CHUNK_SEED_STEPS", 0)


def interrupt_after_chunk(monkeypatch, chunk: int) -> None:
    """Deliver a real SIGINT to this process right after ``chunk`` (as a user's Ctrl-C would)."""
    from qlearn.cli.progress import Progress

    def update(self, trainer, record):
        if record["chunk"] == chunk:
            os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(Progress, "update", update)


def test_interrupt_then_resume_is_bit_identical(cli, monkeypatch):
    assert cli("train", *BUDGET, "--out", "whole").code == 0

    with monkeypatch.context() as patch:
        interrupt_after_chunk(patch, 1)
        r = cli("train", *BUDGET, "--out", "parts", "--checkpoint-every", "3600")
    assert r.code == 130
    assert "interrupted at step 10000" in r.err and "qlearn train --resume parts" in r.err
    assert ql.load("parts").steps == 10000  # the Ctrl-C checkpoint, loadable as a Run
    assert not Path("parts/summary.json").exists()

    r = cli("train", "--resume", "parts", "--quiet", "--json")
    assert r.code == 0, r.err
    assert r.json()["resumed_from_step"] == 10000

    whole, parts = ql.load("whole"), ql.load("parts")
    assert parts.steps == whole.steps == 30000
    np.testing.assert_array_equal(parts.q, whole.q)
    np.testing.assert_array_equal(parts.episode_returns, whole.episode_returns)
    np.testing.assert_array_equal(parts.episode_lengths, whole.episode_lengths)
    _, a = load_checkpoint("whole")
    _, b = load_checkpoint("parts")
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)

    def lines(d):
        return [json.loads(x) for x in Path(d, "metrics.jsonl").read_text().splitlines()]

    def strip(rec):  # timings differ between runs; everything else must not
        return {k: v for k, v in rec.items() if k not in ("seconds", "sps", "wall_seconds")}

    assert [strip(x) for x in lines("parts")] == [strip(x) for x in lines("whole")]
    summary = {k: v for k, v in json.loads(Path("parts/summary.json").read_text()).items()}
    expected = json.loads(Path("whole/summary.json").read_text())
    for key in ("final_return", "greedy_value", "optimal_value", "episodes"):
        assert summary[key] == expected[key], key



# DQN: 2 chunks of 10,000 steps (the deep trainer's chunk size), a tiny network, few gradient steps
DQN_BUDGET = ("CartPole-v1", "--algo", "dqn", "--steps", "20000", "--seed", "3", "--net-arch", "16",
              "--train-freq", "64", "--gradient-steps", "2", "--buffer-size", "5000", "--quiet", "--no-plots")


def test_dqn_interrupt_then_resume_is_bit_identical(cli, monkeypatch):
    """The deep path through the CLI: Ctrl-C after chunk 1 (a trainer checkpoint: params, optimizer,
    target, replay buffer, env state, RNG), --resume, and the final run's parameters and episodes
    equal the uninterrupted run's bit for bit."""
    assert cli("train", *DQN_BUDGET, "--out", "whole").code == 0
    with monkeypatch.context() as patch:
        interrupt_after_chunk(patch, 1)
        r = cli("train", *DQN_BUDGET, "--out", "parts", "--checkpoint-every", "3600")
    assert r.code == 130 and "interrupted at step 10000" in r.err
    r = cli("train", "--resume", "parts", "--quiet", "--json")
    assert r.code == 0, r.err
    assert r.json()["resumed_from_step"] == 10000
    _, a = load_checkpoint("whole")
    _, b = load_checkpoint("parts")
    assert a.keys() == b.keys() and len(a) > 3
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    chunks = [json.loads(x) for x in Path("parts/metrics.jsonl").read_text().splitlines()]
    assert [c["chunk"] for c in chunks if c["type"] == "chunk"] == [1, 2]

def test_resume_of_a_finished_run_changes_nothing(cli):
    assert cli("train", "--episodes", "20", "--seeds", "1", "--quiet", "--no-plots", "--out", "done").code == 0
    before = ql.load("done")
    r = cli("train", "--resume", "done", "--quiet", "--no-plots", "--json")
    assert r.code == 0, r.err
    np.testing.assert_array_equal(ql.load("done").q, before.q)


@pytest.mark.heavy
def test_sigint_to_a_real_process(tmp_path):
    """A subprocess gets Ctrl-C (SIGINT) mid-run: it checkpoints, says how to resume, exits 130."""
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "qlearn", "train", "--steps", "100000000", "--seeds", "1", "--quiet",
         "--no-plots", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    deadline = time.monotonic() + 120
    metrics = out / "metrics.jsonl"
    while time.monotonic() < deadline and not (metrics.is_file() and metrics.read_text().strip()):
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "resume with: qlearn train --resume" in err and "Traceback" not in err
    run = ql.load(out)
    assert 0 < run.steps < 100_000_000


CRASHING_WRITER = textwrap.dedent(
    """
    import os, sys, time
    import numpy as np
    from qlearn.io import checkpoint

    directory, stage = sys.argv[1], sys.argv[2]
    checkpoint.save_checkpoint(directory, {"step": 1}, {"q": np.zeros((4, 2))})

    def announce_and_hang():
        open(os.path.join(directory, "WRITING"), "w").close()
        time.sleep(60)  # killed here

    if stage == "arrays":  # mid-way through the npz
        real = np.savez
        def savez(f, **arrays):
            f.write(b"PK\\x03\\x04 partial")
            f.flush()
            announce_and_hang()
        np.savez = savez
    else:  # the npz is in place, the JSON that commits it is half written
        real_write_text = checkpoint.atomic_write_text
        def write_text(path, text):
            with open(str(path) + ".partial", "w") as f:
                f.write(text[: len(text) // 2])
            announce_and_hang()
        checkpoint.atomic_write_text = write_text
    checkpoint.save_checkpoint(directory, {"step": 2}, {"q": np.ones((4, 2))})
    """
)


@pytest.mark.heavy
def test_kill_9_during_a_checkpoint_write_keeps_the_previous_one(tmp_path):
    for stage in ("arrays", "json"):
        directory = tmp_path / stage
        proc = subprocess.Popen([sys.executable, "-c", CRASHING_WRITER, str(directory), stage])
        deadline = time.monotonic() + 120
        while not (directory / "WRITING").exists() and time.monotonic() < deadline:
            time.sleep(0.02)
        assert (directory / "WRITING").exists(), "the writer never reached the write"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        assert proc.returncode == -signal.SIGKILL
        meta, arrays = load_checkpoint(directory)
        assert meta["step"] == 1, stage
        np.testing.assert_array_equal(arrays["q"], np.zeros((4, 2)))
