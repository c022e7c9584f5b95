"""ArduSub's failsafes (ArduSub/failsafe.cpp, AP_BattMonitor), checked once per physics step.

Each check keeps ArduSub's latching, texts and severities: the GCS failsafe acts once per loss and only while armed,
warns "MYGCS: <sysid>, heartbeat lost" every 30 s while the GCS is silent (armed or not) and says "GCS Failsafe
Cleared" when it comes back; the pilot-input failsafe acts once ("Lost manual control") and stays latched while no
input comes, armed or not (ArduSub hardware; SITL builds compile this check out, docs/simulator.md); the leak
failsafe warns "Leak Detected" every 20 s while wet and surfaces once; the battery failsafe latches for the rest of
the run once the voltage has stayed below BATT_LOW_VOLT for BATT_LOW_TIMER; the EKF failsafe trips after 2 s of a
velocity variance above FS_EKF_THRESH ("EKF bad").

`critical()` is ArduSub's any_failsafe_triggered(): pilot input, battery, GCS or EKF (a leak is not among them).
What a failsafe does to the vehicle goes through the `Actions` the autopilot hands in.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from .params import Params

SEV_CRITICAL, SEV_WARNING, SEV_INFO = 2, 4, 6
GCS_WARN_PERIOD_S = 30.0
LEAK_WARN_PERIOD_S = 20.0
EKF_WARN_PERIOD_S = 20.0
EKF_BAD_FOR_S = 2.0  # "Bad EKF for 2 solid seconds triggers failsafe"
FS_GCS_WARN, FS_GCS_DISARM, FS_GCS_HOLD, FS_GCS_SURFACE = 1, 2, 3, 4
FS_PILOT_DISARM = 2
FS_LEAK_SURFACE = 2
FS_EKF_DISARM = 2
BATT_WARN, BATT_DISARM, BATT_SURFACE = 1, 2, 3


@dataclass
class Actions:
    """What a failsafe may do, provided by the autopilot."""

    say: Callable[[str, int], None]
    disarm: Callable[[str], None]
    set_mode: Callable[[str], bool]  # mode name -> whether the change was made
    neutral_sticks: Callable[[], None]


@dataclass
class Inputs:
    """What the checks read each step."""

    now: float
    armed: bool
    gcs_sysid: int
    last_gcs: float  # vehicle s of the last GCS heartbeat (or pilot input) from MAV_GCS_SYSID; -inf never
    last_pilot: float  # vehicle s of the last MANUAL_CONTROL / RC override from MAV_GCS_SYSID
    leak: bool
    volts: float
    used_mah: float
    velocity_variance: float  # the EKF's normalised velocity variance


class Failsafes:
    def __init__(self, params: Params, actions: Actions):
        self.p = params
        self.act = actions
        self.gcs = False
        self.pilot = False
        self.leak = False
        self.battery = False
        self.ekf = False
        self._last_gcs_warn = -math.inf
        self._last_leak_warn = -math.inf
        self._last_ekf_warn = -math.inf
        self._ekf_good_at = 0.0
        self._batt_low_since: float | None = None

    def critical(self) -> bool:
        """ArduSub's any_failsafe_triggered(): what makes HEARTBEAT system_status MAV_STATE_CRITICAL."""
        return self.pilot or self.battery or self.gcs or self.ekf

    def check(self, x: Inputs) -> None:
        self._gcs(x)
        self._pilot(x)
        self._leak(x)
        self._battery(x)
        self._ekf(x)

    def _gcs(self, x: Inputs) -> None:
        action = int(self.p["FS_GCS_ENABLE"])
        if action == 0 or x.last_gcs == -math.inf:  # disabled, or never had contact with a GCS
            return
        if x.now - x.last_gcs < self.p["FS_GCS_TIMEOUT"]:
            if self.gcs:
                self.act.say("GCS Failsafe Cleared", SEV_WARNING)
            self.gcs = False
            return
        if x.now - self._last_gcs_warn > GCS_WARN_PERIOD_S:
            self._last_gcs_warn = x.now
            self.act.say(f"MYGCS: {x.gcs_sysid}, heartbeat lost", SEV_WARNING)
        if self.gcs or not x.armed:
            return
        self.gcs = True
        if action == FS_GCS_DISARM:
            self.act.disarm("GCS failsafe")
        elif action == FS_GCS_HOLD and not self.act.set_mode("ALT_HOLD"):
            self.act.disarm("GCS failsafe, depth hold failed")
        elif action == FS_GCS_SURFACE and not self.act.set_mode("SURFACE"):
            self.act.disarm("GCS failsafe, surface failed")

    def _pilot(self, x: Inputs) -> None:
        action = int(self.p["FS_PILOT_INPUT"])
        if action == 0:
            self.pilot = False
            return
        if x.now < x.last_pilot + self.p["FS_PILOT_TIMEOUT"]:
            self.pilot = False
            return
        if self.pilot:
            return  # only act once
        self.pilot = True
        self.act.say("Lost manual control", SEV_CRITICAL)
        self.act.neutral_sticks()
        if action == FS_PILOT_DISARM:
            self.act.disarm("pilot input failsafe")

    def _leak(self, x: Inputs) -> None:
        action = int(self.p["FS_LEAK_ENABLE"])
        if not x.leak or action == 0:
            self.leak = False
            return
        if x.now > self._last_leak_warn + LEAK_WARN_PERIOD_S:
            self._last_leak_warn = x.now
            self.act.say("Leak Detected", SEV_CRITICAL)
        if self.leak:
            return
        self.leak = True
        if action == FS_LEAK_SURFACE and x.armed:
            self.act.set_mode("SURFACE")

    def _battery(self, x: Inputs) -> None:
        low = self.p["BATT_LOW_VOLT"]
        if self.battery or low <= 0 or self.p["BATT_LOW_TIMER"] <= 0:
            return  # latched for the rest of the run once triggered, as AP_BattMonitor's state only rises
        if x.volts >= low:
            self._batt_low_since = None
            return
        if self._batt_low_since is None:
            self._batt_low_since = x.now
        if x.now - self._batt_low_since < self.p["BATT_LOW_TIMER"]:
            return
        self.battery = True
        self.act.say(f"Battery 1 is low {x.volts:.2f}V used {x.used_mah:.0f} mAh", SEV_WARNING)
        action = int(self.p["BATT_FS_LOW_ACT"])
        if action == BATT_SURFACE:
            self.act.set_mode("SURFACE")
        elif action == BATT_DISARM:
            self.act.disarm("battery failsafe")

    def _ekf(self, x: Inputs) -> None:
        action = int(self.p["FS_EKF_ACTION"])
        if action == 0 or x.velocity_variance < self.p["FS_EKF_THRESH"]:
            self._ekf_good_at = x.now
            self.ekf = False
            return
        if x.now < self._ekf_good_at + EKF_BAD_FOR_S:
            self.ekf = False
            return
        if self.ekf:
            return
        self.ekf = True
        if x.now > self._last_ekf_warn + EKF_WARN_PERIOD_S:
            self._last_ekf_warn = x.now
            self.act.say("EKF bad", SEV_WARNING)
        if action == FS_EKF_DISARM:
            self.act.disarm("EKF failsafe")
