"""A recorded campaign, read back from its bag: what was asked (``/tuner/campaign``), what was measured (traces,
FRF), what the tuner decided (``/tuner/progress``) and what it applied (``/controller/realisation``); and the audit
that re-runs every decision from it.

Messages are decoded with the installed ``ift_ros_msgs`` types (no graph needs to run).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from ift_ros_msgs import msg
from rclpy.serialization import deserialize_message

from ift_ros.bag.reader import BagScan, scan_bag
from ift_ros.core.emulate.trace import Trace
from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.model.controllers import ControllerParams
from ift_ros.core.model.trajectories import JerkProfile
from ift_ros.core.recorded import RecordedRig
from ift_ros.core.records import campaign_from_dict, from_yaml, structure_notch_gain, trajectory_from_dict
from ift_ros.core.study.crosscheck import OPTIMISED_REL_TOLERANCE, REL_TOLERANCE, Agreement, compare
from ift_ros.core.tune.autotune import AUTOTUNE_MODE, AutotuneResult
from ift_ros.core.tune.campaign import COMBINED_MODE, MAX_ITERATIONS, CampaignLog, CampaignSettings, run_campaign
from ift_ros.core.tune.modes import CampaignMode
from ift_ros.core.tune.tuning import CampaignResult
from ift_ros.errors import BagError
from ift_ros.ros import convert, params
from ift_ros.ros.names import namespace_of, qualified

CAMPAIGN_TOPIC = "/tuner/campaign"
PROGRESS_TOPIC = "/tuner/progress"
TRACE_TOPIC = "/stage/trace"
FRF_TOPIC = "/orchestrator/frf"
REALISATION_TOPIC = "/controller/realisation"
"""The topics a campaign is read from, in a graph without a namespace; a namespaced graph's are under it
(``/x/tuner/campaign``; :func:`bag_namespace`)."""
FINAL_STATES = ("done", "failed", "cancelled")
"""How a campaign's last ``/tuner/progress`` message says it ended."""


@dataclass(frozen=True)
class RecordedCampaign:
    """Everything a bag says about one campaign."""

    path: Path
    campaign_id: str
    settings: CampaignSettings
    trajectory: JerkProfile
    initial: ControllerParams
    frf: FrequencyResponse | None
    traces: dict[int, Trace]
    records: list[Any]
    """The ``IterationRecord`` of every ``running`` progress message, in order."""
    final_state: str
    final_message: str
    scan: BagScan
    applied: list[ControllerParams] | None = None
    """Every controller the campaign applied, in order (each new version ``/controller/realisation`` showed after
    the campaign's initial set); None when the bag has no realisations."""

    @property
    def recorded_rho(self) -> np.ndarray:
        """Shape (iterations + 1, m): the start and every recorded update."""
        if not self.records:
            return np.zeros((0, 0))
        return convert.rho_history(self.records)

    @property
    def campaign_traces(self) -> list[Trace]:
        """The campaign's own experiments (ids from its first one), in id order."""
        first = self.settings.first_experiment_id
        return [self.traces[i] for i in sorted(self.traces) if i >= first]


def _decode(scan: BagScan, topic: str, cls: Any) -> list[Any]:
    return [deserialize_message(m.data, cls) for m in scan.on(topic)]


def bag_namespace(scan: BagScan) -> str:
    """The namespace of the graph whose campaign the bag holds (``"/"``: none), from where its campaign record
    (``tuner/campaign``) is; ``"/"`` when there is none (the caller says it is not a campaign bag).

    Raises
    ------
    BagError
        If the bag holds the campaign records of several namespaces (a recorder without a namespace records
        every graph of its domain): which campaign is meant is not known.
    """
    found = sorted({ns for t in scan.topics if (ns := namespace_of(t)) and t == qualified(ns, CAMPAIGN_TOPIC)})
    if len(found) > 1:
        raise BagError(f"{scan.path}: campaign records of several graphs ({', '.join(found)}): which one is not known")
    return found[0] if found else "/"


