"""What passes between the executor and a task: a TaskContext once, an Observation in and a Command out every
control tick.

A task is a plug-in (goto, survey, learn_spgp, ...): constructed with its validated options and its context, then
`start(obs)`, `tick(obs) -> Command` until `done`, `summary()`, `close()`. It never touches MAVLink; the executor
turns its Command into messages (GUIDED targets shifted by the autopilot's drift, MANUAL_CONTROL axes, mode
changes). Everything else it may use of the mission and the executor comes through its TaskContext: the geofence,
the log, the vehicle clock, a runner for background jobs. Units: metres, seconds of vehicle time, radians, NED,
filter frame. docs/writing-a-task.md walks through a small complete task.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from ..wire import NEUTRAL_STICKS  # noqa: F401 - a task's neutral sticks: MANUAL_CONTROL x, y, z, r with no input

AUTO_HOME_ITEMS = 1  # an AUTO mission's seq 0 is home (ArduPilot's convention), before the legs' items
MISSION_COUNT_MAX = 2 ** 16 - 1  # items: MISSION_COUNT.count (and every mission seq) is a MAVLink uint16

if TYPE_CHECKING:
    from ..geofence import Geofence
    from ..vehicle_time import VehicleTime
    from .jobs import JobRunner


@dataclass(frozen=True)
class UsblReading:
    t: float  # vehicle s it arrived
    ned: tuple[float, float, float]  # the raw fix in the filter frame, m
    sigma: float  # reported accuracy (0 when the device reports none)
    stale: bool  # no new fix since the last tick


@dataclass(frozen=True)
class Observation:
    t: float  # vehicle s
    position: np.ndarray  # filter estimate n, e, d (m)
    position_cov: np.ndarray  # 3x3, m^2
    yaw: float  # rad
    velocity_body: np.ndarray  # u, v, w (m/s)
    converged: bool
    ap_position: tuple[float, float, float] | None  # the autopilot's own (drifting) estimate
    usbl: UsblReading | None
    depth: float | None  # latest pressure depth, m
    mode: str | None
    armed: bool
    link_silent_s: float  # vehicle s since the autopilot was last heard
    loss_percent: float
    pilot_override: bool
    battery_volts: float | None = None


@dataclass(frozen=True)
class Leg:
    """One leg of a survey in the filter frame: fly to (n, e, depth) at `speed`, then stay `hold` s."""

    n: float | None  # None: where the previous leg ended (the vehicle's position, for the first)
    e: float | None
    depth: float  # m below the surface
    hold: float = 0.0  # s at the point (a plan's NAV_LOITER_TIME, or a waypoint's hold time)
    speed: float | None = None  # m/s horizontal (a plan's DO_CHANGE_SPEED; None: the vehicle's WPNAV_SPEED)
    source: str = ""  # file:line that planned it


@dataclass
class Command:
    """What a task wants this tick. Leave a field None for 'no change'."""

    mode: str | None = None
    manual: tuple[int, int, int, int] | None = None  # x, y, z, r (MANUAL_CONTROL units)
    position: tuple[float, float, float] | None = None  # GUIDED target n, e, d in the filter frame
    velocity: tuple[float, float, float] | None = None  # GUIDED NED velocity, m/s
    yaw: float | None = None  # rad
    speed: float | None = None  # m/s horizontal for GUIDED and AUTO legs (sent as DO_CHANGE_SPEED when it changes)
    upload_auto: list[Leg] | None = None  # survey via AUTO: its legs (n, e filled in), one mission
    info: dict[str, Any] = field(default_factory=dict)  # logged with the step

    @staticmethod
    def neutral() -> Command:
        return Command(manual=NEUTRAL_STICKS)


class Paced(Protocol):
    """What auto_layout reads of a leg: a Leg, or a mission's Waypoint before the origin is known."""

    @property
    def speed(self) -> float | None: ...


def auto_layout(legs: Sequence[Paced]) -> list[tuple[str, int]]:
    """The AUTO mission a survey's legs become after the home item (seq 0), as (what, leg index): a DO_CHANGE_SPEED
    ("speed") before each leg whose speed differs from the one before, then the leg's own item ("nav"):
    NAV_LOITER_TIME where it holds, else NAV_WAYPOINT. The executor uploads it; the task reads its progress."""
    out, speed = [], None
    for i, leg in enumerate(legs):
        if leg.speed is not None and leg.speed != speed:
            out.append(("speed", i))
            speed = leg.speed
        out.append(("nav", i))
    return out


def auto_item_count(legs: Sequence[Paced]) -> int:
    """How many items the AUTO mission of these legs has, home included: what MISSION_COUNT will say."""
    return AUTO_HOME_ITEMS + len(auto_layout(legs))


class TaskFailed(RuntimeError):
    """A task could not do its job (a timeout): the executor records it and ends the mission safely."""


@dataclass(frozen=True)
class Marker:
    """Something a task will fly to, along or around, for the log's map, 3D view and top-view plot (NED m)."""

    shape: str  # "point" | "path" | "circle"
    points: tuple[tuple[float, float, float], ...]  # n, e, d (a circle: its centre)
    label: str
    radius: float = 0.0  # a circle's, m


@dataclass(frozen=True)
class TaskContext:
    """A task's one door to the mission and the executor."""

    geofence: Geofence  # the mission's; the executor aborts on a breach, a task may keep a margin from it
    clock: VehicleTime  # vehicle time (the executor waits on it; a task rarely needs it directly)
    emit: Callable[[str, dict[str, Any]], None]  # emit(name, data) -> the log's /learning/<kind>/<name>
    log: Callable[[str, str], None]  # log(level, text) -> the log's /log, under the task's name
    jobs: JobRunner  # background work (a learner's fit) in another process, one error policy


class Task:
    kind = "task"

    def __init__(self, options: dict[str, Any], ctx: TaskContext):
        self.options = options
        self.ctx = ctx
        self.done = False
        self.started_at: float | None = None

    def start(self, obs: Observation) -> None:
        self.started_at = obs.t

    def tick(self, obs: Observation) -> Command:  # pragma: no cover - every task overrides it
        raise NotImplementedError

    def summary(self) -> dict[str, Any]:
        return {"kind": self.kind, "done": self.done}

    def headline(self) -> str | None:
        """One line `murk run` prints after the mission (a learner's evaluation, say); none by default."""
        return None

    def markers(self) -> list[Marker]:
        """What the task plans, drawn in the log before it flies (targets, legs, rings); none by default."""
        return []

    def on_event(self, kind: str, data: dict[str, Any]) -> None:
        """Vehicle events the task may care about (MISSION_ITEM_REACHED)."""

    def close(self) -> None:
        """The mission is over (however it ended): save what should be saved, stop helper processes."""
