"""Python side of the cpf_msgs interface package: `convert` (dataclasses <-> messages), `topics`
(names and QoS), `schema` (MCAP `ros2msg` schemas), `yaml_dump` (`ros2 topic echo` output).
`cpf_msgs_py/cpf_msgs/` holds the interface package itself, built into the venv by
scripts/setup.sh; every module imports without ROS (docs/interfaces.md).
"""
from pathlib import Path

#: the interface package's source folder (package.xml, CMakeLists.txt, msg/)
INTERFACE_DIR = Path(__file__).resolve().parent / "cpf_msgs"
