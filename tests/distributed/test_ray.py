"""Ape-X on a local 2-CPU Ray: a killed actor is replaced, a killed replay actor comes back from
its snapshot, a checkpoint resumes, a cluster that does not answer is an error in bounded time.

They start worker processes and take about 5 minutes on two cores, so they run in their own job
and only when asked, whether or not Ray is installed (docs/design.md):
``pip install ".[test,distributed]" && QLEARN_TEST_RAY=1 python -m pytest -q tests/distributed``
(add ``-m slow`` for the learning check)."""

import os
import time

import numpy as np
import pytest

if not os.environ.get("QLEARN_TEST_RAY"):
    pytest.skip("the Ray tests run in their own job: QLEARN_TEST_RAY=1 pytest tests/distributed",
                allow_module_level=True)
ray = pytest.importorskip("ray")

import qlearn as ql  # noqa: E402
from qlearn.distributed.trainer import ApexTrainer  # noqa: E402
from qlearn.errors import QLearnError  # noqa: E402

TINY = dict(actors=2, rollout_length=25, learning_starts=300, batch_size=32, gradient_steps=4, train_freq=64,
            buffer_size=5_000, net_arch=(32, 32), chunk_steps=500, task_timeout=60)


def test_unreachable_address_fails_fast():
    if ray.is_initialized():
        pytest.skip("needs a process without a Ray connection")
    start = time.monotonic()
    with pytest.raises(QLearnError, match="no Ray cluster answers at 127.0.0.1:9"):
        ql.train("CartPole-v1", algo="apex-dqn", steps=100, address="127.0.0.1:9")
    with pytest.raises(QLearnError, match="address must be"):
        ql.train("CartPole-v1", algo="apex-dqn", steps=100, address="head-without-port")
    assert time.monotonic() - start < 15


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_killed_actor_is_replaced_and_replay_restarts_from_snapshot(local_ray):
    seen = {}

    def faults(trainer, metrics):
        if metrics["chunk"] == 1:
            ray.kill(trainer._actors[0])  # no restart: the trainer must replace it
        elif metrics["chunk"] == 2:
            seen["before"] = ray.get(trainer.replay.info.remote())
            ray.kill(trainer.replay, no_restart=False)  # Ray restarts it; it reloads its snapshot
        elif metrics["chunk"] == 3:
            seen["after"] = ray.get(trainer.replay.info.remote())

    trainer = ApexTrainer("CartPole-v1", steps=2_000, snapshot_interval=400, callback=faults, **TINY)
    run = trainer.run()
    assert trainer.replaced == 1 and run.apex["actors_replaced"] == 1
    assert trainer.step >= 2_000 and run.num_episodes[0] > 10
    # every round the collected steps allow was trained: (steps − learning_starts) // train_freq
    assert trainer.rounds == (trainer.step - 300) // 64
    # the restarted replay actor began from its last snapshot (a multiple of ≥ 400 items)
    restored = seen["after"]["restored_from"]
    assert restored is not None and 400 <= restored <= seen["before"]["added"]
    assert run.metrics[0]["actors_replaced"] == 0 and run.metrics[-1]["actors_replaced"] == 1


def test_resume_from_checkpoint(local_ray, tmp_path):
    first = ApexTrainer("CartPole-v1", steps=1_500, callback=lambda t, m: False, **TINY)
    first.run()  # stops after its first chunk
    first.checkpoint(tmp_path / "ckpt")
    params = first.result().params
    again = ApexTrainer.restore(tmp_path / "ckpt")
    assert again.step == first.step and again.rounds == first.rounds and not again.done
    for a, b in zip(ray_free_leaves(params), ray_free_leaves(again.result().params)):
        np.testing.assert_array_equal(a, b)
    sizes = []
    run = again.run(lambda t, m: sizes.append(ray.get(t.replay.info.remote())["size"]))
    assert again.step >= 1_500 and again.rounds == (again.step - 300) // 64 > first.rounds
    assert sizes[0] > first.step - 100  # the buffer came back (it is not refilled from zero)
    run.save(tmp_path / "run")
    loaded = ql.load(tmp_path / "run")
    assert loaded.kind == "distributed" and loaded.apex["algo"] == "apex-dqn"
    obs = np.zeros((3, 4), np.float32)
    np.testing.assert_array_equal(loaded.predict(obs), run.predict(obs))


def ray_free_leaves(params):
    import jax

    return jax.tree.leaves(params)


def test_unschedulable_actors_error_in_bounded_time(local_ray):
    start = time.monotonic()
    with pytest.raises(QLearnError, match="no actor has reported for 5 s"):
        ApexTrainer("CartPole-v1", steps=1_000, actors=1, actor_cpus=64, task_timeout=5).run()
    assert time.monotonic() - start < 20


@pytest.mark.slow
def test_learns_cartpole_on_two_cpus(local_ray):
    run = ql.train("CartPole-v1", algo="apex-dqn", actors=2, steps=20_000, seed=0)
    returns = run.evaluate_episodes(10)
    assert returns.shape == (1, 10) and returns.mean() >= 195, returns


def test_killed_cli_run_resumes(local_ray, tmp_path):
    """``qlearn train --algo apex-dqn`` killed (SIGKILL, after its first checkpoint) resumes
    with ``--resume`` from that checkpoint and completes."""
    import json
    import os
    import signal
    import subprocess
    import sys

    from qlearn.cli import main

    out = tmp_path / "run"
    script = ("import sys, qlearn.distributed.trainer as t; t.DEFAULT_CHUNK_STEPS = 500; from qlearn.cli import main; "
              f"sys.exit(main({['train', 'CartPole-v1', '--algo', 'apex-dqn', '--actors', '1', '--steps', '6000', '--out', str(out), '--checkpoint-every', '0', '--no-plots', '--learning-starts', '300', '--train-freq', '64', '--gradient-steps', '4', '--net-arch', '32,32']!r}))")
    proc = subprocess.Popen([sys.executable, "-c", script], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and proc.poll() is None:
            meta = out / "checkpoint.json"
            if meta.is_file() and json.loads(meta.read_text()).get("meta", {}).get("step", 0) >= 500:
                break
            time.sleep(0.05)  # a chunk takes a fraction of a second on a quiet machine
        assert proc.poll() is None, "the run ended before it could be killed"
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the run and the local Ray it started
        proc.wait()
    saved = json.loads((out / "checkpoint.json").read_text())["meta"]
    assert saved["kind"] == "distributed" and saved["content"] == "trainer" and 500 <= saved["step"] < 6000
    assert main(["train", "--resume", str(out), "--no-plots", "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "complete" and summary["resumed_from_step"] == saved["step"]
    assert ql.load(out).steps >= 6000
    assert main(["eval", str(out), "--episodes", "3", "--json"]) == 0  # the saved run evaluates as a deep one


def test_an_apex_run_meets_the_run_contract(local_ray, tmp_path):
    """The contract every family's run meets (tests/train/test_contract.py), on an Ape-X run."""
    from run_contract import check_run_contract

    run = ql.train("CartPole-v1", algo="apex-dqn", steps=600, seed=1, **TINY)
    check_run_contract(run, "apex-dqn", tmp_path)
