"""Strangers' changes: what someone other than murk does to the vehicle during a mission, noticed from the wire.

Once preflight has set the mission's parameters, the executor hands every message it receives (from any source) to
`StrangerWatch.see`, one hook per message kind (MAVProxy-style). A change is a `Change` naming what changed; the
executor records it as an event and applies the mission's `safety.strangers.action` (abort by default):

- PARAM_VALUE: a parameter the mission set (`params:`) now holds another value. ArduPilot tells every link of a set
  value, so a ground station's PARAM_SET shows here whoever sent it (and so would murk's own, which never changes a
  mission parameter after preflight).
- A mission upload by someone else: MISSION_COUNT / MISSION_ITEM(_INT) from another source aimed at our vehicle (a
  shared router shows them), the vehicle's "Flight plan received" text outside murk's own uploads, or its
  MISSION_CURRENT jumping backwards outside them.
A mode or arm change that is neither murk's, the vehicle's own nor an operator's is the executor's own check
(`_check_safety`: "changed mode underneath us").
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass, field

UPLOAD_TEXT = "Flight plan received"  # ArduPilot's STATUSTEXT when a mission upload completes
OWN_UPLOAD_GRACE_S = 2.0  # vehicle s after murk's own upload within which the vehicle's texts about it are ours
MISSION_UPLOAD_KINDS = ("MISSION_COUNT", "MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_CLEAR_ALL")


@dataclass(frozen=True)
class Change:
    """Something a stranger changed: `what` (a short name), and a sentence for the log and the abort reason."""

    what: str
    text: str
    detail: dict = field(default_factory=dict)


def _float32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


class StrangerWatch:
    def __init__(self, ours: tuple[int, int], vehicle: tuple[int, int], params: dict[str, float]):
        """ours: murk's (sysid, compid); vehicle: the autopilot's; params: what the mission set."""
        self.ours, self.vehicle = ours, vehicle
        self.params = {name.upper(): _float32(float(v)) for name, v in params.items()}
        self.watching = False
        self._own_upload: tuple[float, float] | None = None  # (start, end) vehicle s of murk's upload in progress
        self._mission_seq: int | None = None
        self._reported: set[tuple] = set()  # each stranger's change is told once
        self._hooks: dict[str, Callable] = {"PARAM_VALUE": self._param_value, "STATUSTEXT": self._statustext,
                                            "MISSION_CURRENT": self._mission_current}
        for kind in MISSION_UPLOAD_KINDS:
            self._hooks[kind] = self._upload_traffic

    def start(self) -> None:
        """Preflight is done: the mission's parameters hold what it set, and what changes from here is news."""
        self.watching = True

    def own_upload(self, start: float, end: float | None) -> None:
        """murk uploads a mission from vehicle time `start` (end None: still going)."""
        self._own_upload = (start, math.inf if end is None else end)
        self._mission_seq = None

    def _ours_upload(self, t: float) -> bool:
        up = self._own_upload
        return up is not None and up[0] <= t <= up[1] + OWN_UPLOAD_GRACE_S

    def see(self, msg, t: float) -> Change | None:
        if not self.watching:
            return None
        hook = self._hooks.get(msg.get_type())
        if hook is None:
            return None
        change = hook(msg, t)
        if change is None:
            return None
        key = (change.what, tuple(sorted((k, str(v)) for k, v in change.detail.items())))
        if key in self._reported:
            return None
        self._reported.add(key)
        return change

    # one hook per message kind
    def _src(self, msg) -> tuple[int, int]:
        return msg.get_srcSystem(), msg.get_srcComponent()

    def _param_value(self, msg, t: float) -> Change | None:
        if self._src(msg) != self.vehicle:
            return None
        name = msg.param_id.upper() if isinstance(msg.param_id, str) else str(msg.param_id).upper()
        want = self.params.get(name)
        if want is None or _float32(msg.param_value) == want:
            return None
        return Change("param", f"{name} changed to {msg.param_value:g} by someone else (the mission set {want:g})",
                      {"param": name, "value": float(msg.param_value), "mission_value": want})

    def _statustext(self, msg, t: float) -> Change | None:
        if self._src(msg)[0] != self.vehicle[0] or not msg.text.startswith(UPLOAD_TEXT) or self._ours_upload(t):
            return None
        return Change("mission", f"someone else uploaded a mission to the vehicle (it said {msg.text!r})",
                      {"said": msg.text, "t": round(t, 1)})

    def _upload_traffic(self, msg, t: float) -> Change | None:
        src = self._src(msg)
        if src in (self.ours, self.vehicle) or getattr(msg, "target_system", 0) != self.vehicle[0]:
            return None
        return Change("mission", f"{src[0]}/{src[1]} is uploading a mission to the vehicle ({msg.get_type()})",
                      {"source": f"{src[0]}/{src[1]}"})

    def _mission_current(self, msg, t: float) -> Change | None:
        if self._src(msg) != self.vehicle:
            return None
        seq, before = msg.seq, self._mission_seq
        self._mission_seq = seq
        if before is None or seq >= before or self._ours_upload(t):
            return None
        return Change("mission_current", f"the vehicle's current mission item went back from {before} to {seq} "
                      "(someone else set it, or uploaded a mission)", {"from": before, "to": seq, "t": round(t, 1)})
