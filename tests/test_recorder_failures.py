"""The last line of defence (docs/safety.md): no failure of the log stops the safe stop, and a run that cannot keep its
log is refused before anything is sent.

The full disk is a real one where the machine lets us make it: a tmpfs of a few hundred kB mounted in a private
user and mount namespace (`unshare -rm`), the run inside it in a subprocess. The vehicle's state at the end comes
from an observer on the simulator's TCP port that sends nothing (the log may lack the last heartbeats)."""

from __future__ import annotations

import errno
import glob
import json
import os
import shutil
import subprocess
import sys
import textwrap

import pytest
from harness import MURK
from logread import events, read_all
from mcap.reader import make_reader
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autonomy import run as run_mod
from autonomy.logs import write as write_mod
from autonomy.logs.write import Recorder
from autonomy.run import RunOptions, run_mission
from autonomy.tasks.basic import Hold

TESTS = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(TESTS)
MISSION = """
name: recfail
safety: {geofence: {radius: 60}, max_depth: 10, max_duration: 400}
tasks:
  - {kind: goto, n: 4, e: 0, depth: 3, tolerance: 1.5, timeout: 120}
  - {kind: hold, duration: 60}
"""
# The lockstep run above writes ~550 kB of log in ~67 vehicle s (~8 kB per vehicle s): a filesystem of this size
# fills during the 60 s hold (measured: at tick ~33 of 64; 120 kB fills at tick 22, 480 kB only in the finish).
FULL_DISK_BYTES = 200 * 1024


def _unshare_works() -> bool:
    if shutil.which("unshare") is None:
        return False
    return subprocess.run(["unshare", "-rm", "true"], capture_output=True).returncode == 0


needs_unshare = pytest.mark.skipif(not _unshare_works(), reason="unshare -rm (user and mount namespaces) is not "
                                   "available here: no tiny or read-only filesystem can be mounted for the test")


def in_tmpfs(mount: str, size: int, argv: list[str], read_only: bool = False, timeout: float = 300):
    """Run argv with a fresh tmpfs of `size` bytes at `mount`, in a user and mount namespace of its own."""
    opts = f"size={size}" + (",ro" if read_only else "")
    cmd = f"mount -t tmpfs -o {opts} tmpfs {mount} && exec " + " ".join(f"'{a}'" for a in argv)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([TESTS, ROOT, os.environ.get("PYTHONPATH", "")])}
    return subprocess.run(["unshare", "-rm", "sh", "-c", cmd], capture_output=True, text=True, timeout=timeout,
                          cwd=ROOT, env=env)


# The run inside the namespace: the embedded lockstep simulator, an observer on its port, one JSON line out.
FULL_DISK_BODY = textwrap.dedent('''
    import json, sys, threading
    from simclient import Client
    from autonomy import run as run_mod
    from autonomy.logs import write
    from autonomy.run import RunOptions, run_mission

    mission, log_dir = sys.argv[1], sys.argv[2]
    # the start check and the floor off: this test is about the disk really filling up
    write.LOG_BYTES_PER_VEHICLE_HOUR = write.LOG_SPACE_MARGIN_BYTES = write.LOG_FREE_FLOOR_BYTES = 0

    class Observer:
        """The vehicle's heartbeats as any ground station on its port hears them; it sends nothing."""

        def __init__(self, port):
            self.client = Client(port)
            self.heartbeats = []
            self.thread = threading.Thread(target=self.read, daemon=True)
            self.thread.start()

        def read(self):
            try:
                while True:
                    for m in self.client._read(0.5):
                        if m.get_type() == "HEARTBEAT" and (m.get_srcSystem(), m.get_srcComponent()) == (1, 1):
                            self.heartbeats.append(m.base_mode)
            except (ConnectionError, OSError):
                return  # the simulator stopped

    seen = {}
    real_launch = run_mod.launch_sim

    def launch(*args, **kw):
        sim = real_launch(*args, **kw)
        seen["observer"] = Observer(sim[1])
        return sim

    run_mod.launch_sim = launch
    said = []
    res = run_mission(RunOptions(mission=mission, lockstep=True, log_dir=log_dir, quiet=True), out=said.append,
                      err=said.append)
    obs = seen["observer"]
    obs.thread.join(10)
    print("RESULT " + json.dumps({"code": res.code, "outcome": res.outcome, "said": said, "log": res.log,
                                  "heartbeats": obs.heartbeats}))
''')


