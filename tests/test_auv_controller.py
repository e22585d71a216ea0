"""The D7 path-following controller and the AUV agent (cpf_vehicle.auv_controller / auv)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from cpf_coordination.config import ConfigError, Section
from cpf_vehicle.agent import StepInput, rk4_step
from cpf_vehicle.auv import AuvAgent, from_config
from cpf_vehicle.auv_controller import ControlLaw, Measurement, pf_control, pf_torques
from cpf_vehicle.auv_model import auv_rhs, quat_to_rot, rot_to_quat, rpy_to_quat

PAPER = {"type": "helix", "radius": 20.0, "period": 400.0, "phase": -3 * math.pi / 4,
         "climb": 0.05}
LINE = {"type": "line", "origin": [0.0, 0.0, 0.0], "velocity": [0.5, 0.0, 0.0]}
VEHICLES = ("sirene", "remus100")


def make(path=PAPER, position=(10.0, -15.0, -5.0), vehicle="sirene", v_r=1.0, **extra) -> AuvAgent:
    cfg = {"name": "auv1", "model": "auv", "coordination": {"whatever": 1}, "path": dict(path),
           "vehicle": vehicle, "initial": {"position": list(position)}}
    for key, val in extra.items():
        cfg[key] = val
    return from_config(Section(cfg, "agents[0]", "scenario.yaml"), v_r=v_r, base_dir=".")


def on_path_start(path, gamma=0.0, offset=(0.0, 0.0, 0.0), delta1=-1.0):
    """Initial conditions |delta1| behind p_d(gamma) along the tangent, aligned, at path speed."""
    from cpf_vehicle.paths import path_from_config
    pd, pd1 = path_from_config(Section(dict(path))).derivatives(gamma, 1)
    t = pd1 / np.linalg.norm(pd1)
    yaw, pitch = math.atan2(t[1], t[0]), -math.asin(t[2])
    p0 = pd + delta1 * t + np.asarray(offset)        # p = p_d + R delta at e = 0
    return {"position": p0.tolist(), "attitude_rpy": [0.0, pitch, yaw],
            "velocity": [float(np.linalg.norm(pd1)), 0.0, 0.0], "gamma": gamma, "gamma_dot": 1.0}


def run(agent, t_final, dt=0.05, u=None):
    u = u or StepInput()
    x, rows = agent.initial_state(), []
    for k in range(int(round(t_final / dt))):
        t = k * dt
        c = agent.control(t, x, u)
        rows.append((t, c.lyapunov, c.saturated, agent.outputs(t, x, u)))
        x = agent.project(rk4_step(lambda s, y: agent.dynamics(s, y, u), t, x, dt))
    return x, rows


def convergence_time(rows, delta1=1.0, tol=0.05):
    bad = [t for t, _, _, o in rows if abs(o.pf_error - delta1) >= tol]
    return bad[-1] if bad else 0.0


# -- analytic derivatives -------------------------------------------------------------------
@pytest.mark.parametrize("law", ["tracking", "gradient"])
@pytest.mark.parametrize("vehicle", VEHICLES)
def test_alpha_dot_matches_finite_difference_along_trajectory(vehicle, law):
    agent = make(vehicle=vehicle, controller={"update_law": law, "k_gamma": 0.3},
                 initial={"position": [10.0, -15.0, -5.0], "attitude_rpy": [0.1, -0.2, 0.4],
                          "velocity": [0.4, 0.1, -0.05], "angular_velocity": [0.02, 0.05, -0.03],
                          "gamma": 2.0, "gamma_dot": 0.7})
    u = StepInput(v_tilde=0.13)

    def f(t, y):
        return agent.dynamics(t, y, u)

    x, h = agent.initial_state(), 1e-4
    checked = 0
    for k in range(600):                                 # 30 s, through the transient
        if k % 75 == 0:
            xp = rk4_step(f, 0.0, x, h)
            xm = rk4_step(f, 0.0, x, -h)
            fd = (np.array(agent.control(0, xp, u).alpha) - agent.control(0, xm, u).alpha) / (2 * h)
            c = agent.control(0, x, u)
            assert_allclose(c.alpha_dot, fd, rtol=1e-5, atol=1e-7 * (1 + np.abs(fd).max()))
            checked += 1
        x = agent.project(rk4_step(f, 0.0, x, 0.05))
    assert checked == 8


@pytest.mark.parametrize("vehicle", VEHICLES)
def test_lyapunov_derivative_is_minus_k1_e_sigma_minus_k2_z2(vehicle):
    start = on_path_start(PAPER, offset=(0.1, -0.15, 0.1))
    start["angular_velocity"] = [0.0, 0.01, -0.01]
    agent = make(vehicle=vehicle, initial=start)
    u = StepInput()
    x, h = agent.initial_state(), 1e-4

    def f(t, y):
        return agent.dynamics(t, y, u)

    c = agent.control(0, x, u)
    assert not c.saturated
    V_fd = (agent.control(0, rk4_step(f, 0, x, h), u).lyapunov
            - agent.control(0, rk4_step(f, 0, x, -h), u).lyapunov) / (2 * h)
    e, z = np.array(c.e), np.array(c.z)
    sigma = e / math.sqrt(1 + e @ e / 1.5 ** 2)
    assert_allclose(V_fd, -0.3 * e @ sigma - 1.0 * z @ z, rtol=1e-6)
    assert V_fd < 0


# -- single-vehicle convergence -------------------------------------------------------------
@pytest.mark.parametrize("vehicle", VEHICLES)
@pytest.mark.parametrize("path,offset", [(LINE, (0.0, 0.3, 0.2)), (PAPER, (0.1, -0.2, 0.15))],
                         ids=["line", "helix"])
def test_converges_with_nonincreasing_lyapunov_function(vehicle, path, offset):
    agent = make(path, vehicle=vehicle, initial=on_path_start(path, offset=offset))
    x, rows = run(agent, 120.0)
    V = np.array([r[1] for r in rows])
    assert not any(r[2] for r in rows), "actuator limits were hit: the V2 check does not apply"
    assert V[0] > 1e-3
    assert np.all(np.diff(V) <= 1e-10 * V[0])
    assert V[-1] < 1e-12 * V[0] + 1e-14
    out = agent.outputs(120.0, x, StepInput())
    assert_allclose(out.tracking_error, 0.0, atol=1e-6)
    assert_allclose(out.pf_error, 1.0, atol=1e-6)         # |p - p_d| -> |delta1|
    assert_allclose(x[14], 1.0, atol=1e-12)               # gamma_dot stays at v_r (v_tilde = 0)
    # the vehicle moves along the path at the path speed with the point ahead on it
    R = quat_to_rot(x[3:7])
    assert_allclose(x[0:3] + R @ [-agent.gains.delta1, 0, 0], out.desired, atol=1e-6)


@pytest.mark.parametrize("vehicle", VEHICLES)
@pytest.mark.parametrize("law", ["tracking", "gradient"])
def test_converges_from_the_papers_initial_conditions(vehicle, law):
    # gamma(0) = 0, gamma_dot(0) = 0, R = I, v = omega = 0; with v_tilde = 0 the single-vehicle
    # gamma_dot -> v_r is left to k_gamma (law (25) without neighbours contains -k2(gd - v_r)).
    agent = make(vehicle=vehicle, controller={"update_law": law, "k_gamma": 0.5})
    x, rows = run(agent, 150.0)
    out = agent.outputs(150.0, x, StepInput())
    assert_allclose(out.pf_error, 1.0, atol=1e-4)
    assert out.tracking_error < 1e-4
    assert_allclose(x[14], 1.0, atol=1e-3)
    assert convergence_time(rows) < 60.0
    assert any(r[2] for r in rows[:100]) and not any(r[2] for r in rows[-100:])


@pytest.mark.parametrize("radius,start", [(20.0, (10.0, -15.0, -5.0)), (15.0, (5.0, 0.0, 0.0)),
                                          (25.0, (20.0, -25.0, 5.0))])
def test_sirene_paper_vehicles_converge_within_about_25_s(radius, start):
    """docs/design.md D7 sanity range: |p - p_d| -> |delta1| within about 25 s (here: < 35 s)."""
    agent = make(dict(PAPER, radius=radius), position=start, controller={"k_gamma": 0.5})
    _, rows = run(agent, 60.0)
    assert convergence_time(rows) < 35.0
    assert abs(rows[-1][3].pf_error - 1.0) < 1e-3


def test_gradient_law_slows_gamma_when_the_vehicle_lags():
    # at rest 5 m behind the target on a straight line: e^T R^T p_d' < 0 -> gammaddot < 0
    agent = make(LINE, position=(-6.0, 0.0, 0.0),
                 controller={"update_law": "gradient", "mu": 0.5},
                 initial={"position": [-6.0, 0.0, 0.0], "gamma_dot": 1.0})
    x = agent.initial_state()
    assert agent.dynamics(0.0, x, StepInput())[14] < 0
    ahead = make(LINE, controller={"update_law": "gradient", "mu": 0.5},
                 initial={"position": [3.0, 0.0, 0.0], "gamma_dot": 1.0})
    assert ahead.dynamics(0.0, ahead.initial_state(), StepInput())[14] > 0
    tracking = make(LINE, initial={"position": [-6.0, 0.0, 0.0], "gamma_dot": 1.0})
    assert tracking.dynamics(0.0, tracking.initial_state(), StepInput(v_tilde=0.25))[14] == 0.25


# -- agent interface ----------------------------------------------------------------------------
def test_rate_override_holds_gamma_rate():
    agent = make(controller={"k_gamma": 0.5},
                 initial={"position": [1.0, 2.0, 3.0], "gamma_dot": 0.4})
    x = agent.initial_state()
    u = StepInput(v_tilde=0.3, rate_override=0.1)
    y = agent.hold_gamma_rate(x, 0.1)
    assert y[14] == 0.1 and x[14] == 0.4
    d = agent.dynamics(0.0, y, u)
    assert d[13] == 0.1 and d[14] == 0.0
    cs = agent.coordination_state(0.0, y, u)
    assert (cs.gamma, cs.gamma_dot, cs.v_r, cs.v_tilde, cs.omega_bar) == (0.0, 0.1, 1.0, 0.3, 0.0)
    assert agent.dynamics(0.0, x, StepInput())[13] == 0.4


def test_actuator_limits_clip_and_are_reported():
    agent = make()
    x, u = agent.initial_state(), StepInput()
    c = agent.control(0.0, x, u)
    assert c.saturated and agent.outputs(0.0, x, u).saturated
    assert np.all(np.abs(c.tau) <= agent.params.tau_max)
    assert np.any(np.abs(c.tau_raw) > agent.params.tau_max)
    # the clipped torque is what the plant receives
    d = agent.dynamics(0.0, x, u)
    assert_allclose(d[7], c.tau[0] / agent.params.M[0] + c.drift[0])


def test_outputs_and_state_layout():
    agent = make(initial={"position": [10.0, -15.0, -5.0], "attitude_rpy": [0.0, 0.0, 0.5],
                          "velocity": [0.2, 0.0, 0.0], "gamma": 3.0})
    x = agent.initial_state()
    assert x.shape == (15,) and agent.relative_degree == 2
    assert_allclose(x[3:7], rpy_to_quat(0.0, 0.0, 0.5))
    out = agent.outputs(0.0, x, StepInput())
    pd = agent.path.derivatives(3.0, 0)[0]
    assert_allclose(out.desired, pd)
    assert_allclose(out.pf_error, np.linalg.norm(x[:3] - pd))
    e = quat_to_rot(x[3:7]).T @ (x[:3] - pd) - [-1.0, 0, 0]
    assert_allclose(out.tracking_error, np.linalg.norm(e))
    assert_allclose(out.linear_velocity, [0.2, 0, 0]) and out.orientation.shape == (4,)
    assert out.lyapunov >= 0.5 * out.tracking_error ** 2


def test_closest_initial_gamma():
    agent = make(initial={"position": [0.0, -21.0, 0.4], "gamma": "closest"})
    g = agent.initial_state()[13]
    pd = agent.path.derivatives(g, 0)[0]
    grid = np.linspace(-200, 200, 40001)
    best = min(grid, key=lambda s: np.linalg.norm(agent.path.derivatives(s, 0)[0] - [0, -21, 0.4]))
    assert abs(g - best) < 0.02
    assert np.linalg.norm(pd - [0, -21, 0.4]) <= np.linalg.norm(
        agent.path.derivatives(best, 0)[0] - [0, -21, 0.4]) + 1e-12


def test_noise_corrupts_only_the_controllers_view():
    agent = make(noise={"position": 0.1, "attitude": 0.01, "velocity": 0.02,
                        "angular_velocity": 0.005})
    assert agent.noise_size == 12
    assert_allclose(agent.noise_std, [0.1] * 3 + [0.01] * 3 + [0.02] * 3 + [0.005] * 3)
    x = agent.initial_state()
    quiet = agent.dynamics(0.0, x, StepInput())
    assert_allclose(agent.dynamics(0.0, x, StepInput(noise=np.zeros(12))), quiet, rtol=1e-13)
    n = np.random.default_rng(1).standard_normal(12) * agent.noise_std
    noisy = agent.dynamics(0.0, x, StepInput(noise=n))
    assert_allclose(noisy[0:7], quiet[0:7])               # kinematics of the true state
    assert np.abs(noisy[7:] - quiet[7:]).max() > 0        # control differs
    assert make().noise_size == 0 and make().noise_std is None


def test_current_is_a_disturbance_and_drives_the_plant():
    agent = make(LINE, initial=on_path_start(LINE), current=[0.0, 0.2, 0.0])
    x = agent.initial_state()
    d = agent.dynamics(0.0, x, StepInput())
    assert d[1] == 0.0 and d[8] > 0      # the water (moving to +y) drags the vehicle along
    x, rows = run(agent, 150.0)
    assert rows[-1][3].pf_error < 5.0                # bounded, no exact convergence


# -- configuration ----------------------------------------------------------------------------
@pytest.mark.parametrize("patch,key", [
    ({"controller": {"delta1": 0.5}}, "agents[0].controller.delta1"),
    ({"controller": {"delta1": 0.0}}, "agents[0].controller.delta1"),
    ({"controller": {"k1": -0.3}}, "agents[0].controller.k1"),
    ({"controller": {"k2": 0.0}}, "agents[0].controller.k2"),
    ({"controller": {"e_max": -1}}, "agents[0].controller.e_max"),
    ({"controller": {"k_gamma": -0.1}}, "agents[0].controller.k_gamma"),
    ({"controller": {"update_law": "gradient", "mu": -0.5}}, "agents[0].controller.mu"),
    ({"controller": {"update_law": "filtered"}}, "agents[0].controller.update_law"),
    ({"controller": {"kk": 1}}, "agents[0].controller.kk"),
    ({"vehicle": "nautilus"}, "agents[0].vehicle"),
    ({"initial": {"position": [0, 0]}}, "agents[0].initial.position"),
    ({"initial": {"position": [0, 0, 0], "gamma": "nearest"}}, "agents[0].initial.gamma"),
    ({"noise": {"position": -1}}, "agents[0].noise.position"),
    ({"current": [0, 0]}, "agents[0].current"),
    ({"colour": "yellow"}, "agents[0].colour"),
])
def test_config_errors_name_the_key(patch, key):
    with pytest.raises(ConfigError) as exc:
        make(**patch)
    assert exc.value.key == key
    assert key in str(exc.value) and "scenario.yaml" in str(exc.value)


def test_vehicle_file_relative_to_base_dir(tmp_path):
    from cpf_vehicle.auv_params import PARAMS_DIR
    (tmp_path / "veh.yaml").write_text((PARAMS_DIR / "remus100.yaml").read_text())
    cfg = {"path": PAPER, "vehicle": "veh.yaml", "initial": {"position": [0, 0, 0]}}
    agent = from_config(Section(cfg), v_r=1.0, base_dir=tmp_path)
    assert agent.params.name == "remus100"


def reference_law(agent, state, gamma_dot, path_sample, v_r, v_tilde):
    """docs/design.md D7 in numpy matrices, written independently of the float implementation, at
    the agent's state vector `state`."""
    params, gains = agent.params, agent.gains
    R, p, v, omega = quat_to_rot(state[3:7]), state[0:3], state[7:10], state[10:13]
    pd, pd1, pd2 = (np.array(c) for c in path_sample)
    d1, k1, k2, em = gains.delta1, gains.k1, gains.k2, gains.e_max
    Delta = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -d1], [0.0, d1, 0.0]])
    S = np.array([[0.0, -omega[2], omega[1]], [omega[2], 0.0, -omega[0]],
                  [-omega[1], omega[0], 0.0]])
    xi = np.array([v[0], omega[1], omega[2]])
    vw = np.array([0.0, v[1], v[2]])
    e = R.T @ (p - pd) - np.array([d1, 0.0, 0.0])
    h = R.T @ pd1
    s = math.sqrt(1 + e @ e / em ** 2)
    alpha = np.linalg.solve(Delta, -k1 * e / s + h * gamma_dot - vw)
    z = xi - alpha
    gdd = -gains.k_gamma * (gamma_dot - v_r) + gains.mu_effective * (e @ h) + v_tilde
    e_dot = -S @ e + Delta @ xi + vw - h * gamma_dot
    sigma_dot = (np.eye(3) / s - np.outer(e, e) / (em ** 2 * s ** 3)) @ e_dot
    h_dot = -S @ h + R.T @ pd2 * gamma_dot
    x = np.r_[p, rot_to_quat(R), v, omega]
    a = auv_rhs(0.0, x, (0.0, 0.0, 0.0), params)[7:13]      # the model at tau = 0
    alpha_dot = np.linalg.solve(Delta, -k1 * sigma_dot + h_dot * gamma_dot + h * gdd
                                - np.array([0.0, a[1], a[2]]))
    B_inv = np.diag([params.M[0], params.J[1], params.J[2]])
    tau = B_inv @ (-a[[0, 4, 5]] + alpha_dot - Delta.T @ e - k2 * z)
    return dict(e=e, alpha=alpha, z=z, gamma_ddot=gdd, alpha_dot=alpha_dot, tau_raw=tau,
                lyapunov=0.5 * (e @ e + z @ z))