def load_campaign(bag: Path) -> RecordedCampaign:
    """Read a campaign bag.

    Raises
    ------
    BagError
        If the bag lacks the campaign record (``/tuner/campaign``), i.e. it is not a campaign bag.
    """
    scan = scan_bag(bag)
    ns = bag_namespace(scan)
    infos = _decode(scan, qualified(ns, CAMPAIGN_TOPIC), msg.CampaignInfo)
    if not infos:
        raise BagError(f"{bag}: no {CAMPAIGN_TOPIC} message: not a campaign bag (topics: {sorted(scan.topics)})")
    info = infos[-1]  # a latched record of an earlier campaign may precede this one's
    record = from_yaml(info.settings_yaml)
    settings = campaign_from_dict(record)
    trajectory = trajectory_from_dict(from_yaml(info.trajectory_yaml))
    traces = {}
    for m in _decode(scan, qualified(ns, TRACE_TOPIC), msg.Trace):
        tr = convert.trace_from_msg(m)
        traces[tr.experiment_id] = tr
    ts = next(iter(traces.values())).ts_s if traces else 1e-4
    initial = convert.params_from_msg(info.initial, ts_s=ts, notch_gain=structure_notch_gain(record))
    frfs = _decode(scan, qualified(ns, FRF_TOPIC), msg.Frf)
    frf = convert.frf_from_msg(frfs[-1]) if frfs else None
    progress = [
        p for p in _decode(scan, qualified(ns, PROGRESS_TOPIC), msg.TuningProgress) if p.campaign_id == info.campaign_id
    ]
    records = [p.record for p in progress if p.state == "running"]
    final = next((p for p in reversed(progress) if p.state in FINAL_STATES), None)
    realisations = _decode(scan, qualified(ns, REALISATION_TOPIC), msg.ControllerRealisation)
    return RecordedCampaign(
        path=Path(bag),
        campaign_id=str(info.campaign_id),
        settings=settings,
        trajectory=trajectory,
        initial=initial,
        frf=frf,
        traces=traces,
        records=records,
        final_state=str(final.state) if final is not None else "unfinished",
        final_message=str(final.message) if final is not None else "",
        scan=scan,
        applied=applied_after(realisations, initial),
    )


def applied_after(realisations: list[Any], initial: ControllerParams) -> list[ControllerParams] | None:
    """The controllers applied after ``initial``: from the first realisation that shows ``initial``, each newer
    version once, in order (a restarted controller repeats its version; a bag's first realisation is the one in
    force when it opened, latched). None when no realisation shows ``initial`` (nothing to audit against)."""
    shown = (i for i, m in enumerate(realisations) if convert.realised_params_from_msg(m) == initial)
    start = next(shown, None)
    if start is None:
        return None
    out, version = [], int(realisations[start].version)
    for m in realisations[start + 1 :]:
        if int(m.version) > version:
            version = int(m.version)
            out.append(convert.realised_params_from_msg(m))
    return out


def controller_rows(applied: list[ControllerParams]) -> tuple[list[tuple[Any, ...]], np.ndarray]:
    """The structure of each controller (notches, low-pass, ripple: decisions) and its numbers, one row each."""
    structure = [(len(p.notches), p.lowpass is not None, p.ripple is not None) for p in applied]
    rows = []
    for p in applied:
        row: list[float] = []
        for v in params.values_of(p).values():
            if isinstance(v, list | tuple):
                row.extend(float(x) for x in v)
            elif not isinstance(v, bool | str):
                row.append(float(v))
        rows.append(row)
    if len(set(structure)) > 1:  # rows of several lengths: the structures (compared first) tell them apart
        return structure, np.zeros((len(applied), 0))
    return structure, np.asarray(rows, dtype=float).reshape(len(applied), -1)


@dataclass(frozen=True)
class RetuneReport:
    """Outcome of :func:`retune`: the recomputed sequence judged against the recorded one by the rule of
    :func:`ift_ros.core.study.crosscheck.compare` (bit for bit, within its tolerance, or diverged)."""

    campaign_id: str
    iterations: int
    recomputed_rho: np.ndarray
    recorded_rho: np.ndarray
    agreement: Agreement
    result: CampaignResult
    account: AutotuneResult | None = None
    """An autotune campaign's whole account, recomputed (the placement, ``|S|`` and ``J_e`` at each stage)."""

    @property
    def exact(self) -> bool:
        """Whether the recomputed sequence is the recorded one bit for bit."""
        return self.agreement.verdict == "bit for bit"

    @property
    def reproduces(self) -> bool:
        """Whether the bag's decisions are reproduced (bit for bit or within the tolerance)."""
        return self.agreement.ok

    @property
    def max_rel_difference(self) -> float:
        return self.agreement.max_rel_difference

    def summary(self) -> str:
        a = self.agreement
        verdict = (
            f"reproduces the recorded parameter sequence {a.describe()}"
            if a.ok
            else f"does NOT reproduce the recorded sequence: {a.describe()}"
        )
        return f"{self.campaign_id}: {self.iterations} iterations re-computed from the bag alone; {verdict}"


