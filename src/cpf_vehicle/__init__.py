"""Vehicle models, path-following controllers, the per-vehicle runtime (ROS-free) and the vehicle node."""
