# VOA-Grasp on the official ROS 2 Jazzy image (for the lab PC; CI machines have no Docker engine,
# so CI runs the build step of this file, scripts/colcon_build.sh, with the ROS 2 wheels as the
# underlay instead: docs/docker.md). Build from the repository root:
#   docker build -f docker/Dockerfile -t voa-grasp .
FROM ros:jazzy

ENV DEBIAN_FRONTEND=noninteractive
# Tools of the build (colcon from apt) and the OpenGL/EGL libraries MuJoCo renders with.
RUN apt-get update && apt-get install -y --no-install-recommends \
        python3-venv python3-pip python3-colcon-common-extensions \
        libgl1 libegl1 libgl1-mesa-dri libosmesa6 libspatialindex-dev \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /voa
COPY requirements/lab-pip.txt requirements/
COPY ros2_ws/src ros2_ws/src
COPY scripts/lab_deps.sh scripts/colcon_build.sh scripts/check_install_tree.py scripts/
# rosdep: the apt keys of every package.xml; the pip-only packages into /opt/voa-venv, a venv
# with --system-site-packages (the apt packages stay visible; nothing is pip-installed over them).
RUN . /opt/ros/jazzy/setup.sh && apt-get update && rosdep update --rosdistro jazzy \
    && scripts/lab_deps.sh /opt/voa-venv \
    && rm -rf /var/lib/apt/lists/* /root/.cache/pip
# colcon build under the venv's interpreter (the installed executables run it), then the
# install-tree check: the same script CI runs.
RUN . /opt/ros/jazzy/setup.sh \
    && VOA_PYTHON=/opt/voa-venv/bin/python VOA_COLCON_BASE=/voa/ros2_ws \
       bash scripts/colcon_build.sh plain

COPY docker/entrypoint.sh /entrypoint.sh
ENV MUJOCO_GL=egl PYOPENGL_PLATFORM=egl
ENTRYPOINT ["/entrypoint.sh"]
CMD ["ros2", "launch", "voa_bringup", "sim.launch.py"]
