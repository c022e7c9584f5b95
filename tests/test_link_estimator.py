"""The link against a scripted fake autopilot over loopback TCP, and the filter's late-fix replay."""

import math
import os
import socket
import threading
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autonomy.estimator import Estimator, EstimatorConfig, Measurement
from autonomy.link import Link


class FakeAutopilot:
    """A TCP server that sends what the test scripts and records what the link sends."""

    def __init__(self):
        self.ls = socket.socket()
        self.ls.bind(("127.0.0.1", 0))
        self.ls.listen(1)
        self.port = self.ls.getsockname()[1]
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.received = []
        self.conn = None
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self):
        self.conn, _ = self.ls.accept()
        parser = mavlink.MAVLink(None)
        parser.robust_parsing = True
        while True:
            try:
                data = self.conn.recv(4096)
            except OSError:
                return
            if not data:
                return
            for m in parser.parse_buffer(data) or []:
                self.received.append((time.monotonic(), m))
                if m.get_type() == "PARAM_REQUEST_READ":
                    self.send(mavlink.MAVLink_param_value_message(m.param_id.encode(), 1.0, 9, 1, 0))

    def send(self, msg, comp=1, raw=None):
        self.mav.srcComponent = comp
        buf = raw or msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        while self.conn is None:
            time.sleep(0.01)
        self.conn.sendall(buf)
        return buf

    def heartbeat(self):
        return self.send(mavlink.MAVLink_heartbeat_message(12, 3, 81, 19, 3, 3))


@pytest.fixture
def fake():
    f = FakeAutopilot()
    yield f
    f.ls.close()


def connect(fake) -> Link:
    link = Link(f"tcp:127.0.0.1:{fake.port}")
    threading.Thread(target=lambda: [fake.heartbeat() or time.sleep(0.2) for _ in range(10)], daemon=True).start()
    link.start(heartbeat_timeout=5)
    return link


def test_hostile_duplicate_and_zero_time_messages(fake):
    link = connect(fake)
    try:
        nan_att = mavlink.MAVLink_attitude_message(1000, 0, 0, float("nan"), 0, 0, 0)  # yaw: murk's heading
        fake.send(nan_att)
        unknown_roll = mavlink.MAVLink_attitude_message(1200, float("nan"), 0, 0.4, 0, 0, 0)  # roll: murk reads none
        fake.send(unknown_roll)
        good = fake.send(mavlink.MAVLink_attitude_message(1500, 0.1, 0, 0.5, 0, 0, 0))
        fake.send(None, raw=good)  # an exact duplicate (same sequence number and payload)
        gps = mavlink.MAVLink_gps_input_message(0, 0, 8 | 16 | 32, 0, 0, 3, -353632610, 1491652300, -2.0, 1, 1, 0, 0, 0,
                                                0, 1.2, 1.2, 10, 0)
        fake.send(gps, comp=220)
        time.sleep(0.5)
        assert link.stats.hostile == 1 and link.stats.duplicates == 1
        assert link.stats.unknown_values == 1  # NaN where the spec means "unknown": passed on, counted apart
        assert link.latest["ATTITUDE"].msg.yaw == pytest.approx(0.5)
        rec = link.latest["GPS_INPUT"]
        assert rec.msg.time_usec == 0 and rec.vehicle_time > 0  # stamped at receipt
    finally:
        link.close()


@pytest.mark.serial
def test_vehicle_clock_extrapolates_and_detects_a_reboot(fake):
    link = connect(fake)
    try:
        fake.send(mavlink.MAVLink_system_time_message(0, 100_000))
        time.sleep(0.3)
        t1 = link.clock.now()
        assert t1 >= 100.0
        time.sleep(0.5)  # silent vehicle: the clock keeps running
        assert link.clock.now() == pytest.approx(t1 + 0.5, abs=0.15)
        fake.send(mavlink.MAVLink_system_time_message(0, 2_000))  # time_boot_ms jumped back: one stamp is no proof
        time.sleep(0.3)
        assert link.clock.reboots == 0 and link.stats.implausible_time == 1
        for ms in (2_100, 2_200):  # the new timeline goes on, from two message types: a reboot
            fake.send(mavlink.MAVLink_attitude_message(ms, 0, 0, 0, 0, 0, 0))
        fake.send(mavlink.MAVLink_system_time_message(0, 2_300))
        time.sleep(0.3)
        assert link.clock.reboots == 1 and link.clock.now() >= t1
        assert any(e.kind == "reboot" for e in link.events)
    finally:
        link.close()


