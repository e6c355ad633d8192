"""JSONL metrics: JSON-safe values, one flushed line per record, torn lines skipped."""

import json
import math
import sys

import numpy as np
import pytest

from qlearn.errors import QLearnError
from qlearn.io.logging import MetricsLog, json_safe, make_tensorboard_writer, read_metrics, rewrite_metrics


def test_json_safe_converts_numpy_and_non_finite():
    out = json_safe({"a": np.float32(0.5), "b": np.int64(3), "c": np.array([1.0, np.nan]), "d": math.inf,
                     "e": (1, 2), "f": np.bool_(True), 3: None})
    assert out == {"a": 0.5, "b": 3, "c": [1.0, None], "d": None, "e": [1, 2], "f": True, "3": None}
    json.dumps(out, allow_nan=False)


def test_log_appends_flushed_lines_and_reader_skips_a_torn_one(tmp_path):
    path = tmp_path / "metrics.jsonl"
    log = MetricsLog(path)
    log.log({"type": "chunk", "step": 10, "mean_return": np.float64(0.25)})
    # flushed before close: a crash now would keep this line
    assert json.loads(path.read_text().splitlines()[0]) == {"type": "chunk", "step": 10, "mean_return": 0.25}
    log.log({"type": "chunk", "step": 20, "mean_return": float("nan")})
    log.close()
    with open(path, "a") as f:
        f.write('{"type": "chunk", "st')  # killed mid-line
    records = read_metrics(path)
    assert [r["step"] for r in records] == [10, 20]
    assert records[1]["mean_return"] is None
    rewrite_metrics(path, records[:1])
    assert read_metrics(path) == records[:1]
    assert read_metrics(tmp_path / "absent.jsonl") == []


def test_tensorboard_missing_is_one_sentence(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "tensorboardX", None)
    with pytest.raises(QLearnError, match=r'pip install "qlearn\[tensorboard\]"'):
        make_tensorboard_writer(tmp_path)


def test_tensorboard_event_files(tmp_path):
    pytest.importorskip("tensorboardX")
    log = MetricsLog(tmp_path / "m.jsonl", tensorboard_dir=tmp_path / "tb")
    log.log({"type": "chunk", "mean_return": 1.5, "note": "x"}, step=100)
    log.log_many([{"type": "episode", "episode": 1, "return_mean": 0.5},
                  {"type": "episode", "episode": [2, 3], "return_mean": 0.7}], step_key="episode")
    log.close()
    assert len(read_metrics(tmp_path / "m.jsonl")) == 3
    events = list((tmp_path / "tb").glob("events.out.tfevents.*"))
    assert len(events) == 1 and events[0].stat().st_size > 0
