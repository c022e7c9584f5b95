"""Dynamics against the cited coefficients (vehicle_sim/coefficients.py), driven over MAVLink in lockstep."""

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from simclient import Client, SimProcess, truth_depth, truth_ne

from vehicle_sim.coefficients import HULL
from vehicle_sim.thrusters import body_wrench, motor_thrusts

CALM = {"SIM_CURR_VAR": 0.0, "FS_PILOT_INPUT": 0}  # the clients arm before they stream MANUAL_CONTROL


def steady_speed(force: float, lin: float, quad: float) -> float:
    """Solve force = -lin*u - quad*u|u| for u (lin, quad are the negative Fossen derivatives)."""
    a, b = -quad, -lin
    sgn = math.copysign(1.0, force)
    return sgn * (-b + math.sqrt(b * b + 4 * a * abs(force))) / (2 * a)


def servo_pwms(c: Client) -> list[float]:
    so = c.latest("SERVO_OUTPUT_RAW")
    return [float(getattr(so, f"servo{i}_raw")) for i in range(1, 7)]


def body_speed(ss) -> tuple[float, float]:
    c, s = math.cos(ss.yaw), math.sin(ss.yaw)
    return c * ss.vn + s * ss.ve, -s * ss.vn + c * ss.ve


def armed_client(sim, mode="MANUAL") -> Client:
    c = Client(sim.port)
    c.run(3.0)
    assert c.arm().result == mavlink.MAV_RESULT_ACCEPTED
    if mode != "MANUAL":
        assert c.set_mode(mode).result == mavlink.MAV_RESULT_ACCEPTED
    return c


@pytest.mark.parametrize("x", [500, 1000])
def test_steady_surge_speed_solves_damping_equation(x):
    with SimProcess(seed=2, params=CALM) as sim:
        c = armed_client(sim)
        c.run(25.0, manual=(x, 0, 500, 0))
        fx, fy, _, _ = body_wrench(motor_thrusts(servo_pwms(c)))
        u_expected = steady_speed(fx, HULL.x_u, HULL.x_uu)
        u, v = body_speed(c.latest("SIM_STATE"))
        print(f"surge x={x}: thrust {fx:.2f} N, steady u {u:.3f} m/s, Wu (2018) damping root {u_expected:.3f} m/s")
        assert u == pytest.approx(u_expected, rel=0.05)
        assert abs(v) < 0.05 and abs(fy) < 1e-6


def test_heave_reverse_weaker_than_forward():
    speeds = {}
    for name, z in (("up", 1000), ("down", 0)):
        with SimProcess(seed=2, params=CALM, extra=["--start", "0,0,20"]) as sim:
            c = armed_client(sim)
            c.run(6.0, manual=(0, 0, z, 0))
            thrust_each = motor_thrusts(servo_pwms(c))[4]
            net_down = 2 * thrust_each - 1.5  # a positive vertical output pushes down; +1.5 N buoyancy
            speeds[name] = (c.latest("SIM_STATE").vd, steady_speed(net_down, HULL.z_w, HULL.z_ww), thrust_each)
    up, down = speeds["up"], speeds["down"]
    print(f"heave: up {up[0]:.3f} vs {up[1]:.3f} m/s ({up[2]:.1f} N/thruster), "
          f"down {down[0]:.3f} vs {down[1]:.3f} m/s ({down[2]:.1f} N/thruster)")
    assert up[0] == pytest.approx(up[1], rel=0.05) and down[0] == pytest.approx(down[1], rel=0.05)
    # same PWM offset; ascending uses the thrusters' stronger direction (coefficients.Frame.efficient)
    assert abs(down[2]) < abs(up[2]) and abs(down[0]) < abs(up[0])


def test_deadband_near_1500us():
    with SimProcess(seed=2, params=CALM) as sim:
        c = armed_client(sim)
        # motor PWM = 1500 +- 0.4 * JS_GAIN_DEFAULT * x
        c.run(5.0, manual=(60, 0, 500, 0))  # 1512 / 1488 us: inside the +-25 us deadband
        assert abs(body_speed(c.latest("SIM_STATE"))[0]) < 0.005
        c.run(5.0, manual=(120, 0, 500, 0))  # 1524 / 1476: still inside
        assert abs(body_speed(c.latest("SIM_STATE"))[0]) < 0.005
        c.run(10.0, manual=(200, 0, 500, 0))  # 1540 / 1460: outside
        assert body_speed(c.latest("SIM_STATE"))[0] > 0.02


def test_thrust_step_response_time_constant():
    tau = 0.5
    with SimProcess(seed=2, params={**CALM, "SIM_THR_TAU": tau}) as sim:
        c = armed_client(sim)
        c.set_interval(mavlink.MAVLINK_MSG_ID_SIM_STATE, 50)
        c.run(1.0, step_ms=20, manual=(0, 0, 500, 0))
        t0 = c.t
        start = len(c.log)
        c.run(3.0, step_ms=20, manual=(1000, 0, 500, 0))
        states = [s for s in c.of_type("SIM_STATE", start)]
        pwm = servo_pwms(c)
        x_ss = body_wrench(motor_thrusts(pwm))[0]
        m_u = HULL.mass - HULL.x_udot
        forces, prev_u = [], 0.0
        for s in states:
            u = body_speed(s.msg)[0]
            forces.append((s.t - t0, m_u * s.msg.xacc + (-HULL.x_u - HULL.x_uu * abs(prev_u)) * u))
            prev_u = u
        # first time the recovered thrust reaches 1 - 1/e of its final value ~ tau (the command lands one step late)
        t63 = next(t for t, f in forces if f >= (1 - math.exp(-1)) * x_ss)
        print(f"thrust lag: 63% of {x_ss:.1f} N at {t63:.3f} s (SIM_THR_TAU {tau} s)")
        assert t63 == pytest.approx(tau, abs=0.06)
        assert forces[-1][1] == pytest.approx(x_ss, rel=0.03)


