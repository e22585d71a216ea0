"""The untrusted part of a scenario: reading its YAML file and applying `--set` overrides.

Everything here is refused with a `ConfigError` naming the file, the key, the value and what
was expected; the checked scenario is built from the result by `cpf_sim.scenario`.
"""
from __future__ import annotations

import re
from pathlib import Path

import yaml

from cpf_coordination.config import ConfigError

__all__ = ["load_yaml", "apply_override"]


def load_yaml(path: Path) -> dict:
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise ConfigError(str(path), "", None,
                          f"a readable scenario file ({exc.strerror})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(str(path), "", None, f"valid YAML ({exc})") from None
    if not isinstance(data, dict):
        raise ConfigError(str(path), "", data, "a mapping at the top level")
    return data


def apply_override(data: dict, assignment: str, file: str) -> None:
    """`key.path=value` into the scenario mapping; list items by index or by their `name`."""
    if "=" not in assignment:
        raise ConfigError(file, assignment, assignment, "--set KEY=VALUE with a dotted KEY")
    key, text = assignment.split("=", 1)
    parts = key.split(".")
    node = data
    for depth, part in enumerate(parts[:-1]):
        node = _child(node, part, ".".join(parts[: depth + 1]), file)
    last = parts[-1]
    value = _override_value(text, key, file)
    if isinstance(node, list):
        node[_index(node, last, key, file)] = value
    elif isinstance(node, dict):
        node[last] = value
    else:
        raise ConfigError(file, key, node, "a mapping or list to set a key in")


_NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")


def _override_value(text: str, key: str, file: str):
    """The value of `--set KEY=TEXT`, parsed as YAML; a plain number with an exponent and no
    dot (1e30, 2E-3) is a number, although YAML 1.1 (PyYAML) reads it as a string."""
    if not text:
        return None
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(file, key, text, f"a YAML value after '=' ({problem})") from None
    if isinstance(value, str) and _NUMBER.fullmatch(text.strip()):
        return float(text)
    return value


def _index(node: list, part: str, key: str, file: str) -> int:
    if part.lstrip("-").isdigit() and -len(node) <= int(part) < len(node):
        return int(part)
    for i, item in enumerate(node):
        if isinstance(item, dict) and item.get("name") == part:
            return i
    raise ConfigError(file, key, part, f"an index below {len(node)} or the name of an item")


def _child(node, part: str, key: str, file: str):
    if isinstance(node, list):
        return node[_index(node, part, key, file)]
    if isinstance(node, dict):
        if part not in node:
            node[part] = {}
        return node[part]
    raise ConfigError(file, key, node, "a mapping or list")
