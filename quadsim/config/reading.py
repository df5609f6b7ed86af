"""Reading a configuration file: a bounded regular file, strict YAML, and the line of every key."""

from __future__ import annotations

import dataclasses
import re
import stat
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

from quadsim.config.building import build
from quadsim.config.errors import _NO_VALUE, ConfigError

MAX_FILE_BYTES = 1 << 20  # a configuration is a few hundred bytes; this stops a wrong path (a log, a device) early
_MAX_DEPTH = 32  # configurations nest two levels deep; deeper YAML would only exhaust Python's recursion
_FLOAT_TAG = "tag:yaml.org,2002:float"
_MERGE_TAG = "tag:yaml.org,2002:merge"
# PyYAML's YAML 1.1 floats need a '.' and a signed exponent, so `1e-6` and `1.0e3` would be read as text. These are
# YAML 1.2's forms plus 1.1's sexagesimal and special values: whatever a person writes as a real number.
_FLOAT = re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*\.[0-9_]*|\.[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)?
                        |[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+
                        |[-+]?[0-9][0-9_]*(?::[0-5]?[0-9])+\.[0-9_]*
                        |[-+]?\.(?:inf|Inf|INF)
                        |\.(?:nan|NaN|NAN))$""", re.X)


class ConfigLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` for configuration files.

    Refuses anchors, aliases, merge keys (``<<`` is an ordinary, hence unknown, key), repeated keys and nesting
    deeper than 32 levels, each as a ConfigError naming the key and line; reads every usual way of writing a real
    number as a float; and records in ``lines`` the line of every dotted key (``vehicle.mass_kg``, ``q[2]``).
    """

    yaml_implicit_resolvers = {first: [(tag, rx) for tag, rx in resolvers if tag not in (_FLOAT_TAG, _MERGE_TAG)]
                               for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}

    def __init__(self, text: str, source: str):
        super().__init__(text)
        self.source = source
        self.lines: dict[str, int] = {}
        self._path: list[str] = []  # the key parts down to the node being composed
        self._seen: dict[int, dict[tuple[str, str], int]] = {}  # id(mapping node) -> {key: line}
        self._depth = 0  # nodes being composed, keys included

    def _key(self) -> str | None:
        key = ""
        for part in self._path:
            key += part if part.startswith("[") or not key else f".{part}"
        return key or None

    def _refuse(self, reason: str, mark, value: Any = _NO_VALUE) -> "NoReturn":  # noqa: F821
        raise ConfigError(self._key() or "<top level>", value, reason, self.source, mark.line + 1)

    def compose_node(self, parent, index):
        # ``index`` is the key node for a mapping value, the position for a sequence item, None otherwise.
        event = self.peek_event()
        part = None
        if isinstance(index, yaml.Node):
            part, line = (str(index.value) if isinstance(index, yaml.ScalarNode) else "?"), index.start_mark.line + 1
        elif isinstance(index, int):
            part, line = f"[{index}]", event.start_mark.line + 1
        if part is not None:
            self._path.append(part)
        self._depth += 1
        try:
            if isinstance(index, yaml.ScalarNode):
                seen = self._seen.setdefault(id(parent), {})
                if (index.tag, index.value) in seen:
                    self._refuse(f"is given twice (first on line {seen[index.tag, index.value]}); give each key "
                                 "once", index.start_mark)
                seen[index.tag, index.value] = line
            if part is not None:
                self.lines[self._key()] = line
            if isinstance(event, yaml.AliasEvent):
                self._refuse(f"is an alias (*{event.anchor}): configuration files may not use anchors or aliases; "
                             "write the value out", event.start_mark)
            if event.anchor is not None:
                self._refuse(f"has an anchor (&{event.anchor}): configuration files may not use anchors or "
                             "aliases; write the value out", event.start_mark)
            if self._depth > _MAX_DEPTH:
                self._refuse(f"nests deeper than {_MAX_DEPTH} levels", event.start_mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1
            if part is not None:
                self._path.pop()


ConfigLoader.add_implicit_resolver(_FLOAT_TAG, _FLOAT, list("-+0123456789."))


def _file_kind(mode: int) -> str | None:
    """What a file that is not a regular file is ("a directory", "a FIFO", ...), None for a regular file."""
    kinds = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character "
             "device"), (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))
    return next((name for test, name in kinds if test(mode)), None if stat.S_ISREG(mode) else "not a regular file")


