"""The layout rules of docs/architecture.md that import-linter does not check.

The dependency contracts themselves are import-linter's (pyproject.toml, run by scripts/test.sh);
here: the ROS-free packages really import without ROS, and modules and functions stay small.
"""
from __future__ import annotations

import ast
import json
import subprocess
import sys
import textwrap
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"
MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 60


def test_the_ros_free_packages_import_where_rclpy_cannot():
    """Every module of cpf_coordination and cpf_vehicle (but cpf_vehicle.ros) imports in a fresh
    interpreter in which rclpy and the message packages cannot be imported."""
    code = textwrap.dedent("""
        import importlib, json, pkgutil, sys
        for name in ("rclpy", "cpf_msgs", "builtin_interfaces", "nav_msgs", "geometry_msgs",
                     "std_msgs", "rosgraph_msgs", "cpf_msgs_py"):
            sys.modules[name] = None          # any import of them now fails
        done = []
        for package in ("cpf_coordination", "cpf_vehicle"):
            root = importlib.import_module(package)
            for info in pkgutil.walk_packages(root.__path__, package + "."):
                if info.name.startswith("cpf_vehicle.ros"):
                    continue
                importlib.import_module(info.name)
                done.append(info.name)
        print(json.dumps(done))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    imported = json.loads(out.stdout)
    assert {"cpf_coordination.communication", "cpf_vehicle.runtime",
            "cpf_vehicle.auv"} <= set(imported)


def _sources():
    return sorted(p for p in SRC.rglob("*.py") if "egg-info" not in str(p))


def test_no_module_over_400_lines():
    long = {str(p.relative_to(SRC)): n for p in _sources()
            if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES}
    assert long == {}


def test_no_function_over_60_lines():
    long = {}
    for p in _sources():
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    long[f"{p.relative_to(SRC)}:{node.lineno} {node.name}"] = n
    assert long == {}
