"""ift_ros.ros.convert: every core object survives a message, and a serialisation, exactly."""

from __future__ import annotations

import array
import dataclasses

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from ift_ros.core.emulate.trace import TRACE_SIGNALS
from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.identify.output_noise import OutputNoise
from ift_ros.core.model.controllers import Notch, RippleCompensation, realise
from ift_ros.core.scenario import load_scenario
from ift_ros.core.tune.tuning import TuningStep
from ift_ros.errors import FrfError
from ift_ros.ros import convert
from ift_ros.ros.errors import GraphError

pytestmark = pytest.mark.ros


def _wire(m):  # type: ignore[no-untyped-def]
    """The message as a subscriber receives it."""
    return deserialize_message(serialize_message(m), type(m))


@pytest.fixture(scope="module")
def scenario():  # type: ignore[no-untyped-def]
    return load_scenario("wafer_stage")


def test_trace_round_trip(scenario) -> None:  # type: ignore[no-untyped-def]
    tb = scenario.testbed()
    tr = tb.run(experiment_id=5, kind="ift_II", u_aux_m=None, duration_s=0.05)
    tr = dataclasses.replace(tr, controller_version=7)
    m = _wire(convert.trace_to_msg(tr))
    assert isinstance(m.y_m, array.array)
    back = convert.trace_from_msg(m)
    assert back.equals(tr, rtol=0.0)
    for name in TRACE_SIGNALS:
        np.testing.assert_array_equal(getattr(back, name), getattr(tr, name))
    assert (back.experiment_id, back.kind, back.controller_version, back.status, back.ts_s) == (
        5,
        "ift_II",
        7,
        "ok",
        tr.ts_s,
    )


def test_a_partial_trace_carries_its_signals_exactly_and_nan_for_the_rest(scenario) -> None:  # type: ignore[no-untyped-def]
    tr = scenario.testbed().run(experiment_id=6, kind="ift_I", duration_s=0.05)
    names = ("t_s", "e_m", "y_m")
    m = _wire(convert.trace_to_msg(tr, signals=names))
    assert len(m.r_m) == 0 and len(m.u_fb_n) == 0  # what is not asked for does not cross the graph
    back = convert.partial_trace_from_msg(m, names)
    for name in TRACE_SIGNALS:
        got = getattr(back, name)
        if name in names:
            np.testing.assert_array_equal(got, getattr(tr, name))
        else:
            assert got.shape == tr.t_s.shape and np.all(np.isnan(got)), name
    assert (back.experiment_id, back.kind, back.status) == (6, "ift_I", "ok")
    with pytest.raises(GraphError, match="missing"):
        convert.partial_trace_from_msg(m, ("t_s", "r_m"))


def test_trace_with_unequal_signals_is_refused(scenario) -> None:  # type: ignore[no-untyped-def]
    m = convert.trace_to_msg(scenario.testbed().run(experiment_id=1, duration_s=0.01))
    m.y_m = convert.to_array(np.zeros(3))
    with pytest.raises(GraphError, match="different lengths"):
        convert.trace_from_msg(m)


def test_frf_round_trip() -> None:
    f = np.linspace(2.0, 4500.0, 100)
    h = (1.0 + 2j) / (1j * f) ** 2
    frf = FrequencyResponse(f, h, np.linspace(0.5, 1.0, 100), experiment_id=3)
    back = convert.frf_from_msg(_wire(convert.frf_to_msg(frf)))
    np.testing.assert_array_equal(back.f_hz, f)
    np.testing.assert_array_equal(back.response, h)
    np.testing.assert_array_equal(back.coherence, frf.coherence)
    assert (back.method, back.quantity, back.experiment_id) == (frf.method, frf.quantity, 3)
    assert back.noise is None


def test_an_frfs_output_noise_travels_with_it_and_a_bad_one_is_refused() -> None:
    f = np.linspace(2.0, 4500.0, 100)
    noise = OutputNoise(np.linspace(0.5, 4500.0, 120), np.linspace(1e-22, 1e-20, 120))
    frf = FrequencyResponse(f, np.asarray(1.0 / (1j * f) ** 2, dtype=complex), np.ones(100), noise=noise)
    back = convert.frf_from_msg(_wire(convert.frf_to_msg(frf)))
    assert back.noise is not None
    np.testing.assert_array_equal(back.noise.f_hz, noise.f_hz)
    np.testing.assert_array_equal(back.noise.psd_m2_hz, noise.psd_m2_hz)
    m = convert.frf_to_msg(frf)
    m.noise_psd = convert.to_array(np.ones(3))
    with pytest.raises(FrfError, match="one non-zero length"):
        convert.frf_from_msg(m)


