"""`--clock async`: vehicles on their own ROS timers, no barrier (docs/running.md, "Async runs").

The schedule and the timing summary against hand-computed values; the options an async run
refuses (one line, exit 2, before any node starts); and real async runs of a few tens of
seconds of ROS time, compared with the in-process run (bit-identical to lockstep). An async
run is not bit-identical to anything: what is asserted holds whatever the machine's load,
except the agreement with lockstep, which a machine too busy to keep the steps' deadlines may
break — that case is asserted to be said on the run's last line instead.
"""
from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cpf_sim.inprocess import run_inprocess
from cpf_sim.recording.rebuild import analyze_recording
from cpf_sim.results.run_folder import write_run_folder
from cpf_sim.results.timing import MISS_SHARE, agreement, timing_note
from cpf_sim.scenario.definition import load_scenario
from cpf_vehicle.schedule import StepSchedule, lateness_summary
from processes import kill_node_of_a_run, run_launcher, sweep
from test_bad_input import refused, run_refused

ROOT = Path(__file__).resolve().parents[1]
PAPER = str(ROOT / "scenarios" / "paper_auv3.yaml")
CLOCKS = str(ROOT / "scenarios" / "paper_auv3_clocks.yaml")
WINDOWS = "windows={early: [0, 15], late: [15, 30]}"


def test_a_schedule_ticks_at_dt_of_its_own_clock():
    s = StepSchedule(start=10.0, dt=0.05, drift_ppm=50.0, last_step=100)
    assert s.period == pytest.approx(0.05 / 1.00005, rel=1e-15)
    assert s.due(40) == pytest.approx(10.0 + 40 * 0.05 / 1.00005, rel=1e-15)
    assert s.last_due(9.99) == -1                    # before step 0
    assert s.last_due(10.0) == 0
    assert s.last_due(s.due(7)) == 7                 # a tick on time runs its step
    assert s.last_due(s.due(7) - 1e-9) == 7          # ... even read a nanosecond early
    assert s.last_due(s.due(7) - 0.01) == 6
    assert s.last_due(1e6) == 100                    # never past the last step


def test_misses_and_jitter_are_counted_from_the_start_times():
    s = StepSchedule(start=0.0, dt=0.1, last_step=9)
    steps = np.arange(10)
    late = np.array([0.0, 0.01, 0.02, 0.0, 0.06, 0.0, 0.3, 0.0, 0.04, 0.05])
    t = lateness_summary(s, steps, steps * 0.1 + late)
    assert t.steps == 10 and t.misses == 2           # more than dt/2 = 0.05 late: 0.06, 0.3
    assert t.max == pytest.approx(0.3)
    assert t.p50 == pytest.approx(np.percentile(late, 50))
    assert t.p99 == pytest.approx(np.percentile(late, 99))
    assert t.miss_fraction == pytest.approx(0.2)


def test_the_last_line_names_misses_over_one_percent():
    def summary(misses):
        timing = {"steps": 1000, "deadline_misses": misses, "miss_fraction": misses / 1000,
                  "jitter_p50_s": 0.0, "jitter_p99_s": 0.01, "jitter_max_s": 0.2}
        return {"vehicles": {"auv1": {"timing": timing}, "auv2": {}}}
    assert timing_note(summary(10)) == ""            # 1 %: not over
    note = timing_note(summary(11))
    assert "DEADLINE MISSES" in note and "auv1 11 of 1000" in note and "CPU" in note
    assert MISS_SHARE == 0.01


def test_agreement_applies_the_larger_of_ten_percent_and_0_05():
    def summary(tx, ce):
        return {"tx_total": tx, "neighbour_bound_violations": 0,
                "windows": {"w": {"coord_error_max": ce}}}
    assert agreement(summary(110, 0.149), summary(100, 0.1))["ok"]      # 0.05 applies
    assert not agreement(summary(111, 0.1), summary(100, 0.1))["ok"]    # tx 11 % off
    assert not agreement(summary(100, 0.151), summary(100, 0.1))["ok"]
    assert agreement(summary(100, 1.09), summary(100, 1.0))["ok"]       # 10 % applies
    assert not agreement(summary(100, 1.11), summary(100, 1.0))["ok"]


