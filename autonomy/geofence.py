"""The mission's geofence: a radius about the origin or a polygon, in local NED metres (north, east)."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class Geofence:
    radius: float | None = None
    polygon: list[tuple[float, float]] | None = None

    def contains(self, n: float, e: float, margin: float = 0.0) -> bool:
        if self.radius is not None:
            return math.hypot(n, e) <= self.radius - margin
        if self.polygon:
            inside = _point_in_polygon(n, e, self.polygon)
            if not inside or margin <= 0:
                return inside
            return _distance_to_polygon(n, e, self.polygon) >= margin
        return True


def _point_in_polygon(n: float, e: float, poly: list[tuple[float, float]]) -> bool:
    inside = False
    j = len(poly) - 1
    for i in range(len(poly)):
        ni, ei = poly[i]
        nj, ej = poly[j]
        if (ei > e) != (ej > e) and n < (nj - ni) * (e - ei) / (ej - ei + 1e-300) + ni:
            inside = not inside
        j = i
    return inside


def _distance_to_polygon(n: float, e: float, poly: list[tuple[float, float]]) -> float:
    best = math.inf
    for i in range(len(poly)):
        (n1, e1), (n2, e2) = poly[i], poly[(i + 1) % len(poly)]
        dn, de = n2 - n1, e2 - e1
        t = max(0.0, min(1.0, ((n - n1) * dn + (e - e1) * de) / (dn * dn + de * de + 1e-300)))
        best = min(best, math.hypot(n - (n1 + t * dn), e - (e1 + t * de)))
    return best
