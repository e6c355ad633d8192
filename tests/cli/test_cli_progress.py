"""The progress line: what it shows between chunks, and that it stays off stdout."""

from qlearn.cli.progress import Progress, _si


def test_si_numbers_fit_a_narrow_terminal():
    assert [_si(x) for x in (999, 1500, 2_480_000, 3e9)] == ["999", "1.5k", "2.48M", "3G"]


def test_progress_shows_steps_episodes_return_and_rate_on_stderr(capsys):
    progress = Progress(budget={"steps": 30_000, "episodes": None}, seeds=2, enabled=True, label="q-learning")
    with progress:
        # the metrics schema: "episodes" is the running count per seed, in every family
        progress.update(None, {"step": 10_000, "episodes": 2500.0, "chunk_episodes": 5000, "return_mean": 0.5})
        progress._first_step = (progress._first_step[0], progress._first_step[1] - 1.0)  # one second ago
        progress.update(None, {"step": 30_000, "episodes": 7400.0, "chunk_episodes": 9800, "return_mean": 0.97})
    captured = capsys.readouterr()
    assert captured.out == ""
    line = captured.err.strip().splitlines()[-1]
    assert "q-learning" in line and "100%" in line
    assert "30k steps" in line and "7.4k ep" in line and "return 0.97" in line
    assert "steps/s" in line  # (30,000 - 10,000) steps x 2 seeds in about a second: ~40k steps/s


def test_disabled_progress_prints_nothing(capsys):
    progress = Progress(budget={"steps": 10, "episodes": None}, seeds=1, enabled=False, label="x")
    with progress:
        progress.update(None, {"step": 10})
    assert capsys.readouterr() == ("", "")


def test_the_progress_of_a_real_deep_run_counts_episodes_per_seed(capsys):
    """The bar shows what a deep trainer's metrics say: episodes finished per seed so far (the
    deep trainer counted them per chunk over all seeds, which the bar had to guess)."""
    from qlearn.train.deep.trainer import DeepTrainer

    trainer = DeepTrainer("CartPole-v1", "dqn", steps=400, seeds=2, chunk_steps=200, net_arch=(8,), batch_size=8,
                          learning_starts=50)
    progress = Progress(budget={"steps": 400, "episodes": None}, seeds=2, enabled=True, label="dqn")
    with progress:
        records = [trainer.run_chunk(), trainer.run_chunk()]
        for r in records:
            progress.update(trainer, r)
    counts = trainer.episode_arrays()[2]
    assert records[-1]["episodes"] == counts.mean()
    assert records[0]["chunk_episodes"] + records[1]["chunk_episodes"] == counts.sum()
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert f"{counts.mean():.0f} ep" in line and "400 steps" in line
