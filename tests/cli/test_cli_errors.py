"""Bad input and faults: exit status 2, one sentence on stderr starting 'error:', no traceback."""

import errno
import json
from pathlib import Path

import pytest

FAST = ("--episodes", "20", "--seeds", "1", "--quiet", "--no-plots")


def assert_one_sentence(r, *fragments):
    assert r.code == 2, (r.code, r.err)
    assert r.out == ""
    lines = r.err.strip().splitlines()
    assert len(lines) == 1, r.err
    assert lines[0].startswith("error: ") and "Traceback" not in r.err
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])


@pytest.mark.parametrize(
    "args, fragments",
    [
        (("train", "--algo", "q-learnin"), ("Unknown algorithm 'q-learnin'", "Did you mean 'q-learning'?")),
        (("train", "gridwrld"), ("Unknown env 'gridwrld'", "Did you mean 'gridworld'?")),
        (("train", "--alpha", "2"), ("alpha must be a number in (0.0, 1.0], got 2.0",)),
        (("train", "--gamma", "abc"), ("--gamma must be a number, got 'abc'",)),
        (("train", "--gamma", "1.5"), ("gamma must be a number in [0.0, 1.0]",)),
        (("train", "--epsilon", "linear:1,2"), ("takes 3 number(s)",)),
        (("train", "--epsilon", "cosine:1"), ("Unknown schedule for epsilon 'cosine'",)),
        (("train", "--exploration", "greedy"), ("Unknown exploration rule 'greedy'",)),
        (("train", "--episodes", "0"), ("--episodes must be an integer in [1, inf]",)),
        (("train", "--episodes", "ten"), ("Argument --episodes: invalid int value: 'ten'",)),
        (("train", "--seeds", "0"), ("--seeds must be an integer",)),
        (("train", "--steps", "10", "--episodes", "10"), ("not allowed with argument",)),
        (("train", "--foo", "1"), ("Unknown qlearn train option '--foo'",)),
        (("train", "--layout", "0,0,1;0"), ("grid rows must all have the same length",)),
        (("train", "--layout", "0,0,a"), ("grid cell 'a' is not a number",)),
        (("train", "--layout", "0,0;0,0"), ("no goal or terminal cell",)),
        (("train", "--layout", "0,0,1;0,0,0", "--walls", "0,1;1,2"), ("no goal or terminal cell can be reached",)),
        (("train", "--start", "1,1", "--walls", "1,1"), ("start cell (1, 1) is a wall",)),
        (("train", "--start", "9,9"), ("outside the 4x4 grid",)),
        (("train", "--walls", "1"), ("--walls must list cells as 'row,col'",)),
        (("train", "--layout", "missing.txt"), ("neither a grid like",)),
        (("train", "--grid", "0,0,1"), ("--grid is now --layout", "qlearn sweep --grid")),
        (("solve", "--grid", "0,0,1"), ("--grid is now --layout",)),
        (("train", "gymnasium:NoSuchEnv-v0"), ("Unknown Gymnasium env id 'NoSuchEnv-v0'",)),
        (("train", "gymnasium:CartPole-v1"), ("has no P table",)),
        (("train", "--env-arg", "oops"), ("--env-arg must look like KEY=VALUE",)),
        (("train", "--out", "/proc/qlearn/run"), ("cannot write the run directory '/proc/qlearn/run'",)),
        (("train", "--resume", "nowhere"), ("run directory 'nowhere' does not exist",)),
        (("train", "--resume", "r", "--alpha", "0.5"), ("--resume continues a run with its saved settings; drop --alpha",)),
        (("train", "--resume", "r", "--seed", "3", "--env-arg", "a=1"), ("drop --seed, --env-arg",)),
        (("train", "--seed", "-1"), ("--seed must be an integer in [0, 2147483647]",)),
        (("eval", "nowhere"), ("run directory 'nowhere' does not exist",)),
        (("eval",), ("The following arguments are required: DIR",)),
        (("plot", "nowhere"), ("does not exist",)),
        (("solve", "--gamma", "2"), ("--gamma must be a number in [0.0, 1.0], got 2.0",)),
        (("solve", "gymnasium:CartPole-v1"), ("has no P table",)),
        (("bogus",), ("Unknown command 'bogus'",)),
        (("trian",), ("Did you mean 'train'?",)),
    ],
)
def test_bad_input(cli, args, fragments):
    assert_one_sentence(cli(*args), *fragments)


def test_file_where_the_run_directory_should_be(cli):
    Path("taken").write_text("")
    assert_one_sentence(cli("train", *FAST, "--out", "taken/run"), "cannot write the run directory 'taken/run'")
    assert_one_sentence(cli("train", *FAST, "--out", "taken"), "is a file, not a directory")


def test_disk_full(cli, monkeypatch):
    def full(src, dst):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr("os.replace", full)
    assert_one_sentence(cli("train", *FAST, "--out", "full"), "config.json': No space left on device.")


