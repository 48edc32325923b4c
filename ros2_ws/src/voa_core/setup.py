"""voa_core: the ROS-free library of VOA-Grasp (an ament_python package and a plain pip package).

Plain setup.py + setup.cfg, so colcon builds it both ways (``--symlink-install`` too); a
``[project]`` table in pyproject.toml breaks colcon's setup.py introspection.
"""

from glob import glob

from setuptools import find_packages, setup

package_name = "voa_core"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["specs/*.yaml", "py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/specs", glob("voa_core/specs/*.yaml")),
    ],
    python_requires=">=3.10",
    install_requires=[
        "setuptools",
        "numpy",
        "scipy",
        "pyyaml",
        "tqdm",
        "trimesh",
        "matplotlib",
        "opencv-python-headless",
        "rosbags",
    ],
    zip_safe=False,
    maintainer="VOA-Grasp team",
    maintainer_email="voa-grasp@example.org",
    description="Value of Assistance for grasping: maths, object models, observation prediction "
    "(no ROS)",
    license="BSD-3-Clause",
    entry_points={"console_scripts": ["voa = voa_core.cli:main"]},
)
