"""The progress line: what it shows between chunks, and that it stays off stdout."""

from qlearn.cli.progress import Progress, _si


def test_si_numbers_fit_a_narrow_terminal():
    assert [_si(x) for x in (999, 1500, 2_480_000, 3e9)] == ["999", "1.5k", "2.48M", "3G"]


def test_progress_shows_steps_episodes_return_and_rate_on_stderr(capsys):
    progress = Progress(budget={"steps": 30_000, "episodes": None}, seeds=2, enabled=True, label="q-learning")
    with progress:
        # tabular chunk metrics: "episodes" is the running mean per seed
        progress.update(None, {"step": 10_000, "episodes": 2500.0, "chunk_episodes": 5000, "mean_return": 0.5})
        progress._first_step = (progress._first_step[0], progress._first_step[1] - 1.0)  # one second ago
        progress.update(None, {"step": 30_000, "episodes": 7400.0, "chunk_episodes": 9800, "mean_return": 0.97})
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


def test_deep_chunks_count_their_own_episodes(capsys):
    progress = Progress(budget={"steps": 2000, "episodes": None}, seeds=2, enabled=True, label="dqn")
    with progress:
        progress.update(None, {"step": 1000, "episodes": 30, "return_mean": 9.5})
        progress.update(None, {"step": 2000, "episodes": 10, "return_mean": 50.0})
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert "20 ep" in line and "return 50" in line  # (30 + 10) episodes over 2 seeds
