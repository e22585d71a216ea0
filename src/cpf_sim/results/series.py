"""The time series of a run, the common input of analysis and plots.

Both the in-process runner (directly) and a recording (through `cpf_sim.recording.rebuild`)
produce a `RunSeries`, so a run and a replay are analysed by the same code. Arrays are
allocated once (the number of steps is known before the run starts) and filled step by step.
"""
from __future__ import annotations

import json
from dataclasses import astuple, dataclass, field, is_dataclass
from operator import attrgetter
from pathlib import Path

import numpy as np

from cpf_coordination.packets import Packet
from cpf_vehicle.status import VehicleStatus

# scalar VehicleStatus fields stored as (steps, vehicles) arrays
SCALAR_FIELDS = ("gamma", "gamma_dot", "v_tilde", "omega_bar", "pf_error", "tracking_error",
                 "lyapunov", "trigger_index", "estimate_error", "estimate_bound", "threshold")
# per directed pair (holder, subject) of neighbours: what the holder holds of the subject
# (from the holder's status) and what the protocol says it should hold (the subject's)
PAIR_FIELDS = {"held": np.nan, "link_bound": np.nan}
PAIR_COUNTERS = ("held_sequence", "link_sequence", "link_assumption")
# per pair, in runs that estimate clock offsets: the holder's estimate of (its clock - the
# subject's) and the bound on its error
OFFSET_FIELDS = ("offset_estimate", "offset_bound")
COUNTER_FIELDS = ("tx", "echoes", "rx", "rx_rejected",   # cumulative counters, int
                  "odom_stale",                           # (plant: external)
                  "estimate_assumption")                  # and the EQ21_* code
VECTOR_FIELDS = {"position": 3, "desired": 3}

PACKET_DTYPE = np.dtype([("step", "i8"), ("t", "f8"), ("sender", "i8"), ("receiver", "i8"),
                         ("sequence", "i8"), ("kind", "i8")])
# one acoustic frame at one addressee (cpf_coordination.acoustic.FrameRecord, field for field)
FRAME_DTYPE = np.dtype([("sender", "i8"), ("receiver", "i8"), ("kind", "i8"),
                        ("sequence", "i8"), ("step", "i8"), ("t_send", "f8"),
                        ("t_arrive", "f8"), ("distance", "f8"), ("duration", "f8"),
                        ("mac_wait", "f8"), ("outcome", "i8"), ("decided", "i8")])


def bytes_needed(n_vehicles: int, n_steps: int, n_edges: int) -> int:
    """What a run's series takes in memory (float64 / int64 arrays), before it starts."""
    per_step = n_vehicles * (len(SCALAR_FIELDS) + len(COUNTER_FIELDS) + 1
                             + sum(VECTOR_FIELDS.values()))
    per_step += 2 * n_edges * (len(PAIR_FIELDS) + len(PAIR_COUNTERS))
    return 8 * per_step * int(n_steps)


def neighbour_pairs(edges) -> np.ndarray:
    """(P, 2) int array of the directed pairs (holder, subject) of the graph's edges, sorted."""
    pairs = sorted({(int(i), int(j)) for e in edges for i, j in (tuple(e), tuple(e)[::-1])})
    return np.array(pairs, dtype=np.int64).reshape(-1, 2)


