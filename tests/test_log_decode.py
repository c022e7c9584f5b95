"""autonomy.logs.decode: the plain `mcap` reader decodes a murk log with JsonDecoderFactory (and cannot without
it), message for message the same as json.loads of the raw bytes."""

from __future__ import annotations

import json

import pytest
from mcap.exceptions import DecoderNotFoundError
from mcap.reader import make_reader

from autonomy.logs.decode import JsonDecoderFactory
from autonomy.logs.write import Recorder


@pytest.fixture
def log(tmp_path):
    path = str(tmp_path / "d.mcap")
    rec = Recorder(path, {"mission_name": "d"}, wall_start=1000.0)
    for k in range(4):
        rec.record("/executor/tick", "murk.Tick", float(k), {"t": float(k), "latency_ms": 0.5 * k, "task": "goto",
                                                              "task_ms": 0.1})
        rec.pose("/nav/estimate", float(k), 1.0 * k, -2.0, 3.0, 0.1 * k)
    rec.log(2.5, "warning", "a warning", "test")
    rec.close()
    return path


def test_iter_decoded_messages_with_the_factory_equals_json_loads(log):
    with open(log, "rb") as f:
        raw = [(c.topic, m.log_time, json.loads(m.data)) for _, c, m in make_reader(f).iter_messages()]
    with open(log, "rb") as f:
        reader = make_reader(f, decoder_factories=[JsonDecoderFactory()])
        decoded = [(c.topic, m.log_time, d) for _, c, m, d in reader.iter_decoded_messages()]
    assert decoded == raw and len(decoded) == 9
    assert {t for t, _, _ in decoded} == {"/executor/tick", "/nav/estimate", "/log"}
    with open(log, "rb") as f:
        reader = make_reader(f, decoder_factories=[JsonDecoderFactory()])
        est = [d for _, _, _, d in reader.iter_decoded_messages(topics=["/nav/estimate"])]
    assert [d["pose"]["position"]["y"] for d in est] == [0.0, 1.0, 2.0, 3.0]  # ENU: y is north


def test_without_it_the_plain_reader_cannot_decode_and_other_encodings_are_left_alone(log):
    with open(log, "rb") as f, pytest.raises(DecoderNotFoundError):
        next(make_reader(f).iter_decoded_messages())
    assert JsonDecoderFactory().decoder_for("protobuf", None) is None
    assert JsonDecoderFactory().decoder_for("json", None)(b'{"a": [1, 2.5]}') == {"a": [1, 2.5]}
