"""The ROS 2 side of a run: the node runtime (`runtime`, `participant`) and the run's node
processes (`vehicle`, `relay`, `clock`, `recorder`). Leaves on the ROS-free core of cpf_sim."""
