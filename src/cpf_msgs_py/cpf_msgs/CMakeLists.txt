cmake_minimum_required(VERSION 3.8)
project(cpf_msgs)

# Standard ament_cmake interface package: builds with colcon on a ROS 2 install, and with
# plain cmake against the ROS 2 PyPI wheels (scripts/setup.sh does that into the venv).

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/CoordinationPacket.msg"
  "msg/VehicleStatus.msg"
  "msg/Step.msg"
  "msg/Ack.msg"
  "msg/RunControl.msg"
  "msg/RelayStats.msg"
  "msg/Delivery.msg"
  "msg/Scenario.msg"
  "msg/FrameRecord.msg"
  "msg/FrameLog.msg"
  "msg/StatusBatch.msg"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