def test_timing_goes_to_each_vehicle_of_summary_json(tmp_path):
    scenario = load_scenario(PAPER, t_final=1.0)
    series, wall = run_inprocess(scenario)
    timing = {n: {"steps": 21} for n in scenario.names}
    summary = write_run_folder(tmp_path, scenario, series, wall, figures=False,
                               recording={"complete": True, "timing": timing})
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk["vehicles"]["auv2"]["timing"] == {"steps": 21} == summary["vehicles"][
        "auv2"]["timing"]
    assert "timing" not in on_disk["recording"]


@pytest.mark.parametrize("args, words", [
    (["--clock", "async", "--time", "wall", "--rate", "5"], ["--rate 5", "--time wall"]),
    (["--time", "wall"], ["--time wall", "expected --clock async"]),
    (["--clock", "async", "--stop-on-divergence"], ["--stop-on-divergence", "async"]),
    (["--clock", "async", "--time", "ros"], ["--time 'ros'", "sim or wall"]),
], ids=["wall-rate", "time-lockstep", "stop-on-divergence", "bad-time"])
def test_async_options_refused_in_one_line(tmp_path, args, words):
    line = run_refused([PAPER, *args], tmp_path)
    assert all(w in line for w in words), line


def test_async_refuses_inprocess_mode_and_run_vehicle_a_bad_time(tmp_path):
    line = refused([PAPER, "--clock", "async", "--mode", "inprocess"], tmp_path)
    assert "--clock async refused" in line and "--mode distributed" in line
    r = subprocess.run([sys.executable, "-m", "cpf_sim.launch.run_vehicle", PAPER, "auv2",
                        "--domain-id", "40", "--time", "wall"], capture_output=True, text=True,
                       timeout=60, cwd=tmp_path)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert "--time wall refused" in lines[0] and "--clock async" in lines[0]


def test_async_refuses_the_acoustic_channel(tmp_path):
    line = run_refused([str(ROOT / "scenarios" / "paper_auv3_acoustic.yaml"),
                        "--clock", "async"], tmp_path)
    assert "paper_auv3_acoustic.yaml" in line and "acoustic" in line and "lockstep" in line


@pytest.fixture
def run_dir(tmp_path):
    out = tmp_path / "run"
    yield out
    sweep(str(out))


def async_run(scenario: str, out: Path, *extra: str, t_final: float = 30.0, rate: float = 5.0):
    result = run_launcher([scenario, "--mode", "distributed", "--clock", "async", "--rate",
                           f"{rate:g}", "--t-final", f"{t_final:g}", "--set", WINDOWS,
                           "--out", str(out), *extra], timeout=600, cwd=ROOT)
    assert result.returncode == 0, result.stderr[-4000:]
    return result, json.loads((out / "summary.json").read_text())


def reference(scenario: str, t_final: float = 30.0) -> dict:
    s = load_scenario(scenario, [WINDOWS], t_final=t_final)
    series, wall = run_inprocess(s)
    import tempfile
    with tempfile.TemporaryDirectory() as folder:
        return write_run_folder(Path(folder), s, series, wall, figures=False)


def check_async_summary(summary: dict, result, n_steps: int) -> bool:
    """Every step of every vehicle recorded, with its timing; the last line names misses
    over 1 % exactly when there are. True when the machine kept (nearly) every deadline."""
    assert summary["steps"] == n_steps and summary["recording"]["complete"]
    timing = {n: v["timing"] for n, v in summary["vehicles"].items()}
    assert all(t["steps"] == n_steps for t in timing.values()), timing
    late = any(t["miss_fraction"] > MISS_SHARE for t in timing.values())
    last = result.stderr.strip().splitlines()[-1]
    assert ("DEADLINE MISSES" in last) == late, last
    return max(t["miss_fraction"] for t in timing.values()) <= 0.05


