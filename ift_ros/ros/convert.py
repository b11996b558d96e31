"""The one mapping between core data objects and ``ift_ros_msgs`` messages.

``float64[]`` fields are filled from ``array.array('d')`` built from the numpy buffer (the generated setters
check every element of any other sequence, which costs ~0.1 s per 10^5 samples) and read back with
``np.frombuffer`` (deserialised messages hold ``array.array``). Everything round-trips exactly: a trace, FRF or
parameter set that went through a message compares equal to the original.
"""

from __future__ import annotations

import array
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from ift_ros_msgs import msg

from ift_ros.core.declare import DOUBLE, DOUBLE_ARRAY, declared, flat_declared, flat_values, from_flat
from ift_ros.core.emulate.trace import TRACE_SIGNALS, Trace
from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.identify.output_noise import OutputNoise
from ift_ros.core.model.controllers import ControllerParams, ControllerRealisation, Notch, notch_gain_of
from ift_ros.core.model.lti import FloatArray
from ift_ros.core.model.reference import ReferenceSpec
from ift_ros.core.model.trajectories import JerkProfile
from ift_ros.core.records import campaign_to_dict, from_yaml, structure_to_dict, to_yaml, trajectory_to_dict
from ift_ros.core.tune.campaign import CampaignSettings
from ift_ros.core.tune.tuning import CampaignResult, TuningStep, rho_history_of
from ift_ros.errors import InvalidParameterError
from ift_ros.ros.errors import GraphError

_NOTCH_KEYS = tuple(d.name for d in declared(Notch))


def copy_fields(src: Any, dst: Any) -> Any:
    """Copy every field of the message ``src`` into the message ``dst`` (which has them all, e.g. a ``Tune``
    request into the ``Tune`` action's goal); returns ``dst``."""
    for name in src.get_fields_and_field_types():
        setattr(dst, name, getattr(src, name))
    return dst


def to_array(x: Any) -> array.array[float]:
    """A ``float64[]`` field value from anything array-like, shape (N,)."""
    out = array.array("d")
    out.frombytes(np.ascontiguousarray(x, dtype=np.float64).ravel().tobytes())
    return out


def from_array(a: Any) -> FloatArray:
    """A float64 numpy copy of a ``float64[]`` field (``array.array`` after deserialisation, or a list)."""
    if isinstance(a, array.array) and a.typecode == "d":
        return np.frombuffer(a, dtype=np.float64).copy()
    return np.asarray(a, dtype=np.float64).copy()


def to_stamp(t_s: float) -> Time:
    """A ``builtin_interfaces/Time`` from seconds."""
    sec = math.floor(t_s)
    return Time(sec=int(sec), nanosec=round((t_s - sec) * 1e9) % 1_000_000_000)


# -- traces ---------------------------------------------------------------------------------------------------
def check_signals(names: Sequence[str]) -> tuple[str, ...]:
    """The trace signals a request names, validated (empty: all of them).

    Raises
    ------
    InvalidParameterError
        Naming ``signals`` and what is allowed.
    """
    unknown = [n for n in names if n not in TRACE_SIGNALS]
    if unknown:
        raise InvalidParameterError("signals", list(names), f"unknown {unknown}; must be among {TRACE_SIGNALS}")
    return tuple(names) or TRACE_SIGNALS


def trace_to_msg(trace: Trace, *, stamp: Time | None = None, signals: Sequence[str] = ()) -> msg.Trace:
    """A :class:`~ift_ros.core.emulate.trace.Trace` as a ``Trace`` message (``meta`` is not carried).

    ``signals`` (validated by :func:`check_signals`) limits the arrays filled; the others stay empty (a partial
    trace: read it with :func:`signals_from_msg`)."""
    m = msg.Trace(
        experiment_id=int(trace.experiment_id),
        kind=trace.kind,
        ts_s=float(trace.ts_s),
        controller_version=int(trace.controller_version),
        status=trace.status,
        message=trace.message,
    )
    if stamp is not None:
        m.stamp = stamp
    for name in check_signals(signals):
        setattr(m, name, to_array(getattr(trace, name)))
    return m


def trace_msg_bytes(m: msg.Trace) -> int:
    """The bytes of a ``Trace`` message's signals (8 per sample of each signal it carries): what dominates the size
    of an answer that carries it."""
    return 8 * sum(len(getattr(m, name)) for name in TRACE_SIGNALS)


