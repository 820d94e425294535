"""The one registry mechanism: every kind of thing a user may add, found by name.

Each kind (the DMF stages, generalizers, strategies, engines, steps, tasks) has one :class:`Registry`, made
where its built-in members are defined. A member joins it in one of two ways, both giving the same result:

- in code, by its decorator: ``@REGISTRY.register("name")``, in a module imported with ``--plugin MODULE``,
  a configuration's ``plugins = [...]`` (:func:`cgda.plugins.load_plugins`) or cgda itself;
- by an entry point of an installed distribution, in the registry's group (``cgda.<kind>s``), which is
  loaded the first time its name is asked for::

    [project.entry-points."cgda.strategies"]
    halves = "my_package.strategies:HALVES"

A registry checks each member against its kind's contract the moment it joins (its ``check``: what can be
checked cheaply, such as a signature); the test suite checks everything registered against the whole
contract (``tests/test_contracts.py``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, MutableMapping
from importlib.metadata import EntryPoint, entry_points
from typing import TypeVar

from cgda.errors import SettingsError, UnknownChoiceError

T = TypeVar("T")
Item = TypeVar("Item")


class Registry(MutableMapping[str, T]):
    """Members of one kind by name: those registered in code, then the entry points of ``group``.

    Parameters
    ----------
    kind : str
        What a member is, in messages (``"strategy"``).
    group : str
        The entry-point group of installed distributions' members.
    check : callable, optional
        ``check(name, member)`` raises a :class:`SettingsError` for a member that breaks the kind's contract.
    load : callable, optional
        Turns what an entry point names into the member (a task's class into its instance, say).
    """

    def __init__(
        self,
        kind: str,
        group: str,
        check: Callable[[str, T], None] | None = None,
        load: Callable[[str, object], T] | None = None,
    ):
        self.kind, self.group = kind, group
        self._check, self._load = check, load
        self._members: dict[str, T] = {}
        self._points: dict[str, EntryPoint] | None = None

    def _entry_points(self) -> dict[str, EntryPoint]:
        if self._points is None:
            self._points = {point.name: point for point in entry_points(group=self.group)}
        return self._points

    def register(self, name: str) -> Callable[[Item], Item]:
        """A decorator that registers its object under ``name``; registering the same object again (its module
        imported twice) is harmless, taking a name another member holds is an error."""
        if not isinstance(name, str) or not name:
            raise SettingsError(f"a {self.kind} needs a non-empty name, not {name!r}")

        def decorator(member: Item) -> Item:
            self[name] = member  # type: ignore[assignment]  # the member is a T: the registry's contract checks it
            return member

        return decorator

    def choose(self, name: str) -> T:
        """The member ``name``, or an error that lists the valid names."""
        try:
            return self[name]
        except (KeyError, TypeError):
            raise UnknownChoiceError(self.kind, name, self) from None

    def __setitem__(self, name: str, member: T) -> None:
        held = self._members.get(name)
        if held is not None and _identity(held) != _identity(member):
            raise SettingsError(
                f"{self.kind} {name!r} is registered already (by {getattr(held, '__module__', '?')}); "
                "choose another name"
            )
        if self._check is not None:
            self._check(name, member)
        self._members[name] = member

    def __getitem__(self, name: str) -> T:
        if name in self._members:
            return self._members[name]
        point = self._entry_points().get(name) if isinstance(name, str) else None
        if point is None:
            raise KeyError(name)
        loaded = point.load()
        self[name] = self._load(name, loaded) if self._load is not None else loaded
        return self._members[name]

    def __delitem__(self, name: str) -> None:
        del self._members[name]

    def __contains__(self, name: object) -> bool:
        return name in self._members or name in self._entry_points()

    def __iter__(self) -> Iterator[str]:
        yield from self._members
        yield from (name for name in self._entry_points() if name not in self._members)

    def __len__(self) -> int:
        return len(set(self._members) | set(self._entry_points()))

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}: {', '.join(self)})"

    def clear(self) -> None:
        """Forget the members registered in code (entry points stay, loaded again when asked for)."""
        self._members.clear()


def _identity(member: object) -> tuple[str, str]:
    return getattr(member, "__module__", ""), getattr(member, "__qualname__", repr(member))