@pytest.mark.parametrize("law", ["tracking", "gradient"])
@pytest.mark.parametrize("vehicle", VEHICLES)
def test_pf_control_matches_the_matrix_form_of_d7(vehicle, law):
    agent = make(vehicle=vehicle, controller={"update_law": law, "k_gamma": 0.4, "mu": 0.3},
                 initial={"position": [10.0, -15.0, -5.0], "attitude_rpy": [0.1, 0.2, 0.3],
                          "velocity": [0.3, 0.1, -0.05], "angular_velocity": [0.02, -0.03, 0.04],
                          "gamma": 1.0, "gamma_dot": 0.8})
    x = agent.initial_state()
    R = quat_to_rot(x[3:7])
    law_ = ControlLaw.of(agent.params, agent.gains, v_r=1.0)
    m = Measurement(R.ravel().tolist(), x[0:3].tolist(), x[7:10].tolist(), x[10:13].tolist())
    sample = agent.path.sample(x[13])
    c = pf_control(law_, m, sample, x[14], v_tilde=0.05)
    ref = reference_law(agent, x, x[14], sample, v_r=1.0, v_tilde=0.05)
    for key, val in ref.items():
        assert_allclose(getattr(c, key), val, rtol=1e-10, atol=1e-10, err_msg=key)
    assert_allclose(c.tau, np.clip(ref["tau_raw"], -agent.params.tau_max, agent.params.tau_max),
                    rtol=1e-10)
    # the integrator's entry point computes the same numbers, bit for bit
    assert pf_torques(law_, m, sample, x[14], 0.05, False) == (*c.tau, c.gamma_ddot, c.drift)
    # under a rate override gamma'' = 0 and gamma_dot is the override rate
    held = pf_control(law_, m, sample, 0.1, v_tilde=0.05, override=True)
    ref = reference_law(agent, x, 0.1, sample, v_r=1.0, v_tilde=0.05)
    assert held.gamma_ddot == 0.0
    assert_allclose(held.alpha, ref["alpha"], rtol=1e-10)


