"""How a config section declares and checks its keys, and the forms they are read in.

A section is a frozen dataclass whose fields are :func:`config_key`: a default, a check and
a doc, which the loader applies and the nodes declare as ROS parameters (:class:`ConfigKey`).
The checks are :class:`Number`, :func:`choice` and :func:`optional`; :func:`check_section`
builds a section from a mapping. A file is read by :func:`read_yaml`; :func:`dotted_keys` and
:func:`nested_keys` turn ``{section: {key: value}}`` into the parameters' ``section.key`` names
and back. The campaign's own sections are :mod:`.config`; the studies declare theirs here too.
"""

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from ..support.errors import ConfigError, prefixed

__all__ = [
    "ConfigKey",
    "config_key",
    "config_keys",
    "Number",
    "choice",
    "optional",
    "checked_fields",
    "check_section",
    "read_yaml",
    "dotted_keys",
    "nested_keys",
]


@dataclass(frozen=True)
class ConfigKey:
    """One key of a config section, as the loader checks it and a ROS parameter declares it.

    Attributes
    ----------
    name : str
        The key in its section (``samples``).
    default : object
        Its default; None for an optional key (``force_limit``: no limit).
    check : callable
        ``check(value)`` returns the value to store or raises ``ValueError``
        saying why; a :class:`Number` also gives the key's type and bounds.
    doc : str
    read_only : bool
        Fixed while a node runs (the plant and the controller are sized by it).
    """

    name: str
    default: object
    check: object
    doc: str
    read_only: bool = False

    @property
    def number(self) -> "Number | None":
        """The key's type and bounds, when it is one plain number."""
        return self.check if isinstance(self.check, Number) else None


def config_key(default: Any, check: Callable, doc: str, read_only: bool = False) -> Any:
    """A config dataclass field: its default and its :class:`ConfigKey` (see :func:`config_keys`)."""
    return field(default=default, metadata={"check": check, "doc": doc, "read_only": read_only})


def config_keys(section: Any) -> list:
    """The :class:`ConfigKey` of every key of a config section (a class or an instance)."""
    return [
        ConfigKey(
            f.name, f.default, f.metadata["check"], f.metadata["doc"], f.metadata["read_only"]
        )
        for f in dataclasses.fields(section)
    ]


@dataclass(frozen=True)
class Number:
    """A number check with its bounds: one value, or the range a ROS parameter shows.

    ``Number(0, 1, high_open=True)(value)`` returns ``value`` if ``0 <= value < 1``,
    else raises ``ValueError`` saying why.
    """

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    integer: bool = False

    def __call__(self, value):
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, float))
            or (self.integer and not isinstance(value, int))
        ):
            raise ValueError(
                f"expected {'an integer' if self.integer else 'a number'}, got {value!r}"
            )
        low, high = self.low, self.high
        if low is not None and (value <= low if self.low_open else value < low):
            raise ValueError(f"must be {'>' if self.low_open else '>='} {low}, got {value}")
        if high is not None and (value >= high if self.high_open else value > high):
            raise ValueError(f"must be {'<' if self.high_open else '<='} {high}, got {value}")
        return value


def choice(options: Sequence[str]) -> Callable[[Any], Any]:
    """A check that a value is one of ``options``: returns it, or raises ``ValueError``."""

    def check(value):
        if value not in options:
            raise ValueError(f"expected one of {', '.join(options)}, got {value!r}")
        return value

    return check


def optional(check: Callable) -> Callable[[Any], Any]:
    """``check`` for a key that may be null: None stays None, any other value is ``check``'s."""
    return lambda value: None if value is None else check(value)


def checked_fields(cls: type, values: object, where: str, prefix: str, kind: str) -> dict:
    """The dataclass fields of ``cls`` by name, after checking ``values`` names only those.

    ``where`` starts the error for a ``values`` that is not a mapping, ``prefix`` the one for
    an unknown name, said to be an unknown ``kind`` (``key``, ``section``).
    """
    if not isinstance(values, dict):
        raise ConfigError(f"{where}: expected a mapping, got {values!r}")
    known = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise ConfigError(
            f"{prefix}{unknown[0]}: unknown {kind}; known {kind}s are {', '.join(known)}"
        )
    return known


def check_section(cls: type, values: dict | None, source: str, name: str) -> Any:
    """The config section ``cls`` built from the mapping ``values`` (None: every default).

    Raises
    ------
    ConfigError
        For a key ``cls`` does not have or a value its check rejects, naming
        ``source``, the section ``name`` and the key.
    """
    values = {} if values is None else values
    checked_fields(cls, values, f"{source}: {name}", f"{source}: {name}.", "key")
    checks = {key.name: key.check for key in config_keys(cls)}
    checked = {}
    for key, value in values.items():
        with prefixed(f"{source}: {name}.{key}: ", ValueError, ConfigError):
            checked[key] = checks[key](value)
    return cls(**checked)


def read_yaml(path: str | Path) -> Any:
    """The parsed content of a YAML file; :class:`ConfigError` if unreadable or not YAML."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror}") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        # one line: the problem and where, without the excerpt PyYAML draws under it
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        raise ConfigError(f"{path}: not valid YAML: {problem}{where}") from None


def dotted_keys(data: Mapping[str, Mapping[str, Any]]) -> dict:
    """``{section: {key: value}}`` as ``{"section.key": value}``, the parameters' and grids' names.

    Parameters
    ----------
    data : mapping
        A config dict (:meth:`CampaignConfig.to_dict`) or a part of one.

    Returns
    -------
    dict
        One entry per key, sections in order.
    """
    return {
        f"{section}.{key}": value
        for section, values in data.items()
        for key, value in values.items()
    }


def nested_keys(dotted: Mapping[str, Any], into: dict | None = None) -> dict:
    """``{"a.b.c": value}`` nested as ``{"a": {"b": {"c": value}}}``: :func:`dotted_keys` undone.

    Parameters
    ----------
    dotted : mapping
        Values by dotted name; a name without a dot (``use_sim_time``) stays at the top.
    into : dict, optional
        Nested dict to write into (changed in place); a new one by default.

    Returns
    -------
    dict
        ``into`` with the values written in.
    """
    out = {} if into is None else into
    for name, value in dotted.items():
        *parents, leaf = name.split(".")
        node = out
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return out
