"""Refactorings leave behaviour as it was: seeded lockstep runs of missions/demo.yaml and missions/rings.yaml give
the `/nav/estimate` and `/mavlink` streams recorded in tests/data/stream_digests.json (see tests/stream_digest.py).

A change that alters these streams on purpose regenerates the digests in the same commit
(`python tests/stream_digest.py --write`) and says why. The comparison runs on the CPU and BLAS the digests were
recorded on: elsewhere the filter's matrix products may round differently in the last bit, and the test says so
and skips."""

import json

import pytest
import stream_digest

pytestmark = pytest.mark.slow


def test_lockstep_streams_match_the_recorded_digests(tmp_path):
    with open(stream_digest.DIGESTS) as fh:
        recorded = json.load(fh)
    here = stream_digest.machine()
    if here != recorded["machine"]:
        pytest.skip(f"digests were recorded on {recorded['machine']}, this is {here}")
    for name in stream_digest.RUNS:
        assert stream_digest.digests(stream_digest.fly(name, str(tmp_path))) == recorded["digests"][name], name