@dataclass
class RunSeries:
    """Every vehicle's record at every step of a run, and the packets sent."""

    names: list[str]
    dt: float
    t: np.ndarray                                 # (K,)
    data: dict[str, np.ndarray]                   # field -> (K, n), (K, n, 3) or (K, P)
    packets: np.ndarray                           # PACKET_DTYPE, every DATA and ECHO sent
    pairs: np.ndarray                             # (P, 2) (holder, subject) of the pair fields
    lost: int = 0                                 # deliveries dropped by the link model
    rejected: dict = field(default_factory=dict)  # packets the medium refused, by reason
    meta: dict = field(default_factory=dict)
    # acoustic channel: every frame decided, in the order decided (empty for delay models)
    frames: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=FRAME_DTYPE))

    def __getattr__(self, name: str) -> np.ndarray:
        try:
            return self.__dict__["data"][name]
        except KeyError:
            raise AttributeError(name) from None

    def save(self, path: Path) -> None:
        np.savez_compressed(path, names=np.array(self.names), dt=self.dt, t=self.t,
                            packets=self.packets, pairs=self.pairs, lost=self.lost,
                            rejected=json.dumps(self.rejected, sort_keys=True),
                            frames=self.frames, **{f"data_{k}": v for k, v in self.data.items()})

    @classmethod
    def load(cls, path: Path) -> "RunSeries":
        with np.load(path) as z:
            data = {k[5:]: z[k] for k in z.files if k.startswith("data_")}
            frames = z["frames"] if "frames" in z.files else np.zeros(0, dtype=FRAME_DTYPE)
            return cls(names=[str(n) for n in z["names"]], dt=float(z["dt"]), t=z["t"],
                       data=data, packets=z["packets"], pairs=z["pairs"], lost=int(z["lost"]),
                       rejected=json.loads(str(z["rejected"])) if "rejected" in z.files else {},
                       frames=frames)


# statuses held before they are written into the arrays in one go (`SeriesBuilder._store`)
STATUS_BLOCK = 256


