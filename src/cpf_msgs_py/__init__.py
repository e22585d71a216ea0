"""Python side of the cpf_msgs interface package.

`cpf_msgs_py/cpf_msgs/` holds the ROS 2 interface package itself (package.xml, CMakeLists.txt,
msg/*.msg); scripts/setup.sh builds it into the venv, which provides the generated Python
package `cpf_msgs` (`from cpf_msgs.msg import CoordinationPacket`).

Modules (each imports rclpy-generated code lazily, so importing this package needs no ROS):

- `convert`:   ROS-free dataclasses (Packet, vehicle statuses) <-> cpf_msgs / nav_msgs messages
- `topics`:    the run's topic names and QoS profiles
- `yaml_dump`: `ros2 topic echo`-shaped YAML / CSV of any message, message class lookup
- `schema`:    the MCAP / rosbag2 `ros2msg` schema text of a message type
"""
from pathlib import Path

#: the interface package's source folder (package.xml, CMakeLists.txt, msg/)
INTERFACE_DIR = Path(__file__).resolve().parent / "cpf_msgs"
