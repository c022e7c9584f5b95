"""Fixtures for the tests. Helpers live in harness.py (murk CLI, flying a mission, truth), simclient.py (a
pymavlink ground station on a simulator process) and logread.py (the plain mcap reader).

Markers (the lanes: `make test` and `make test-fast`, see the Makefile):
- `slow`: more than ~10 s of wall time on the 2-core development machine (the numbers are in docs/benchmarks.md);
  `make test-fast` leaves them out. Mark the test itself: `@pytest.mark.slow` on the function, or
  `pytestmark = pytest.mark.slow` at the top of a module whose every test is slow.
- `serial`: free-running timing, wall-clock counts, load or a Ray cluster: `make test` runs these after the rest,
  alone, since the parallel workers would disturb them. Mark it the same way: `@pytest.mark.serial` or
  `pytestmark = pytest.mark.serial`.
One rule, in pytest_collection_modifyitems below: every `serial` test is also `slow` (so `make test-fast`, which
leaves out slow tests, never runs a serial one); there is no other marking and no list of test ids here, so a test
keeps its lane when it is renamed or moved. pyproject.toml's --strict-markers makes a misspelt marker a collection
error rather than a test silently in the fast lane."""

import os
import sys

os.environ.setdefault("MAVLINK20", "1")
sys.path.insert(0, os.path.dirname(__file__))

import pytest  # noqa: E402


def pytest_addoption(parser):
    parser.addoption("--connect", default=None, metavar="CONN",
                     help="tests/test_ardusub_conformance.py: the ArduSub endpoint to test (a pymavlink connection "
                          "string: ArduSub SITL, a bench vehicle); default: a murk simulator the suite starts")


@pytest.fixture
def client():
    """A ground station (255/191) on a fresh lockstep simulator, seed 1. It streams no MANUAL_CONTROL, so the
    pilot-input failsafe (ArduSub's default FS_PILOT_INPUT 2 disarms) is set off explicitly."""
    from simclient import Client, SimProcess

    with SimProcess(seed=1, params={"FS_PILOT_INPUT": 0}) as sim:
        c = Client(sim.port)
        yield c
        c.close()


@pytest.fixture
def sim_client():
    """A factory: sim_client(seed=..., params={...}, extra=[...], lockstep=True) -> a Client connected to a fresh
    simulator process (`.sim` is the process), all stopped when the test ends."""
    from simclient import Client, SimProcess

    started = []

    def make(seed: int = 1, **kw):
        sim = SimProcess(seed=seed, **kw).__enter__()
        c = Client(sim.port)
        c.sim = sim
        started.append((sim, c))
        return c

    yield make
    for sim, c in started:
        c.close()
        sim.__exit__(None, None, None)


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.get_closest_marker("serial"):  # the one rule: serial implies slow
            item.add_marker(pytest.mark.slow)
