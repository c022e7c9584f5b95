"""The autopilot's own navigation estimate, as ArduSub's EKF3 with ExtNav (DVL) sources produces it.

Heading: gyro integration corrected towards the compass. Depth and vertical speed: the accelerometer predicts,
the pressure sensor corrects (a complementary alpha-beta filter). Horizontal position: dead reckoning on the DVL's
position deltas rotated by the estimated heading, so it drifts exactly as the DVL does; with SIM_AP_USBL = 1 each
USBL fix also pulls it back by a scalar Kalman gain. A position exists once the DVL has delivered WARMUP_REPORTS
locked reports and the vehicle time has reached `position_from` (SIM_POS_DELAY: ArduSub's EKF takes its time before
it uses a position source), and is lost after LOCK_TIMEOUT s without a locked report (GUIDED, AUTO, CIRCLE and
POSHOLD need it). `baro_depth` is the pressure sensor's last depth, which ArduSub's surface detector reads.

The EKF's normalised velocity variance (what ArduSub's EKF failsafe compares with FS_EKF_THRESH) is modelled as the
time since the last locked DVL report over LOCK_TIMEOUT: 0 while the DVL aids, 1 when the position is given up.
The DVL's range to the floor (its DISTANCE_SENSOR) is the rangefinder that SURFTRAK and terrain frames use.
"""

from __future__ import annotations

import math

WARMUP_REPORTS = 10
LOCK_TIMEOUT = 3.0  # s
HEADING_GAIN = 0.02  # per 50 Hz step towards the compass
DEPTH_ALPHA, DEPTH_BETA = 0.05, 0.005
DR_GROWTH = 0.02  # m^2/s of position variance growth of dead reckoning (for USBL fusion gains)


def wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


class ApEstimate:
    def __init__(self):
        self.n = self.e = 0.0
        self.vn = self.ve = 0.0
        self.d = 0.0
        self.vd = 0.0
        self.psi = 0.0
        self.r = 0.0
        self.var = 1.0  # horizontal position variance, m^2
        self.locked_reports = 0
        self.last_lock = -math.inf
        self.altitude: float | None = None  # m above the floor from the last locked DVL report
        self.baro_depth = 0.0  # m, the pressure sensor's last reading
        self.position_from = 0.0  # vehicle s before which the EKF has no position (SIM_POS_DELAY)
        self._heading_init = False
        self._depth_init = False

    def has_position(self, now: float) -> bool:
        return (now >= self.position_from - 1e-9 and self.locked_reports >= WARMUP_REPORTS
                and now - self.last_lock <= LOCK_TIMEOUT)

    def velocity_variance(self, now: float) -> float:
        """Normalised velocity variance: 0 before velocity aiding has started and while the DVL aids."""
        if self.locked_reports == 0:
            return 0.0
        return max(0.0, now - self.last_lock) / LOCK_TIMEOUT

    def rangefinder(self, now: float) -> float | None:
        """Altitude above the floor (m) while the DVL holds bottom lock, else None."""
        return self.altitude if now - self.last_lock <= LOCK_TIMEOUT else None

    def attitude(self, compass: float, gyro_r: float, dt: float) -> None:
        if not self._heading_init:
            self.psi, self._heading_init = compass, True
        self.r = gyro_r
        self.psi = wrap(self.psi + gyro_r * dt)
        self.psi = wrap(self.psi + HEADING_GAIN * wrap(compass - self.psi))

    def depth(self, measured: float, accel_down: float, dt: float) -> None:
        """Pressure depth (m) fused with the accelerometer's vertical acceleration (m/s^2, down) that predicts it."""
        self.baro_depth = measured
        if not self._depth_init:
            self.d, self._depth_init = measured, True
        self.vd += accel_down * dt
        self.d += self.vd * dt
        res = measured - self.d
        self.d += DEPTH_ALPHA * res
        self.vd += DEPTH_BETA * res / dt

    def dvl(self, now: float, delta: tuple[float, float, float], velocity: tuple[float, float, float],
            locked: bool, dt: float, altitude: float | None = None) -> None:
        if not locked:
            return
        self.altitude = altitude
        c, s = math.cos(self.psi), math.sin(self.psi)
        self.n += c * delta[0] - s * delta[1]
        self.e += s * delta[0] + c * delta[1]
        self.vn = c * velocity[0] - s * velocity[1]
        self.ve = s * velocity[0] + c * velocity[1]
        self.var += DR_GROWTH * dt
        self.locked_reports += 1
        self.last_lock = now

    def usbl(self, n: float, e: float, sigma: float) -> None:
        k = self.var / (self.var + sigma * sigma)
        self.n += k * (n - self.n)
        self.e += k * (e - self.e)
        self.var *= 1.0 - k

    def shift(self, dn: float, de: float) -> None:
        self.n += dn
        self.e += de
