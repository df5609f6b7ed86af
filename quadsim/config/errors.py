"""ConfigError, the one-line refusal of a configuration value, and the checks that raise it."""

from __future__ import annotations

import math
import reprlib
from typing import Any

_NO_VALUE = object()  # a ConfigError about a file or a line rather than a value
_MAX_VALUE_CHARS = 60


def _make_repr() -> reprlib.Repr:
    short = reprlib.Repr()
    short.maxlevel, short.maxstring, short.maxother, short.maxlong = 2, 40, 40, 40
    short.maxlist = short.maxtuple = short.maxdict = short.maxset = short.maxfrozenset = short.maxdeque = 4
    return short


_REPR = _make_repr()


def short_repr(value: Any) -> str:
    """``repr(value)`` cut to about 60 characters, in time and memory bounded whatever ``value`` holds."""
    text = _REPR.repr(value)
    return text if len(text) <= _MAX_VALUE_CHARS else text[: _MAX_VALUE_CHARS - 3] + "..."


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


class ConfigError(ValueError):
    """A configuration value that cannot be used; ``str()`` is one line naming file, line, key and value.

    ``key`` is the dotted key (``vehicle.mass_kg``, ``q[2]``) or None for an error about the whole file, ``value``
    the offending value, ``reason`` what is wrong, ``source`` the file and ``line`` its 1-based line, when known.
    The message shows at most about 60 characters of the value.
    """

    def __init__(self, key: str | None, value: Any, reason: str, source: str | None = None,
                 line: int | None = None):
        self.key, self.value, self.reason, self.source, self.line = key, value, reason, source, line
        where = ""
        if source:
            where = f"{source}, line {line}: " if line else f"{source}: "
        what = ""
        if key is not None:
            what = key if key.isprintable() and len(key) <= 2 * _MAX_VALUE_CHARS else short_repr(key)
            what += ": " if value is _NO_VALUE else f" = {short_repr(value)}: "
        super().__init__(f"{where}{what}{_one_line(reason)}")

    def within(self, prefix: str = "", source: str | None = None, line: int | None = None) -> "ConfigError":
        key = f"{prefix}.{self.key}" if prefix and self.key is not None else self.key
        return ConfigError(key, self.value, self.reason, source or self.source, self.line or line)


def require(ok: bool, key: str, value: Any, reason: str) -> None:
    if not ok:
        raise ConfigError(key, value, reason)


def _positive(obj: Any, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        require(value > 0 and math.isfinite(value), name, value, "must be a positive finite number")


def _non_negative(obj: Any, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        require(value >= 0 and math.isfinite(value), name, value, "must be a non-negative finite number")
