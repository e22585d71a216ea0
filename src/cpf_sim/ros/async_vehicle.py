"""The vehicle process of an async run (`--clock async`): one or several
`AsyncVehicleNode`s, each on its own ROS timer, on one loop. The command line is the lockstep
vehicle process's (`cpf_sim.ros.vehicle`), with `-p use_sim_time:=true` when ROS time is the
clock's /clock:

    python -m cpf_sim.ros.async_vehicle --ros-args -r __ns:=/auv1 -p vehicle:=auv1 \
        -p scenario_file:=run/scenario.yaml -p keys_file:=HOST_KEYS [-p use_sim_time:=true]

A vehicle with `plant: external` gets its plant node in the same process, as in lockstep, on
its own timer (`cpf_sim.ros.plant`, `timer`) on the same ROS time.
"""
from __future__ import annotations

import sys

from cpf_vehicle.ros.async_vehicle_node import AsyncVehicleNode

from .runtime import Process
from .vehicle import load_setup, node_names, run_vehicles, vehicle_process

__all__ = ["make_async_vehicles", "main"]


def make_async_vehicles(names: list[str]) -> Process:
    """The async vehicles `names` (none: the single-vehicle form), each on its own timer."""
    return vehicle_process([AsyncVehicleNode(load_setup, **node_names(n))
                            for n in names or [None]], timer=True)


def main(argv=None) -> int:
    return run_vehicles(make_async_vehicles, argv)


if __name__ == "__main__":
    sys.exit(main())
