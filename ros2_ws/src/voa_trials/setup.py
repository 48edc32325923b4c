"""voa_trials: an ament_python package; its metadata is in setup.cfg."""

from setuptools import setup

setup()
