"""Pressure sensor (Bar30 on SCALED_PRESSURE2): absolute pressure from depth plus white noise (SIM_BARO_RND, m)."""

from __future__ import annotations

import numpy as np

from ..coefficients import ATM_HPA, RHO_WATER, G

HPA_PER_M = RHO_WATER * G / 100.0


class DepthSensor:
    def __init__(self, rng: np.random.Generator):
        self.rng = rng

    def pressure_hpa(self, depth: float, noise_m: float) -> float:
        return ATM_HPA + HPA_PER_M * (depth + noise_m * float(self.rng.standard_normal()))


def depth_from_pressure(press_hpa: float, specific_gravity: float = 1.0, ground_hpa: float = ATM_HPA) -> float:
    """The autopilot's depth from the sensor, as ArduSub converts it: against the ground pressure it calibrated
    (BARO2_GND_PRESS) in water of BARO_SPEC_GRAV (the simulated water is fresh and its surface at ATM_HPA: other
    settings bias the autopilot's depth as they would on a vehicle set up wrongly)."""
    return (press_hpa - ground_hpa) / (HPA_PER_M * specific_gravity)
