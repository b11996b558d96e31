"""The controller's lockstep answers on an integrator (``u[n] = e[n] + u[n-1]``, worked out by hand): in order, a
repeat answered again without a step, a sample out of order ignored, each experiment started afresh."""

from __future__ import annotations

import numpy as np

from ift_ros.core.emulate.simulate import SosState
from ift_ros.ros.nodes.controller_loop import LoopAnswers

INTEGRATOR = np.array([[1.0, 0.0, 0.0, 1.0, -1.0, 0.0]])
"""One section, b = (1, 0, 0), a = (1, -1, 0): the sum of the errors so far."""


class _Starts:
    def __init__(self) -> None:
        self.count = 0

    def __call__(self) -> SosState:
        self.count += 1
        return SosState(INTEGRATOR)


def test_samples_in_order_are_summed_and_a_repeat_gets_the_same_answer_without_a_step() -> None:
    starts = _Starts()
    loop = LoopAnswers(starts)
    assert loop.key == (-1, -1)
    assert loop.answer(5, 0, 1.0) == 1.0
    assert loop.answer(5, 1, 2.0) == 3.0
    assert loop.answer(5, 1, 2.0) == 3.0  # resent: not 5.0
    assert loop.answer(5, 2, 0.5) == 3.5
    assert loop.key == (5, 2) and starts.count == 1


def test_a_sample_out_of_order_is_ignored_and_a_new_experiment_starts_afresh() -> None:
    starts = _Starts()
    loop = LoopAnswers(starts)
    assert loop.answer(5, 1, 1.0) is None  # no sample 0 yet: no state
    assert starts.count == 0
    assert loop.answer(5, 0, 1.0) == 1.0
    assert loop.answer(5, 2, 1.0) is None  # sample 1 skipped
    assert loop.key == (5, 0)
    assert loop.answer(6, 1, 1.0) is None  # another experiment's next index is not this one's
    assert loop.answer(6, 0, 2.0) == 2.0  # afresh: not 3.0
    assert starts.count == 2
