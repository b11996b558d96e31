"""What the tuner publishes of a campaign: ``~/progress`` after every iteration and at the end, ``~/campaign`` (its
inputs, latched) once it starts, and on ``~/sensitivity`` the |S| of each set it judged that is new to the loop.

:class:`CampaignFeed` builds each message through :mod:`ift_ros.ros.convert`, publishes it and counts it for the
campaign's bag (the recorder waits for every message counted before it closes the bag). :class:`JudgedSets`
decides which set ``~/sensitivity`` shows. Neither imports rclpy: the node gives the publishers, its clock and the
counter, and a test drives them with stand-ins.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol

from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.model.controllers import ControllerParams
from ift_ros.core.model.trajectories import JerkProfile
from ift_ros.core.tune.campaign import CampaignLog, CampaignSettings
from ift_ros.core.tune.ift import SensitivityBound, sensitivity_db
from ift_ros.core.tune.safety import feedback_part
from ift_ros.core.tune.tuning import TuningStep
from ift_ros.ros import convert


class _Publisher(Protocol):
    @property
    def topic_name(self) -> str: ...

    def publish(self, msg: Any) -> None: ...


@dataclass
class JudgedSets:
    """What ``~/sensitivity`` has shown of a campaign: the FRF the rig held before it (a set is shown on the
    campaign's own), the refused candidates shown, the loop last shown as applied."""

    frf_before: FrequencyResponse | None
    loop: ControllerParams | None
    refused: int = 0

    def new_set(
        self, step: TuningStep, log: CampaignLog, frf: FrequencyResponse | None, in_force: ControllerParams | None
    ) -> tuple[ControllerParams, bool, str] | None:
        """The set ``step`` ended with, if it is new to the loop: the candidate the gate refused last (with the
        step's note), or the set in force (``in_force``) when the step was accepted and changed the feedback;
        ``(set, applied, verdict)``, or None. Nothing before the campaign measured its own ``frf``."""
        if frf is None or frf is self.frf_before:
            return None
        if len(log.refused) > self.refused:
            self.refused = len(log.refused)
            return log.refused[-1], False, step.note
        if not step.accepted or in_force is None:
            return None
        if self.loop is not None and feedback_part(in_force) == feedback_part(self.loop):
            return None
        self.loop = in_force
        return in_force, True, ""


class CampaignFeed:
    """The tuner's three campaign topics.

    Parameters
    ----------
    progress, info, sensitivity : publisher
        ``~/progress`` (``TuningProgress``), ``~/campaign`` (``CampaignInfo``), ``~/sensitivity``
        (``SensitivityCheck``): ``publish`` and ``topic_name``.
    stamp : callable
        The node clock's time now, as a ``builtin_interfaces/Time``.
    count : callable
        Counts one message on a topic for the campaign's bag.

    Attributes
    ----------
    feedback : callable or None
        Gets every ``running`` progress message (the action goal's feedback, while one runs).
    """

    def __init__(
        self,
        *,
        progress: _Publisher,
        info: _Publisher,
        sensitivity: _Publisher,
        stamp: Callable[[], Any],
        count: Callable[[str], None],
    ) -> None:
        self._progress, self._info, self._sensitivity = progress, info, sensitivity
        self._stamp, self._count = stamp, count
        self.feedback: Callable[[Any], None] | None = None

    def _send(self, publisher: _Publisher, m: Any) -> None:
        publisher.publish(m)
        self._count(publisher.topic_name)

    def progress(
        self,
        campaign_id: str,
        mode: str,
        total: int,
        step: TuningStep | None,
        state: str,
        message: str,
        *,
        iteration: int | None = None,
        bag: str = "",
    ) -> None:
        """Publish the campaign's progress (see :func:`~ift_ros.ros.convert.progress_to_msg`); a ``running`` one
        goes to :attr:`feedback` as well."""
        m = convert.progress_to_msg(
            campaign_id, mode, total, state, message, step=step, iteration=iteration, bag=bag, stamp=self._stamp()
        )
        self._send(self._progress, m)
        if self.feedback is not None and state == "running":
            self.feedback(m)

    def info(
        self,
        campaign_id: str,
        settings: CampaignSettings,
        sources: Mapping[str, str],
        controller: ControllerParams,
        trajectory: JerkProfile,
        bag: str,
    ) -> None:
        """Publish the campaign's inputs (see :func:`~ift_ros.ros.convert.campaign_info_to_msg`)."""
        m = convert.campaign_info_to_msg(
            campaign_id, settings, sources, controller, trajectory, bag=bag, stamp=self._stamp()
        )
        self._send(self._info, m)

    def sensitivity(
        self,
        campaign_id: str,
        step: TuningStep,
        judged: tuple[ControllerParams, bool, str],
        frf: FrequencyResponse,
        bound: SensitivityBound,
    ) -> None:
        """Publish the |S| on ``frf`` of the set ``judged`` (:meth:`JudgedSets.new_set`) after ``step``, against
        ``bound``."""
        controller, applied, verdict = judged
        m = convert.sensitivity_check_to_msg(
            campaign_id,
            step.iteration + 1,
            frf.f_hz,
            sensitivity_db(controller, frf),
            bound.at(frf.f_hz),
            applied=applied,
            verdict=verdict,
            stamp=self._stamp(),
        )
        self._send(self._sensitivity, m)
