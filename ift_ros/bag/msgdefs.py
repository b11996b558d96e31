"""Complete message definitions (``ros2msg`` encoding) and type hashes, as rosbag2 stores them.

rosbag2's ``ros2msg`` encoding: the top-level ``.msg`` text first, then each dependency preceded by a line of 80
``=`` and a line ``MSG: <pkg>/msg/<Name>``. Definitions come from the ``share/<pkg>/msg/<Name>.msg`` files of the
installed interface packages; the RIHS01 type hash from the ``.json`` type description rosidl installs next to
them.
"""

from __future__ import annotations

import json
import os
import re
import sys
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from ift_ros.errors import BagError

DELIMITER = "=" * 80
PRIMITIVES = frozenset(
    [
        "bool",
        "byte",
        "char",
        "float32",
        "float64",
        "int8",
        "uint8",
        "int16",
        "uint16",
        "int32",
        "uint32",
        "int64",
        "uint64",
        "string",
        "wstring",
    ]
)
_FIELD = re.compile(r"^\s*([A-Za-z_][\w/]*)(?:<=\d+)?(?:\[[^\]]*\])?\s+([a-z_]\w*)(?:\s+.*)?$")


@dataclass(frozen=True)
class MessageDefinition:
    """``msgtype`` (``pkg/msg/Name``), its complete ``ros2msg`` text, and its RIHS01 hash (may be empty)."""

    msgtype: str
    text: str
    rihs01: str


def share_dirs() -> list[Path]:
    """Where interface packages' ``share`` folders are: ``AMENT_PREFIX_PATH`` entries, then this interpreter's."""
    dirs = [Path(p) / "share" for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    dirs.append(Path(sys.prefix) / "share")
    return [d for d in dirs if d.is_dir()]


def _split(msgtype: str) -> tuple[str, str]:
    parts = msgtype.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise BagError(f"not a message type name: {msgtype!r} (expected pkg/msg/Name)")


def _find(pkg: str, name: str, ext: str, dirs: tuple[Path, ...]) -> Path:
    for d in dirs:
        p = d / pkg / "msg" / f"{name}.{ext}"
        if p.is_file():
            return p
    raise BagError(f"no {pkg}/msg/{name}.{ext} under {[str(d) for d in dirs]}")


def _dependencies(text: str, pkg: str) -> list[str]:
    deps = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line or "=" in line.split()[0] or (len(line.split()) > 1 and "=" in line.split()[1]):
            continue  # comments, blank lines and constants (constants are primitive)
        m = _FIELD.match(line)
        if not m:
            continue
        ftype = m.group(1)
        if ftype in PRIMITIVES:
            continue
        if "/" in ftype:
            p, n = _split(ftype) if ftype.count("/") else (pkg, ftype)
        else:
            p, n = pkg, ftype
        deps.append(f"{p}/msg/{n}")
    return deps


@lru_cache(maxsize=256)
def _definition(msgtype: str, dirs: tuple[Path, ...]) -> MessageDefinition:
    pkg, name = _split(msgtype)
    top = _find(pkg, name, "msg", dirs).read_text().rstrip("\n")
    seen: list[str] = []
    stack = _dependencies(top, pkg)
    texts: dict[str, str] = {}
    while stack:
        dep = stack.pop(0)
        if dep in seen:
            continue
        seen.append(dep)
        dp, dn = _split(dep)
        t = _find(dp, dn, "msg", dirs).read_text().rstrip("\n")
        texts[dep] = t
        stack.extend(_dependencies(t, dp))
    parts = [top] + [f"{DELIMITER}\nMSG: {dep}\n{texts[dep]}" for dep in seen]
    rihs01 = ""
    try:
        desc = json.loads(_find(pkg, name, "json", dirs).read_text())
        for h in desc.get("type_hashes", []):
            if h.get("type_name") == f"{pkg}/msg/{name}":
                rihs01 = str(h.get("hash_string", ""))
    except BagError:
        pass
    return MessageDefinition(f"{pkg}/msg/{name}", "\n".join(parts) + "\n", rihs01)


def definition(msgtype: str) -> MessageDefinition:
    """Complete ``ros2msg`` definition of an installed message type.

    Raises
    ------
    BagError
        If the type or one of its dependencies is not installed.
    """
    return _definition(msgtype, tuple(share_dirs()))
