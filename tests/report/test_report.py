"""Campaign reports: every figure is written and valid, the HTML page is self-contained, and the numbers the
figures show agree with independent computations."""

from __future__ import annotations

import base64
import dataclasses
import re
import struct
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ift_ros.core.declare import SETTING
from ift_ros.core.model.controllers import FEEDFORWARD_NAMES, ControllerParams, realise
from ift_ros.core.scenario import Scenario, load_scenario, parse_scenario
from ift_ros.core.tune.campaign import CampaignLog, CampaignSettings, run_campaign
from ift_ros.errors import InvalidParameterError
from ift_ros.report import CampaignRecord, write_report
from ift_ros.report.figures import (
    FIGURES,
    available_figures,
    cumulative_psd,
    plot_frf,
    plot_sensitivity,
    sensitivity_curves,
)
from ift_ros.report.html import REPORT_FILE
from ift_ros.report.record import parameter_unit

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
DATA_URI = "data:image/png;base64,"

# Paper 2's mass-damper stage, inline so the tests do not depend on which scenarios are shipped.
MASS_DAMPER: dict[str, Any] = {
    "name": "mass_damper_test",
    "ts_s": 1.0e-4,
    "plant": {"type": "mass_damper", "k": 12.0, "m": 5.3, "b": 7.2},
    "disturbance": {"seed": 7, "sensor_noise_rms_m": 1.0e-9},
    "interlocks": {"following_error_limit_m": 1.0e-2},
    "controller": {"lowpass": {"f_hz": 800.0, "zeta": 0.7}, "kp": 8000.0, "fd_hz": 13.0, "fi_hz": 5.0},
    "trajectory": {
        "type": "scan_and_return",
        "scan_velocity_m_s": 0.1,
        "a_max_m_s2": 0.2,
        "j_max_m_s3": 20.0,
        "scan_time_s": 0.3,
    },
    "tuning": {"mode": "feedforward", "iterations": 3},
}
RIPPLE: dict[str, Any] = {
    **MASS_DAMPER,
    "name": "ripple_test",
    "ripple": {"w0_rad_per_m": 209.44, "a": [0.05, 0.02], "b": [0.03, -0.01]},
    "controller": {
        **MASS_DAMPER["controller"],
        "ff_acc": 0.44166666666666665,
        "ff_vel": 0.6,
        "ripple_compensation": {"kc": 0.6, "w0_rad_per_m": 209.44, "a": [0.0, 0.0], "b": [0.0, 0.0]},
    },
    "trajectory": {**MASS_DAMPER["trajectory"], "scan_velocity_m_s": 0.25, "a_max_m_s2": 0.25, "j_max_m_s3": 25.0},
    "tuning": {"mode": "ripple", "iterations": 2, "ripple": {"window": ["scan", "return_scan"]}},
}


def _record(sc: Scenario, settings: CampaignSettings) -> CampaignRecord:
    log = CampaignLog()
    res = run_campaign(sc.rig(), settings, log=log)
    return CampaignRecord.from_campaign(res, log, sc, settings=settings)


@pytest.fixture(scope="module")
def feedback_record() -> CampaignRecord:
    sc = load_scenario("wafer_stage")
    return _record(sc, dataclasses.replace(sc.campaign, iterations=3))


@pytest.fixture(scope="module")
def feedforward_record() -> CampaignRecord:
    sc = parse_scenario(MASS_DAMPER)
    return _record(sc, sc.campaign)


@pytest.fixture(scope="module")
def ripple_record() -> CampaignRecord:
    sc = parse_scenario(RIPPLE)
    return _record(sc, sc.campaign)


