"""Local NED <-> WGS-84 latitude/longitude about the vehicle's EKF origin: the same flat-earth mapping ArduPilot
uses (good to centimetres over a few km), with ArduPilot's floor on the longitude scale near the poles."""

from __future__ import annotations

import math

EARTH_RADIUS = 6378137.0  # m, WGS-84 equatorial
MIN_LON_SCALE = 0.01  # ArduPilot's longitude_scale floor: east metres per degree never vanish near a pole


class Origin:
    def __init__(self, lat: float, lon: float, alt: float = 0.0):
        self.lat, self.lon, self.alt = lat, lon, alt

    def to_ne(self, lat: float, lon: float) -> tuple[float, float]:
        n = math.radians(lat - self.lat) * EARTH_RADIUS
        e = math.radians(lon - self.lon) * EARTH_RADIUS * max(math.cos(math.radians(self.lat)), MIN_LON_SCALE)
        return n, e

    def to_latlon(self, n: float, e: float) -> tuple[float, float]:
        lat = self.lat + math.degrees(n / EARTH_RADIUS)
        lon = self.lon + math.degrees(e / (EARTH_RADIUS * max(math.cos(math.radians(self.lat)), MIN_LON_SCALE)))
        return lat, lon
