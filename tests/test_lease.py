"""The last line of defence (docs/safety.md): a murk that stops making progress lets the vehicle's failsafes act.

The lease (autonomy/lease.py) as a state machine; then flights against a free-running simulator on loopback, with a
passive observer (it sends nothing) reading the vehicle's arming and its ground truth, and a proxy recording what
murk sends: murk's main process stopped (SIGSTOP) mid-pattern, and a plug-in task whose tick() never returns. In
both the vehicle ends disarmed, it travels less than RUNAWAY_M after murk stopped, and after the neutral window no
HEARTBEAT or MANUAL_CONTROL of murk's sysid is on the wire until murk resumes."""

from __future__ import annotations

import glob
import os
import signal
import subprocess
import threading
import time

import pytest
from harness import MURK, murk_run
from logread import events, read_all
from mavhub import MavHub
from observer import Observer, RecordingProxy
from simclient import Client, SimProcess

from autonomy.estimator import Estimator
from autonomy.lease import NEUTRAL_WINDOW_S, KeepaliveState, Lease, LeaseGuard, LeaseTerms, freeze_plan
from autonomy.run import RunOptions, run_mission

SPEEDUP = 5.0
# the distance (m) the vehicle may travel after murk stops: up to NEUTRAL_AFTER_TICKS ticks of the task's sticks
# since the last renewal at x = 600 (about 1.05 m/s in vehicle_sim: 1.3 m), its coast on neutral sticks (1.3-1.5 m)
# and the observer's sampling; benchmarks/reliability.py measures it against the 3 m goal (2.2-2.6 m)
RUNAWAY_M = 3.5
FS_PILOT_TIMEOUT_S = 3.0  # ArduSub's default (vehicle_sim/params.py)
LEASE_S = 2.5  # vehicle s a lease lasts at SPEEDUP (0.5 s of wall time: the floor decides)
PATTERN = """
name: runaway
safety: {{geofence: {{radius: 200}}, max_depth: 10, max_duration: 600}}
tasks:
  - {{kind: goto, n: 0, e: 0, depth: 2, tolerance: 1.5, timeout: 120}}
  - kind: pattern
    mode: {mode}
    steps: [{{duration: 300, x: 600}}]
"""
STUCK_TASK = '''
from autonomy.tasks.api import Command, Task
from autonomy.tasks.registry import TaskKind


class Stuck(Task):
    kind = "stuck"

    def tick(self, obs):
        self.ticks = getattr(self, "ticks", 0) + 1
        if self.ticks > 3:
            while True:  # a plug-in's bug: no exit, and it swallows what it can
                try:
                    sum(range(10000))
                except Exception:
                    pass
        return Command(mode="ALT_HOLD", manual=(600, 0, 500, 0))


KIND = TaskKind("stuck", "stuck_task:Stuck", "forward, then a tick that never returns", options=())
'''


# ---------------------------------------------------------------------- the state machine
def test_an_expired_lease_goes_neutral_then_silent_and_stays_latched():
    g = LeaseGuard()
    assert g.step(100.0, 100.0, True) is KeepaliveState.SENDING  # no lease taken yet: connecting
    g.renew(LeaseTerms(vehicle_until=10.0, wall_until=50.0))
    assert g.step(9.0, 51.0, True) is KeepaliveState.SENDING  # wall time passed, vehicle time not: holds
    assert g.step(11.0, 49.0, True) is KeepaliveState.NEUTRAL  # vehicle time passed: the vehicle stops
    g.renew(LeaseTerms(vehicle_until=20.0, wall_until=50.0))  # a renewal in time: the sticks come back
    assert g.step(12.0, 49.5, True) is KeepaliveState.SENDING and g.neutral_episodes == 1
    assert g.step(21.0, 49.9, True) is KeepaliveState.NEUTRAL
    assert g.step(30.0, 49.99, True) is KeepaliveState.NEUTRAL  # the wall floor has not passed: no silence yet
    assert g.step(21.0 + NEUTRAL_WINDOW_S - 0.01, 51.0, True) is KeepaliveState.NEUTRAL
    assert g.step(21.0 + NEUTRAL_WINDOW_S, 51.0, True) is KeepaliveState.SILENT  # both passed, and the window
    assert g.silence.expired_at == 21.0 and g.silence.neutral_window
    g.renew(LeaseTerms(1e9, 1e9))  # a renewal does not unlatch: only the executor's resume does
    assert g.step(23.0, 53.0, True) is KeepaliveState.SILENT
    g.resume(LeaseTerms(30.0, 60.0))
    assert g.step(23.0, 53.0, True) is KeepaliveState.SENDING and g.silence is None


