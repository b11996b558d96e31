"""The controller's last accepted set, kept in a file next to the bags: a restarted ``/controller`` comes back with
it and its version, never with the scenario's start.

The file is written after every accepted set, whole or not at all (a temporary file in the same directory, synced,
then renamed over the old one), so a process killed while it writes leaves the previous set. It holds the
parameter values (:data:`ift_ros.ros.params.NAMES`), the version and the scenario; the safety gate's settings and
the campaign lock are not in it (a restarted controller judges with its start-up gate and belongs to no campaign
until one claims it again).
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ift_ros.ros import params
from ift_ros.ros.errors import ControllerStateError

FORMAT = 1
"""The file's format version."""

STATE_FILE = "state_file"
RESUME = "resume"
NOT_SAVED = (params.CAMPAIGN_ID, params.CAMPAIGN_OWNER, *params.CAMPAIGN_BOUND_NAMES, STATE_FILE, RESUME)
"""``/controller`` parameters that belong to one run of it, not to the controller: ``ift-ros tune --save-params``
leaves them out."""


@dataclass(frozen=True)
class SavedController:
    """A controller set as the file keeps it.

    Attributes
    ----------
    version : int
        Its realisation's version (>= 1).
    values : dict
        Parameter name (:data:`ift_ros.ros.params.NAMES`) -> value.
    scenario : str
        The scenario of the controller that wrote it.
    """

    version: int
    values: dict[str, Any]
    scenario: str


def save(path: Path, saved: SavedController) -> None:
    """Write ``saved`` to ``path`` atomically (its directory is made if needed)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(
        {"format": FORMAT, "version": saved.version, "scenario": saved.scenario, "values": saved.values}, indent=1
    )
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text + "\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def load(path: Path, *, scenario: str) -> SavedController:
    """The set kept in ``path`` by a controller of ``scenario``.

    Raises
    ------
    ControllerStateError
        If the file is missing, unreadable, of another format or scenario, or lacks a parameter; the values
        themselves are validated by the node (the core builds the controller).
    """
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ControllerStateError(f"controller state {path}: cannot be read: {exc}") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ControllerStateError(f"controller state {path}: not a format-{FORMAT} controller state")
    version, values = data.get("version"), data.get("values")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise ControllerStateError(f"controller state {path}: version={version!r} is invalid: must be an integer >= 1")
    if data.get("scenario") != scenario:
        raise ControllerStateError(
            f"controller state {path}: written for scenario {data.get('scenario')!r}, this controller runs {scenario!r}"
        )
    if not isinstance(values, dict) or sorted(values) != sorted(params.NAMES):
        raise ControllerStateError(f"controller state {path}: values must name exactly {list(params.NAMES)}")
    return SavedController(version, values, scenario)