def answer_traces(answer: Any) -> list[msg.Trace]:
    """The ``Trace`` messages a stage's answer carries: its ``traces``, or its ``trace`` (none for another answer)."""
    return list(getattr(answer, "traces", ())) + ([answer.trace] if hasattr(answer, "trace") else [])


def answer_bytes(answer: Any) -> int:
    """About how many bytes a stage's answer is on the wire: the signals of the traces it carries
    (:func:`answer_traces`, :func:`trace_msg_bytes`); 0 for an answer without them."""
    return sum(trace_msg_bytes(m) for m in answer_traces(answer))


def signals_from_msg(m: msg.Trace, names: Sequence[str]) -> dict[str, FloatArray]:
    """The named signals of a (partial) ``Trace`` message, each shape (N,).

    Raises
    ------
    GraphError
        If a named signal is missing or their lengths differ.
    """
    out = {name: from_array(getattr(m, name)) for name in check_signals(names)}
    lengths = {name: s.shape[0] for name, s in out.items()}
    if len(set(lengths.values())) != 1 or 0 in lengths.values():
        raise GraphError(f"trace {m.experiment_id}: signals missing or of different lengths {lengths}")
    return out


def _trace(m: msg.Trace, signals: dict[str, FloatArray]) -> Trace:
    """A core trace of ``m``'s header and ``signals`` (every name of ``TRACE_SIGNALS``, equal lengths)."""
    return Trace(
        **{name: signals[name] for name in TRACE_SIGNALS},  # type: ignore[arg-type]
        ts_s=float(m.ts_s),
        experiment_id=int(m.experiment_id),
        kind=str(m.kind),
        controller_version=int(m.controller_version),
        status=str(m.status) or "ok",
        message=str(m.message),
    )


def partial_trace_from_msg(m: msg.Trace, names: Sequence[str]) -> Trace:
    """The core trace of a partial ``Trace`` message that carries ``names``: the other signals are NaN, so that a
    computation reading one of them gives NaN, not a plausible number.

    Raises
    ------
    GraphError
        If a named signal is missing or their lengths differ.
    """
    got = signals_from_msg(m, names)
    n = next(iter(got.values())).shape[0]
    return _trace(m, {name: got.get(name, np.full(n, np.nan)) for name in TRACE_SIGNALS})


def trace_from_msg(m: msg.Trace) -> Trace:
    """The core trace a ``Trace`` message carries.

    Raises
    ------
    GraphError
        If the signals do not all have the same length.
    """
    signals = {name: from_array(getattr(m, name)) for name in TRACE_SIGNALS}
    lengths = {name: s.shape[0] for name, s in signals.items()}
    if len(set(lengths.values())) != 1:
        raise GraphError(f"trace {m.experiment_id}: signals of different lengths {lengths}")
    return _trace(m, signals)


# -- frequency responses --------------------------------------------------------------------------------------
def frf_to_msg(frf: FrequencyResponse, *, stamp: Time | None = None) -> msg.Frf:
    """A :class:`~ift_ros.core.identify.frf.FrequencyResponse` as an ``Frf`` message."""
    m = msg.Frf(
        experiment_id=int(frf.experiment_id),
        method=frf.method,
        quantity=frf.quantity,
        f_hz=to_array(frf.f_hz),
        re=to_array(frf.response.real),
        im=to_array(frf.response.imag),
        coherence=to_array(frf.coherence),
        noise_f_hz=to_array(frf.noise.f_hz if frf.noise is not None else np.zeros(0)),
        noise_psd=to_array(frf.noise.psd_m2_hz if frf.noise is not None else np.zeros(0)),
    )
    if stamp is not None:
        m.stamp = stamp
    return m


def sensitivity_check_to_msg(
    campaign_id: str,
    iteration: int,
    f_hz: FloatArray,
    s_db: FloatArray,
    bound_db: FloatArray,
    *,
    applied: bool,
    verdict: str,
    stamp: Time | None = None,
) -> msg.SensitivityCheck:
    """One judged set's ``|S|`` on the measured FRF (``f_hz``, ``s_db``, dB) against ``bound_db`` (dB), each shape
    (M,), as a ``SensitivityCheck`` message."""
    m = msg.SensitivityCheck(
        campaign_id=campaign_id,
        iteration=int(iteration),
        applied=bool(applied),
        verdict=verdict,
        max_s_db=float(np.max(s_db)),
        g_db=float(np.max(s_db - bound_db)),
        f_hz=to_array(f_hz),
        s_db=to_array(s_db),
        bound_db=to_array(bound_db),
    )
    if stamp is not None:
        m.stamp = stamp
    return m


