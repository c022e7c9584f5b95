"""Experiments that fly the simulated vehicle over MAVLink (they need autonomy, so they cannot live in
learning/experiments): fig5_7 (`murk reproduce fig5_7`), rings (the rings task side by side) and usbl_noise (the
learned USBL noise in the filter, measured). Results: docs/results/vehicle.md."""
