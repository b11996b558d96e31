"""The stage contract's version (``docs/stage-contract.md``) and whether a stage that states one can be driven.

A stage states the version it speaks in its read-only string parameter :data:`VERSION_PARAMETER` (and the key of
that name in its ``diagnostics`` status); a stage that does not declare it speaks ``1.0``. A caller drives a stage
whose major version is its own (a minor version only adds); it refuses any other, naming both versions.
"""

from __future__ import annotations

import re

CONTRACT_VERSION = "1.1"
"""The version of ``docs/stage-contract.md`` this package speaks."""

VERSION_PARAMETER = "contract_version"
"""The stage's read-only parameter (a string ``MAJOR.MINOR``) that states the version it speaks."""

UNSTATED_VERSION = "1.0"
"""The version of a stage that does not declare :data:`VERSION_PARAMETER`."""

_VERSION = re.compile(r"(\d+)\.(\d+)")


def parse_version(text: str) -> tuple[int, int] | None:
    """``(major, minor)`` of ``MAJOR.MINOR``, None when ``text`` is not one."""
    m = _VERSION.fullmatch(text.strip())
    return (int(m.group(1)), int(m.group(2))) if m else None


def refusal(stage_version: str, own: str = CONTRACT_VERSION) -> str:
    """Why a caller speaking ``own`` cannot drive a stage that states ``stage_version``; "" when it can.

    A stage drives when both parse and share the major version; the refusal names both versions.
    """
    theirs, mine = parse_version(stage_version), parse_version(own)
    if theirs is not None and mine is not None and theirs[0] == mine[0]:
        return ""
    return (
        f"the stage speaks stage contract {stage_version!r} ({VERSION_PARAMETER}); this caller speaks {own} "
        f"and drives {own.split('.')[0]}.x only"
    )


def speaks_request_reference(stage_version: str) -> bool:
    """Whether a stage of ``stage_version`` follows the reference in its experiment request (1.1 and later); a
    1.0 stage runs its own, which must then match the caller's trajectory (the tuner checks ``r_m``)."""
    v = parse_version(stage_version)
    return v is not None and v >= (1, 1)