@pytest.mark.parametrize("extra", [{}, {"current": [0.1, -0.2, 0.0]},
                                   {"noise": {"position": 0.1, "attitude": 0.02}}])
def test_the_compiled_step_is_rk4_of_the_closed_loop(extra):
    """`AuvAgent.advance` (the runtime's one compiled call per step) is `rk4_step` of
    `dynamics`, then `project`, bit for bit, with and without current, noise and override."""
    agent = make(initial={"position": [10.0, -15.0, -5.0], "attitude_rpy": [0.1, 0.2, 0.3],
                          "velocity": [0.3, 0.1, -0.05], "gamma_dot": 0.8}, **extra)
    noise = (np.random.default_rng(3).standard_normal(12) * agent.noise_std
             if agent.noise_size else None)
    x = agent.initial_state()
    for u in (StepInput(0.05, None, noise), StepInput(0.0, 0.7, noise)):
        for k in range(3):
            stepped = agent.advance(k * 0.05, x, u, 0.05)
            generic = agent.project(rk4_step(lambda s, y, u=u: agent.dynamics(s, y, u),
                                             k * 0.05, x, 0.05))
            assert np.array_equal(stepped, generic)
            # the step's one call (the status's outputs and the step) is the two, bit for bit
            out, fused = agent.outputs_and_advance(k * 0.05, x, u, 0.05)
            apart = agent.outputs(k * 0.05, x, u)
            assert np.array_equal(fused, stepped)
            for name in ("position", "desired", "orientation", "linear_velocity",
                         "angular_velocity"):
                assert np.array_equal(getattr(out, name), getattr(apart, name))
            assert (out.pf_error, out.tracking_error, out.lyapunov, out.saturated) == \
                (apart.pf_error, apart.tracking_error, apart.lyapunov, apart.saturated)
            x = stepped


def test_a_scenario_loads_without_numba_and_its_limits_equal_the_compiled_ones():
    """The paper scenario's default divergence limits are computed interpreted, so that a
    process that steps no vehicle does not import numba: they equal the compiled outputs'."""
    import subprocess
    import sys
    from pathlib import Path

    from cpf_sim.scenario import load_scenario

    root = Path(__file__).resolve().parents[1]
    code = ("import sys; from cpf_sim.scenario import load_scenario; "
            "s = load_scenario('scenarios/paper_auv3.yaml'); "
            "print(repr(s.divergence.pf_error), 'numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=root, check=True).stdout.split()
    assert out[1] == "False", "loading a scenario imported numba"
    specs = load_scenario(root / "scenarios" / "paper_auv3.yaml").specs
    compiled = sum(s.agent.outputs(0.0, s.agent.initial_state(), StepInput()).pf_error
                   for s in specs)                        # numba is loaded in this process
    assert float(out[0]) == 10.0 * max(len(specs), compiled)
