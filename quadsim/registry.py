"""One registry per kind of plug-in: filters, controllers, gust (wind) models, sensors.

A plug-in module registers its entries where it is defined (as dm_control's suite does with ``@SUITE.add``)::

    from quadsim.registry import GUST_MODELS

    @GUST_MODELS.register("von_karman")
    def von_karman(wind_config): ...

and everything that lists or checks names (command-line choices, configuration checks, search spaces, colours)
asks the registry. Each registry names the modules that hold its built-in entries and imports them, once, the
first time it is asked: whoever asks first, the same names are there, and nothing below the plug-ins has to import
them to fill the registry. Adding a built-in plug-in is one file plus its registration (and its module in the
list below); a user's plug-in is ``module:attribute`` or an entry point. ``resolve`` also accepts
``module:attribute`` (any importable object) and, for registries with an entry-point group, what installed
packages declare under that group (``[project.entry-points."quadsim.filters"]``).
"""

from __future__ import annotations

import importlib
from importlib import metadata
from typing import Any, Callable, Generic, Iterator, TypeVar

T = TypeVar("T")


class UnknownName(ValueError):
    """A name no registry entry has; ``key`` is the kind of plug-in, ``value`` the name, ``choices`` the known."""

    def __init__(self, kind: str, value: str, choices: tuple[str, ...], reason: str | None = None):
        self.key, self.value, self.choices = kind, value, choices
        super().__init__(reason or f"unknown {kind} {value!r}; choose one of {', '.join(choices)} "
                                   "or give module:attribute")


class Registry(Generic[T]):
    """Name -> entry, in registration order. ``kind`` names the plug-in in messages ("filter", "gust model")."""

    def __init__(self, kind: str, *, builtins: tuple[str, ...] = (), entry_point_group: str | None = None):
        self.kind = kind
        #: the modules whose import registers the package's own entries, in the order they are listed
        self.builtins = builtins
        self._loaded_builtins = not builtins
        self.entry_point_group = entry_point_group
        self._entries: dict[str, T] = {}
        self._broken: dict[str, str] = {}  # entry points that failed to load: name -> why
        self._loaded_entry_points = entry_point_group is None

    def register(self, name: str, entry: T | None = None) -> Any:
        """Add ``entry`` under ``name``; without ``entry``, a decorator that adds what it decorates."""
        if entry is None:
            def decorate(obj):
                self.register(name, obj)
                return obj
            return decorate
        if name in self._entries and self._entries[name] is not entry:
            raise ValueError(f"{self.kind} {name!r} is already registered")
        if ":" in name:
            raise ValueError(f"a registered {self.kind} name may not contain ':', got {name!r}")
        self._entries[name] = entry
        return entry

    def _load_builtins(self) -> None:
        if self._loaded_builtins:
            return
        self._loaded_builtins = True  # first: a built-in module that asks for the names while it loads sees its own
        for module in self.builtins:
            importlib.import_module(module)

    def _load_entry_points(self) -> None:
        self._load_builtins()
        if self._loaded_entry_points:
            return
        self._loaded_entry_points = True
        for ep in metadata.entry_points(group=self.entry_point_group):
            if ep.name in self._entries:
                continue  # a package's own entry keeps its name; the installed one is not used
            try:
                self._entries[ep.name] = ep.load()
            except Exception as err:  # one broken installed plug-in must not break every command
                self._broken[ep.name] = f"{ep.value}: {type(err).__name__}: {err}"

    def names(self) -> tuple[str, ...]:
        self._load_entry_points()
        return tuple(self._entries)

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and name in self.names()

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __getitem__(self, name: str) -> T:
        if name not in self:
            if name in self._broken:
                raise UnknownName(self.kind, name, self.names(),
                                  f"the installed {self.kind} {name!r} cannot be loaded ({self._broken[name]})")
            raise UnknownName(self.kind, name, self.names())
        return self._entries[name]

    def items(self):
        self._load_entry_points()
        return self._entries.items()

    def resolve(self, name: str, adapt: Callable[[str, Any], T] | None = None) -> T:
        """The entry called ``name``, or for ``module:attribute`` that object (passed through ``adapt(name,
        obj)`` when given, which turns e.g. a bare class into an entry); UnknownName if there is none."""
        if ":" not in name:
            return self[name]
        module_name, _, attribute = name.partition(":")
        try:
            obj: Any = importlib.import_module(module_name)
            for part in attribute.split("."):
                obj = getattr(obj, part)
        except (Exception, SystemExit) as err:  # anything the module raises while importing (a Ctrl-C aside)
            raise UnknownName(self.kind, name, self.names(),
                              f"cannot load {self.kind} {name!r}: {type(err).__name__}: {err}") from None
        return adapt(name, obj) if adapt is not None else obj


FILTERS: Registry = Registry("filter", builtins=("quadsim.filters.builtin", "quadsim.filters.oracle"),
                              entry_point_group="quadsim.filters")
CONTROLLERS: Registry = Registry("controller", builtins=("quadsim.control.open_loop", "quadsim.control.cascade",
                                                         "quadsim.control.lqr"))
GUST_MODELS: Registry = Registry("gust model", builtins=("quadsim.wind.turbulence",))
SENSORS: Registry = Registry("sensor", builtins=("quadsim.world.sensors",))
