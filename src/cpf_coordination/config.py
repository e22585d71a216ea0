"""Checked access to configuration dictionaries (scenario YAML, parameter files).

Every error names the file, the dotted key, the offending value and what was expected, so a
bad scenario is refused before anything runs. `Section` wraps one mapping; `finish()` refuses
keys nobody read (a typo in a key is an error, not a silently ignored setting).
"""
from __future__ import annotations

import math
import reprlib
from typing import Any, Iterable, Sequence

import numpy as np

_MISSING = object()


_SHORT = reprlib.Repr()
_SHORT.maxlevel, _SHORT.maxdict, _SHORT.maxlist, _SHORT.maxtuple = 2, 4, 4, 4
_SHORT.maxset, _SHORT.maxstring, _SHORT.maxother = 4, 60, 60
SHOWN = 80                      # an error quotes at most this many characters of a value


def shown(value: Any) -> str:
    """A value as an error quotes it: bounded in size and in the work to make it (a huge or
    self-referencing structure is abbreviated, never expanded)."""
    text = _SHORT.repr(value)
    return text if len(text) <= SHOWN else text[:SHOWN - 3] + "..."


class ConfigError(ValueError):
    """A configuration value is missing, malformed or out of range (one line)."""

    def __init__(self, file: str | None, key: str, value: Any, expected: str):
        self.file, self.key, self.value, self.expected = file, key, value, expected
        where = f"{file}: " if file else ""
        text = "<missing>" if value is _MISSING else shown(value)
        message = f"{where}{key or '<top level>'} = {text}: expected {expected}"
        super().__init__(" ".join(message.split()))          # one line, whatever the parts


class Section:
    """A view of one mapping of a configuration file, with its dotted key prefix."""

    def __init__(self, data: Any, key: str = "", file: str | None = None):
        if not isinstance(data, dict):
            # a whole file that is not a mapping: say what it is, never quote its contents
            shown_value = data if key else f"<{type(data).__name__}>"
            raise ConfigError(file, key, shown_value, "a mapping")
        self.data, self.key, self.file = data, key, file
        self._read: set[str] = set()

    # -- helpers ---------------------------------------------------------------------------
    def path(self, name: str | int) -> str:
        if isinstance(name, int):
            return f"{self.key}[{name}]"
        return f"{self.key}.{name}" if self.key else name

    def error(self, name: str, value: Any, expected: str) -> ConfigError:
        return ConfigError(self.file, self.path(name), value, expected)

    def has(self, name: str) -> bool:
        return name in self.data

    def raw(self, name: str, default: Any = _MISSING) -> Any:
        self._read.add(name)
        if name in self.data:
            return self.data[name]
        if default is _MISSING:
            raise self.error(name, _MISSING, "a value (this key is required)")
        return default

    # -- typed getters ---------------------------------------------------------------------
    def number(self, name: str, default: Any = _MISSING, *, positive: bool = False,
               nonnegative: bool = False, minimum: float | None = None,
               maximum: float | None = None) -> float:
        value = self.raw(name, default)
        if (isinstance(value, bool) or not isinstance(value, (int, float))
                or not math.isfinite(value)):
            raise self.error(name, value, "a finite number")
        value = float(value)
        if positive and not value > 0:
            raise self.error(name, value, "a number > 0")
        if nonnegative and value < 0:
            raise self.error(name, value, "a number >= 0")
        if minimum is not None and value < minimum:
            raise self.error(name, value, f"a number >= {minimum}")
        if maximum is not None and value > maximum:
            raise self.error(name, value, f"a number <= {maximum}")
        return value

    def integer(self, name: str, default: Any = _MISSING, *, minimum: int | None = None) -> int:
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, value, "an integer")
        if minimum is not None and value < minimum:
            raise self.error(name, value, f"an integer >= {minimum}")
        return value

    def string(self, name: str, default: Any = _MISSING) -> str:
        value = self.raw(name, default)
        if not isinstance(value, str) or not value:
            raise self.error(name, value, "a non-empty string")
        return value

    def choice(self, name: str, options: Sequence[str], default: Any = _MISSING) -> str:
        value = self.raw(name, default)
        if value not in options:
            raise self.error(name, value, "one of " + ", ".join(repr(o) for o in options))
        return value

    def vector(self, name: str, length: int, default: Any = _MISSING) -> np.ndarray:
        value = self.raw(name, default)
        ok = (isinstance(value, (list, tuple)) and len(value) == length
              and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                      and math.isfinite(v) for v in value))
        if not ok:
            raise self.error(name, value, f"a list of {length} finite numbers")
        return np.array(value, dtype=float)

    def section(self, name: str, default: Any = _MISSING) -> "Section":
        value = self.raw(name, default)
        return Section(value, self.path(name), self.file)

    def sections(self, name: str) -> list["Section"]:
        value = self.raw(name)
        if not isinstance(value, list) or not value:
            raise self.error(name, value, "a non-empty list of mappings")
        return [Section(item, f"{self.path(name)}[{i}]", self.file) for i, item in enumerate(value)]

    def finish(self, also_allowed: Iterable[str] = ()) -> None:
        """Refuse keys that no getter read (typos must not be ignored)."""
        unknown = set(self.data) - self._read - set(also_allowed)
        if unknown:
            name = sorted(unknown)[0]
            raise self.error(name, self.data[name],
                             "no such key here (known keys: "
                             + ", ".join(sorted(self._read | set(also_allowed))) + ")")
