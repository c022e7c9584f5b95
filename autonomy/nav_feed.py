"""From MAVLink to the navigation filter: which message feeds which measurement, in the filter's NED frame.

The frame's origin is the vehicle's EKF origin (GPS_GLOBAL_ORIGIN, or HOME_POSITION); lat/lon become NED by the
same flat-earth mapping the vehicle uses. DVL: VISION_POSITION_DELTA (confidence >= 50). Heading: ATTITUDE yaw.
Depth: SCALED_PRESSURE2 against the vehicle's surface pressure, in water of its BARO_SPEC_GRAV (1.0 fresh,
~1.024 sea): the ground pressure the vehicle calibrated at boot (BARO2_GND_PRESS, `set_surface`), so murk's depth
is the autopilot's; where the vehicle has none, the median of the first SURFACE_SAMPLES readings (the vehicle floats
at the surface while murk connects). Until either, no depth reaches the filter. The weather moves the surface
pressure by 0.2-0.3 m of water, and ArduSub SITL homed above sea level reads a negative pressure at its surface.
USBL: GPS_INPUT with fix_type >= 3 (time_usec = 0 means "unknown": the
filter infers the latency). Fallback: LOCAL_POSITION_NED when the vehicle sends neither DVL nor USBL messages.
"""

from __future__ import annotations

import math
import statistics
from collections import deque

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .estimator import Estimator
from .geodesy import Origin

ATM_HPA, HPA_PER_M = 1013.25, 1000.0 * 9.80665 / 100.0  # standard atmosphere; hPa per m of fresh water
SURFACE_SAMPLES = 10  # pressure readings (2-5 s at 2-5 Hz) the surface reference is the median of
PLAUSIBLE_SURFACE_HPA = (500.0, 1100.0)  # a surface pressure outside these is no atmosphere: said, still used
FALLBACK_AFTER_S = 5.0
DVL_MIN_CONFIDENCE = 50  # VISION_POSITION_DELTA confidence (percent) below which a report is not used
# what a measurement can be and still be true; anything beyond is refused (counted), never fed to the filter
MAX_DVL_SPEED = 10.0  # m/s over ground (a BlueROV2 makes 1.5)
MAX_DEPTH = 11_000.0  # m
MAX_RANGE = 100_000.0  # m from the origin, for a fix or a local position
MAX_YAW = 4 * math.pi  # rad (ATTITUDE yaw is within +-pi)
ORIGIN_SAME_M = 1.0  # a repeated origin message within this is the same origin