class SeriesBuilder:
    """Collects VehicleStatus records and packets into preallocated arrays.

    Statuses are stored a block at a time (a hot path: one per vehicle and step, and one numpy
    assignment per field and block costs a fraction of one per status): the scalar fields as
    rows of a (steps, vehicles, fields) float array, the counters (and `saturated`) as rows of
    an int array, position and desired as rows of six floats, the pairs' fields by column;
    `data` holds views of them by field, made contiguous by `finish`. `complete_steps` and
    `finish` store what is held first."""

    def __init__(self, names: list[str], n_steps: int, dt: float, edges):
        n = len(names)
        self.names, self.n_steps, self.dt = names, n_steps, dt
        self.pairs = neighbour_pairs(edges)
        self.pair_index = {(int(h), int(s)): p for p, (h, s) in enumerate(self.pairs)}
        n_pairs = len(self.pairs)
        self._scalars = np.full((n_steps, n, len(SCALAR_FIELDS)), np.nan)
        self._counters = np.zeros((n_steps, n, len(COUNTER_FIELDS) + 1), dtype=np.int64)
        self._vectors = np.full((n_steps, n, sum(VECTOR_FIELDS.values())), np.nan)
        self.data = {f: self._scalars[:, :, m] for m, f in enumerate(SCALAR_FIELDS)}
        self.data.update({f: self._counters[:, :, m] for m, f in enumerate(COUNTER_FIELDS)})
        self.data.update({f: np.full((n_steps, n_pairs), v) for f, v in PAIR_FIELDS.items()})
        self.data.update({f: np.full((n_steps, n_pairs), -1, dtype=np.int64)
                          for f in PAIR_COUNTERS})
        self.data["position"], self.data["desired"] = (self._vectors[:, :, :3],
                                                       self._vectors[:, :, 3:])
        self.filled = np.zeros((n_steps, n), dtype=bool)
        self.packets: list[tuple] = []
        self.frames: list[tuple] = []
        self.lost = 0
        self.rejected: dict[str, int] = {}       # packets the medium refused, by reason
        self._scalar_row = attrgetter(*SCALAR_FIELDS)
        self._counter_row = attrgetter(*COUNTER_FIELDS, "saturated")
        self._pair_columns: dict[tuple, tuple[tuple[int, ...], tuple[int, ...]]] = {}
        self._held: list[VehicleStatus] = []

    def _columns(self, i: int, neighbours: tuple[int, ...]
                 ) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """Per neighbour j of vehicle i: the columns of (i holds j), and of (j's copy of i)."""
        key = (i, tuple(neighbours))
        if key not in self._pair_columns:
            self._pair_columns[key] = (tuple(self.pair_index[(i, j)] for j in neighbours),
                                       tuple(self.pair_index[(j, i)] for j in neighbours))
        return self._pair_columns[key]

    def add_status(self, s: VehicleStatus) -> None:
        self._held.append(s)
        if len(self._held) >= STATUS_BLOCK:
            self._store()

    def _store(self) -> None:
        """Write the statuses held into the arrays (a later one of the same vehicle and step
        overwrites an earlier one, as if stored one by one)."""
        block, self._held = self._held, []
        if not block:
            return
        k = np.array([s.step for s in block], dtype=np.int64)
        i = np.array([s.vehicle for s in block], dtype=np.int64)
        if len(np.unique(k * len(self.names) + i)) < len(block):
            # numpy leaves the order of repeated indices' writes open: the last status only
            self._held = list({(s.step, s.vehicle): s for s in block}.values())
            self._store()
            return
        self._scalars[k, i] = [self._scalar_row(s) for s in block]
        self._counters[k, i] = [self._counter_row(s) for s in block]
        self._vectors[k, i, :3] = [s.position for s in block]
        self._vectors[k, i, 3:] = [s.desired for s in block]
        self._store_pairs(block)
        for s in block:
            if s.offset_estimates:
                self._add_offsets(s)
        self.filled[k, i] = True

    def _store_pairs(self, block: list[VehicleStatus]) -> None:
        """Per status and neighbour: what it holds (its columns), what its copy should hold."""
        steps, held, link = [], [], []
        for s in block:
            columns = self._columns(s.vehicle, s.neighbours)
            steps += [s.step] * len(columns[0])
            held += columns[0]
            link += columns[1]
        steps, held, link = (np.array(v, dtype=np.int64) for v in (steps, held, link))
        d = self.data
        d["held"][steps, held] = [v for s in block for v in s.estimates]
        d["held_sequence"][steps, held] = [v for s in block for v in s.estimate_sequences]
        d["link_bound"][steps, link] = [v for s in block for v in s.link_bounds]
        d["link_sequence"][steps, link] = [v for s in block for v in s.link_sequences]
        d["link_assumption"][steps, link] = [v for s in block for v in s.link_assumptions]

    def _add_offsets(self, s: VehicleStatus) -> None:
        """What the holder estimates of (its clock - the subject's), and the bound; the
        arrays exist only in runs that estimate offsets (other series stay as they were)."""
        if "offset_estimate" not in self.data:
            for f in OFFSET_FIELDS:
                self.data[f] = np.full((self.n_steps, len(self.pairs)), np.nan)
        for m, j in enumerate(s.neighbours):
            held = self.pair_index[(s.vehicle, j)]
            self.data["offset_estimate"][s.step, held] = s.offset_estimates[m]
            self.data["offset_bound"][s.step, held] = s.offset_bounds[m]

    def add_packet(self, step: int, p: Packet) -> None:
        self.packets.append((step, p.stamp, p.sender, p.receiver, p.sequence, int(p.kind)))

    def complete_steps(self) -> int:
        """How many leading steps hold every vehicle's status."""
        self._store()
        incomplete = np.flatnonzero(~self.filled.all(axis=1))
        return int(incomplete[0]) if len(incomplete) else self.n_steps
    def add_frames(self, records) -> None:
        """Frame records (`FrameRecord`s, or tuples of their fields), in the order decided."""
        self.frames += [astuple(r) if is_dataclass(r) else tuple(r) for r in records]

    def finish(self, steps: int | None = None) -> RunSeries:
        """The series of steps 0 .. steps - 1 (default: every step); each must be complete."""
        steps = self.n_steps if steps is None else steps
        self._store()
        missing = np.argwhere(~self.filled[:steps])
        if len(missing):
            k, i = missing[0]
            raise ValueError(f"incomplete run: no status of {self.names[i]} at step {k} "
                             f"({len(missing)} records missing)")
        packets = np.array(sorted(p for p in self.packets if p[0] < steps), dtype=PACKET_DTYPE)
        data = {f: np.ascontiguousarray(v[:steps]) for f, v in self.data.items()}
        data["saturated"] = self._counters[:steps, :, -1] != 0
        t = np.arange(steps) * self.dt
        frames = np.array([f for f in self.frames if f[-1] < steps], dtype=FRAME_DTYPE)
        return RunSeries(self.names, self.dt, t, data, packets, self.pairs, self.lost,
                         rejected=dict(self.rejected), frames=frames)
