"""Process clean-up shared by the tests that spawn nodes: nothing outlives its test."""
import os
import signal
import subprocess


def stop(procs, sig: int = signal.SIGINT, grace: float = 5.0) -> None:
    """`sig` (SIGINT) to every live process (group), then SIGKILL what is left after
    `grace` seconds."""
    for p in procs:
        if p.poll() is None:
            try:
                os.killpg(p.pid, sig)
            except ProcessLookupError:
                pass
    for p in procs:
        try:
            p.wait(timeout=grace)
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
