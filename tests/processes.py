"""Process clean-up shared by the tests that spawn nodes: nothing outlives its test."""
import os
import signal
import subprocess


def stop(procs) -> None:
    """SIGINT every live process (group), then SIGKILL what is left after 5 s."""
    for p in procs:
        if p.poll() is None:
            try:
                os.killpg(p.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
    for p in procs:
        try:
            p.wait(timeout=5)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()


def sweep(marker: str) -> None:
    """Kill every process whose command line mentions `marker` (a test's run folder): the
    launcher's nodes run in process groups of their own, so a killed launcher leaves them."""
    out = subprocess.run(["pgrep", "-f", marker], capture_output=True, text=True).stdout
    for pid in out.split():
        if int(pid) != os.getpid():
            try:
                os.kill(int(pid), signal.SIGKILL)
            except ProcessLookupError:
                pass