def frf_from_msg(m: msg.Frf) -> FrequencyResponse:
    """The frequency response an ``Frf`` message carries (validated by the core: raises ``FrfError``)."""
    f = from_array(m.f_hz)
    re, im = from_array(m.re), from_array(m.im)
    coh = from_array(m.coherence)
    if re.shape != f.shape or im.shape != f.shape:
        raise GraphError(f"FRF {m.experiment_id}: f_hz, re and im have different lengths")
    noise_f, noise_psd = from_array(m.noise_f_hz), from_array(m.noise_psd)
    noise = OutputNoise(noise_f, noise_psd) if noise_f.size or noise_psd.size else None
    return FrequencyResponse(
        f,
        re + 1j * im,
        coh if coh.size else np.ones_like(f),
        method=str(m.method),
        quantity=str(m.quantity),
        experiment_id=int(m.experiment_id),
        noise=noise,
    )


# -- controller parameters and realisation --------------------------------------------------------------------
_CONTROLLER_FLATS = flat_declared(ControllerParams)
"""The controller's flat names: the message's fields, but the notches, which travel as ``Notch[] notches``."""


def params_to_msg(p: ControllerParams) -> msg.ControllerParams:
    """Controller parameters as a ``ControllerParams`` message (``ts_s`` travels in the realisation)."""
    values = flat_values(p)
    m = msg.ControllerParams(notches=[msg.Notch(**{k: float(getattr(n, k)) for k in _NOTCH_KEYS}) for n in p.notches])
    for f in _CONTROLLER_FLATS:
        if f.path[0] != "notches":
            v = values[f.name]
            setattr(m, f.name, to_array(v) if f.kind == DOUBLE_ARRAY else v)
    return m


def params_from_msg(m: msg.ControllerParams, *, ts_s: float, notch_gain: str = "literal") -> ControllerParams:
    """The parameters a ``ControllerParams`` message carries, at sample time ``ts_s`` (s), with eq. (30) read as
    ``notch_gain`` (both structure, not parameters: a realisation message says them, see
    :func:`realisation_from_msg`).

    Raises
    ------
    InvalidParameterError
        If they are not a valid controller.
    """
    values: dict[str, Any] = {}
    for f in _CONTROLLER_FLATS:
        if f.path[0] == "notches":
            values[f.name] = [float(getattr(n, f.path[1])) for n in m.notches]
        elif f.kind == DOUBLE_ARRAY:
            values[f.name] = from_array(getattr(m, f.name)).tolist()
        elif f.kind == DOUBLE:
            values[f.name] = float(getattr(m, f.name))
        else:
            values[f.name] = getattr(m, f.name)
    return from_flat(ControllerParams, values, ts_s=float(ts_s), notch_gain=notch_gain)  # type: ignore[no-any-return]


def realisation_to_msg(
    real: ControllerRealisation, *, version: int, stamp: Time | None = None
) -> msg.ControllerRealisation:
    """The discrete controller as a latched ``ControllerRealisation`` message, with its ``version``."""
    sos = np.atleast_2d(np.asarray(real.sos, dtype=np.float64))
    m = msg.ControllerRealisation(
        ts_s=float(real.ts_s),
        discretisation=real.discretisation,
        n_sections=int(sos.shape[0]),
        sos=to_array(sos),
        params=params_to_msg(real.params),
        version=int(version),
    )
    if stamp is not None:
        m.stamp = stamp
    return m


def realisation_from_msg(m: msg.ControllerRealisation) -> ControllerRealisation:
    """The realisation (sections and the parameters they realise) a message carries.

    Raises
    ------
    GraphError
        If ``sos`` is not ``n_sections x 6`` finite numbers with ``a0 = 1`` in each row.
    """
    sos = from_array(m.sos)
    n = int(m.n_sections)
    if n < 1 or sos.shape != (6 * n,):
        raise GraphError(f"realisation {m.version}: sos has {sos.shape[0]} values, expected 6 x {n}")
    if not np.all(np.isfinite(sos)) or np.any(sos.reshape(n, 6)[:, 3] != 1.0):
        raise GraphError(f"realisation {m.version}: sos must be finite with a0 = 1 in every section")
    return ControllerRealisation(
        sos.reshape(n, 6),
        realised_params_from_msg(m),
        discretisation=str(m.discretisation),
    )