@pytest.mark.ros
def test_an_async_run_of_own_clocks_agrees_with_lockstep(run_dir, tmp_path):
    """paper_auv3_clocks (delays 0.2-1.5 s, offsets of seconds, drifts, offsets estimated)
    for 30 s of /clock at 5x: no neighbour-held violation, every offset estimate within its
    bound, and, whenever the machine kept (nearly) every deadline, the same transmissions
    within 10 % of the lockstep (= in-process) run.
    Its windows are not compared: they move with which DATA -> ECHO exchange sets each
    estimate, which the delays actually met decide (docs/measured-results.md, "Async runs")."""
    result, summary = async_run(CLOCKS, run_dir)
    kept_up = check_async_summary(summary, result, 601)
    lockstep = reference(CLOCKS)
    assert summary["rejected"] == lockstep["rejected"]      # nothing refused
    verdict = agreement(summary, lockstep)
    assert verdict["violations"][1], verdict
    if kept_up:         # a late step sends late: tx is compared when the deadlines were kept
        assert verdict["tx"][2], verdict
    assert summary["estimate_bound_violations"] == 0
    # the recording alone gives the same summary, timing included (cpf bag plot)
    again = analyze_recording(run_dir / "recording", tmp_path / "again", figures=False)
    assert json.loads(json.dumps(again)) == summary


@pytest.mark.ros
def test_an_async_paper_run_agrees_with_lockstep(run_dir):
    """paper_auv3 for 30 s of /clock at 5x: tx within 10 %, every window within 10 % or 0.05
    of the lockstep (= in-process) run, no neighbour-held violation within the assumptions,
    whenever the machine kept (nearly) every deadline."""
    result, summary = async_run(PAPER, run_dir)
    kept_up = check_async_summary(summary, result, 601)
    verdict = agreement(summary, reference(PAPER))
    assert verdict["violations"][1], verdict
    if kept_up:
        assert verdict["ok"], verdict


@pytest.mark.ros
def test_an_overloaded_async_run_degrades_and_says_why(run_dir, spawn):
    """A busy loop on each core beside a paper run at 5x: no deadlock, no crash, every step
    recorded, the misses counted and, when over 1 %, named on the last line with their cause."""
    for _ in range(2):
        spawn([sys.executable, "-c", "while True: pass"])
    result, summary = async_run(PAPER, run_dir, t_final=20.0)
    check_async_summary(summary, result, 401)
    assert re.search(r"done in [0-9.]+ s: tx \d+", result.stderr)


@pytest.mark.ros
def test_a_remote_vehicle_joins_an_async_run(tmp_path):
    """run_vehicle.sh --clock async: the vehicle started apart steps on its own timer on the
    run's /clock, and the run records all its steps."""
    from cpf_sim.tools import cli
    from processes import stop
    from test_faults import Launch
    fleet, run_dir = tmp_path / "fleet", tmp_path / "run"
    assert cli.main(["keys", "create", str(fleet), "--scenario", PAPER]) == 0
    launch = Launch([PAPER, "--t-final", "10", "--clock", "async", "--rate", "5", "--remote",
                     "auv2", "--keys", str(fleet / "base.keys")], run_dir)
    try:
        domain = launch.wait_for(r"ROS_DOMAIN_ID=(\d+)").group(1)
        assert launch.wait_for(r"run_vehicle\.sh SCENARIO auv2 .* --clock async --time sim")
        vehicle = subprocess.run(
            [sys.executable, "-m", "cpf_sim.launch.run_vehicle", PAPER, "auv2", "--domain-id",
             domain, "--keys", str(fleet / "auv2.keys"), "--t-final", "10", "--clock", "async"],
            capture_output=True, text=True, timeout=300, cwd=ROOT)
        code, err = launch.finish(timeout=180)
    finally:
        stop([launch.proc])
        sweep(str(run_dir))
    assert vehicle.returncode == 0, vehicle.stderr[-2000:]
    assert code == 0, err[-2000:]
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["steps"] == 201 and summary["recording"]["complete"]
    assert summary["vehicles"]["auv2"]["timing"]["steps"] == 201
    assert not (run_dir / "logs" / "auv2.log").exists()


@pytest.mark.ros
def test_killing_a_vehicle_of_an_async_run_stops_it_and_names_it(run_dir):
    code, err = kill_node_of_a_run(
        [PAPER, "--mode", "distributed", "--clock", "async", "--rate", "5", "--t-final", "60",
         "--vehicles-per-process", "1", "--out", str(run_dir)], f"{run_dir}.*vehicle:=auv2",
        ROOT, at_s=10.0)
    assert code == 1, err[-2000:]
    assert "auv2" in err.split("run failed")[1] and "SIGKILL" in err
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["recording"]["complete"] is False and 0 < summary["steps"] < 1201
