"""The time series of a run, the common input of analysis and plots.

Both the in-process runner (directly) and a recording (through `cpf_sim.recording.rebuild`)
produce a `RunSeries`, so a run and a replay are analysed by the same code. Arrays are
allocated once (the number of steps is known before the run starts) and filled step by step.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cpf_coordination.packets import Packet
from cpf_vehicle.status import VehicleStatus

# scalar VehicleStatus fields stored as (steps, vehicles) arrays
SCALAR_FIELDS = ("gamma", "gamma_dot", "v_tilde", "omega_bar", "pf_error", "tracking_error",
                 "lyapunov", "trigger_index", "estimate_error", "estimate_bound")
COUNTER_FIELDS = ("tx", "echoes", "rx", "rx_rejected")   # cumulative counters, int
VECTOR_FIELDS = {"position": 3, "desired": 3}

PACKET_DTYPE = np.dtype([("step", "i8"), ("t", "f8"), ("sender", "i8"), ("receiver", "i8"),
                         ("sequence", "i8"), ("kind", "i8")])


@dataclass
class RunSeries:
    """Every vehicle's record at every step of a run, and the packets sent."""

    names: list[str]
    dt: float
    t: np.ndarray                                 # (K,)
    data: dict[str, np.ndarray]                   # field -> (K, n) or (K, n, 3)
    packets: np.ndarray                           # PACKET_DTYPE, every DATA and ECHO sent
    lost: int = 0                                 # deliveries dropped by the link model
    meta: dict = field(default_factory=dict)

    def __getattr__(self, name: str) -> np.ndarray:
        try:
            return self.__dict__["data"][name]
        except KeyError:
            raise AttributeError(name) from None

    def save(self, path: Path) -> None:
        np.savez_compressed(path, names=np.array(self.names), dt=self.dt, t=self.t,
                            packets=self.packets, lost=self.lost,
                            **{f"data_{k}": v for k, v in self.data.items()})

    @classmethod
    def load(cls, path: Path) -> "RunSeries":
        with np.load(path) as z:
            data = {k[5:]: z[k] for k in z.files if k.startswith("data_")}
            return cls(names=[str(n) for n in z["names"]], dt=float(z["dt"]), t=z["t"],
                       data=data, packets=z["packets"], lost=int(z["lost"]))


class SeriesBuilder:
    """Collects VehicleStatus records and packets into preallocated arrays."""

    def __init__(self, names: list[str], n_steps: int, dt: float):
        n = len(names)
        self.names, self.n_steps, self.dt = names, n_steps, dt
        self.data = {f: np.full((n_steps, n), np.nan) for f in SCALAR_FIELDS}
        self.data.update({f: np.zeros((n_steps, n), dtype=np.int64) for f in COUNTER_FIELDS})
        self.data["saturated"] = np.zeros((n_steps, n), dtype=bool)
        self.data.update({f: np.full((n_steps, n, d), np.nan) for f, d in VECTOR_FIELDS.items()})
        self.filled = np.zeros((n_steps, n), dtype=bool)
        self.packets: list[tuple] = []
        self.lost = 0

    def add_status(self, s: VehicleStatus) -> None:
        k, i = s.step, s.vehicle
        for f in SCALAR_FIELDS + COUNTER_FIELDS:
            self.data[f][k, i] = getattr(s, f)
        self.data["saturated"][k, i] = s.saturated
        for f in VECTOR_FIELDS:
            self.data[f][k, i] = getattr(s, f)
        self.filled[k, i] = True

    def add_packet(self, step: int, p: Packet) -> None:
        self.packets.append((step, p.stamp, p.sender, p.receiver, p.sequence, int(p.kind)))

    def finish(self) -> RunSeries:
        missing = np.argwhere(~self.filled)
        if len(missing):
            k, i = missing[0]
            raise ValueError(f"incomplete run: no status of {self.names[i]} at step {k} "
                             f"({len(missing)} records missing)")
        packets = np.array(sorted(self.packets), dtype=PACKET_DTYPE)
        t = np.arange(self.n_steps) * self.dt
        return RunSeries(self.names, self.dt, t, self.data, packets, self.lost)