@pytest.fixture(scope="module")
def feedback_report(feedback_record: CampaignRecord, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_report(feedback_record, tmp_path_factory.mktemp("feedback"))


@pytest.fixture(scope="module")
def feedforward_report(feedforward_record: CampaignRecord, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_report(feedforward_record, tmp_path_factory.mktemp("feedforward"))


def _png_size(path: Path) -> tuple[int, int]:
    """Width and height from the IHDR chunk; asserts the file is a PNG."""
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE, f"{path.name} is not a PNG"
    assert data[12:16] == b"IHDR"
    width, height = struct.unpack(">II", data[16:24])
    return int(width), int(height)


def _assert_valid_png(path: Path) -> None:
    assert path.is_file(), f"{path.name} missing"
    assert path.stat().st_size > 10_000, f"{path.name} is suspiciously small ({path.stat().st_size} B)"
    w, h = _png_size(path)
    assert w >= 600 and h >= 300, (w, h)


def _assert_self_contained(page: str) -> None:
    for pattern in ('src="http', "src='http", 'href="http', "href='http", "<script", "<link", "@import", "url("):
        assert pattern not in page, f"external reference {pattern!r} in the page"


# -- the record ---------------------------------------------------------------------------------------------
def test_record_from_campaign(feedback_record: CampaignRecord) -> None:
    r = feedback_record
    assert r.mode == "feedback" and r.iterations == 3
    assert r.parameter_names == ("kp", "fd_hz", "fi_hz")
    assert r.frf is not None
    assert len(r.traces) == 9
    assert r.before is not None and r.before.kind == "ift_I" and r.before.experiment_id == r.steps[0].experiment_ids[0]
    assert r.after is not None and r.after.kind == "final"
    hist = r.rho_history
    assert hist.shape == (4, 3)
    np.testing.assert_array_equal(hist[0], r.initial.rho_feedback)
    np.testing.assert_array_equal(hist[-1], r.final.rho_feedback)
    assert r.window == ("acceleration", "scan")
    assert r.cost_history.shape == (4,)


def test_final_cost_recomputed_from_trace_matches_campaign(feedback_record: CampaignRecord) -> None:
    """Without the campaign's number (as from a bag lacking it) the record computes J_e from the final trace."""
    bare = dataclasses.replace(feedback_record, final_cost_e=float("nan"))
    assert bare.final_cost() == pytest.approx(feedback_record.final_cost_e, rel=1e-12)


def test_record_rejects_an_unknown_mode(feedback_record: CampaignRecord) -> None:
    with pytest.raises(InvalidParameterError, match="mode"):
        dataclasses.replace(feedback_record, mode="magic")


def test_record_and_package_import_no_matplotlib_or_ros() -> None:
    code = (
        "import sys, ift_ros.report, ift_ros.report.record\n"
        "bad = [m for m in sys.modules if m.split('.')[0] in ('matplotlib', 'rclpy')]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


# -- the numbers the figures show ---------------------------------------------------------------------------
@pytest.mark.parametrize(("nperseg", "window", "rel"), [(None, "boxcar", 1e-9), (1024, "hann", 0.02)])
def test_cumulative_psd_ends_at_the_variance(nperseg: int | None, window: str, rel: float) -> None:
    rng = np.random.default_rng(3)
    fs, n = 10_000.0, 20_000
    t = np.arange(n) / fs
    x = 3e-9 * rng.standard_normal(n) + 5e-9 * np.sin(2 * np.pi * 230.0 * t) + 2e-9 * np.sin(2 * np.pi * 17.0 * t)
    x += 4e-8  # an offset: the variance, not the mean square
    cp = cumulative_psd(x, fs, nperseg=nperseg, window=window)
    assert cp.f_hz[0] == 0.0 and cp.f_hz[-1] == pytest.approx(fs / 2)
    assert np.all(np.diff(cp.cumulative) >= 0.0)
    assert cp.variance == pytest.approx(float(np.var(x)), rel=max(rel, 1e-12))


def test_sensitivity_curves_equal_an_independent_computation(feedback_record: CampaignRecord) -> None:
    frf = feedback_record.frf
    assert frf is not None
    curves = sensitivity_curves(feedback_record)
    for params, got in ((feedback_record.initial, curves.before_db), (feedback_record.final, curves.after_db)):
        s = 1.0 / (1.0 + realise(params).response(frf.f_hz) * frf.response)
        np.testing.assert_allclose(got, 20.0 * np.log10(np.abs(s)), rtol=0, atol=1e-9)
    np.testing.assert_allclose(curves.sb_db, 9.5)
    assert curves.epsilon_db == feedback_record.epsilon_db
    # the tuner kept g <= epsilon on the FRF, and the figure's curve says the same
    assert np.max(curves.after_db - curves.sb_db) <= curves.epsilon_db + 1e-9


# -- figures and page ---------------------------------------------------------------------------------------
PAPER1_FIGURES = tuple(n for n in FIGURES if n != "controller")
"""A campaign of kp, fd, fi has every figure but the controller's (shown when filters are tuned)."""


def test_feedback_report_has_every_figure(feedback_record: CampaignRecord, feedback_report: Path) -> None:
    assert feedback_report.name == REPORT_FILE
    assert available_figures(feedback_record) == PAPER1_FIGURES
    for name in PAPER1_FIGURES:
        _assert_valid_png(feedback_report.parent / f"{name}.png")


def test_a_filter_campaign_report_shows_the_controller_and_the_eq30_reading(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    sc = load_scenario("wafer_stage_detuned_notch")
    names = ("kp", "fd_hz", "fi_hz", "notch1.fz_hz", "notch1.fp_hz")
    assert sc.campaign.feedback.parameters == names
    rec = _record(sc, dataclasses.replace(sc.campaign, iterations=2))
    assert rec.parameter_names == names and available_figures(rec) == FIGURES
    np.testing.assert_array_equal(rec.rho_initial, [3e6, 50.0, 10.0, 1100.0, 900.0])
    page = write_report(rec, tmp_path_factory.mktemp("filters"))
    _assert_valid_png(page.parent / "controller.png")
    text = page.read_text(encoding="utf-8")
    assert text.count(DATA_URI) == len(FIGURES)
    for needle in ("notch1.fz_hz", "eq. (30) notch gain", "literal", "Controller before and after"):
        assert needle in text
    assert parameter_unit("notch1.fz_hz") == "Hz" and parameter_unit("notch1.zeta_p") == "-"


def test_every_feedforward_gain_is_shown_in_its_declared_unit() -> None:
    """The report's unit of each feedforward gain is its declaration's, powers as superscripts (``N s^3/m``:
    ``N s³/m``)."""
    superscript = str.maketrans("234", "²³⁴")
    declared = {f.name: f.metadata[SETTING].unit for f in dataclasses.fields(ControllerParams) if SETTING in f.metadata}
    for name in FEEDFORWARD_NAMES:
        assert parameter_unit(name) == declared[name].replace("^", "").translate(superscript), name


def test_feedback_html_embeds_every_figure_and_is_self_contained(feedback_report: Path) -> None:
    page = feedback_report.read_text(encoding="utf-8")
    assert page.count(DATA_URI) == len(PAPER1_FIGURES)
    _assert_self_contained(page)
    # each embedded image is exactly the PNG written next to the page
    embedded = re.findall(r'data:image/png;base64,([A-Za-z0-9+/=]+)"', page)
    files = {(feedback_report.parent / f"{n}.png").read_bytes() for n in PAPER1_FIGURES}
    assert {base64.b64decode(b) for b in embedded} == files
    for text in ("feedback", "kp", "N/m", "fd_hz", "Hz", "g (dB)", "wafer_stage"):
        assert text in page


def test_feedforward_report_has_no_frf_figures(feedforward_record: CampaignRecord, feedforward_report: Path) -> None:
    assert feedforward_record.frf is None
    expected = ("parameters", "cost", "error")
    assert available_figures(feedforward_record) == expected
    out = feedforward_report.parent
    for name in expected:
        _assert_valid_png(out / f"{name}.png")
    assert not (out / "sensitivity.png").exists() and not (out / "frf.png").exists()
    page = feedforward_report.read_text(encoding="utf-8")
    assert page.count(DATA_URI) == len(expected)
    _assert_self_contained(page)
    assert "g (dB)" not in page
    assert "ff_acc" in page and "N s²/m" in page


def test_feedforward_cost_falls(feedforward_record: CampaignRecord) -> None:
    costs = feedforward_record.cost_history
    assert costs[-1] < 1e-2 * costs[0]


def test_frf_figures_refuse_a_record_without_frf(feedforward_record: CampaignRecord, tmp_path: Path) -> None:
    for plot in (plot_sensitivity, plot_frf):
        with pytest.raises(InvalidParameterError, match="frf"):
            plot(feedforward_record, tmp_path / "x.png")


def test_ripple_report_lays_out_many_parameters(ripple_record: CampaignRecord, tmp_path: Path) -> None:
    assert len(ripple_record.parameter_names) == 6
    page = write_report(ripple_record, tmp_path)
    w, h = _png_size(tmp_path / "parameters.png")
    assert w > h  # two columns of panels
    assert page.read_text(encoding="utf-8").count(DATA_URI) == 3
