"""The one thing pyproject.toml cannot say: the mission files and the Foxglove layout, which live at the top of a
source checkout (missions/, foxglove/), are installed inside the autonomy package as autonomy/missions/ and
autonomy/foxglove/, and the task plug-in example docs/examples/orbit_task.py as autonomy/examples/.
autonomy/resources.py finds the missions and the layout in either place. Everything else is in pyproject.toml."""

from setuptools import find_packages, setup

SHIPPED = {"autonomy.missions": "missions", "autonomy.foxglove": "foxglove",  # installed package -> source folder
           "autonomy.examples": "docs/examples"}  # docs/writing-a-task.md's worked example (orbit_task.py)

setup(packages=find_packages(include=["autonomy*", "learning*", "vehicle_sim*"]) + list(SHIPPED),
      package_dir=dict(SHIPPED),
      package_data={name: ["*.yaml", "*.plan", "*.json", "*.py"] for name in SHIPPED})