@needs_unshare
def test_a_disk_that_fills_mid_flight_still_surfaces_and_disarms(tmp_path):
    (tmp_path / "m.yaml").write_text(MISSION)
    (tmp_path / "body.py").write_text(FULL_DISK_BODY)
    logs = tmp_path / "logs"
    logs.mkdir()
    proc = in_tmpfs(str(logs), FULL_DISK_BYTES, [sys.executable, str(tmp_path / "body.py"), str(tmp_path / "m.yaml"),
                                                str(logs)])
    line = next((x for x in proc.stdout.splitlines() if x.startswith("RESULT ")), None)
    assert line is not None, proc.stdout + proc.stderr  # before the fix: a traceback out of rec.close()
    got = json.loads(line.removeprefix("RESULT "))
    armed = [bool(b & mavlink.MAV_MODE_FLAG_SAFETY_ARMED) for b in got["heartbeats"]]
    assert any(armed), "the vehicle never armed: the disk filled too early for this test"
    assert not armed[-1], f"left armed: {got}"
    assert got["code"] == 1 and got["outcome"].startswith("aborted: the log: the log's disk is full (ENOSPC)"), got
    # said once on stderr, in one line, with the file and the errno
    enospc = [x for x in proc.stderr.splitlines() if "No space left on device (ENOSPC)" in x]
    assert len(enospc) == 1 and got["log"] in enospc[0], proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    assert any(x.startswith(f"log: {got['log']} (damaged: ") for x in got["said"]), got["said"]


@needs_unshare
def test_a_full_disk_at_the_start_is_one_line_and_nothing_is_sent(tmp_path):
    (tmp_path / "m.yaml").write_text(MISSION)
    logs = tmp_path / "logs"
    logs.mkdir()
    proc = in_tmpfs(str(logs), 2 * 1024 * 1024, [MURK, "run", str(tmp_path / "m.yaml"), "--log-dir", str(logs),
                                                "--lockstep", "--quiet"], timeout=120)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 1 and len(lines) == 1, proc.stdout + proc.stderr
    assert "MB free" in lines[0] and "nothing was sent" in lines[0] and str(logs) in lines[0], lines
    assert proc.stdout == ""  # no simulator, no link, no log: nothing to say
    assert not glob.glob(str(logs / "*.mcap"))


@needs_unshare
@pytest.mark.parametrize("sub", ["", "sub"])
def test_a_read_only_log_dir_is_one_line_exit_2(tmp_path, sub):
    (tmp_path / "m.yaml").write_text(MISSION)
    logs = tmp_path / "logs"
    logs.mkdir()
    target = str(logs / sub) if sub else str(logs)
    proc = in_tmpfs(str(logs), 1024 * 1024, [MURK, "run", str(tmp_path / "m.yaml"), "--log-dir", target,
                                            "--lockstep", "--quiet"], read_only=True, timeout=120)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stdout + proc.stderr
    assert f"--log-dir {target}" in lines[0] and "Read-only file system (EROFS)" in lines[0], lines


def test_a_log_dir_that_is_a_file_is_one_line_exit_2_before_the_simulator(tmp_path, monkeypatch):
    (tmp_path / "m.yaml").write_text(MISSION)
    (tmp_path / "logs").write_text("not a directory")
    launched = []
    monkeypatch.setattr(run_mod, "launch_sim", lambda *a, **k: launched.append(a))
    said: list[str] = []
    res = run_mission(RunOptions(mission=str(tmp_path / "m.yaml"), lockstep=True, log_dir=str(tmp_path / "logs"),
                                 quiet=True), out=said.append, err=said.append)
    assert res.code == 2 and len(said) == 1 and "is a file, not a directory" in said[0], said
    assert not launched