def retune(bag: Path) -> RetuneReport:
    """Re-run every tuner update from the bag's experiments and FRF (no graph) and compare with the record."""
    return retune_campaign(load_campaign(bag))


def retune_campaign(rc: RecordedCampaign) -> RetuneReport:
    """:func:`retune` of a campaign already read from its bag."""
    done: list[object] = []
    should_stop = None
    # a combined campaign's records span its parts, an autotune campaign may end early: their settings say it
    whole = rc.settings.mode in (COMBINED_MODE, AUTOTUNE_MODE)
    iterations = rc.settings.iterations if whole else max(len(rc.records), 1)
    if rc.final_state == "cancelled":  # it ran its recorded iterations and no final experiment: stop there too
        should_stop, iterations = (lambda: len(done) >= len(rc.records)), min(len(rc.records) + 1, MAX_ITERATIONS)
    settings = dataclasses.replace(rc.settings, iterations=iterations)
    ex = RecordedRig(rc.trajectory, rc.initial, rc.traces, rc.frf)
    log = CampaignLog()
    result = run_campaign(ex, settings, on_step=done.append, should_stop=should_stop, log=log)
    mine = result.rho_history
    decisions = (
        [(bool(s.accepted), int(s.inner_iterations)) for s in result.steps],
        [(bool(r.accepted), int(r.inner_iterations)) for r in rc.records],
    )
    # autotune's decisions are an optimiser's: the tolerance of its argument (see OPTIMISED_REL_TOLERANCE)
    tolerance = OPTIMISED_REL_TOLERANCE if rc.settings.mode == AUTOTUNE_MODE else REL_TOLERANCE
    agreement = compare(mine, rc.recorded_rho, decisions=decisions, rel_tolerance=tolerance)
    if agreement.ok and rc.applied is not None:  # and every controller applied, the placement's included
        (s_mine, v_mine), (s_rec, v_rec) = controller_rows(ex.applied), controller_rows(rc.applied)
        sets = compare(v_mine, v_rec, decisions=(s_mine, s_rec), rel_tolerance=agreement.rel_tolerance)
        if not sets.ok:
            agreement = dataclasses.replace(sets, reason=f"the controllers applied: {sets.reason}")
        elif sets.max_rel_difference > agreement.max_rel_difference:
            agreement = sets
    return RetuneReport(rc.campaign_id, len(result.steps), mine, rc.recorded_rho, agreement, result, log.autotune)


def campaign_record(bag: Path | RecordedCampaign) -> Any:
    """The report's :class:`~ift_ros.report.record.CampaignRecord` of a bag, or of a campaign already read from it
    (steps re-computed exactly)."""
    from ift_ros.report.record import CampaignRecord

    rc = bag if isinstance(bag, RecordedCampaign) else load_campaign(bag)
    rt = retune_campaign(rc)
    traces = rc.campaign_traces
    final = next((t for t in reversed(traces) if t.kind == "final"), None)
    s = rc.settings
    windows = {
        "feedback": s.feedback.window,
        "feedforward": s.feedforward.window,
        "ripple": s.ripple.window,
        COMBINED_MODE: s.feedback.window,
        AUTOTUNE_MODE: s.feedback.window,
    }
    return CampaignRecord(
        mode=s.mode,
        parameter_names=rt.result.parameter_names,
        steps=rt.result.steps,
        initial=rc.initial,
        final=rt.result.final,
        frf=rc.frf if s.mode in (CampaignMode.FEEDBACK, CampaignMode.AUTOTUNE) else None,
        traces=tuple(t for t in traces if t.kind not in ("final", "frf")),
        final_trace=final,
        trajectory=rc.trajectory,
        window=tuple(windows[s.mode]),
        sb_db_curve=s.feedback.bound,
        epsilon_db=s.feedback.epsilon_db,
        title=f"{rc.campaign_id}: {s.mode} tuning",
        source=str(rc.path),
        final_cost_e=rt.result.final_cost_e,
        stopped=rt.result.stopped,
    )
