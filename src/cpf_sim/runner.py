"""The in-process runner: every vehicle and the medium in one process, stepped in lockstep.

Per step k: the relay hands out the packets due at k; each vehicle (in index order; within a
step vehicles do not interact, so the order does not matter) runs `VehicleRuntime.step`; the
packets sent at k go to the relay, which schedules them for delivery at a later step. The
distributed lockstep run executes exactly this, one vehicle per process.
"""
from __future__ import annotations

import time
from typing import Callable

from .scenario import Scenario
from .series import RunSeries, SeriesBuilder

Progress = Callable[[int, float, int], None]  # (step, wall seconds, transmissions so far)


def run_inprocess(scenario: Scenario, progress: Progress | None = None,
                  observer: Callable | None = None) -> tuple[RunSeries, float]:
    """Run the scenario; returns the series and the wall time in seconds.

    `observer(k, runtimes, sent)`, if given, is called after each step with the packets sent
    at step k (tests use it to check invariants the series does not hold, such as estimator
    synchronization)."""
    runtimes = scenario.runtimes()
    relay = scenario.relay()
    builder = SeriesBuilder(scenario.names, scenario.n_steps, scenario.dt)
    start = time.perf_counter()
    for k in range(scenario.n_steps):
        inbox = relay.due(k)
        sent_now = []
        for rt in runtimes:
            sent, status = rt.step(k, inbox.get(rt.index, []))
            builder.add_status(status)
            for p in sent:
                builder.add_packet(k, p)
            sent_now += sent
        relay.submit(k, sent_now)
        if observer:
            observer(k, runtimes, sent_now)
        if progress:
            progress(k, time.perf_counter() - start, sum(rt.logic.tx for rt in runtimes))
    builder.lost = relay.counters.lost
    return builder.finish(), time.perf_counter() - start