class _FillingFile:
    """A binary file that takes `room` bytes and then fails every write as a full (or broken) disk does."""

    def __init__(self, path: str, room: int, err: int):
        self._fh = open(path, "wb")  # noqa: SIM115 - closed by close(), as the Recorder's own file is
        self.room, self.err = room, err

    def write(self, data) -> int:
        if len(data) > self.room:
            raise OSError(self.err, os.strerror(self.err))
        self.room -= len(data)
        return self._fh.write(data)

    def __getattr__(self, name):
        return getattr(self._fh, name)

    def close(self) -> None:
        self._fh.close()


@pytest.mark.parametrize("err,said", [(errno.ENOSPC, "the log's disk is full (ENOSPC)"),
                                      (errno.EIO, "Input/output error (EIO)")])
def test_the_recorder_never_raises_on_a_failing_file(tmp_path, monkeypatch, capsys, err, said):
    monkeypatch.setattr(write_mod, "open", lambda path, mode: _FillingFile(path, 4096, err), raising=False)
    monkeypatch.setattr(write_mod, "FLUSH_WALL_S", 0.0)  # every message flushed: the failure comes at once
    rec = Recorder(str(tmp_path / "r.mcap"), {"mission_name": "r"}, wall_start=1000.0)
    for i in range(200):
        rec.log(float(i), "info", "x" * 200)
        rec.record("/t", "murk.T", float(i), {"i": i})
    rec.close()
    rec.close()
    assert rec.write_failures == 1 and rec.messages_dropped > 0  # the first failure stops the writer
    assert said in rec.problem and rec.damaged and not rec.gone
    lines = [x for x in capsys.readouterr().err.splitlines() if x]
    assert len(lines) == 1 and str(tmp_path / "r.mcap") in lines[0] and f"({errno.errorcode[err]})" in lines[0]


def fly(tmp_path, monkeypatch, on_hold=None):
    """The mission in this process against the embedded lockstep simulator; on_hold(log_dir) at the hold's
    first tick."""
    (tmp_path / "m.yaml").write_text(MISSION)
    monkeypatch.setattr(write_mod, "WATCH_WALL_S", 0.0)  # look at every write: a lockstep hold is quick in wall time
    real_tick = Hold.tick
    done = []

    def tick(self, obs):
        if on_hold is not None and not done:
            done.append(True)
            on_hold(tmp_path / "logs")
        return real_tick(self, obs)

    monkeypatch.setattr(Hold, "tick", tick)
    said: list[str] = []
    res = run_mission(RunOptions(mission=str(tmp_path / "m.yaml"), lockstep=True, log_dir=str(tmp_path / "logs"),
                                 quiet=True), out=said.append, err=said.append)
    return res, said


def test_a_log_directory_removed_mid_flight_fails_the_run_and_names_no_log(tmp_path, monkeypatch, capsys):
    res, said = fly(tmp_path, monkeypatch, on_hold=shutil.rmtree)
    assert res.code == 1 and not res.outcome.startswith("completed"), res.outcome
    assert "the log directory was removed" in res.outcome and res.log is None, res
    assert not any(x.startswith("log: ") for x in said), said
    assert any(x.startswith("murk run: the log is lost: the log directory was removed") for x in said), said
    assert "the log directory was removed" in capsys.readouterr().err  # the recorder's own line


def test_a_disk_nearly_full_ends_the_mission_with_a_whole_log(tmp_path, monkeypatch):
    """Below the floor the safe stop runs while it can still be written: the log keeps its end and footer."""
    low = []
    real_free = write_mod.free_bytes
    monkeypatch.setattr(write_mod, "free_bytes",
                        lambda d: write_mod.LOG_FREE_FLOOR_BYTES - 1 if low else real_free(d))
    res, said = fly(tmp_path, monkeypatch, on_hold=lambda _: low.append(True))
    assert res.code == 1 and "below the 20 MB floor" in res.outcome, res.outcome
    with open(res.log, "rb") as fh:
        assert make_reader(fh).get_summary() is not None  # the log is whole
    topics = read_all(res.log)
    assert events(topics)[-3:] == ["finish", "disarmed", "finished"]
    assert "below the 20 MB floor" in topics["/mission/events"][-1][1]["detail"]["recorder_problem"]
    hb = topics["/mavlink/1/1/HEARTBEAT"][-1][1]
    assert not hb["base_mode"] & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert any(x == f"log: {res.log}" for x in said), said


