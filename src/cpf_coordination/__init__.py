"""Coordination core of cpf (ROS-free): graph, laws, estimators, trigger, communication
logic, links."""
