"""Local NED <-> WGS-84 latitude/longitude about the EKF origin, flat-earth (good to centimetres over a few km)."""

from __future__ import annotations

import math
from dataclasses import dataclass

EARTH_RADIUS = 6378137.0  # m, WGS-84 equatorial
MIN_LON_SCALE = 0.01  # ArduPilot's longitude_scale floor: east metres per degree never vanish near a pole


CMAC = (-35.363261, 149.165230, 584.0)  # ArduPilot SITL's default location (the home of QGC's ArduSub test plan)


@dataclass
class Origin:
    """The EKF origin: latitude, longitude (degrees) and the altitude of the water surface (m AMSL); murk's
    default is ArduPilot SITL's, CMAC."""

    lat: float = CMAC[0]
    lon: float = CMAC[1]
    alt: float = CMAC[2]

    def to_latlon(self, n: float, e: float) -> tuple[float, float]:
        lat = self.lat + math.degrees(n / EARTH_RADIUS)
        lon = self.lon + math.degrees(e / (EARTH_RADIUS * max(math.cos(math.radians(self.lat)), MIN_LON_SCALE)))
        return lat, lon

    def to_ne(self, lat: float, lon: float) -> tuple[float, float]:
        n = math.radians(lat - self.lat) * EARTH_RADIUS
        e = math.radians(lon - self.lon) * EARTH_RADIUS * max(math.cos(math.radians(self.lat)), MIN_LON_SCALE)
        return n, e
