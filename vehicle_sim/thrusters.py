"""T200 thrusters on the vectored frame: ArduSub's motor mixing, the thrust curve and the thrust lag.

The autopilot asks for normalised axis demands (forward, lateral, throttle-up, yaw-clockwise, each -1..1);
`mix` turns them into per-motor PWM the way ArduSub's AP_Motors6DOF does (factors, then a common scale-down when a
motor would saturate); `thrust_from_pwm` is the steady thrust of one T200; `Thrusters.step` lags each thrust
towards its steady value with a first-order time constant and sums the body forces and yaw moment.
"""

from __future__ import annotations

import math

from .coefficients import FRAME, T200, THRUSTER, Frame

N_MOTORS = 6


def mix(forward: float, lateral: float, throttle: float, yaw: float, frame: Frame = FRAME) -> list[float]:
    """Normalised axis demands -> motor PWM (us), 1100..1900, 1500 neutral."""
    outs = [f[0] * forward + f[1] * lateral + f[2] * throttle + f[3] * yaw for f in frame.factors]
    peak = max(abs(o) for o in outs)
    scale = 1.0 / peak if peak > 1.0 else 1.0
    return [1500.0 + 400.0 * o * scale for o in outs]


def thrust_from_pwm(pwm: float, efficient: int = 1, t200: T200 = THRUSTER) -> float:
    """Steady thrust (N) of one T200 along its positive-output direction at a PWM command: deadband, then a
    1.5-power rise; the direction opposite to `efficient` (the output sign of its stronger thrust) is weaker."""
    pwm = min(max(pwm, t200.pwm_min), t200.pwm_max)
    span = (t200.pwm_max - t200.pwm_min) / 2.0 - t200.deadband_us  # 375 us of active range each way
    if pwm > 1500.0 + t200.deadband_us:
        s = (pwm - 1500.0 - t200.deadband_us) / span
        return (t200.max_forward_n if efficient > 0 else t200.max_reverse_n) * s**t200.exponent
    if pwm < 1500.0 - t200.deadband_us:
        s = (1500.0 - t200.deadband_us - pwm) / span
        return -(t200.max_reverse_n if efficient > 0 else t200.max_forward_n) * s**t200.exponent
    return 0.0


def motor_thrusts(pwms: list[float], frame: Frame = FRAME) -> list[float]:
    """Per-motor steady thrust (N, along each motor's positive-output direction) for a set of PWMs."""
    return [thrust_from_pwm(p, e) for p, e in zip(pwms, frame.efficient, strict=True)]


def body_wrench(thrusts: list[float], frame: Frame = FRAME) -> tuple[float, float, float, float]:
    """Per-motor thrusts (N, along each positive-output direction) -> body force X (forward), Y (right), Z (down) in N
    and yaw moment N (clockwise), N m."""
    fx = fy = mz = 0.0
    for t, ((px, py), (dx, dy)) in zip(thrusts[:4], frame.horizontal, strict=True):
        tx, ty = t * dx, t * dy
        fx += tx
        fy += ty
        mz += px * ty - py * tx
    fz = thrusts[4] + thrusts[5]  # a positive output pushes down
    mz_v = 0.0  # vertical thrusters sit on the y axis: they roll, and roll is held level
    return fx, fy, fz, mz + mz_v


class Thrusters:
    """Six thrusters with first-order thrust lag; `tau` s (SIM_THR_TAU)."""

    def __init__(self, tau: float = 0.1):
        self.tau = tau
        self.pwm = [1500.0] * N_MOTORS
        self.thrust = [0.0] * N_MOTORS

    def step(self, pwm: list[float], dt: float) -> tuple[float, float, float, float]:
        self.pwm = list(pwm)
        alpha = 1.0 if self.tau <= 0 else 1.0 - math.exp(-dt / self.tau)
        self.thrust = [t + alpha * (f - t) for t, f in zip(self.thrust, motor_thrusts(pwm), strict=True)]
        return body_wrench(self.thrust)

    def current_amps(self) -> float:
        return sum(THRUSTER.amps_coeff * abs(t) ** 1.5 for t in self.thrust)
