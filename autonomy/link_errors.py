"""The link's one error a person reads, in a leaf module so that the pacers (autonomy/vehicle_time.py) raise the
same error as the link without importing it."""

from __future__ import annotations


class LinkError(RuntimeError):
    """Something a person should read: the vehicle did not answer, refused, or the connection string is wrong."""
