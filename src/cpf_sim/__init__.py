"""Scenarios, runners, ROS 2 clock/relay/recorder nodes, analysis, plots and tools."""
