"""The stage contract's version (``docs/stage-contract.md``) and whether a stage that states one can be driven.

A stage states the version it speaks in its read-only string parameter :data:`VERSION_PARAMETER` (and the key of
that name in its ``diagnostics`` status); a stage that does not declare it speaks ``1.0``. A caller drives a stage
whose major version is its own and whose minor version is at least :data:`OLDEST_DRIVEN`'s; it refuses any other,
naming both versions.
"""

from __future__ import annotations

import re

CONTRACT_VERSION = "1.1"
"""The version of ``docs/stage-contract.md`` this package speaks."""

VERSION_PARAMETER = "contract_version"
"""The stage's read-only parameter (a string ``MAJOR.MINOR``) that states the version it speaks."""

UNSTATED_VERSION = "1.0"
"""The version of a stage that does not declare :data:`VERSION_PARAMETER`."""

OLDEST_DRIVEN = "1.1"
"""The oldest version of this major version a caller drives. 1.1's ``RunExperiment`` request carries the
``trajectory`` before ``call_id``, and its ``ExperimentRequest`` before ``u_aux_from``: a stage built against the
1.0 interface files reads the trajectory's ``type`` as the ``call_id`` of every request (and answers each one with
the first answer), and misreads a ``RunExperiments`` batch's items (their ``u_aux_from``) or cannot decode it."""

WHY_NOT_OLDER = (
    "a stage built against the 1.0 interface files cannot read a 1.1 request (it takes the trajectory's type for "
    "the call_id and misreads a batch): rebuild it against the 1.1 ift_ros_msgs and follow "
    "docs/stage-contract.md 1.1"
)
"""Why a stage older than :data:`OLDEST_DRIVEN` is refused, in the refusal."""

_VERSION = re.compile(r"(\d+)\.(\d+)")


def parse_version(text: str) -> tuple[int, int] | None:
    """``(major, minor)`` of ``MAJOR.MINOR``, None when ``text`` is not one."""
    m = _VERSION.fullmatch(text.strip())
    return (int(m.group(1)), int(m.group(2))) if m else None


def refusal(
    stage_version: str, own: str = CONTRACT_VERSION, oldest: str = OLDEST_DRIVEN, *, stated: bool = True
) -> str:
    """Why a caller speaking ``own`` cannot drive a stage that states ``stage_version``; "" when it can.

    A caller drives a stage whose version parses, shares its major version and is not older than ``oldest``; the
    refusal names both versions, and says the stage declares no :data:`VERSION_PARAMETER` when ``stated`` is
    False (``stage_version`` is then :data:`UNSTATED_VERSION`).
    """
    theirs, mine, first = parse_version(stage_version), parse_version(own), parse_version(oldest)
    how = VERSION_PARAMETER if stated else f"it declares no {VERSION_PARAMETER}"
    said = f"the stage speaks stage contract {stage_version!r} ({how}); this caller speaks {own}"
    if theirs is None or mine is None or theirs[0] != mine[0]:
        return f"{said} and drives {own.split('.')[0]}.x only"
    if first is not None and first[0] == mine[0] and theirs < first:
        return f"{said} and drives {oldest} to {own.split('.')[0]}.x only: {WHY_NOT_OLDER}"
    return ""
