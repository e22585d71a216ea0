"""Coordination core of cpf: graph, laws, estimators, trigger, communication logic, links (ROS-free)."""
