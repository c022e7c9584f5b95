"""BlueROV2-class rigid body in surge, sway, heave and yaw (roll and pitch held level), in a current.

Fossen's (2011) equations with diagonal rigid-body + added mass M, the rigid-body Coriolis terms, linear +
quadratic damping D(nu_r) on the water-relative velocity nu_r = nu - nu_c, and the net buoyancy:

    (m - X_udot) du_r/dt = X + m v_r r + X_u u_r + X_u|u| |u_r| u_r
    (m - Y_vdot) dv_r/dt = Y - m u_r r + Y_v v_r + Y_v|v| |v_r| v_r
    (m - Z_wdot) dw/dt   = Z - B_net + Z_w w + Z_w|w| |w| w
    (I_z - N_rdot) dr/dt = N + N_r r + N_r|r| |r| r

The added-mass Coriolis matrix C_A is left out: with Wu's (2018) added masses its Munk moment
(Y_vdot - X_udot) u_r v_r turns a vehicle translating diagonally at about 1 rad/s (MANUAL, forward and lateral
sticks, no heading hold), which neither ArduSub SITL's submarine model nor BlueROV2 pilots see; Wu identified each
axis on its own, so that coupling of this bluff frame was never measured (docs/simulator.md). C_RB keeps the
kinematic coupling of a turning body and, like C_A, does no work.

The current is steady in NED plus a slow Gauss-Markov variation per horizontal axis; its own acceleration is
neglected (it varies over minutes). Integration: fixed step, damping implicit (stable at the 50 Hz step for the
fast yaw mode, exact steady states), positions by the trapezoid rule. Units: metres, seconds, radians, NED.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .coefficients import HULL, Hull


@dataclass
class TrueState:
    """Ground truth. n, e, d: NED position of the vehicle (m, d = depth below the surface); psi: heading (rad);
    u_r, v_r: water-relative body velocity (m/s); w: heave velocity (m/s, down); r: yaw rate (rad/s, clockwise)."""

    n: float = 0.0
    e: float = 0.0
    d: float = 0.0
    psi: float = 0.0
    u_r: float = 0.0
    v_r: float = 0.0
    w: float = 0.0
    r: float = 0.0
    # ground-referenced body velocity and body acceleration of the last step, for sensors and SIM_STATE
    u: float = 0.0
    v: float = 0.0
    ax: float = 0.0
    ay: float = 0.0
    az: float = 0.0

    def ned_velocity(self) -> tuple[float, float, float]:
        c, s = math.cos(self.psi), math.sin(self.psi)
        return c * self.u - s * self.v, s * self.u + c * self.v, self.w


class Current:
    """Ambient current, NED m/s: steady (n, e) plus a Gauss-Markov variation of std `var` and time constant `tau`."""

    def __init__(self, rng: np.random.Generator, steady=(0.0, 0.0), var: float = 0.0, tau: float = 120.0):
        self.rng = rng
        self.steady = steady
        self.var = var
        self.tau = tau
        self.dev = [float(x) for x in rng.normal(0.0, 1.0, 2) * var]

    def step(self, dt: float) -> tuple[float, float]:
        if self.var > 0:
            a = math.exp(-dt / self.tau)
            q = self.var * math.sqrt(1.0 - a * a)
            z = self.rng.standard_normal(2)
            self.dev = [a * self.dev[0] + q * z[0], a * self.dev[1] + q * z[1]]
        else:
            self.dev = [0.0, 0.0]
        return self.steady[0] + self.dev[0], self.steady[1] + self.dev[1]


class RigidBody:
    """Integrates TrueState under body wrench (X, Y, Z, N), net buoyancy and current."""

    def __init__(self, hull: Hull = HULL, water_depth: float = 40.0, net_buoyancy: float = 1.5):
        self.h = hull
        self.water_depth = water_depth
        self.net_buoyancy = net_buoyancy
        self.m_u = hull.mass - hull.x_udot
        self.m_v = hull.mass - hull.y_vdot
        self.m_w = hull.mass - hull.z_wdot
        self.m_r = hull.iz - hull.n_rdot
        self.state = TrueState()

    def step(self, wrench: tuple[float, float, float, float], current_ne: tuple[float, float], dt: float) -> None:
        h, s = self.h, self.state
        fx, fy, fz, mz = wrench
        u_r, v_r, w, r = s.u_r, s.v_r, s.w, s.r
        # explicit coupling forces, implicit damping: m (x' - x) / dt = F - d(|x|) x'
        cx = fx + h.mass * v_r * r
        cy = fy - h.mass * u_r * r
        cz = fz - self.net_buoyancy
        cn = mz
        u_new = (self.m_u * u_r + dt * cx) / (self.m_u + dt * (-h.x_u - h.x_uu * abs(u_r)))
        v_new = (self.m_v * v_r + dt * cy) / (self.m_v + dt * (-h.y_v - h.y_vv * abs(v_r)))
        w_new = (self.m_w * w + dt * cz) / (self.m_w + dt * (-h.z_w - h.z_ww * abs(w)))
        r_new = (self.m_r * r + dt * cn) / (self.m_r + dt * (-h.n_r - h.n_rr * abs(r)))

        psi_old = s.psi
        psi_new = psi_old + 0.5 * (r + r_new) * dt
        cn_, ce_ = current_ne
        # ground velocity = water-relative velocity + current (body frame)
        c0, s0 = math.cos(psi_old), math.sin(psi_old)
        c1, s1 = math.cos(psi_new), math.sin(psi_new)
        vn0, ve0 = c0 * u_r - s0 * v_r + cn_, s0 * u_r + c0 * v_r + ce_
        vn1, ve1 = c1 * u_new - s1 * v_new + cn_, s1 * u_new + c1 * v_new + ce_
        s.n += 0.5 * (vn0 + vn1) * dt
        s.e += 0.5 * (ve0 + ve1) * dt
        d_new = s.d + 0.5 * (w + w_new) * dt
        # the surface and the sea floor bound the depth; the vehicle stops against them
        if d_new < 0.0:
            d_new, w_new = 0.0, max(w_new, 0.0)
        floor = self.water_depth - 0.2
        if d_new > floor:
            d_new, w_new = floor, min(w_new, 0.0)
        u_g_old, v_g_old = s.u, s.v
        s.d = d_new
        s.psi = math.atan2(math.sin(psi_new), math.cos(psi_new))
        s.u_r, s.v_r, s.w, s.r = u_new, v_new, w_new, r_new
        s.u = c1 * vn1 + s1 * ve1
        s.v = -s1 * vn1 + c1 * ve1
        s.ax = (s.u - u_g_old) / dt
        s.ay = (s.v - v_g_old) / dt
        s.az = (w_new - w) / dt
