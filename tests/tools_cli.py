"""Running the `cpf` tool from the tests: in a subprocess (guarded, always stopped) or
in-process (`cpf_sim.tools.cli.main`), and reading the output of long-running verbs.

Every process started here runs in its own session and is interrupted, then killed, when it
outlives its guard — also when the test fails. No guard is an assertion on speed.
"""
from __future__ import annotations

import queue
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from cpf_sim.tools import cli
from processes import stop

ROOT = Path(__file__).resolve().parents[1]
PUBLISHER = str(ROOT / "tests" / "tools_publisher.py")
CLI = ["-m", "cpf_sim.tools.cli"]
SPIN = ["--spin-time", "4"]
GUARD_S = 90          # a guard against a hung process, never an assertion on speed


class Lines:
    """The stdout lines of a process, read by a thread (so that waiting has a guard)."""

    def __init__(self, proc):
        self.proc, self.lines, self._q = proc, [], queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stdout:
            self._q.put(line.rstrip("\n"))
        self._q.put(None)

    def wait_for(self, pred, guard=GUARD_S):
        """The first line (from now on) for which pred(line) holds; fails on EOF / guard."""
        deadline = time.monotonic() + guard
        while True:
            try:
                line = self._q.get(timeout=max(0.01, deadline - time.monotonic()))
            except queue.Empty:
                pytest.fail(f"no expected output within {guard} s; got {self.lines[-10:]}")
            if line is None:
                err = self.proc.stderr.read() if self.proc.stderr else ""
                pytest.fail(f"process ended (rc {self.proc.wait()}) before the expected "
                            f"output; stdout {self.lines[-10:]}, stderr {err[-2000:]}")
            self.lines.append(line)
            if pred(line):
                return line


def start_node(args, env, procs):
    """tools_publisher.py with `args`; returns once it printed READY."""
    p = subprocess.Popen([sys.executable, PUBLISHER, *args], env=env, text=True,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    procs.append(p)
    Lines(p).wait_for(lambda line: line == "READY")
    return p


def run_cli(*args, env, guard=GUARD_S):
    """`cpf ARGS` in a subprocess -> CompletedProcess (text). Killed (with its group) when it
    outlives the guard."""
    p = subprocess.Popen([sys.executable, *CLI, *args], env=env, text=True,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    try:
        out, err = p.communicate(timeout=guard)
    except subprocess.TimeoutExpired:
        stop([p])
        out, err = p.communicate()
        pytest.fail(f"cpf {' '.join(args)} hung; stdout {out[-2000:]} stderr {err[-2000:]}")
    finally:
        if p.poll() is None:
            stop([p])
    return subprocess.CompletedProcess(p.args, p.returncode, out, err)


def cli_main(capsys, *args):
    """cpf_sim.tools.cli.main in-process -> (rc, stdout, stderr)."""
    capsys.readouterr()
    rc = cli.main([str(a) for a in args])
    out, err = capsys.readouterr()
    return rc, out, err