def test_a_pilot_with_the_sticks_gets_no_neutral_window():
    g = LeaseGuard()
    g.renew(LeaseTerms(1.0, 1.0))
    assert g.step(2.0, 2.0, holds_sticks=False) is KeepaliveState.SILENT
    assert not g.silence.neutral_window
    g2 = LeaseGuard()  # a pilot who takes the sticks during the neutral window: silent at once
    g2.renew(LeaseTerms(1.0, 1.0))
    assert g2.step(2.0, 2.0, True) is KeepaliveState.NEUTRAL
    assert g2.step(2.1, 2.1, False) is KeepaliveState.SILENT
    g3 = LeaseGuard()  # a pilot's sticks and an overdue lease, the wall floor not passed: no neutral, no silence
    g3.renew(LeaseTerms(1.0, 5.0))
    assert g3.step(2.0, 2.0, False) is KeepaliveState.SENDING


def test_a_blocking_calls_terms_end_with_it_a_hold_is_a_floor_and_only_its_thread_renews():
    granted: list[LeaseTerms] = []

    class Clock:
        speedup = 10.0

        def now(self):
            return 100.0

        def wall_for(self, s):
            return s / self.speedup

    lease = Lease(Clock(), 1.0, lambda terms, hold: granted.append(terms), granted.append)
    lease.renew()
    vehicle_s, wall_s = lease.span()
    assert (vehicle_s, wall_s) == (2.0, 0.5)  # at 10x two ticks are 0.2 s of wall time: the wall floor holds
    assert granted[-1].vehicle_until == 102.0
    assert granted[-1].neutral_vehicle == 101.25  # the next renewal is overdue a quarter tick after it was due
    assert lease.neutral_vehicle_s() == 1.25 and lease.expiry_vehicle_s() == 5.0  # at 10x 0.5 s are 5 vehicle s
    terms = granted[-1]
    assert not terms.overdue(101.2, terms.wall_until) and terms.overdue(101.3, terms.wall_until)
    lease.renew(blocking_wall_s=1.5)  # a blocking call: 1.5 s of wall time is up to 15 vehicle s at 10x
    assert granted[-1].vehicle_until == pytest.approx(117.0)
    t = threading.Thread(target=lease.renew)
    t.start()
    t.join()
    assert len(granted) == 2  # the other thread's call did nothing
    g = LeaseGuard()
    g.renew(LeaseTerms(50.0, 50.0))
    g.renew(LeaseTerms(10.0, 10.0))  # the blocking call returned: its terms end
    assert g.step(11.0, 11.0, True) is KeepaliveState.NEUTRAL
    g = LeaseGuard()
    g.renew(LeaseTerms(90.0, 90.0), hold=True)  # the surfacing lease
    g.renew(LeaseTerms(10.0, 10.0))
    assert g.step(50.0, 50.0, True) is KeepaliveState.SENDING
    assert g.step(91.0, 91.0, True) is KeepaliveState.NEUTRAL


