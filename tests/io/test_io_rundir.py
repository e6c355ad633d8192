"""The run directory: files, refusals, version checks and the between-chunk recorder."""

import errno
import json

import numpy as np
import pytest

from qlearn.errors import QLearnError
from qlearn.io.logging import MetricsLog, read_metrics
from qlearn.io.rundir import (
    Recorder,
    RunDir,
    default_run_dir,
    os_error_sentence,
    restore_trainer,
)


def test_default_run_dir_is_unique_and_safe(tmp_path):
    first = default_run_dir("gymnasium:FrozenLake-v1", "q-learning", tmp_path)
    assert first.parent == tmp_path and first.name.startswith("gymnasium-FrozenLake-v1-q-learning-")
    first.mkdir()
    second = default_run_dir("gymnasium:FrozenLake-v1", "q-learning", tmp_path)
    assert second != first and second.name.startswith(first.name)


def test_create_refuses_an_existing_run_and_files(tmp_path):
    rd = RunDir.create(tmp_path / "run")
    rd.write_config({"algo": "q-learning"})
    with pytest.raises(QLearnError, match="already holds a run; continue it with --resume"):
        RunDir.create(tmp_path / "run")
    (tmp_path / "file").write_text("x")
    with pytest.raises(QLearnError, match="is a file, not a directory"):
        RunDir.create(tmp_path / "file")
    with pytest.raises(QLearnError, match="cannot write the run directory"):
        RunDir.create(tmp_path / "file" / "sub")  # a file where a directory should be
    with pytest.raises(QLearnError, match="cannot write the run directory '/proc/"):
        RunDir.create("/proc/qlearn-test/run")  # not writable, even for root


def test_config_round_trip_and_version_checks(tmp_path):
    rd = RunDir.create(tmp_path / "run")
    rd.write_config({"algo": "sarsa", "hyperparameters": {"alpha": np.float32(0.5)}})
    config = RunDir.open(rd.path).read_config()
    assert config["algo"] == "sarsa" and config["hyperparameters"] == {"alpha": 0.5}
    assert config["format"] == "qlearn-run" and config["format_version"] == 1 and "qlearn_version" in config
    rd.config_path.write_text(json.dumps({**config, "format_version": 99}))
    with pytest.raises(QLearnError, match="format version 99; this qlearn reads version 1"):
        rd.read_config()
    rd.config_path.write_text(json.dumps(config)[:20])
    with pytest.raises(QLearnError, match="truncated or not valid JSON"):
        rd.read_config()
    with pytest.raises(QLearnError, match="does not exist"):
        RunDir.open(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(QLearnError, match="not a qlearn run directory"):
        RunDir.open(tmp_path / "empty")


def test_disk_full_is_one_sentence(tmp_path, monkeypatch):
    rd = RunDir.create(tmp_path / "run")

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr("os.replace", full)
    with pytest.raises(QLearnError, match=r"cannot write '.*config.json': No space left on device\."):
        rd.write_config({"algo": "q-learning"})
    assert not list(rd.path.iterdir())  # no temp file left behind
    assert str(os_error_sentence("write", "x", OSError(errno.EROFS, "Read-only file system"))) == (
        "cannot write 'x': Read-only file system."
    )


class FakeTrainer:
    def __init__(self):
        self.step = 0
        self.done = False
        self.saved = []

    def checkpoint(self, directory):
        self.saved.append(self.step)


def test_recorder_logs_checkpoints_at_intervals_and_stops(tmp_path):
    rd = RunDir.create(tmp_path / "run")
    log = MetricsLog(rd.metrics_path)
    seen = []
    recorder = Recorder(rd, log, checkpoint_every=0, on_first_chunk=seen.append)
    trainer = FakeTrainer()
    for step in (10, 20):
        trainer.step = step
        assert recorder(trainer, {"mean_return": np.array([1.0, 3.0]), "episodes": 4.0}) is True
    assert seen == [trainer]  # once
    assert trainer.saved == [10, 20]  # every chunk with checkpoint_every=0
    recorder.request_stop()
    trainer.step = 30
    assert recorder(trainer, {}) is False
    assert trainer.saved == [10, 20, 30] and recorder.checkpoint_step == 30
    assert not recorder.budget_spent  # stopped early: the CLI reports an interruption, even if the
    trainer.done = True  # trainer then counts the stop as "done" (the deep trainer does)
    assert not recorder.budget_spent
    log.close()
    records = read_metrics(rd.metrics_path)
    assert [(r["chunk"], r["step"]) for r in records] == [(1, 10), (2, 20), (3, 30)]
    assert records[0]["mean_return"] == 2.0  # per-seed arrays are averaged
    rd.truncate_metrics(20)
    assert [r["step"] for r in read_metrics(rd.metrics_path)] == [10, 20]

    lazy = Recorder(rd, MetricsLog(rd.metrics_path), checkpoint_every=3600)
    t2 = FakeTrainer()
    t2.step = 5
    lazy(t2, {})
    assert t2.saved == []  # interval not reached
    t2.done = True
    lazy.request_stop()
    lazy(t2, {})
    assert t2.saved == []  # a finished run is saved by run.save, not here


def test_restore_trainer_finds_the_trainer_through_the_checkpoints_family(tmp_path):
    """``--resume`` imports no module path from config.json: the checkpoint's kind names the
    family, and the family its trainer, so a trainer class may move without breaking old runs."""
    from qlearn.train.games.trainer import GameTrainer
    from qlearn.train.tabular.trainer import TabularTrainer

    for cls, env, algo in ((TabularTrainer, "gridworld", "q-learning"), (GameTrainer, "chicken", "iql")):
        t = cls(env, algo, steps=400, seeds=2, chunk_size=200)
        t.run_chunk()
        t.checkpoint(tmp_path / algo)
        back = restore_trainer(tmp_path / algo)
        assert type(back) is cls and back.step == t.step
        np.testing.assert_array_equal(back.q_tables(), t.q_tables())
    with pytest.raises(QLearnError, match="holds no checkpoint"):
        restore_trainer(tmp_path)
