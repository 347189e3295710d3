"""YAML in the block style that rosbag2 (yaml-cpp) writes, and a safe loader.

rosbag2 writes ``metadata.yaml``, the MCAP ``serialized_metadata`` and the
channel ``offered_qos_profiles`` with yaml-cpp's emitter: block mappings and
sequences, two-space indentation, a sequence indented under its key
(``key:\\n  - item``), ``""`` for an empty string and ``~`` for null. :func:`dump`
writes the same layout, keys in the order given. A string that a YAML 1.1 or
1.2 reader would take for something else (``"1"``, ``"true"``, a date) is
double-quoted, so the text reads back to the same values with PyYAML, ruamel
(rosbags) and yaml-cpp (``as<std::string>()`` accepts quoted and plain alike).
"""

import json
import re
from typing import Any

import yaml

__all__ = ["dump", "load"]

_Loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
# Plain (unquoted) only for what starts with a letter, '_' or '/' and holds no
# YAML indicator; anything starting with a digit (a number in YAML 1.1 or 1.2,
# a date, a sexagesimal) is quoted.
_PLAIN = re.compile(r"[A-Za-z_/][A-Za-z0-9_/.\-+]*\Z")


def load(text: str) -> Any:
    """Parse YAML text with the safe loader (C-accelerated where available)."""
    return yaml.load(text, Loader=_Loader)  # noqa: S506 (safe loader)


def _plain_ok(text: str) -> bool:
    if not _PLAIN.match(text):
        return False
    try:
        return load(text) == text
    except yaml.YAMLError:
        return False


def _scalar(value: Any) -> str:
    if value is None:
        return "~"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        if value == "":
            return '""'
        return value if _plain_ok(value) else json.dumps(value)
    raise TypeError(f"cannot write {type(value).__name__} to YAML")


def _inline(value: Any) -> str:
    if isinstance(value, dict):
        return "{}"
    if isinstance(value, (list, tuple)):
        return "[]"
    return _scalar(value)


def _block(value: Any, indent: int, lines: list) -> None:
    pad = " " * indent
    if isinstance(value, dict):
        for key, item in value.items():
            if isinstance(item, (dict, list, tuple)) and item:
                lines.append(f"{pad}{_scalar(key)}:")
                _block(item, indent + 2, lines)
            else:
                lines.append(f"{pad}{_scalar(key)}: {_inline(item)}")
        return
    for item in value:
        if isinstance(item, (dict, list, tuple)) and item:
            sub: list = []
            _block(item, indent + 2, sub)
            sub[0] = f"{pad}- {sub[0][indent + 2:]}"
            lines.extend(sub)
        else:
            lines.append(f"{pad}- {_inline(item)}")


def dump(value: Any) -> str:
    """Write ``value`` (dicts, lists, str, int, bool, None) as block YAML, no final newline."""
    if not isinstance(value, (dict, list, tuple)) or not value:
        return _inline(value)
    lines: list = []
    _block(value, 0, lines)
    return "\n".join(lines)