@pytest.mark.serial
def test_heartbeats_and_manual_control_keep_going_and_a_pilot_pauses_ours(fake):
    link = connect(fake)
    try:
        time.sleep(2.0)  # the fake vehicle is silent now
        sent = [m.get_type() for _, m in fake.received]
        assert sent.count("HEARTBEAT") >= 2 and sent.count("MANUAL_CONTROL") >= 6
        mc = [m for _, m in fake.received if m.get_type() == "MANUAL_CONTROL"][-1]
        assert (mc.x, mc.y, mc.z, mc.r) == (0, 0, 500, 0)
        qgc = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)  # a pilot at QGroundControl
        fake.send(None, raw=mavlink.MAVLink_manual_control_message(1, 300, 0, 500, 0, 0).pack(qgc))
        time.sleep(0.3)
        assert link.pilot_override
        n_before = sum(1 for _, m in fake.received if m.get_type() == "MANUAL_CONTROL")
        time.sleep(0.5)
        assert sum(1 for _, m in fake.received if m.get_type() == "MANUAL_CONTROL") == n_before
        time.sleep(3.2)  # the pilot let go (PILOT_RELEASE_S)
        assert not link.pilot_override
    finally:
        link.close()


def _moving_north(est: Estimator, upto: float, fix_at: float | None = None, fix_pos=None):
    """DVL at 5 Hz of 1 m/s north, heading 0; the USBL fix inserted in time order."""
    t = 0.0
    while t < upto - 1e-9:
        t = round(t + 0.2, 6)
        est.add(Measurement(t, "heading", np.array([0.0]), np.array([0.01])))
        est.add(Measurement(t, "dvl", np.array([1.0, 0.0, 0.0]), np.full(3, 0.02)))
        if fix_at is not None and abs(t - fix_at) < 1e-9:
            est.add(Measurement(fix_at, "usbl", np.asarray(fix_pos, float), np.full(3, 0.5)))


def test_a_late_usbl_fix_is_applied_at_its_own_time():
    cfg = EstimatorConfig(initial_std=5.0)
    in_order, late, at_arrival = Estimator(cfg), Estimator(cfg), Estimator(cfg)
    fix = (5.0 + 0.3, 0.2, 0.0)  # the vehicle was 5 m north at t = 5 s
    _moving_north(in_order, 10.0, fix_at=5.0, fix_pos=fix)
    _moving_north(late, 10.0)
    late.add(Measurement(5.0, "usbl", np.asarray(fix, float), np.full(3, 0.5)))  # arrives at t = 10
    _moving_north(at_arrival, 10.0)
    at_arrival.add(Measurement(10.0, "usbl", np.asarray(fix, float), np.full(3, 0.5)))
    a, b, c = (e.estimate(10.0) for e in (in_order, late, at_arrival))
    assert np.allclose(a.x, b.x, atol=1e-9) and np.allclose(a.P, b.P, atol=1e-9)
    assert late.stats.late_replays == 1
    assert abs(c.x[0] - a.x[0]) > 1.0  # treating it as current would drag the estimate 5 m back
    assert math.isclose(a.x[0], 10.3, abs_tol=0.6)


def test_non_finite_measurement_is_refused_and_the_state_is_untouched():
    est = Estimator()
    _moving_north(est, 2.0)
    before = est.estimate(2.0)
    with pytest.raises(ValueError):
        est.add(Measurement(2.2, "usbl", np.array([np.nan, 0.0, 0.0]), np.full(3, 1.0)))
    after = est.estimate(2.0)
    assert np.array_equal(before.x, after.x) and np.array_equal(before.P, after.P)


def test_without_dvl_or_usbl_the_filter_fuses_the_autopilots_local_position():
    from autonomy.nav_feed import NavFeed

    est = Estimator()
    feed = NavFeed(est)
    kinds = [feed.feed(mavlink.MAVLink_local_position_ned_message(int(t * 1000), 3.0, -2.0, 1.5, 0, 0, 0), t)
             for t in np.arange(6.0, 20.0, 0.5)]
    assert kinds.count("local") == len(kinds)
    e = est.estimate(20.0)
    assert np.allclose(e.position, [3.0, -2.0, 1.5], atol=0.05) and e.converged