def test_a_mission_larger_than_the_vehicle_holds_is_refused_before_arming(tmp_path):
    """The simulator holds SIM_MIS_MAX (700) items, as ArduSub's storage does: a 701-point AUTO survey (702 items)
    is asked about at preflight (MISSION_COUNT, answered MAV_MISSION_NO_SPACE) and never armed for."""
    points = ",".join(f"[{i % 7}, 0]" for i in range(701))
    (tmp_path / "m.yaml").write_text("name: toolarge\nsafety: {geofence: {radius: 60}, max_depth: 10}\ntasks:\n"
                                     f"  - {{kind: survey, via: auto, depth: 2, waypoints: [{points}]}}\n")
    said: list[str] = []
    res = run_mission(RunOptions(mission=str(tmp_path / "m.yaml"), lockstep=True, log_dir=str(tmp_path / "logs"),
                                 quiet=True), out=said.append, err=said.append)
    assert res.code == 1 and "MISSION_COUNT 702 answered MAV_MISSION_NO_SPACE" in res.outcome, res.outcome
    assert "m.yaml:4: tasks[0]" in res.outcome
    topics = read_all(res.log)
    ev = events(topics)
    assert "armed" not in ev and "preflight_ok" not in ev and ev[-1] == "finished", ev
    hb = topics["/mavlink/1/1/HEARTBEAT"]
    assert not any(d["base_mode"] & mavlink.MAV_MODE_FLAG_SAFETY_ARMED for _, d in hb)


def test_the_capacity_probe_asks_for_what_the_upload_sends(tmp_path):
    """A survey that fits flies: the probe's MISSION_COUNT and the upload's carry the same count, and the probe's
    transfer is cancelled (MISSION_ACK OPERATION_CANCELLED)."""
    (tmp_path / "m.yaml").write_text("name: fits\nsafety: {geofence: {radius: 60}, max_depth: 10}\ntasks:\n"
                                     "  - {kind: survey, via: auto, depth: 2, waypoints: [[4, 0], [4, 4]]}\n")
    res = run_mission(RunOptions(mission=str(tmp_path / "m.yaml"), lockstep=True, log_dir=str(tmp_path / "logs"),
                                 quiet=True), out=lambda s: None, err=lambda s: None)
    assert res.code == 0, res.outcome
    topics = read_all(res.log)
    counts = [d["count"] for _, d in topics["/mavlink/255/191/MISSION_COUNT"]]
    assert counts == [3, 3], counts  # home and two waypoints: probed, then uploaded
    acks = [d["type"] for _, d in topics["/mavlink/255/191/MISSION_ACK"]]
    assert acks[0] == mavlink.MAV_MISSION_OPERATION_CANCELLED, acks


def test_a_finish_step_whose_failure_cannot_be_logged_still_lets_the_vehicle_disarm(tmp_path, monkeypatch, capsys):
    """The finish's error handler logs through the recorder; should that raise too, the handler says it on stderr
    and the next steps (the disarm) still run."""
    def close(self):
        raise RuntimeError("injected close failure")

    real_log = Recorder.log

    def log(self, t, level, text, name="murk"):
        if text.startswith("finish: hold.close"):
            raise RuntimeError("injected log failure")
        return real_log(self, t, level, text, name)

    monkeypatch.setattr(Hold, "close", close)
    monkeypatch.setattr(Recorder, "log", log)
    res, said = fly(tmp_path, monkeypatch)
    topics = read_all(res.log)
    assert events(topics)[-2:] == ["disarmed", "finished"], events(topics)
    assert not topics["/mavlink/1/1/HEARTBEAT"][-1][1]["base_mode"] & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    err = capsys.readouterr().err
    assert "murk: finish: hold.close: RuntimeError: injected close failure (not logged: RuntimeError: injected log " \
           "failure)" in err, err