def test_the_freeze_plan_says_what_the_vehicles_failsafes_will_do():
    text = freeze_plan(1.25, 2.0, {"FS_GCS_ENABLE": 2.0, "FS_GCS_TIMEOUT": 5.0, "FS_PILOT_INPUT": 2.0,
                                   "FS_PILOT_TIMEOUT": 3.0})
    assert text == ("if murk freezes: neutral at +1.25 s, silent at +2.25 s, disarm at +5.25 s (FS_PILOT_INPUT 2), "
                    "disarm at +7.25 s (FS_GCS_ENABLE 2)")
    assert "surface at +8 s (FS_GCS_ENABLE 4)" in freeze_plan(2.0, 2.0, {"FS_GCS_ENABLE": 4, "FS_GCS_TIMEOUT": 5,
                                                                         "FS_PILOT_INPUT": 0, "FS_PILOT_TIMEOUT": 3})
    assert "no failsafe of the vehicle acts" in freeze_plan(2.0, 2.0, {"FS_GCS_ENABLE": 0, "FS_PILOT_INPUT": 0})
    # at 10x the wall floor (0.5 s = 5 vehicle s) decides the silence; neutral comes after the two ticks
    assert freeze_plan(2.0, 5.0, {}).startswith("if murk freezes: neutral at +2 s, silent at +5 s")


