"""BlueROV2 coefficients, in one place, with their sources.

Rigid body, added mass and damping: Wu, C.-J. (2018), *6-DoF Modelling and Control of a Remotely Operated
Vehicle*, Flinders University (BlueROV2, standard 6-thruster vectored frame), as tabulated again by von Benzon et
al. (2022), "An Open-Source Benchmark Simulator: Control of a BlueROV2 Underwater Robot", J. Mar. Sci. Eng. 10(12),
1898. Sign convention of Fossen (2011): added-mass and damping derivatives are negative.

Thrusters: Blue Robotics T200 published performance data at 16 V: about 5.25 kgf forward and 4.1 kgf reverse at
full command, a deadband of +-25 us around 1500 us, thrust rising roughly as the 1.5 power of the command beyond
it (0.5 kgf at 1600 us, 1.7 kgf at 1700 us, 3.2 kgf at 1800 us). Thruster positions: Wu (2018), BlueROV2 frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field

G = 9.80665  # m/s^2
RHO_WATER = 1000.0  # kg/m^3, fresh water as ArduSub's default BARO_SPEC_GRAV = 1.0
ATM_HPA = 1013.25


@dataclass(frozen=True)
class Hull:
    """Wu (2018) identified values for the BlueROV2; units kg, kg m^2, N s/m, N s^2/m^2 (per axis / rad)."""

    mass: float = 11.5
    iz: float = 0.16
    x_udot: float = -5.5
    y_vdot: float = -12.7
    z_wdot: float = -14.57
    n_rdot: float = -0.12
    x_u: float = -4.03
    y_v: float = -6.22
    z_w: float = -5.18
    n_r: float = -0.07
    x_uu: float = -18.18
    y_vv: float = -21.66
    z_ww: float = -36.99
    n_rr: float = -1.55


@dataclass(frozen=True)
class T200:
    """T200 at 16 V: thrust in newtons as a function of PWM, deadband and asymmetry as published."""

    max_forward_n: float = 5.25 * G
    max_reverse_n: float = 4.1 * G
    deadband_us: float = 25.0
    exponent: float = 1.5
    pwm_min: float = 1100.0
    pwm_max: float = 1900.0
    # electrical: ~24 A at full forward thrust (published 16 V data), modelled as a * |thrust|^1.5
    amps_coeff: float = 0.065


@dataclass(frozen=True)
class Frame:
    """The vectored frame: four horizontal thrusters at 45 degrees and two vertical ones, numbered and mixed as
    ArduSub's AP_Motors6DOF SUB_FRAME_VECTORED.

    Each horizontal thruster: position (x forward, y right) in metres and the unit direction (body FRD) along which
    a positive motor output pushes the vehicle; the vertical thrusters push down (+z) for a positive output.
    `efficient` is the output sign at which each T200 delivers its stronger (forward) thrust: the propellers are
    mounted so that driving forward and ascending use the strong direction of every thruster (a mounting choice of
    murk's: ArduSub SITL's thrusters are symmetric and need none; see docs/simulator.md).
    """

    horizontal: tuple = (
        ((0.156, 0.111), (-0.7071, 0.7071)),  # 1 front right
        ((0.156, -0.111), (-0.7071, -0.7071)),  # 2 front left
        ((-0.156, 0.111), (0.7071, 0.7071)),  # 3 rear right
        ((-0.156, -0.111), (0.7071, -0.7071)),  # 4 rear left
    )
    vertical_y: tuple = (0.218, -0.218)  # 5 right, 6 left
    # AP_Motors6DOF's SUB_FRAME_VECTORED factors per motor, in murk's order (forward, lateral, throttle-up,
    # yaw-clockwise); ArduSub's table lists them as (roll, pitch, yaw, throttle, forward, lateral).
    factors: tuple = field(default=(
        (-1.0, 1.0, 0.0, 1.0),
        (-1.0, -1.0, 0.0, -1.0),
        (1.0, 1.0, 0.0, -1.0),
        (1.0, -1.0, 0.0, 1.0),
        (0.0, 0.0, -1.0, 0.0),
        (0.0, 0.0, -1.0, 0.0),
    ))
    efficient: tuple = (-1, -1, 1, 1, -1, -1)


HULL = Hull()
THRUSTER = T200()
FRAME = Frame()
