"""``ros2 launch PACKAGE FILE ARG:=VALUE ...`` without ros2cli (not on PyPI): the real
``launch`` / ``launch_ros`` LaunchService on a launch file of an installed package.

    python tests/nodes/run_launch.py voa_bringup lab.launch.py object:=mug robot_ip:=127.0.0.1

This is what ``ros2 launch`` does (ros2launch.api.launch_a_launch_file): include the file with
its arguments and run the service until SIGINT; the exit code is the service's.
"""

from __future__ import annotations

import os
import sys


def main(argv: list[str]) -> int:
    from ament_index_python.packages import get_package_share_directory
    from launch import LaunchDescription, LaunchService
    from launch.actions import IncludeLaunchDescription
    from launch.launch_description_sources import PythonLaunchDescriptionSource

    package, file, *rest = argv
    path = os.path.join(get_package_share_directory(package), "launch", file)
    launch_args = [tuple(a.split(":=", 1)) for a in rest]
    service = LaunchService(argv=rest)
    service.include_launch_description(
        LaunchDescription(
            [
                IncludeLaunchDescription(
                    PythonLaunchDescriptionSource(path), launch_arguments=launch_args
                )
            ]
        )
    )
    return int(service.run())


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
