"""A name -> object registry, filled by code and by package entry points.

Each kind (env families, teachers, learners) has one registry. Third-party packages add
to it by declaring an entry point in the registry's group, for example::

    [project.entry-points."acl_llm.teachers"]
    my-teacher = "my_package.teacher:MyTeacher"
"""

from __future__ import annotations

from collections.abc import Iterator
from importlib.metadata import EntryPoint, entry_points
from typing import Generic, TypeVar

T = TypeVar("T")


class UnknownNameError(KeyError):
    """Raised when a registry has no entry of the requested name."""

    def __str__(self) -> str:  # KeyError quotes its message; keep it readable
        return str(self.args[0])


class Registry(Generic[T]):
    """Objects of one kind by name; entry points of ``group`` are loaded on first use."""

    def __init__(self, kind: str, group: str) -> None:
        self.kind = kind
        self.group = group
        self._items: dict[str, T] = {}
        self._loaded = False

    def register(self, name: str, item: T, *, replace: bool = False) -> T:
        """Add ``item`` under ``name``; a taken name raises unless ``replace``."""
        self._load()
        if name in self._items and not replace and self._items[name] is not item:
            raise ValueError(f"{self.kind} {name!r} is already registered")
        self._items[name] = item
        return item

    def get(self, name: str) -> T:
        """The item called ``name``; an unknown name raises `UnknownNameError`."""
        self._load()
        try:
            return self._items[name]
        except KeyError:
            known = ", ".join(sorted(self._items)) or "none"
            raise UnknownNameError(f"unknown {self.kind} {name!r} (known: {known})") from None

    def require(self, name: str) -> None:
        """Raise `UnknownNameError` (the message of `get`) unless ``name`` is registered,
        reading only the entry points' metadata: nothing is imported, so a command
        refuses an unknown name before it loads any heavy module.

        Args:
            name: the name asked for.
        """
        if name not in self.names():
            known = ", ".join(self.names()) or "none"
            raise UnknownNameError(f"unknown {self.kind} {name!r} (known: {known})")

    def names(self) -> list[str]:
        """Registered names, sorted: the entry points' names from package metadata (none
        is loaded, so help texts cost no imports) and the items registered by code."""
        return sorted(set(self._items) | set(self.entry_points()))

    def entry_points(self) -> dict[str, EntryPoint]:
        """The group's entry points by name (metadata only: nothing is imported)."""
        return {ep.name: ep for ep in entry_points(group=self.group)}

    def __contains__(self, name: object) -> bool:
        self._load()
        return name in self._items

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def _load(self) -> None:
        if self._loaded:
            return
        self._loaded = True
        for ep in entry_points(group=self.group):
            self._items.setdefault(ep.name, ep.load())
