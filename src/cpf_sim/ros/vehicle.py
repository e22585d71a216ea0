"""The vehicle process: one or several of cpf_vehicle's `VehicleNode`s, given the run's
scenario and joined to it.

    python -m cpf_sim.ros.vehicle --ros-args -r __ns:=/auv1 -p vehicle:=auv1 \
        -p scenario_file:=run/scenario.yaml -p keys_file:=HOST_KEYS [-p base_dir:=scenarios] \
        [-p recorder:=true]
    python -m cpf_sim.ros.vehicle auv1 auv2 auv3 --ros-args -p scenario_file:=... ...

The second form composes several vehicles in one process (`--vehicles-per-process`): each is
its own node, in its own namespace `/<name>` with its own `vehicle` parameter (a per-node
override; the process-wide `-p` parameters are the run's, common to all), on one loop. Only
the process is shared, with its one Step reader and status writer (`ProcessLink`: each
vehicle still checks its own tag of each Step and seals its own status): its topics,
readiness announcement and mathematics are each vehicle's own, so the run is the same
whatever the grouping. A vehicle with `plant: external`
gets its plant node (`cpf_sim.ros.plant`) in the same process, talking to it over its standard
topics.
"""
from __future__ import annotations

import sys
from functools import lru_cache
from typing import Callable

import numpy as np
from rclpy.parameter import Parameter
from rclpy.utilities import remove_ros_args

from cpf_coordination.config import ConfigError
from cpf_sim.keys.key_file import read_keys
from cpf_sim.scenario.definition import Scenario, load_run_scenario
from cpf_vehicle.ros.vehicle_node import VehicleNode, VehicleNodeBase, VehicleSetup

from .participant import ReadinessGate, Requirement, RunEnd
from .plant import PlantNode, load_plant
from .runtime import Process, run_process

PATH_SAMPLES = 400          # points of the desired path published for viewers


@lru_cache(maxsize=4)
def _run_scenario(scenario_file: str, base_dir: str) -> Scenario:
    """The scenario, loaded once per process however many vehicles it hosts (validating a
    large fleet's scenario is most of a vehicle's set-up). Each vehicle still gets runtime
    objects of its own (`Scenario.runtime` builds them fresh), as in the in-process runner,
    which builds every vehicle from one Scenario too."""
    return load_run_scenario(scenario_file, base_dir)


def load_setup(scenario_file: str, base_dir: str, vehicle: str,
               keys_file: str) -> VehicleSetup:
    """The `VehicleSetup` of one vehicle of the scenario file (ConfigError if it has none)."""
    scenario = _run_scenario(scenario_file, base_dir)
    if vehicle not in scenario.names:
        raise ConfigError(scenario.file, "vehicle", vehicle,
                          f"one of the scenario's agents {scenario.names}")
    keys = read_keys(keys_file, [vehicle])
    runtime = scenario.runtime(scenario.names.index(vehicle))
    gammas = np.linspace(0.0, scenario.v_r * scenario.t_final, PATH_SAMPLES)
    points = np.array([runtime.agent.path.derivatives(g, 0)[0] for g in gammas])
    return VehicleSetup(runtime=runtime, dt=scenario.dt, names=tuple(scenario.names),
                        last_step=scenario.n_steps - 1, keys=keys, desired_path=points)


def node_names(name: str | None) -> dict:
    """A vehicle node's name arguments: its namespace and `vehicle` parameter, or none for
    `name` None (the process's own arguments give them: `-p vehicle:=`, `-r __ns:=`)."""
    return {} if name is None else {
        "namespace": f"/{name}", "parameter_overrides": [Parameter("vehicle", value=name)]}


def vehicle_gate(node: VehicleNodeBase, *more: Requirement) -> ReadinessGate:
    """The vehicle's readiness announcement: its node's own requirements, and `more`; it
    stops once the vehicle has stepped or holds a step."""
    return ReadinessGate(node, node.vehicle, [*(Requirement(*r) for r in node.needed), *more],
                         trust=node.trust, sender=node.vehicle, ack_readers=node.readers,
                         started=lambda: node.done >= 0 or node.pending is not None)


def vehicle_names(argv: list[str]) -> list[str]:
    """The vehicles named before `--ros-args` (none: the single-vehicle form)."""
    return remove_ros_args(argv)[1:]


def simulated_plant(node: VehicleNodeBase, *, timer: bool = False) -> PlantNode:
    """The plant node of a vehicle with an external plant, in the vehicle's process and
    namespace: the stand-in for its simulator or robot (`cpf_sim.ros.plant`); on its own
    timer (`timer`) in an async run."""
    scenario = _run_scenario(node.get_parameter("scenario_file").value,
                             node.get_parameter("base_dir").value)
    return PlantNode(load_plant(scenario, node.vehicle), node.vehicle, readers=node.readers,
                     timer=timer, namespace=f"/{node.vehicle}")


def vehicle_process(nodes: list, *, timer: bool = False) -> Process:
    """The process of these vehicle nodes (of either clock): each with its readiness gate,
    a plant node for each with an external plant (on its own timer: `timer`), and one
    RunEnd, as every node ends on the same latched RunControl."""
    for node in nodes:
        vehicle_gate(node)
    plants = [simulated_plant(v, timer=timer) for v in nodes if v.plant is not None]
    first = nodes[0]
    return Process([*nodes, *plants], RunEnd(first, first.trust, first.setup.last_step,
                                                first.vehicle).exit_status)


def make_vehicles(names: list[str]) -> Process:
    """The lockstep vehicles `names` (none: the single-vehicle form), on the first one's
    Step reader and status writer (`ProcessLink`)."""
    first = VehicleNode(load_setup, **node_names(names[0] if names else None))
    return vehicle_process([first, *(VehicleNode(load_setup, first.link, **node_names(n))
                                     for n in names[1:])])


def run_vehicles(make: Callable[[list[str]], Process], argv=None) -> int:
    """The `main` of a vehicle process of either clock: `make` its vehicles, named on the
    command line."""
    argv = list(sys.argv if argv is None else argv)
    names = vehicle_names(argv)
    return run_process(lambda: make(names), label="vehicle", argv=argv, refused=(ConfigError,))


def main(argv=None) -> int:
    return run_vehicles(make_vehicles, argv)


if __name__ == "__main__":
    sys.exit(main())