def realises(m: msg.ControllerRealisation, p: ControllerParams) -> bool:
    """Whether realisation ``m`` has the sample time and eq. (30) reading of ``p`` (its parameters compared apart,
    as messages: ``m.params == params_to_msg(p)``)."""
    return float(m.ts_s) == p.ts_s and notch_gain_of(str(m.discretisation)) == p.notch_gain


def realised_params_from_msg(m: msg.ControllerRealisation) -> ControllerParams:
    """The parameters a realisation message realises, with its sample time and eq. (30) reading.

    Raises
    ------
    InvalidParameterError
        If they are not a valid controller.
    """
    return params_from_msg(m.params, ts_s=m.ts_s, notch_gain=notch_gain_of(str(m.discretisation)))


# -- tuning ---------------------------------------------------------------------------------------------------
_REFERENCE_NUMBERS = tuple(f for f in ReferenceSpec.__dataclass_fields__ if f != "type")


def reference_to_msg(spec: ReferenceSpec | None) -> msg.Trajectory:
    """An experiment request's ``trajectory`` field; None gives ``type ""`` (the stage's own reference)."""
    if spec is None:
        return msg.Trajectory()
    return msg.Trajectory(type=spec.type, **{k: float(getattr(spec, k)) for k in _REFERENCE_NUMBERS})


def reference_from_msg(m: msg.Trajectory) -> ReferenceSpec | None:
    """The reference an experiment request names, None for ``type ""``.

    Raises
    ------
    InvalidParameterError
        An unknown type, a number out of range (naming the field ``trajectory.<name>``).
    """
    if not m.type:
        return None
    return ReferenceSpec(type=str(m.type), **{k: float(getattr(m, k)) for k in _REFERENCE_NUMBERS})


def step_to_record(step: TuningStep) -> msg.IterationRecord:
    """One tuner iteration as an ``IterationRecord`` (NaN ``g`` where the mode has no constraint)."""
    return msg.IterationRecord(
        iteration=int(step.iteration),
        parameter_names=list(step.parameter_names),
        parameters=to_array(step.rho),
        parameters_next=to_array(step.rho_next),
        cost=float(step.cost),
        cost_e=float(step.cost_e),
        g_db=float(step.g_db),
        g_next_db=float(step.g_next_db),
        gamma=float(step.gamma),
        inner_iterations=int(step.inner_iterations),
        accepted=bool(step.accepted),
        note=step.note,
        experiment_ids=[int(i) for i in step.experiment_ids],
    )


def progress_to_msg(
    campaign_id: str,
    mode: str,
    total: int,
    state: str,
    message: str,
    *,
    step: TuningStep | None = None,
    iteration: int | None = None,
    bag: str = "",
    stamp: Time | None = None,
) -> msg.TuningProgress:
    """A campaign's progress as ``TuningProgress``: ``total`` iterations over every part (a negative one reads 0),
    its ``state`` (running, done, failed, cancelled); after ``step`` its 1-based iteration and record, else
    ``iteration`` (the iterations done) when given."""
    m = msg.TuningProgress(
        campaign_id=campaign_id,
        mode=mode,
        iterations_total=max(int(total), 0),
        state=state,
        message=message,
        bag_path=bag,
    )
    if stamp is not None:
        m.stamp = stamp
    if step is not None:
        m.iteration = step.iteration + 1
        m.record = step_to_record(step)
    elif iteration is not None:
        m.iteration = iteration
    return m


def campaign_info_to_msg(
    campaign_id: str,
    settings: CampaignSettings,
    sources: Mapping[str, str],
    controller: ControllerParams,
    trajectory: JerkProfile,
    *,
    bag: str = "",
    stamp: Time | None = None,
) -> msg.CampaignInfo:
    """A campaign's inputs as ``CampaignInfo``: its settings (``settings_yaml``: the settings, under ``controller``
    what the parameters of ``controller``, the controller it starts from, do not say (eq. (30)'s reading), under
    ``sources`` where each setting came from), the trajectory, the starting controller, the bag's path."""
    m = msg.CampaignInfo(
        campaign_id=campaign_id,
        mode=settings.mode,
        settings_yaml=to_yaml(
            {**campaign_to_dict(settings), "controller": structure_to_dict(controller), "sources": dict(sources)}
        ),
        trajectory_yaml=to_yaml(trajectory_to_dict(trajectory)),
        initial=params_to_msg(controller),
        first_experiment_id=int(settings.first_experiment_id),
        bag_path=bag,
    )
    if stamp is not None:
        m.stamp = stamp
    return m


