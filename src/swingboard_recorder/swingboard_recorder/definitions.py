"""Message definitions in rosbag2's MCAP schema layout, read from the installed interface files.

rosbag2's MCAP storage plugin stores, per message type, a schema with encoding ``ros2msg`` whose
data is the type's ``.msg`` text followed by one section per nested type (each once, depth
first, dependencies of a file in sorted order)::

    <text of pkg/msg/Type.msg>
    ================================================================================
    MSG: std_msgs/Header
    <text of std_msgs/msg/Header.msg>
    ...

Files are found under ``<prefix>/share/<pkg>/msg/`` of the ament prefixes (``AMENT_PREFIX_PATH``;
the project venv is one). The type description hash (REP-2011, ``RIHS01_...``) comes from the
``<Type>.json`` rosidl installs beside the ``.msg``.
"""
from __future__ import annotations

import functools
import json
import os
import pathlib
import re

SEPARATOR = "=" * 80 + "\n"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"

_TYPE_NAME = re.compile(r"^([a-zA-Z][a-zA-Z0-9_]*)/(?:(msg|srv)/)?([a-zA-Z][a-zA-Z0-9_]*)$")
# A field's type at the start of a line ("foo_msgs/Bar[] bar", "Header header"); same rule as rosbag2.
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = frozenset({"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16",
                         "uint16", "int32", "uint32", "int64", "uint64", "string", "wstring"})


class DefinitionError(LookupError):
    """A message type whose definition cannot be found or understood."""


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """``"pkg/msg/Type"`` or ``"pkg/Type"`` -> ``(pkg, "msg", Type)``; raises DefinitionError."""
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise DefinitionError(f"not a ROS message type name: {type_name!r}")
    return match.group(1), match.group(2) or "msg", match.group(3)


def _prefixes() -> list[pathlib.Path]:
    return [pathlib.Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]


@functools.lru_cache(maxsize=None)
def interface_file(type_name: str, suffix: str) -> pathlib.Path:
    """Path of the installed ``<Type><suffix>`` (``.msg``, ``.json``) of ``type_name``."""
    package, namespace, name = split_type_name(type_name)
    for prefix in _prefixes():
        candidate = prefix / "share" / package / namespace / f"{name}{suffix}"
        if candidate.is_file():
            return candidate
    raise DefinitionError(f"no {name}{suffix} of {package} under AMENT_PREFIX_PATH "
                          f"({os.environ.get('AMENT_PREFIX_PATH', 'unset')})")


def _dependencies(text: str, package: str) -> list[str]:
    found = set()
    for field_type in _FIELD_TYPE.findall(text):
        if field_type in _PRIMITIVES:
            continue
        found.add(field_type if "/" in field_type else f"{package}/{field_type}")
    return sorted(found)


@functools.lru_cache(maxsize=None)
def full_definition(type_name: str) -> str:
    """The concatenated ``ros2msg`` definition of ``type_name`` with all nested types.

    Parameters
    ----------
    type_name : str
        ``"pkg/msg/Type"``.

    Returns
    -------
    str
        rosbag2's layout: the root text, then ``SEPARATOR + "MSG: pkg/Type\\n" + text`` for
        every nested type, each once.
    """
    seen: set[str] = set()

    def append(name: str, depth: int) -> str:
        if depth > 50:
            raise DefinitionError(f"nesting too deep resolving {type_name}")
        package = split_type_name(name)[0]
        text = interface_file(name, ".msg").read_text()
        result = text
        for dependency in _dependencies(text, package):
            if dependency not in seen:
                seen.add(dependency)
                result += "\n" + SEPARATOR + f"MSG: {dependency}\n" + append(dependency, depth + 1)
        return result

    return append(type_name, 0)


@functools.lru_cache(maxsize=None)
def type_description_hash(type_name: str) -> str:
    """REP-2011 hash (``"RIHS01_<hex>"``) of ``type_name`` from its installed .json, or ``""``."""
    try:
        path = interface_file(type_name, ".json")
    except DefinitionError:
        return ""
    package, namespace, name = split_type_name(type_name)
    full_name = f"{package}/{namespace}/{name}"
    for entry in json.loads(path.read_text()).get("type_hashes", []):
        if entry.get("type_name") == full_name:
            return entry.get("hash_string", "")
    return ""
