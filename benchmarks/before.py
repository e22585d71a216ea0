"""Before and after in one run: the same measurement on an older commit, in a subprocess.

A benchmark script calls `measured(rev, argv)`: it checks out `rev` into a git worktree (once,
under /tmp/cpf-bench-REV, removed with `git worktree remove`), runs this very script with
PYTHONPATH pointing at that tree's src/ (so the old library, measured by today's code) and
the argument --emit-json, and returns the figures the script printed as its last line.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

__all__ = ["EMIT", "emit", "library_env", "measured", "worktree"]

ROOT = Path(__file__).resolve().parents[1]
EMIT = "--emit-json"


def worktree(rev: str) -> Path:
    """A checkout of `rev` (a git worktree of this repository, made once)."""
    sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--verify", f"{rev}^{{commit}}"],
                         check=True, capture_output=True, text=True).stdout.strip()
    tree = Path(f"/tmp/cpf-bench-{sha[:12]}")
    if not (tree / "src").is_dir():
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), sha],
                       check=True, capture_output=True, text=True)
    return tree


def library_env(library: Path | None) -> dict:
    """The environment of a process that imports the library in `library` (a tree's src/;
    None: this one), it and every process it starts."""
    if library is None:
        return dict(os.environ)
    return {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(library), *filter(None, [os.environ.get("PYTHONPATH")])])}


def measured(rev: str, script: str, argv: list[str]) -> dict:
    """The figures of `script argv` run on the library of commit `rev`."""
    tree = worktree(rev)
    proc = subprocess.run([sys.executable, script, *argv, EMIT], env=library_env(tree / "src"),
                          cwd=ROOT, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{script} on {rev} failed:\n{proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def emit(figures: dict) -> None:
    """The child's answer: the figures as one JSON line."""
    print(json.dumps(figures), flush=True)