def result_to_response(resp: Any, result: CampaignResult, names: Sequence[str], final: FloatArray) -> None:
    """Write a campaign's ``result`` into a successful ``Tune`` response: the parameters ``names`` and their
    ``final`` values (shape (len(names),)), the notch gain reading, every iteration's record, the final cost
    ``J_e`` (m^2)."""
    resp.success = True
    resp.parameter_names = list(names)
    resp.final_parameters = to_array(final)
    resp.notch_gain = result.final.notch_gain
    resp.history = [step_to_record(s) for s in result.steps]
    resp.final_cost_e = float(result.final_cost_e)


def record_to_dict(rec: msg.IterationRecord) -> dict[str, Any]:
    """An ``IterationRecord`` as plain data (lists and floats), e.g. for JSON."""
    return {
        "iteration": int(rec.iteration),
        "parameter_names": list(rec.parameter_names),
        "parameters": from_array(rec.parameters).tolist(),
        "parameters_next": from_array(rec.parameters_next).tolist(),
        "cost": float(rec.cost),
        "cost_e": float(rec.cost_e),
        "g_db": float(rec.g_db),
        "g_next_db": float(rec.g_next_db),
        "gamma": float(rec.gamma),
        "inner_iterations": int(rec.inner_iterations),
        "accepted": bool(rec.accepted),
        "note": str(rec.note),
        "experiment_ids": [int(i) for i in rec.experiment_ids],
    }


def tune_response_to_dict(resp: Any) -> dict[str, Any]:
    """A ``Tune`` response as plain data."""
    return {
        "success": bool(resp.success),
        "message": str(resp.message),
        "campaign_id": str(resp.campaign_id),
        "parameter_names": list(resp.parameter_names),
        "final_parameters": from_array(resp.final_parameters).tolist(),
        "notch_gain": str(resp.notch_gain),
        "history": [record_to_dict(r) for r in resp.history],
        "final_cost_e": float(resp.final_cost_e),
        "settings": from_yaml(str(resp.settings_yaml)) if str(resp.settings_yaml) else {},
        "bag_path": str(resp.bag_path),
    }


def rho_history(records: Sequence[msg.IterationRecord]) -> FloatArray:
    """Shape (iterations + 1, m): the start and every update, like :attr:`CampaignResult.rho_history` (over the
    union of the records' parameter names when a campaign had several parts)."""
    if not records:
        return np.zeros((0, 0))
    if any(len(r.parameter_names) != len(r.parameters) for r in records):  # unnamed: one part
        return np.vstack([from_array(records[0].parameters), *[from_array(r.parameters_next) for r in records]])
    steps = [(list(r.parameter_names), from_array(r.parameters), from_array(r.parameters_next)) for r in records]
    return rho_history_of(steps)[1]


def count_published(tally: dict[str, int], topic: str, n: int = 1) -> None:
    """Add ``n`` messages on ``topic`` to ``tally`` (topic -> messages published)."""
    tally[topic] = tally.get(topic, 0) + int(n)


def add_published(tally: dict[str, int], resp: Any) -> dict[str, int]:
    """Add a response's ``published_topics``/``published_counts`` (what the stage published) to ``tally``.

    Returns ``tally``, updated in place. A response whose two arrays differ in length is a bug of its sender.
    """
    if len(resp.published_topics) != len(resp.published_counts):
        raise GraphError(
            f"published_topics ({len(resp.published_topics)}) and published_counts "
            f"({len(resp.published_counts)}) differ in length"
        )
    for topic, n in zip(resp.published_topics, resp.published_counts, strict=True):
        count_published(tally, str(topic), n)
    return tally


def set_published(resp: Any, tally: dict[str, int]) -> None:
    """Write ``tally`` (topic -> messages) into a response's ``published_topics``/``published_counts``."""
    resp.published_topics = list(tally)
    resp.published_counts = [int(n) for n in tally.values()]