def _read_text(path: Path) -> str:
    # Only a regular file is read: opening a FIFO waits for a writer and a device may never end, so either would
    # hang the command instead of refusing it.
    try:
        kind = _file_kind(path.stat().st_mode)
    except OSError as err:
        raise ConfigError(None, _NO_VALUE, f"cannot be read ({err.strerror or err})", str(path)) from None
    if kind is not None:
        raise ConfigError(None, _NO_VALUE, f"is {kind}, not a regular file: give a YAML file", str(path))
    try:
        with path.open("rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as err:
        raise ConfigError(None, _NO_VALUE, f"cannot be read ({err.strerror or err})", str(path)) from None
    if len(raw) > MAX_FILE_BYTES:
        raise ConfigError(None, _NO_VALUE, f"is larger than {MAX_FILE_BYTES >> 20} MiB: not a configuration file",
                          str(path))
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        line = raw.count(b"\n", 0, err.start) + 1
        raise ConfigError(None, _NO_VALUE, f"is not UTF-8 text (byte 0x{raw[err.start]:02x}); save it as UTF-8",
                          str(path), line) from None


def _parse(path: Path) -> tuple[Any, dict[str, int]]:
    """The data in ``path`` and the line of each dotted key in it."""
    text = _read_text(path)
    loader = None
    try:
        loader = ConfigLoader(text, str(path))
        data = loader.get_single_data()
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark or err.context_mark
        raise ConfigError(None, _NO_VALUE, f"is not valid YAML ({err.problem or err.context})", str(path),
                          mark.line + 1 if mark else None) from None
    except yaml.reader.ReaderError as err:  # a character YAML does not allow (a control character, say)
        line = text.count("\n", 0, err.position) + 1
        char = chr(err.character) if isinstance(err.character, int) else err.character
        raise ConfigError(None, _NO_VALUE, f"is not valid YAML (character {char!r} (U+{ord(char):04X}) is not "
                          "allowed)", str(path), line) from None
    except yaml.YAMLError as err:
        raise ConfigError(None, _NO_VALUE, f"is not valid YAML ({err})", str(path)) from None
    finally:
        if loader is not None:
            loader.dispose()
    if data is None:
        raise ConfigError(None, _NO_VALUE, "is empty: give at least one key (or {} to take every default)",
                          str(path))
    return data, loader.lines


def load_yaml(path: str | Path) -> Any:
    """Parse a configuration file with :class:`ConfigLoader`; an unreadable, non-UTF-8, malformed or empty file,
    an anchor, alias or repeated key is a ConfigError naming the file (and the line and key where known)."""
    return _parse(Path(path))[0]


def _line_of(key: str | None, lines: dict[str, int]) -> int | None:
    while key:
        if key in lines:
            return lines[key]
        key = re.sub(r"\[\d+\]$", "", key) if key.endswith("]") else None
    return None


def load(cls: type, path: str | Path, *, check: Callable[[Any], None] | None = None) -> Any:
    """Read dataclass ``cls`` from a YAML file; every error names the file (and line). ``check(value)``, when
    given, checks what the data alone cannot (``quadsim.loading``: the plug-in names); its ConfigError's dotted key
    is placed in the file the same way. Sets ``source`` when ``cls`` has it."""
    data, lines = _parse(Path(path))
    try:
        value = build(cls, data)
        if check is not None:
            check(value)
    except ConfigError as err:
        raise err.within(source=str(path), line=_line_of(err.key, lines)) from None
    if "source" in {f.name for f in dataclasses.fields(cls)}:
        value = dataclasses.replace(value, source=str(path))
    return value
