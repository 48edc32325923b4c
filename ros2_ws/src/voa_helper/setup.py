"""ament_python package voa_helper."""

from glob import glob

from setuptools import find_packages, setup

package_name = "voa_helper"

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
    description="Helper side of VOA-Grasp: helper node, VOA planner, sensor nodes, sensor movers.",
    license="BSD-3-Clause",
    entry_points={
        "console_scripts": [
            "lds01_driver = voa_helper.lds01_node:main",
            "depth_camera = voa_helper.depth_camera_node:main",
            "helper = voa_helper.helper_node:main",
        ],
    },
)
