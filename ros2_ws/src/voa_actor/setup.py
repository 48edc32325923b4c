"""ament_python package voa_actor."""

from glob import glob

from setuptools import find_packages, setup

package_name = "voa_actor"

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
    description="Actor side of VOA-Grasp: actor node, grasp planning and execution.",
    license="BSD-3-Clause",
    entry_points={
        "console_scripts": [
            "actor = voa_actor.actor_node:main",
        ],
    },
)
