"""voa_sim_bridge: an ament_python package; its metadata is in setup.cfg."""

from setuptools import setup

setup()
