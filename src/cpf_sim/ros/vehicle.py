"""The vehicle process: cpf_vehicle's `VehicleNode`, given the run's scenario and joined to it.

    python -m cpf_sim.ros.vehicle --ros-args -r __ns:=/auv1 -p vehicle:=auv1 \
        -p scenario_file:=run/scenario.yaml -p keys_file:=KEYS [-p base_dir:=scenarios] \
        [-p recorder:=true]
"""
from __future__ import annotations

import sys

import numpy as np

from cpf_coordination.config import ConfigError
from cpf_sim.keys import read_keys
from cpf_sim.scenario import load_run_scenario
from cpf_vehicle.ros.vehicle_node import VehicleNode, VehicleSetup

from .participant import ReadinessGate, Requirement, RunEnd
from .runtime import Process, run_process

PATH_SAMPLES = 400          # points of the desired path published for viewers


def load_setup(scenario_file: str, base_dir: str, vehicle: str,
               keys_file: str) -> VehicleSetup:
    """The `VehicleSetup` of one vehicle of the scenario file (ConfigError if it has none)."""
    scenario = load_run_scenario(scenario_file, base_dir)
    keys = read_keys(keys_file, scenario.names)
    if vehicle not in scenario.names:
        raise ConfigError(scenario.file, "vehicle", vehicle,
                          f"one of the scenario's agents {scenario.names}")
    runtime = scenario.runtime(scenario.names.index(vehicle))
    gammas = np.linspace(0.0, scenario.v_r * scenario.t_final, PATH_SAMPLES)
    points = np.array([runtime.agent.path.derivatives(g, 0)[0] for g in gammas])
    return VehicleSetup(runtime=runtime, dt=scenario.dt, names=tuple(scenario.names),
                        last_step=scenario.n_steps - 1, keys=keys, desired_path=points)


def make_vehicle() -> Process:
    node = VehicleNode(load_setup)
    ReadinessGate(node, node.vehicle, [Requirement(*r) for r in node.needed],
                  run_key=node.run_key, ack_readers=node.readers,
                  started=lambda: node.done >= 0 or node.pending is not None)
    return Process([node], RunEnd(node, node.run_key).exit_status)


def main(argv=None) -> int:
    return run_process(make_vehicle, label="vehicle", argv=argv, refused=(ConfigError,))


if __name__ == "__main__":
    sys.exit(main())
