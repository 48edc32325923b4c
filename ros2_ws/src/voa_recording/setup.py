"""ament_python package voa_recording: bag recorder and player nodes (no simulator needed)."""

from setuptools import find_packages, setup

package_name = "voa_recording"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="VOA-Grasp team",
    maintainer_email="voa-grasp@example.org",
    description="VOA-Grasp rosbag2 (mcap) recorder and player nodes.",
    license="BSD-3-Clause",
    entry_points={
        "console_scripts": [
            "recorder = voa_recording.recorder_node:main",
            "player = voa_recording.player_node:main",
        ],
    },
)
