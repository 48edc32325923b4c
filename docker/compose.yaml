# docker compose -f docker/compose.yaml up sim      # the simulated graph
# ROBOT_IP=... GRIPPER_IP=... docker compose -f docker/compose.yaml up lab
# Host networking: DDS and the UR/2FG7 sockets use the host's interfaces directly.
# ipc: host: Fast DDS delivers between processes of one machine through shared memory in
# /dev/shm; without the host's IPC namespace, `ros2 topic echo` / RViz on the host discover the
# container's nodes but receive no data (docs/docker.md).
# No ${VAR:?} anywhere: compose interpolates the whole file for every service, so a required
# lab variable would stop `run sim` too; the lab service checks its addresses itself.
services:
  sim:
    build: {context: .., dockerfile: docker/Dockerfile}
    image: voa-grasp
    network_mode: host
    ipc: host
    environment:
      ROS_DOMAIN_ID: "${ROS_DOMAIN_ID:-42}"
      ROS_AUTOMATIC_DISCOVERY_RANGE: LOCALHOST   # the sim graph stays on this machine
      MUJOCO_GL: egl
    volumes: ["${HOME}/.local/share/voa:/root/.local/share/voa"]
    command: ["ros2", "launch", "voa_bringup", "sim.launch.py", "object:=${OBJECT:-mug}",
              "sensor:=${SENSOR:-lidar}"]
  lab:
    image: voa-grasp
    network_mode: host
    ipc: host
    environment:
      ROS_DOMAIN_ID: "${ROS_DOMAIN_ID:-42}"
      ROBOT_IP: "${ROBOT_IP:-}"
      GRIPPER_IP: "${GRIPPER_IP:-}"
      OBJECT: "${OBJECT:-mug}"
      SENSOR: "${SENSOR:-lidar}"
      EXECUTION: "${EXECUTION:-ur}"
      VOA_DATA_DIR: /root/voa_data               # bags and session.yaml (mounted below)
    # The LDS-01 may be plugged in after the start (or replugged): /dev is mounted and the
    # USB-serial character devices (major 188, ttyUSB*) are allowed, instead of `devices:`,
    # which refuses to start the container when /dev/lds01 does not exist.
    volumes:
      - "${HOME}/.local/share/voa:/root/.local/share/voa"
      - "${VOA_DATA_DIR:-~/voa_data}:/root/voa_data"
      - "/dev:/dev"
    device_cgroup_rules: ["c 188:* rmw"]
    command:
      - sh
      - -c
      - >-
        test -n "$$ROBOT_IP" && test -n "$$GRIPPER_IP" ||
        { echo "set ROBOT_IP and GRIPPER_IP (docs/docker.md)" >&2; exit 2; };
        exec ros2 launch voa_bringup lab.launch.py object:=$$OBJECT sensor:=$$SENSOR
        robot_ip:=$$ROBOT_IP gripper_ip:=$$GRIPPER_IP execution:=$$EXECUTION
