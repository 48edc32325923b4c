"""ament_python package voa_ros_common: the ROS conventions every VOA node package shares."""

from setuptools import find_packages, setup

package_name = "voa_ros_common"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools", "numpy"],
    zip_safe=True,
    maintainer="VOA-Grasp team",
    maintainer_email="voa-grasp@example.org",
    description="VOA-Grasp ROS conventions: QoS, topic and frame names, conversions, node runner.",
    license="BSD-3-Clause",
    entry_points={"console_scripts": []},
)
