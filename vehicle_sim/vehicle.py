"""The whole simulated vehicle without the wire: physics, sensors, the autopilot's estimate and the autopilot.

`Vehicle.step()` advances vehicle time by one fixed physics step (PHYSICS_HZ) and returns what the sensors
produced in it (DVL reports, USBL fixes that have just arrived), for the telemetry to put on the wire. One seed
gives every random stream its own generator (numpy SeedSequence.spawn), so a run is reproducible in lockstep.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field

import numpy as np

from .ap_estimate import ApEstimate
from .autopilot import Autopilot
from .dynamics import Current, RigidBody
from .faults import Faults
from .geodesy import Origin
from .params import Params
from .sensors.battery import Battery
from .sensors.depth import DepthSensor, depth_from_pressure
from .sensors.dvl import Dvl, DvlReport
from .sensors.imu import Imu
from .sensors.usbl import Usbl, UsblFix
from .thrusters import Thrusters, mix

PHYSICS_HZ = 50
DT = 1.0 / PHYSICS_HZ
DEADBAND_COMP = 0.0625  # normalised motor output that just clears the T200 deadband (25 us of 400)


@dataclass
class StepOutput:
    dvl: DvlReport | None = None
    usbl: list[UsblFix] = field(default_factory=list)


class Vehicle:
    def __init__(self, params: Params, seed: int = 0, origin: Origin | None = None,
                 start: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)):
        self.p = params
        self.seed = seed
        self.origin = origin or Origin()
        rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(7)]
        self.rng_faults = rngs[6]
        self.body = RigidBody(water_depth=params["SIM_WATER_DEPTH"], net_buoyancy=params["SIM_BUOYANCY"])
        self.body.state.n, self.body.state.e, self.body.state.d, self.body.state.psi = start
        self.current = Current(rngs[0], (params["SIM_CURR_N"], params["SIM_CURR_E"]), params["SIM_CURR_VAR"],
                               params["SIM_CURR_TAU"])
        self.current_ne = self.current.step(0.0) if params["SIM_CURR_VAR"] > 0 else (params["SIM_CURR_N"],
                                                                                   params["SIM_CURR_E"])
        self.thrusters = Thrusters(params["SIM_THR_TAU"])
        self.dvl = Dvl(rngs[1], params["SIM_DVL_NOISE"], params["SIM_DVL_BIAS"], params["SIM_DVL_BIAS_TAU"],
                       params["SIM_DVL_SCALE"], params["SIM_DVL_MAXALT"])
        self.usbl = Usbl(rngs[2])
        self.depth_sensor = DepthSensor(rngs[3])
        self.imu = Imu(rngs[4])
        self.battery = Battery(params["SIM_BATT_VOLTAGE"], params["SIM_BATT_CAP_AH"])
        self.estimate = ApEstimate()
        self.estimate.n, self.estimate.e = start[0], start[1]  # it powered up knowing where it was (a surface fix)
        self.estimate.position_from = params["SIM_POS_DELAY"]
        self.origin_set = False  # a ground station set the EKF origin (SET_GPS_GLOBAL_ORIGIN)
        self._origin_known = params["SIM_POS_DELAY"] <= 0
        self.autopilot = Autopilot(params, self.estimate, self.origin)
        self.faults = Faults(params)
        self.ticks = 0  # physics steps since boot
        self.pwm = [1500.0] * 6
        self.demands = (0.0, 0.0, 0.0, 0.0)  # the autopilot's last (forward, lateral, throttle, yaw), normalised
        self.pressure_hpa = 0.0
        self.compass = 0.0
        self.last_dvl: DvlReport | None = None
        self.last_usbl: UsblFix | None = None
        self._next_dvl = 1.0 / params["SIM_DVL_RATE"]
        self._next_usbl = 1.0 / params["SIM_USBL_RATE"]
        self._usbl_flight: list[tuple[float, int, UsblFix]] = []  # fixes still travelling through the water
        self._usbl_count = 0

    @property
    def time(self) -> float:
        """Vehicle seconds since boot."""
        return self.ticks * DT

    @property
    def origin_known(self) -> bool:
        """The EKF has an origin: from SIM_POS_DELAY s after boot on (at once by default), or once a ground station
        set one; it stays, as ArduPilot's EKF origin does. Till then no GPS_GLOBAL_ORIGIN, HOME_POSITION nor
        LOCAL_POSITION_NED goes out."""
        if not self._origin_known and (self.origin_set or self.time >= self.p["SIM_POS_DELAY"] - 1e-9):
            self._origin_known = True
        return self._origin_known

    @property
    def beacon(self) -> tuple[float, float, float]:
        return self.p["SIM_BEACON_N"], self.p["SIM_BEACON_E"], self.p["SIM_BEACON_D"]

    def apply_param(self, name: str) -> None:
        """React to a parameter set at run time."""
        p = self.p
        if name == "SIM_BUOYANCY":
            self.body.net_buoyancy = p[name]
        elif name == "SIM_WATER_DEPTH":
            self.body.water_depth = p[name]
        elif name in ("SIM_CURR_N", "SIM_CURR_E"):
            self.current.steady = (p["SIM_CURR_N"], p["SIM_CURR_E"])
        elif name == "SIM_CURR_VAR":
            self.current.var = p[name]
        elif name == "SIM_CURR_TAU":
            self.current.tau = p[name]
        elif name == "SIM_THR_TAU":
            self.thrusters.tau = p[name]
        elif name == "SIM_DVL_NOISE":
            self.dvl.noise = p[name]
        elif name == "SIM_DVL_BIAS":
            self.dvl.bias_std = p[name]
        elif name == "SIM_DVL_BIAS_TAU":
            self.dvl.bias_tau = p[name]
        elif name == "SIM_DVL_MAXALT":
            self.dvl.max_alt = p[name]
        elif name == "SIM_LEAK":
            self.autopilot.leak = bool(p[name])  # the leak detector is read at once, as a GPIO pin is
        elif name == "SIM_BATT_VOLTAGE":
            self.battery.full_volts = p[name]
        elif name == "SIM_POS_DELAY":
            self.estimate.position_from = p[name]
        self.faults.param_changed(name, self.time)

    def shift_origin(self, lat: float, lon: float, alt: float) -> None:
        """SET_GPS_GLOBAL_ORIGIN: the world stays put, the local frame moves with the datum."""
        dn, de = self.origin.to_ne(lat, lon)
        s = self.body.state
        s.n, s.e = s.n - dn, s.e - de
        self.estimate.shift(-dn, -de)
        self.origin.lat, self.origin.lon, self.origin.alt = lat, lon, alt
        self.origin_set = True

    def step(self) -> StepOutput:
        p, s, ap = self.p, self.body.state, self.autopilot
        now = self.time + DT
        out = StepOutput()
        # sensors feeding the autopilot's estimate at the physics rate
        self.compass = self.imu.compass(s.psi, p["SIM_HDG_RND"])
        self.estimate.attitude(self.compass, self.imu.gyro_z(s.r), DT)
        self.pressure_hpa = self.depth_sensor.pressure_hpa(s.d, p["SIM_BARO_RND"])
        depth = depth_from_pressure(self.pressure_hpa, self.p["BARO_SPEC_GRAV"], self.p["BARO2_GND_PRESS"] / 100.0)
        self.estimate.depth(depth, self.imu.accel_down(s.az), DT)
        # autopilot -> mixer -> thrusters -> rigid body; the flight mode's own hand-overs (ArduSub's fast loop)
        # come before the failsafes (its scheduled tasks), so a mode a failsafe sets is announced before it is left
        ap.surface_check()
        ap.check_failsafes(now, bool(p["SIM_LEAK"]), self.battery.volts, self.battery.used_ah * 1000.0)
        demands = ap.update(now, DT)
        self.demands = demands
        if ap.armed:
            pwm = mix(*demands)
            if ap.mode != "MANUAL":
                pwm = [_clear_deadband(x) for x in pwm]
        else:
            pwm = [1500.0] * 6
        self.pwm = pwm
        wrench = self.thrusters.step(pwm, DT)
        self.current_ne = self.current.step(DT)
        self.body.step(wrench, self.current_ne, DT)
        self.battery.step(self.thrusters.current_amps(), DT, p["SIM_BATT_DRAIN"])
        self.ticks += 1
        # DVL
        vn, ve, _ = s.ned_velocity()
        self.dvl.integrate(vn, ve, s.w, s.r, DT)
        if now + 1e-9 >= self._next_dvl:
            self._next_dvl += 1.0 / p["SIM_DVL_RATE"]
            altitude = self.body.water_depth - s.d
            rep = self.dvl.report(now, altitude, not self.faults.active("dvl", now), s.psi)
            self.estimate.dvl(now, rep.delta, rep.velocity, rep.locked, rep.dt, rep.altitude)
            self.last_dvl = out.dvl = rep
        # USBL: a ping now, its fix arrives after the acoustic and processing latency
        if now + 1e-9 >= self._next_usbl:
            self._next_usbl += 1.0 / p["SIM_USBL_RATE"]
            fix = self.usbl.measure(now, (s.n, s.e, s.d), self.beacon, p)
            if fix is not None and not self.faults.active("usbl", now):
                self._usbl_count += 1
                heapq.heappush(self._usbl_flight, (fix.arrives_at, self._usbl_count, fix))
        while self._usbl_flight and self._usbl_flight[0][0] <= now + 1e-9:
            fix = heapq.heappop(self._usbl_flight)[2]
            out.usbl.append(fix)
            self.last_usbl = fix
            if p["SIM_AP_USBL"]:
                self.estimate.usbl(fix.n, fix.e, fix.sigma)
        return out


def _clear_deadband(pwm: float) -> float:
    """Autopilot modes command thrust through the T200 deadband, as a tuned ArduSub does with MOT_PWM settings."""
    o = (pwm - 1500.0) / 400.0
    if abs(o) < 1e-3:
        return 1500.0
    o = math.copysign(DEADBAND_COMP + (1.0 - DEADBAND_COMP) * abs(o), o)
    return 1500.0 + 400.0 * o
