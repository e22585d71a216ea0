"""Cost of the AUV closed loop: per right-hand-side evaluation, per RK4 step, paper scenario.

    PYTHONPATH=src python benchmarks/bench_auv.py [--vehicle sirene] [--steps 8000]

The paper's scenario is 3 AUVs x 400 s at dt = 0.05 s = 8000 RK4 steps x 3 vehicles x 4 RHS
evaluations; it must stay well under a minute. Here each vehicle runs alone (v_tilde = 0,
k_gamma = 0.5 standing in for law (25) without neighbours), integrating and projecting exactly
as the runtime does, plus one `outputs` call per step (the runtime's status record).
"""
from __future__ import annotations

import argparse
import math
import time

from cpf_coordination.config import Section
from cpf_vehicle.agent import StepInput, rk4_step
from cpf_vehicle.auv import from_config
from cpf_vehicle.auv_model import auv_rhs

PAPER = [(20.0, (10.0, -15.0, -5.0)), (15.0, (5.0, 0.0, 0.0)), (25.0, (20.0, -25.0, 5.0))]


def agent(vehicle: str, radius: float, start):
    cfg = {"path": {"type": "helix", "radius": radius, "period": 400.0, "phase": -3 * math.pi / 4,
                    "climb": 0.05},
           "vehicle": vehicle, "initial": {"position": list(start)},
           "controller": {"k_gamma": 0.5}}
    return from_config(Section(cfg), v_r=1.0, base_dir=".")


def per_call(fn, n: int, repeat: int = 5) -> float:
    """Best of `repeat` timings of n calls, per call (seconds)."""
    fn()
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n)
    return best


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicle", default="sirene")
    ap.add_argument("--steps", type=int, default=8000)
    ap.add_argument("--dt", type=float, default=0.05)
    args = ap.parse_args()

    a = agent(args.vehicle, *PAPER[0])
    x, u = a.initial_state(), StepInput()

    def f(t, y):
        return a.dynamics(t, y, u)

    n = 4000
    t_open = per_call(lambda: auv_rhs(0.0, x[:13], (1.0, 2.0, 3.0), a.params), n)
    t_rhs = per_call(lambda: a.dynamics(0.0, x, u), n)
    t_rk4 = per_call(lambda: a.project(rk4_step(f, 0.0, x, args.dt)), n // 4)
    t_out = per_call(lambda: a.outputs(0.0, x, u), n // 4)
    print(f"vehicle {args.vehicle}")
    print(f"open-loop auv_rhs             {t_open * 1e6:8.1f} us")
    print(f"closed-loop RHS (dynamics)    {t_rhs * 1e6:8.1f} us")
    print(f"RK4 step + project            {t_rk4 * 1e6:8.1f} us")
    print(f"outputs (status record)       {t_out * 1e6:8.1f} us")

    t0 = time.perf_counter()
    finals = []
    for radius, start in PAPER:
        a = agent(args.vehicle, radius, start)
        x = a.initial_state()

        def rhs(t, y, a=a):
            return a.dynamics(t, y, u)

        for k in range(args.steps):
            a.outputs(k * args.dt, x, u)
            x = a.project(rk4_step(rhs, k * args.dt, x, args.dt))
        finals.append(a.outputs(args.steps * args.dt, x, u).pf_error)
    wall = time.perf_counter() - t0
    print(f"paper scenario: 3 AUVs x {args.steps} steps (dt {args.dt} s, "
          f"{3 * args.steps * 4} RHS evaluations): {wall:.2f} s "
          f"(final |p - p_d| = {', '.join(f'{e:.4f}' for e in finals)} m)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