def test_non_loopback_vehicle_asks_first_and_sends_nothing_without_yes(tmp_path):
    import subprocess
    import sys

    murk = os.path.join(os.path.dirname(sys.executable), "murk")
    m = tmp_path / "m.yaml"
    m.write_text("name: real\ntasks:\n  - {kind: hold, duration: 5}\n")
    proc = subprocess.run([murk, "run", str(m), "--connect", "/dev/ttyMURKNONE,115200"], input="n\n",
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1
    assert "ARM the vehicle" in proc.stdout and "Proceed?" in proc.stdout
    assert "not confirmed: nothing was sent" in proc.stderr


@pytest.mark.parametrize("kind", ["dvl", "heading", "depth", "usbl"])
def test_the_filters_update_is_filterpys_ekf_update(kind):
    """The estimator's own linear updates (scalar and Cholesky, Joseph form) against filterpy's general EKF update
    on the same state, covariance and measurement: equal to rounding, over 50 random draws each."""
    from filterpy.kalman import ExtendedKalmanFilter

    from autonomy.estimator import DVL_ROWS, ID, IPSI, N_STATE, POSITION_ROWS
    from learning.angles import wrap

    rows = {"dvl": DVL_ROWS, "usbl": POSITION_ROWS, "heading": np.eye(1, N_STATE, IPSI),
            "depth": np.eye(1, N_STATE, ID)}[kind]
    rng = np.random.default_rng(7)
    for _ in range(50):
        est = Estimator(EstimatorConfig(gate=False))
        a = rng.normal(size=(N_STATE, N_STATE))
        x, P = rng.normal(size=(N_STATE, 1)), a @ a.T + 0.1 * np.eye(N_STATE)
        x[IPSI, 0] = wrap(x[IPSI, 0])
        z = rows @ x[:, 0] + rng.normal(scale=0.5, size=rows.shape[0])
        sigma = rng.uniform(0.05, 1.0, size=rows.shape[0])
        est.ekf.x, est.ekf.P, est.t = x.copy(), P.copy(), 1.0
        est._update(Measurement(1.0, kind, z, sigma))
        ref = ExtendedKalmanFilter(dim_x=N_STATE, dim_z=rows.shape[0])
        ref.x, ref.P = x.copy(), P.copy()
        residual = (lambda u, v: np.array([[wrap(u[0, 0] - v[0, 0])]])) if kind == "heading" else np.subtract
        ref.update(z.reshape(-1, 1), lambda s: rows, lambda s: rows @ s, np.diag(sigma ** 2), residual=residual)
        if kind == "heading":
            ref.x[IPSI, 0] = wrap(ref.x[IPSI, 0])
        np.testing.assert_allclose(est.ekf.x, ref.x, rtol=1e-9, atol=1e-10)
        np.testing.assert_allclose(est.ekf.P, 0.5 * (ref.P + ref.P.T), rtol=1e-9, atol=1e-10)


def test_the_filters_predict_is_filterpys_ekf_predict():
    """murk's EKF state holder against filterpy's ExtendedKalmanFilter with the same motion model: the prediction
    (x by the motion model, then P = F P F^T + Q) bit for bit over 200 random draws, and a whole estimator on
    filterpy's filter against the estimator itself over a random measurement sequence with late fixes, bit for bit
    after every measurement."""
    from filterpy.kalman import ExtendedKalmanFilter

    from autonomy.estimator import IPSI, N_STATE, _Ekf

    class FilterpyEkf(ExtendedKalmanFilter):  # what the estimator's _Ekf was before it was murk's own
        predict_x = _Ekf.predict_x

        def __init__(self):
            super().__init__(dim_x=N_STATE, dim_z=3)
            self.dt = 0.0

    def same(a, b):
        return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()

    rng = np.random.default_rng(37)
    for _ in range(200):
        ours, ref = _Ekf(), FilterpyEkf()
        a = rng.normal(size=(N_STATE, N_STATE))
        x, P = rng.normal(size=(N_STATE, 1)), a @ a.T + 0.1 * np.eye(N_STATE)
        x[IPSI, 0] = rng.uniform(-4.0, 4.0)
        F, Q, dt = np.eye(N_STATE) + rng.normal(scale=0.3, size=(N_STATE, N_STATE)), np.diag(rng.uniform(
            0, 0.1, N_STATE)), float(rng.uniform(0.001, 2.0))
        for f in (ours, ref):
            f.x, f.P, f.F, f.Q, f.dt = x.copy(), P.copy(), F.copy(), Q.copy(), dt
            f.predict()
        assert same(ours.x, ref.x) and same(ours.P, ref.P)

    est = Estimator()
    on_filterpy = Estimator()
    on_filterpy.ekf = FilterpyEkf()
    on_filterpy._init_state()
    on_filterpy._base = (on_filterpy.ekf.x.copy(), on_filterpy.ekf.P.copy(), None)
    t, pos = 0.0, np.zeros(3)
    for i in range(400):
        t += float(rng.uniform(0.05, 0.3))
        pos = pos + rng.normal(scale=0.05, size=3)
        r = rng.uniform()
        if r < 0.4:
            feed = ("dvl", t, tuple(rng.normal(scale=0.05, size=3)), 0.2)
        elif r < 0.6:
            feed = ("heading", t, float(rng.uniform(-math.pi, math.pi)))
        elif r < 0.8:
            feed = ("depth", t, float(pos[2]))
        else:  # a fix measured up to 3 s ago: a late one rewinds the filter and replays what came after
            feed = ("usbl", t, tuple(pos + rng.normal(scale=0.5, size=3)), t - float(rng.uniform(0, 3)))
        for e in (est, on_filterpy):
            getattr(e, feed[0])(*feed[1:])
        assert same(est.ekf.x, on_filterpy.ekf.x) and same(est.ekf.P, on_filterpy.ekf.P), i
        a, b = est.estimate(t + 0.5), on_filterpy.estimate(t + 0.5)
        assert same(a.x, b.x) and same(a.P, b.P) and a.converged == b.converged
    assert est.stats == on_filterpy.stats and est.stats.late_replays > 0 and est.stats.usbl_used > 0
