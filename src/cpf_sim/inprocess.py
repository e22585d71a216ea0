"""The in-process runner: every vehicle and the medium in one process, stepped in lockstep.

Per step k: the relay hands out the packets due at k; each vehicle (in index order; within a
step vehicles do not interact, so the order does not matter) runs `VehicleRuntime.step`; the
packets sent at k go to the relay, which schedules them for delivery at a later step. The
distributed lockstep run executes exactly this, one vehicle per process. A vehicle with an
external plant reads its plant's odometry of t_k before its step, and its plant integrates the
step's command after it, as the plant node does (`cpf_sim.ros.plant`).
"""
from __future__ import annotations

import time
from typing import Callable

from cpf_coordination.auth import REJECTION_REASONS
from cpf_coordination.links import kinematics
from cpf_sim.results.series import RunSeries, SeriesBuilder
from cpf_sim.scenario.definition import Scenario
from cpf_sim.scenario.divergence import DivergenceMonitor

# (step, wall seconds, DATA packets so far, sim time of divergence or None)
Progress = Callable[[int, float, int, "float | None"], None]


def run_inprocess(scenario: Scenario, progress: Progress | None = None,
                  observer: Callable | None = None,
                  stop_on_divergence: bool = False) -> tuple[RunSeries, float]:
    """Run the scenario; returns the series and the wall time in seconds.

    `observer(k, runtimes, sent)`, if given, is called after each step with the packets sent
    at step k (tests use it to check invariants the series does not hold, such as estimator
    synchronization). With `stop_on_divergence` the run ends at the first divergent step and
    the series holds the steps up to it."""
    runtimes = scenario.runtimes()
    plants = [scenario.plant(i) for i in range(len(runtimes))]
    relay = scenario.relay()
    builder = SeriesBuilder(scenario.names, scenario.n_steps, scenario.dt, scenario.graph.edges)
    monitor = DivergenceMonitor(scenario.divergence, scenario.graph.edges, scenario.offsets)
    n = len(runtimes)
    gamma, pf = [0.0] * n, [0.0] * n
    start = time.perf_counter()
    steps = scenario.n_steps
    for k in range(scenario.n_steps):
        inbox = relay.due(k)
        sent_now, statuses = [], []
        for rt in runtimes:
            plant = plants[rt.index]
            if plant is not None and plant.due(k):      # the odometry of t_k, as the plant
                rt.external.receive(plant.odometry(k))  # node publishes it before step k
            sent, status = rt.step(k, inbox.get(rt.index, []))
            if plant is not None:
                plant.advance(k, rt.external.command)   # the command of step k, held to t_(k+1)
            builder.add_status(status)
            statuses.append(status)
            gamma[rt.index], pf[rt.index] = status.gamma, status.pf_error
            for p in sent:
                builder.add_packet(k, p)
            sent_now += sent
        # the acoustic channel needs where every vehicle is at t_k, as the relay has it
        kin = kinematics([s.position for s in statuses], [s.orientation for s in statuses],
                         [s.linear_velocity for s in statuses]) if relay.uses_positions else None
        relay.submit(k, sent_now, kin)
        records = relay.pop_records()
        if records:
            builder.add_frames(records)
        diverged = monitor.observe(k * scenario.dt, gamma, pf)
        if observer:
            observer(k, runtimes, sent_now)
        if progress:
            progress(k, time.perf_counter() - start, sum(rt.logic.tx for rt in runtimes),
                     monitor.diverged_at)
        if diverged and stop_on_divergence:
            steps = k + 1
            break
    builder.lost = relay.counters.lost
    builder.rejected = rejections(relay.counters.rejected)
    return builder.finish(steps), time.perf_counter() - start


def rejections(not_neighbour: int, **by_reason: int) -> dict[str, int]:
    """Packets the medium refused, by reason (the in-process medium refuses only packets
    addressed to a non-neighbour; a distributed relay counts every reason)."""
    return {**{r: int(by_reason.get(r, 0)) for r in REJECTION_REASONS},
            "not_neighbour": int(not_neighbour)}
