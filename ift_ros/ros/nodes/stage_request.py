"""An experiment request read and checked: what it asks the stage to run, before anything runs.

A ``RunExperiment`` request, or an item of a ``RunExperiments`` batch, names its kind, its duration (0: the
trajectory's), its trajectory (none: the scenario's), the signals its answer carries, and its auxiliary input:
given sample by sample (``u_aux_m``), made by the stage (``excitation_rms_m`` > 0: the identification excitation of
its experiment id, :func:`~ift_ros.core.identify.frf.identification_excitation`), or, in a batch, an earlier item's
error (``u_aux_from``). :func:`asked` reads one into :class:`Asked`; :func:`check_item` refuses a batch item for a
bad field before any item of the batch runs. No ROS here beyond the message classes: a test drives it with messages
it builds.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from ift_ros_msgs.msg import ExperimentRequest

from ift_ros.core.identify.frf import check_excitation, identification_excitation
from ift_ros.core.model.lti import FloatArray
from ift_ros.core.model.reference import ReferenceSpec
from ift_ros.core.model.trajectories import JerkProfile
from ift_ros.errors import InvalidParameterError
from ift_ros.ros import convert

MAX_KIND_CHARS = 64
"""Longest ``kind`` a request may name."""
MAX_BATCH = 16
"""Experiments one ``/stage/run_experiments`` request may hold."""

Request = Any
"""A ``RunExperiment.Request`` or a batch's ``ExperimentRequest`` (the message classes carry no static types)."""


@dataclass(frozen=True)
class Asked:
    """What one request asks the stage to run (the arguments of the stage's ``run``) and to answer with.

    Attributes
    ----------
    experiment_id : int
    kind : str
    duration_s : float or None
        None: the trajectory's.
    reference : bool
        Whether the reference is applied.
    controller_version : int
        The controller realisation the experiment must run with (0: the one loaded).
    trajectory : JerkProfile or None
        None: the scenario's.
    u_aux_m : ndarray or None
        The auxiliary input, m (None: none).
    signals : tuple of str
        The trace's signals the answer carries.
    """

    experiment_id: int
    kind: str
    duration_s: float | None
    reference: bool
    controller_version: int
    trajectory: JerkProfile | None
    u_aux_m: FloatArray | None
    signals: tuple[str, ...]


def check_kind_and_duration(kind: str, duration_s: float, max_duration_s: float) -> None:
    """Refuse a kind or a duration the stage cannot run, naming the field and its allowed range."""
    if not 1 <= len(kind) <= MAX_KIND_CHARS:
        raise InvalidParameterError("kind", kind, f"must have 1..{MAX_KIND_CHARS} characters")
    if not (math.isfinite(duration_s) and 0.0 <= duration_s <= max_duration_s):
        raise InvalidParameterError(
            "duration_s", duration_s, f"must lie in [0, {max_duration_s:g}] s (0 = the trajectory's; max_duration_s)"
        )


@functools.lru_cache(maxsize=8)
def profile(spec: ReferenceSpec | None) -> JerkProfile | None:
    """The trajectory a request names (None: the scenario's), built once per set of numbers.

    Raises
    ------
    InvalidParameterError
        Numbers the trajectory cannot be built from.
    """
    return None if spec is None else spec.profile()


def asked(req: Request, *, ts_s: float, u_aux_m: Any = None) -> Asked:
    """What ``req`` asks for (``u_aux_m``: its auxiliary input, given here instead of in ``req``: a batch item's
    ``u_aux_from``); the stage's excitation made when it asks for one.

    Raises
    ------
    InvalidParameterError
        A bad signal name or trajectory, or an excitation asked for beside a given ``u_aux_m`` or without a
        duration, or with a bad RMS or band edge.
    """
    u_aux = u_aux_m if u_aux_m is not None else (convert.from_array(req.u_aux_m) if len(req.u_aux_m) else None)
    duration = float(req.duration_s)
    signals = convert.check_signals(list(req.signals))
    trajectory = profile(convert.reference_from_msg(req.trajectory))
    if req.excitation_rms_m != 0.0:
        if u_aux is not None:
            raise InvalidParameterError(
                "u_aux_m", f"{len(req.u_aux_m)} samples", "must be empty when excitation_rms_m asks for the excitation"
            )
        u_aux = identification_excitation(
            int(req.experiment_id),
            duration_s=duration,
            rms_m=float(req.excitation_rms_m),
            f_max_hz=float(req.excitation_f_max_hz),
            ts_s=ts_s,
        )
    return Asked(
        experiment_id=int(req.experiment_id),
        kind=str(req.kind),
        duration_s=duration if duration != 0.0 else None,
        reference=bool(req.reference),
        controller_version=int(req.controller_version),
        trajectory=trajectory,
        u_aux_m=u_aux,
        signals=signals,
    )


def batch_u_aux(item: ExperimentRequest, k: int, earlier_e_m: Sequence[FloatArray]) -> FloatArray | None:
    """The ``u_aux`` that batch item ``k`` takes from an earlier one's error (``earlier_e_m``: the errors of the
    items before it that ran; None when its own fields say its input, or when none ran yet).

    Raises
    ------
    InvalidParameterError
        ``u_aux_from`` names no earlier item, or the item gives its own ``u_aux`` too.
    """
    source = int(item.u_aux_from)
    if source < 0:
        return None
    if source >= k:
        raise InvalidParameterError(
            "u_aux_from", source, f"must name an earlier experiment of the batch (0..{k - 1}), or be -1"
        )
    if len(item.u_aux_m) or item.excitation_rms_m != 0.0:
        raise InvalidParameterError("u_aux_from", source, "u_aux_m must then be empty and excitation_rms_m 0")
    return earlier_e_m[source] if earlier_e_m else None


def check_item(
    item: ExperimentRequest,
    k: int,
    *,
    max_duration_s: float,
    ts_s: float,
    samples: Callable[[float | None, JerkProfile | None], int],
) -> None:
    """Refuse batch item ``k`` for a bad field (what needs no experiment to know: kind, duration, signals,
    trajectory, ``u_aux_m``, ``u_aux_from``, excitation); ``samples(duration_s, trajectory)``: how many samples the
    stage's experiment of that duration and trajectory has.

    Raises
    ------
    InvalidParameterError
        Naming the field and what is allowed.
    """
    duration = float(item.duration_s)
    check_kind_and_duration(str(item.kind), duration, max_duration_s)
    convert.check_signals(list(item.signals))
    trajectory = profile(convert.reference_from_msg(item.trajectory))
    if int(item.u_aux_from) >= 0:
        batch_u_aux(item, k, [])
    n = samples(duration if duration != 0.0 else None, trajectory)
    if len(item.u_aux_m) and (len(item.u_aux_m) != n or not np.all(np.isfinite(convert.from_array(item.u_aux_m)))):
        raise InvalidParameterError("u_aux_m", f"{len(item.u_aux_m)} samples", f"must hold {n} finite samples")
    if item.excitation_rms_m != 0.0:
        if len(item.u_aux_m) or not duration > 0.0:
            raise InvalidParameterError(
                "excitation_rms_m", item.excitation_rms_m, "needs duration_s > 0 and u_aux_m empty"
            )
        check_excitation(rms_m=float(item.excitation_rms_m), f_max_hz=float(item.excitation_f_max_hz), ts_s=ts_s)
