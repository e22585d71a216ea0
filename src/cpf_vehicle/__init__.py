"""Vehicle models, path-following controllers and the per-vehicle runtime (ROS-free); the
vehicle node in `cpf_vehicle.ros`."""
