"""YAML in the block style that rosbag2 (yaml-cpp) writes, and a safe loader.

rosbag2 writes ``metadata.yaml``, the MCAP ``serialized_metadata`` and the
channel ``offered_qos_profiles`` with yaml-cpp's emitter: block mappings and
sequences, two-space indentation, a sequence indented under its key
(``key:\\n  - item``), ``""`` for an empty string and ``~`` for null. :func:`dump`
is PyYAML's emitter with that layout, keys in the order given.

Kept by hand, because PyYAML has no such switch: which strings stay plain. A
string that a YAML 1.1 or 1.2 reader would take for something else (``"1"``,
``"true"``, ``0o17``, a date) is double-quoted, as yaml-cpp quotes it; PyYAML
alone quotes only for YAML 1.1 and with single quotes. So the text reads back
to the same values with PyYAML, ruamel (rosbags) and yaml-cpp.
"""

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


class _Dumper(yaml.SafeDumper):
    """yaml-cpp's block layout: sequences indented under their key."""

    def increase_indent(self, flow=False, indentless=False):
        return super().increase_indent(flow, False)


def _str(dumper, value):
    style = None if value and _plain_ok(value) else '"'
    return dumper.represent_scalar("tag:yaml.org,2002:str", value, style=style)


_Dumper.add_representer(str, _str)
_Dumper.add_representer(type(None), lambda d, _: d.represent_scalar("tag:yaml.org,2002:null", "~"))
_Dumper.add_representer(tuple, _Dumper.represent_list)


def dump(value: Any) -> str:
    """Write ``value`` (dicts, lists, str, int, bool, None) as block YAML, no final newline."""
    text = yaml.dump(
        value,
        Dumper=_Dumper,
        default_flow_style=False,
        sort_keys=False,
        indent=2,
        width=2**31 - 1,
        allow_unicode=False,
    )
    return text[: -len("\n...\n")] if text.endswith("\n...\n") else text.rstrip("\n")