class NavFeed:
    def __init__(self, estimator: Estimator, boot_offset=lambda: 0.0, plausible_time=lambda t: True):
        self.est = estimator
        self.origin: Origin | None = None
        self.boot_offset = boot_offset  # murk vehicle time - vehicle boot time (non-zero after a reboot)
        self.plausible_time = plausible_time  # can a time carried in a message be true now?
        self.last_aiding = -math.inf  # last DVL or USBL message
        self.refused = 0  # measurements that cannot be true (a 1e30 m/s DVL delta, a fix 16,000 km away)
        self.origins_refused = 0
        self.surface_hpa = ATM_HPA  # the pressure at which the depth is 0 (the standard atmosphere until measured)
        self.surface_measured = False
        self.hpa_per_m = HPA_PER_M  # in water of the vehicle's specific gravity
        self._pressures: deque[float] = deque(maxlen=SURFACE_SAMPLES)
        self._handlers = {"GPS_GLOBAL_ORIGIN": self._origin, "HOME_POSITION": self._origin,
                          "VISION_POSITION_DELTA": self._dvl, "ATTITUDE": self._heading,
                          "SCALED_PRESSURE2": self._depth, "GPS_INPUT": self._usbl, "LOCAL_POSITION_NED": self._local}

    def _refuse(self) -> None:
        self.refused += 1
        return None

    def feed(self, msg, t: float) -> str | None:
        """One received message at vehicle time t; returns the measurement kind it produced, if any."""
        handler = self._handlers.get(msg.get_type())
        return handler(msg, t) if handler is not None else None

    # one handler per message kind; each returns the measurement it fed the filter, or None
    def _origin(self, msg, t: float) -> None:
        if msg.get_type() == "GPS_GLOBAL_ORIGIN" or self.origin is None:
            self._set_origin(msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0)

    def _dvl(self, msg, t: float) -> str | None:
        self.last_aiding = t
        if msg.confidence < DVL_MIN_CONFIDENCE or msg.time_delta_usec <= 0:
            return None
        dt = msg.time_delta_usec / 1e6
        if math.hypot(*msg.position_delta) / dt > MAX_DVL_SPEED:
            return self._refuse()
        self.est.dvl(t, tuple(msg.position_delta), dt)
        return "dvl"

    def _heading(self, msg, t: float) -> str | None:
        if abs(msg.yaw) > MAX_YAW:
            return self._refuse()
        self.est.heading(t, msg.yaw)
        return "heading"

    def set_surface(self, hpa: float, specific_gravity: float | None) -> None:
        """The vehicle's own surface reference (its calibrated ground pressure, hPa) and the water's density."""
        self._density(specific_gravity)
        self.surface_hpa, self.surface_measured = hpa, True

    def _density(self, specific_gravity: float | None) -> None:
        if specific_gravity is not None and math.isfinite(specific_gravity) and 0.5 < specific_gravity < 2.0:
            self.hpa_per_m = HPA_PER_M * specific_gravity

    def calibrate_surface(self, specific_gravity: float | None) -> float | None:
        """The surface reference from the pressures read so far (the vehicle at the surface, before the dive),
        unless one is set already, and the water's density; returns the reference (hPa), or None when there is
        none to take."""
        self._density(specific_gravity)
        if not self.surface_measured and self._pressures:
            self.surface_hpa = statistics.median(self._pressures)
            self.surface_measured = True
        return self.surface_hpa if self.surface_measured else None

    @property
    def surface_plausible(self) -> bool:
        """Whether the surface reference is an atmosphere's (ArduSub SITL homed above sea level reads a negative
        pressure at its surface: depth relative to it is still right, as the vehicle's own is)."""
        return PLAUSIBLE_SURFACE_HPA[0] <= self.surface_hpa <= PLAUSIBLE_SURFACE_HPA[1]

    def _depth(self, msg, t: float) -> str | None:
        if not self.surface_measured:
            if math.isfinite(msg.press_abs):
                self._pressures.append(msg.press_abs)
            if len(self._pressures) < SURFACE_SAMPLES:
                return None
            self.calibrate_surface(None)
        depth = (msg.press_abs - self.surface_hpa) / self.hpa_per_m
        if abs(depth) > MAX_DEPTH:
            return self._refuse()
        self.est.depth(t, depth)
        return "depth"

    def _usbl(self, msg, t: float) -> str | None:
        if self.origin is None:
            return None
        self.last_aiding = t
        if msg.fix_type < mavlink.GPS_FIX_TYPE_3D_FIX:
            return None
        n, e = self.origin.to_ne(msg.lat / 1e7, msg.lon / 1e7)
        d = self.origin.alt - msg.alt
        if math.hypot(n, e) > MAX_RANGE or abs(d) > MAX_DEPTH:
            return self._refuse()
        measured = msg.time_usec / 1e6 + self.boot_offset() if msg.time_usec else None
        if measured is not None and not self.plausible_time(measured):
            measured = None  # an implausible ping time: infer the latency as for a fix without one
        if measured is not None and measured > t:
            measured = t
        reported = msg.horiz_accuracy if msg.horiz_accuracy > 0 else None
        self.est.usbl(t, (n, e, d), measured, reported)
        return "usbl"

    def _local(self, msg, t: float) -> str | None:
        if t - self.last_aiding <= FALLBACK_AFTER_S:
            return None
        if math.hypot(msg.x, msg.y) > MAX_RANGE or abs(msg.z) > MAX_DEPTH:
            return self._refuse()
        self.est.local_position(t, (msg.x, msg.y, msg.z))
        return "local"

    def _set_origin(self, lat: float, lon: float, alt: float) -> None:
        """The first representable origin is the frame; ArduPilot's EKF keeps its origin once set, so one that
        moves it by more than ORIGIN_SAME_M later is not believed (counted): the frame would jump under the
        mission."""
        if abs(lat) > 90.0 or abs(lon) > 180.0 or abs(alt) > MAX_DEPTH:
            self.origins_refused += 1
            return
        if self.origin is not None:
            n, e = self.origin.to_ne(lat, lon)
            if math.hypot(n, e) > ORIGIN_SAME_M or abs(alt - self.origin.alt) > ORIGIN_SAME_M:
                self.origins_refused += 1
            return
        self.origin = Origin(lat, lon, alt)
