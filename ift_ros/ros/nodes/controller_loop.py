"""The controller's half of lockstep: one filter state per experiment, stepped once per ``/stage/loop_sample``.

:class:`LoopAnswers` is given each sample's experiment id, index and error and answers with the feedback force; a
sample the stage sends again (its answer was missed) gets the same answer without a step, a sample out of order
none. Plain: no rclpy; the node subscribes, publishes and logs.
"""

from __future__ import annotations

from collections.abc import Callable

from ift_ros.core.emulate.simulate import SosState


class LoopAnswers:
    """The feedback force for each lockstep sample, in order.

    Parameters
    ----------
    start : callable
        A fresh filter state of the realisation in force, taken at every experiment's sample 0.

    Attributes
    ----------
    key : tuple of int
        The experiment id and index last answered (``(-1, -1)``: none yet).
    """

    def __init__(self, start: Callable[[], SosState]) -> None:
        self._start = start
        self._state: SosState | None = None
        self.key: tuple[int, int] = (-1, -1)
        self._last = 0.0

    def answer(self, experiment_id: int, index: int, e_m: float) -> float | None:
        """The feedback force for sample ``index`` of ``experiment_id``, error ``e_m`` (m), N; None for a sample out
        of order (neither the next one nor a repeat of the last, nor a sample 0): it is ignored."""
        key = (experiment_id, index)
        if key == self.key:  # the stage resent a sample whose answer it missed: same answer, no step
            u = self._last
        elif index == 0:
            self._state = self._start()
            u = self._state.step(e_m)
        elif self._state is not None and key == (self.key[0], self.key[1] + 1):
            u = self._state.step(e_m)
        else:
            return None
        self.key, self._last = key, u
        return u
