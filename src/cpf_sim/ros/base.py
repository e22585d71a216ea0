"""The base process of a run: the relay and the clock, two nodes on one loop.

    python -m cpf_sim.ros.base --ros-args -p scenario_file:=run/scenario.yaml \
        -p keys_file:=KEYS [-p base_dir:=scenarios] [-p recorder:=true] [clock parameters]

Each stays its own node, with its own name, topics and handshake; only the process is
shared. The relay's Ack of step k is then taken by the clock without waking another process,
which is one serial hop less per step (docs/architecture.md, "The base process").
"""
from __future__ import annotations

import sys

from cpf_coordination.config import ConfigError

from .clock import make_clock
from .relay import make_relay
from .runtime import Process, run_process

__all__ = ["make_base", "main"]


def make_base() -> Process:
    # the relay first: on one loop its callbacks of a step run before the clock's
    relay, clock = make_relay(), make_clock()
    return Process([*relay.nodes, *clock.nodes], clock.exit_status)


def main(argv=None) -> int:
    return run_process(make_base, label="base", argv=argv, refused=(ConfigError,))


if __name__ == "__main__":
    sys.exit(main())
