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
