"""The one thing pyproject.toml cannot say: the mission files and the Foxglove layout, which live at the top of a
source checkout (missions/, foxglove/), are installed inside the autonomy package as autonomy/missions/ and
autonomy/foxglove/. autonomy/resources.py finds them in either place. Everything else is in pyproject.toml."""

from setuptools import find_packages, setup

SHIPPED = {"autonomy.missions": "missions", "autonomy.foxglove": "foxglove"}  # installed package -> source folder

setup(packages=find_packages(include=["autonomy*", "learning*", "vehicle_sim*"]) + list(SHIPPED),
      package_dir=dict(SHIPPED),
      package_data={name: ["*.yaml", "*.plan", "*.json"] for name in SHIPPED})