# ---------------------------------------------------------------------- flights
def _start(tmp_path, name: str, text: str, sim_port: int, extra_files: dict[str, str] | None = None):
    for fname, body in (extra_files or {}).items():
        (tmp_path / fname).write_text(body)
    (tmp_path / f"{name}.yaml").write_text(text)
    proxy = RecordingProxy(sim_port)
    proc = subprocess.Popen([MURK, "run", str(tmp_path / f"{name}.yaml"), "--connect", f"tcp:127.0.0.1:{proxy.port}",
                             "--log-dir", str(tmp_path / "logs"), "--quiet", "--yes"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return proxy, proc


def _finished_log(tmp_path) -> dict:
    log = glob.glob(str(tmp_path / "logs" / "*.mcap"))[0]
    return read_all(log)


def _moving_forward(obs: Observer, since_wall: float, metres: float) -> bool:
    return obs.armed and obs.travelled_since(since_wall) > metres


@pytest.mark.slow
@pytest.mark.serial
def test_a_stopped_murk_goes_silent_and_the_vehicles_failsafe_disarms_it(tmp_path):
    with SimProcess(seed=3, lockstep=False, speedup=SPEEDUP) as sim:
        obs = Observer(sim.port)
        proxy, proc = _start(tmp_path, "runaway", PATTERN.format(mode="ALT_HOLD"), sim.port)
        try:
            assert obs.wait(lambda o: o.armed, 120), proc.stderr.read() if proc.poll() is not None else "not armed"
            armed_wall = time.monotonic()
            # the pattern drives forward at x = 600: wait until it is well under way
            assert obs.wait(lambda o: _moving_forward(o, armed_wall, 8.0), 120), "the pattern never drove"
            proc.send_signal(signal.SIGSTOP)  # murk's main process only: its keepalive process runs on
            stopped = time.monotonic()
            obs.poll(0.05)
            stopped_t = obs.t
            assert obs.wait(lambda o: o.disarmed_at is not None, 30), "the vehicle stayed armed"
            obs.poll(3.0)  # murk stays stopped: nothing of its sysid may come in this time either
            runaway = obs.travelled_since(stopped)
            mc = proxy.from_murk(("MANUAL_CONTROL",), after=stopped)
            last_frame = max((s.wall for s in proxy.from_murk(("HEARTBEAT", "MANUAL_CONTROL"), after=stopped)),
                             default=stopped)
            silent_checked = time.monotonic()
        finally:
            proc.send_signal(signal.SIGCONT)
        out, err = proc.communicate(timeout=120)
        obs.close()
    # the vehicle's own failsafe acted: FS_PILOT_INPUT 2 disarms FS_PILOT_TIMEOUT after the last sticks
    assert obs.disarmed_at - stopped_t < LEASE_S + NEUTRAL_WINDOW_S + FS_PILOT_TIMEOUT_S + 2.0, (stopped_t,
                                                                                               obs.disarmed_at)
    assert runaway < RUNAWAY_M, (runaway, [(x.t, round(x.n, 2), round(x.e, 2), x.armed) for x in obs.samples
                                            if x.wall >= stopped][::10])
    # the task's sticks stopped with the lease; what went out after its expiry was neutral, then nothing
    assert mc and (mc[-1].msg.x, mc[-1].msg.z) == (0, 500)
    assert silent_checked - last_frame > 2.0, "murk's sysid kept talking while it was stopped"
    assert any("Lost manual control" in text for _, text in obs.texts), obs.texts  # the vehicle's own failsafe
    assert proc.returncode == 1, out + err
    assert "stopped making progress" in out + err
    ev = events(_finished_log(tmp_path))
    assert "keepalive_silenced" in ev and "keepalive_resumed" in ev and ev[-1] == "finished"


@pytest.mark.slow
@pytest.mark.serial
def test_a_tick_that_never_returns_is_interrupted_and_the_vehicle_stops(tmp_path):
    mission = ("name: stuck\nsafety: {geofence: {radius: 200}, max_depth: 10, max_duration: 600}\ntasks:\n"
               "  - {kind: goto, n: 0, e: 0, depth: 2, tolerance: 1.5, timeout: 120}\n"
               "  - {kind: stuck, module: stuck_task.py}\n")
    with SimProcess(seed=3, lockstep=False, speedup=SPEEDUP) as sim:
        obs = Observer(sim.port)
        proxy, proc = _start(tmp_path, "stuck", mission, sim.port, {"stuck_task.py": STUCK_TASK})
        try:
            assert obs.wait(lambda o: o.armed, 120), "never armed"
            out, err = proc.communicate(timeout=180)
        finally:
            if proc.poll() is None:
                proc.kill()
        obs.poll(1.0)
        obs.close()
    assert proc.returncode == 1, out + err
    assert "interrupted by the tick watchdog" in out + err
    assert not obs.armed
    topics = _finished_log(tmp_path)
    ev = events(topics)
    assert "tick_overrun" in ev and ev[-3:] == ["finish", "disarmed", "finished"]
    assert "Traceback" not in err


@pytest.mark.parametrize("sig", [signal.SIGHUP, signal.SIGQUIT])
def test_sighup_and_sigquit_end_with_the_safe_stop(tmp_path, sig):
    (tmp_path / "m.yaml").write_text("name: hup\nsafety: {max_duration: 600}\ntasks:\n"
                                     "  - {kind: hold, depth: 2, duration: 300}\n")
    proc = subprocess.Popen([MURK, "run", str(tmp_path / "m.yaml"), "--lockstep", "--log-dir", str(tmp_path / "logs")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for line in proc.stdout:  # progress lines come every 10 ticks once the first task flies
        if "task 1/1 hold" in line:
            break
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, out + err
    topics = _finished_log(tmp_path)
    assert events(topics)[-3:] == ["finish", "disarmed", "finished"]
    finished = [d for _, d in topics["/mission/events"] if d["event"] == "finished"][0]["detail"]
    assert finished["outcome"] == f"aborted: interrupted by {signal.Signals(sig).name}"


def test_the_freeze_plan_is_said_before_arming(tmp_path):
    (tmp_path / "m.yaml").write_text("name: plan\nsafety: {max_duration: 60}\ntasks:\n  - {kind: hold, duration: 2}\n")
    proc = subprocess.run([MURK, "run", str(tmp_path / "m.yaml"), "--lockstep", "--log-dir", str(tmp_path / "logs"),
                           "--quiet"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert ("if murk freezes: neutral at +1.25 s, silent at +2.25 s, disarm at +5.25 s (FS_PILOT_INPUT 2), "
            "disarm at +7.25 s (FS_GCS_ENABLE 2)") in proc.stdout
    assert os.path.exists(glob.glob(str(tmp_path / "logs" / "*.mcap"))[0])


def test_a_completed_mission_says_when_its_filter_ended_refusing_every_fix(tmp_path, monkeypatch):
    """A USBL that starts reporting the vehicle 40 m north of where it is, half way through the flight: every fix
    after that is gated, and the completed mission says its estimate may have diverged (in-process, lockstep)."""
    real = Estimator.usbl

    def shifted(self, t, ned, *args, **kw):
        if t > 30.0:
            ned = (ned[0] + 40.0, ned[1], ned[2])
        return real(self, t, ned, *args, **kw)

    monkeypatch.setattr(Estimator, "usbl", shifted)
    (tmp_path / "m.yaml").write_text("name: moved\nsafety: {geofence: {radius: 80}, max_duration: 300}\ntasks:\n"
                                     "  - {kind: hold, depth: 2, duration: 60}\n")
    said: list[str] = []
    res = run_mission(RunOptions(mission=str(tmp_path / "m.yaml"), lockstep=True, log_dir=str(tmp_path / "logs"),
                                 quiet=True), out=said.append, err=said.append)
    assert res.code == 0, said
    assert res.outcome.startswith("completed, but the filter gated the last"), res.outcome
    assert "estimate_doubtful" in events(read_all(res.log))


def test_preflight_warns_when_another_station_would_keep_the_failsafes_quiet(tmp_path):
    """QGroundControl (255/190) on the same router as murk, and murk relaying a ground station's commands: either
    would keep sending as the vehicle's GCS sysid should murk freeze, and preflight says so."""
    (tmp_path / "m.yaml").write_text("name: shared\nsafety: {max_duration: 60}\ntasks:\n"
                                     "  - {kind: hold, duration: 2}\n")
    stop = threading.Event()
    with SimProcess(seed=2) as sim:
        hub = MavHub(sim.port)
        qgc = Client(hub.port, sysid=255, compid=190)

        def heartbeats() -> None:
            while not stop.wait(0.05):
                qgc.heartbeat()

        beat = threading.Thread(target=heartbeats, daemon=True)
        beat.start()
        try:
            shared, _ = murk_run(tmp_path / "m.yaml", tmp_path / "logs", "--connect", f"tcp:127.0.0.1:{hub.port}",
                                 "--lockstep", "--yes", timeout=300)
        finally:
            stop.set()
            beat.join(5)
            qgc.close()
            hub.close()
    assert shared.returncode == 0, shared.stdout + shared.stderr
    assert "warning: another station as sysid 255 is on the link (255/190" in shared.stdout
    relay, _ = murk_run(tmp_path / "m.yaml", tmp_path / "relay", "--lockstep", "--gcs-udp", "127.0.0.1:14999",
                        "--gcs-udp-commands", timeout=300)
    assert relay.returncode == 0, relay.stdout + relay.stderr
    assert "--gcs-udp-commands relays a ground station's frames to the vehicle" in relay.stdout


def test_renewals_reach_the_keepalive_process_at_most_every_lease_tell_wall_s_and_a_shorter_lease_at_once():
    """The executor renews on every loop iteration; the process hears a renewal at most every LEASE_TELL_WALL_S
    (its terms then lag by no more than that), a floor (hold) and a lease given back (shorter terms) at once."""
    from autonomy import link as link_mod
    from autonomy.lease import LeaseTerms

    class Child:
        def __init__(self):
            self.told = []

        def push(self, *record):
            self.told.append(record)
            return True

    link = link_mod.Link("udpin:127.0.0.1:0")
    try:
        child = link._ka_child = Child()
        for k in range(50):  # a burst of renewals, each a little longer
            link.grant_lease(LeaseTerms(10.0 + k * 0.01, 1e9 + k * 0.01))
        assert len(child.told) == 1  # the first; the rest within LEASE_TELL_WALL_S of it
        link.grant_lease(LeaseTerms(5.0, 1e9))  # shorter: a blocking call's lease given back
        link.grant_lease(LeaseTerms(20.0, 2e9), hold=True)  # the surfacing floor
        assert [r[1].vehicle_until for r in child.told] == [10.0, 5.0, 20.0]
        time.sleep(link_mod.LEASE_TELL_WALL_S * 2)
        link.grant_lease(LeaseTerms(30.0, 3e9))
        assert child.told[-1][1].vehicle_until == 30.0
        assert link.lease_guard.terms.vehicle_until == 30.0  # the thread's own guard hears every renewal
    finally:
        link._ka_child = None
        link.close()