def test_disk_full_at_a_checkpoint_keeps_the_previous_one(cli, monkeypatch):
    """The second checkpoint write fails (ENOSPC inside np.savez): error, and the first stays loadable."""
    import numpy as np

    import qlearn as ql

    real_savez = np.savez
    calls = []

    def savez(file, **arrays):
        calls.append(1)
        if len(calls) >= 2:
            file.write(b"PK\x03\x04 half an archive")
            raise OSError(errno.ENOSPC, "No space left on device")
        real_savez(file, **arrays)

    monkeypatch.setattr(np, "savez", savez)
    from qlearn.train.tabular import trainer as tabular

    monkeypatch.setattr(tabular, "CHUNK_SEED_STEPS", 0)  # 10,000-step chunks: three of them
    r = cli("train", "--steps", "30000", "--seeds", "1", "--quiet", "--no-plots", "--checkpoint-every", "0",
            "--out", "ck")
    assert_one_sentence(r, "cannot write checkpoint", "No space left on device")
    monkeypatch.setattr(np, "savez", real_savez)
    first = ql.load("ck")  # the first chunk's checkpoint
    assert len(first.metrics) == 1 and 0 < first.steps == first.metrics[0]["step"] < 30000
    assert not list(Path("ck").glob(".*.tmp"))


def test_truncated_and_unknown_version_checkpoints(cli):
    r = cli("train", *FAST, "--out", "run")
    assert r.code == 0, r.err
    meta_path = Path("run/checkpoint.json")
    good = meta_path.read_text()
    record = json.loads(good)
    meta_path.write_text(json.dumps({**record, "format_version": 7}))
    assert_one_sentence(cli("eval", "run"), "format version 7; this qlearn reads version 1")
    meta_path.write_text(good[: len(good) // 2])
    assert_one_sentence(cli("eval", "run"), "truncated or not valid JSON")
    meta_path.write_text(good)
    npz = Path("run") / record["arrays_file"]
    npz.write_bytes(npz.read_bytes()[:100])
    assert_one_sentence(cli("eval", "run", "--exact"), "missing or truncated")
    Path("run/summary.json").unlink()  # as if interrupted: --resume must read the checkpoint
    assert_one_sentence(cli("train", "--resume", "run"), "missing or truncated")
    Path("run/config.json").write_text('{"format": "qlearn-run", "format_version": 2}')
    assert_one_sentence(cli("train", "--resume", "run"), "format version 2; this qlearn reads version 1")


def test_a_run_that_fails_before_its_first_checkpoint_leaves_nothing(cli):
    assert_one_sentence(cli("train", "--algo", "ucb-q", *FAST, "--out", "u"), "ucb-q needs a horizon")
    assert not Path("u").exists()
    assert cli("train", "--algo", "ucb-q", *FAST, "--horizon", "10", "--out", "u").code == 0


def test_deep_mistakes_are_caught_before_any_file(cli):
    assert_one_sentence(cli("train", "Nope-v1", "--algo", "dqn", "--out", "d"), "Did you mean 'CartPole-v1'?")
    assert_one_sentence(cli("train", "--algo", "dqn", "--episodes", "5", "--out", "d"), "takes a --steps budget, not --episodes")
    assert_one_sentence(cli("train", "--algo", "dqn", "--net-arch", "a,b", "--out", "d"), "--net-arch must be integers")
    assert not Path("d").exists()


@pytest.mark.parametrize(
    "args, fragments",
    [
        (("CartPole-v1", "--algo", "td3"), ("td3 needs a Box (continuous) action space; env CartPole-v1 has Discrete(2): use dqn or pqn.",)),
        (("gymnasium:Pendulum-v1", "--algo", "dqn"), ("dqn needs a Discrete action space; env gymnasium:Pendulum-v1 has Box(",)),
        (("--algo", "ddpg", "--action-noise", "pink"), ("action_noise must be a noise name (normal, ornstein-uhlenbeck, none) "
                                                       "or a number >= 0 (the std of normal noise), got 'pink'.",)),
        (("--algo", "naf", "--noise-type", "ou"), ("noise_type must be one of normal, ornstein-uhlenbeck, none, got 'ou'.",)),
        (("--algo", "td3", "--policy-delay", "0"), ("policy_delay must be an integer",)),
    ],
)
def test_continuous_action_mistakes_are_caught_before_any_file(cli, args, fragments):
    assert_one_sentence(cli("train", *args, "--steps", "10", "--out", "c"), *fragments)
    assert not Path("c").exists()


def test_continuous_algos_default_to_pendulum(cli):
    r = cli("train", "--algo", "td3", "--steps", "60", "--learning-starts", "30", "--batch-size", "8",
            "--net-arch", "8", "--quiet", "--no-plots", "--json", "--out", "p")
    assert r.code == 0, r.err
    assert json.loads(Path("p/config.json").read_text())["env"] == "Pendulum-v1"


def test_an_existing_run_is_not_overwritten(cli):
    assert cli("train", *FAST, "--out", "same").code == 0
    assert_one_sentence(cli("train", *FAST, "--out", "same"), "already holds a run; continue it with --resume same")


def test_tensorboard_needs_the_extra(cli, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "tensorboardX", None)
    assert_one_sentence(cli("train", *FAST, "--tensorboard", "--out", "tb"), 'pip install "qlearn[tensorboard]"')


def test_tensorboard_event_files(cli):
    pytest.importorskip("tensorboardX")
    assert cli("train", *FAST, "--tensorboard", "--out", "tb").code == 0
    assert list(Path("tb/tensorboard").glob("events.out.tfevents.*"))
