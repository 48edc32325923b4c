"""ament_python package voa_sim_bridge."""

from glob import glob

from setuptools import find_packages, setup

package_name = "voa_sim_bridge"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
        ("share/" + package_name + "/config", glob("config/*")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="VOA-Grasp team",
    maintainer_email="voa-grasp@example.org",
    description="MuJoCo stand-ins for the VOA-Grasp lab hardware.",
    license="BSD-3-Clause",
    entry_points={
        "voa_core.cli": [
            "collect = voa_sim_bridge.cli_collect:add_parser",
            "grasp-scores = voa_sim_bridge.cli_grasp_scores:add_parser",
            "reproduce = voa_sim_bridge.cli_reproduce:add_parser",
        ],
        "console_scripts": [
            "sim_world = voa_sim_bridge.sim_world_node:main",
            "predicted_sensor = voa_sim_bridge.predicted_sensor_node:main",
        ],
    },
)
