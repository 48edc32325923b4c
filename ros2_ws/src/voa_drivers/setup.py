"""ament_python package voa_drivers: the lab hardware as plain libraries (no ROS)."""

from setuptools import find_packages, setup

package_name = "voa_drivers"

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
    description="VOA-Grasp lab hardware drivers (UR5e, 2FG7, LDS-01, RealSense); no ROS.",
    license="BSD-3-Clause",
    entry_points={"console_scripts": []},
)
