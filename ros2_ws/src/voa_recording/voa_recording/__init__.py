"""rosbag2 (mcap) recorder and player nodes of VOA-Grasp, usable in the lab without the simulator.
The bag format code itself (writer, reader, CRC) is :mod:`voa_core.bags`."""
