"""The vehicle's ROS 2 side: the vehicle node (the only place in cpf_vehicle that imports rclpy).

It receives what it needs of the run (scenario loading, the `VehicleRuntime`) from the process
that hosts it (`cpf_sim.ros.vehicle`), so cpf_vehicle never imports cpf_sim.
"""