def test_drift_with_the_current_at_zero_thrust():
    with SimProcess(seed=2, params={**CALM, "SIM_CURR_N": 0.2, "SIM_CURR_E": -0.1}) as sim:
        c = Client(sim.port)
        c.run(30.0)
        ss = c.latest("SIM_STATE")
        assert ss.vn == pytest.approx(0.2, abs=0.005) and ss.ve == pytest.approx(-0.1, abs=0.005)
        n, e = truth_ne(ss)
        assert n > 4.0 and e < -2.0


def test_alt_hold_forward_and_yaw_clockwise_only_from_the_gcs_sysid():
    # FS_PILOT_INPUT 0: our client stops its sticks while the other station sends its own
    with SimProcess(seed=2, params=CALM, extra=["--start", "0,0,5"]) as sim:
        c = armed_client(sim, "ALT_HOLD")
        d0 = truth_depth(c.latest("SIM_STATE"))
        c.run(15.0, manual=(500, 0, 500, 0))
        ss = c.latest("SIM_STATE")
        assert truth_ne(ss)[0] > 4.0
        depths = [truth_depth(s.msg) for s in c.of_type("SIM_STATE")[-150:]]
        assert max(abs(d - d0) for d in depths) < 0.2
        yaw0 = ss.yaw
        # a 0.25 rad/s yaw-rate demand for 1.5 s (no Munk moment to help the turn: vehicle_sim/dynamics.py)
        c.run(1.5, manual=(0, 0, 500, 500))
        assert 0.2 < (c.latest("SIM_STATE").yaw - yaw0) % (2 * math.pi) < math.pi  # clockwise = yaw increases
        # the same input from another ground station's sysid is ignored
        other = Client(sim.port, sysid=254, compid=190)
        c.run(3.0, manual=(0, 0, 500, 0))
        n0 = truth_ne(c.latest("SIM_STATE"))[0]
        for _ in range(50):
            other.manual(1000, 0, 500, 0)
            c.heartbeat()
            c.step(100)
        assert abs(truth_ne(c.latest("SIM_STATE"))[0] - n0) < 0.3


def test_rc_channels_override_3_to_6():
    with SimProcess(seed=2, params=CALM, extra=["--start", "0,0,5"]) as sim:
        c = armed_client(sim)
        ignore = 65535

        def rc(ch3=ignore, ch4=ignore, ch5=ignore, ch6=ignore):
            c.send(mavlink.MAVLink_rc_channels_override_message(1, 1, ignore, ignore, ch3, ch4, ch5, ch6, ignore,
                                                                ignore))

        c.run(8.0, every_step=lambda cl: rc(1500, 1500, 1650, 1650))
        ss = c.latest("SIM_STATE")
        u, v = body_speed(ss)
        assert u > 0.2 and v > 0.2  # forward and to the right
        yaw0 = ss.yaw
        c.run(1.0, every_step=lambda cl: rc(1500, 1650, 1500, 1500))
        assert 0.2 < (c.latest("SIM_STATE").yaw - yaw0) % (2 * math.pi) < math.pi
        d0 = truth_depth(c.latest("SIM_STATE"))
        c.run(3.0, every_step=lambda cl: rc(1300, 1500, 1500, 1500))
        assert truth_depth(c.latest("SIM_STATE")) > d0 + 0.5  # throttle below neutral dives


def test_guided_position_and_velocity_targets():
    with SimProcess(seed=2, params=CALM, extra=["--start", "0,0,3"]) as sim:
        c = armed_client(sim, "GUIDED")
        lp = c.latest("LOCAL_POSITION_NED")
        target = (lp.x + 10.0, lp.y, 3.0)
        c.send(mavlink.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, 0b110111111000, *target,
                                                                     0, 0, 0, 0, 0, 0, 0, 0))
        c.run(45.0, manual=(0, 0, 500, 0))
        lp = c.latest("LOCAL_POSITION_NED")
        assert math.dist((lp.x, lp.y, lp.z), target) < 1.0
        # velocity target, refreshed for 5 s, then left alone: the vehicle stops 3 s after the last one
        vel_mask = 0b110111000111
        for _ in range(5):
            c.send(mavlink.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, vel_mask, 0, 0, 0, 0, 0.4, 0,
                                                                         0, 0, 0, 0, 0))
            c.run(1.0, manual=(0, 0, 500, 0))
        c.run(2.0, manual=(0, 0, 500, 0))
        assert c.latest("SIM_STATE").ve > 0.25  # still going 2 s after the last update
        c.run(6.0, manual=(0, 0, 500, 0))
        assert math.hypot(c.latest("SIM_STATE").vn, c.latest("SIM_STATE").ve) < 0.08
