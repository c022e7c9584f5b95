"""Experiments that fly the simulated vehicle over MAVLink (they need autonomy, so they cannot live in
learning/experiments): fig5_7 (`murk reproduce fig5_7`) and the learned USBL noise measurement."""