@pytest.mark.parametrize("variant", ["scenario", "notches+ripple"])
def test_params_and_realisation_round_trip(scenario, variant: str) -> None:  # type: ignore[no-untyped-def]
    p = scenario.controller
    if variant != "scenario":
        p = dataclasses.replace(
            p,
            notches=(Notch(1100.0, 0.12, 900.0, 0.2), Notch(430.0, 0.01, 430.0, 0.03)),
            ff_vel=1.5,
            ff_snap=-2.5e-7,
            ff_jerk=1.75e-3,
            ripple=RippleCompensation(kc=2.0, w0_rad_per_m=196.35, a=(0.01, 0.003), b=(0.005, 0.001), gamma0=0.1),
        )
    assert convert.params_from_msg(_wire(convert.params_to_msg(p)), ts_s=p.ts_s) == p
    real = realise(p)
    m = _wire(convert.realisation_to_msg(real, version=42))
    assert m.version == 42 and m.n_sections == real.sos.shape[0]
    back = convert.realisation_from_msg(m)
    np.testing.assert_array_equal(back.sos, real.sos)
    assert back.params == p and back.discretisation == real.discretisation


def test_step_to_record() -> None:
    step = TuningStep(
        iteration=2,
        parameter_names=("kp", "fd_hz", "fi_hz"),
        rho=np.array([1e7, 90.0, 40.0]),
        rho_next=np.array([1.1e7, 95.0, 41.0]),
        cost=2e-18,
        cost_e=1.5e-18,
        gradient=np.zeros(3),
        hessian=np.eye(3),
        g_db=-0.4,
        g_next_db=0.2,
        gamma=0.5,
        inner_iterations=3,
        accepted=True,
        note="constraint met",
        experiment_ids=(8, 9, 10),
    )
    d = convert.record_to_dict(_wire(convert.step_to_record(step)))
    assert d["parameters"] == step.rho.tolist() and d["parameters_next"] == step.rho_next.tolist()
    assert (d["cost"], d["cost_e"], d["g_db"], d["g_next_db"], d["gamma"]) == (2e-18, 1.5e-18, -0.4, 0.2, 0.5)
    assert (d["iteration"], d["inner_iterations"], d["accepted"], d["experiment_ids"]) == (2, 3, True, [8, 9, 10])
    nan = convert.step_to_record(dataclasses.replace(step, g_db=float("nan")))
    assert np.isnan(_wire(nan).g_db)


def test_a_set_names_only_what_changes_and_builds_the_same_controller() -> None:
    from ift_ros.ros import params

    p = load_scenario("wafer_stage").controller
    q = p.with_feedback([1.1 * p.kp, p.fd_hz, 0.9 * p.fi_hz])
    changed = params.changed_values(q, p)
    assert set(changed) == {"kp", "fi_hz"} and changed["kp"] == q.kp
    # the controller builds the candidate from its current values plus the changes: the same parameters
    built = params.params_from_values({**params.values_of(p), **changed}, ts_s=p.ts_s, notch_gain=p.notch_gain)
    assert built == q
    assert params.changed_values(q, None) == params.values_of(q)  # nothing known in force: every value
    assert params.changed_values(p, p) == params.values_of(p)  # nothing differs: a set still names them


def test_a_realisation_is_recognised_as_the_parameters_sent() -> None:
    p = load_scenario("wafer_stage").controller
    m = convert.realisation_to_msg(realise(p), version=3)
    assert m.params == convert.params_to_msg(p) and convert.realises(m, p)
    other = p.with_feedback([1.1 * p.kp, p.fd_hz, p.fi_hz])
    assert m.params != convert.params_to_msg(other)
    assert not convert.realises(m, dataclasses.replace(p, ts_s=2 * p.ts_s))


@pytest.mark.parametrize("name", ["mass_damper_ripple", "modal_stage_low_mode", "wafer_stage"])
def test_a_reference_round_trips_through_its_message(name: str) -> None:
    spec = load_scenario(name).reference
    m = deserialize_message(serialize_message(convert.reference_to_msg(spec)), type(convert.reference_to_msg(spec)))
    assert convert.reference_from_msg(m) == spec
    assert convert.reference_from_msg(convert.reference_to_msg(None)) is None


@pytest.mark.parametrize(("index", "value"), [(3, 2.0), (0, float("nan")), (5, float("inf"))])
def test_a_realisation_with_a0_not_1_or_a_non_finite_coefficient_is_refused(index: int, value: float) -> None:
    m = convert.realisation_to_msg(realise(load_scenario("mass_damper_quick").controller), version=3)
    sos = list(m.sos)
    sos[index] = value
    m.sos = sos
    with pytest.raises(GraphError, match="finite with a0 = 1"):
        convert.realisation_from_msg(m)
