#!/usr/bin/env python3
"""The FRF experiment's output noise, read by the local polynomial method, against the disturbance alone.

For a scenario (default ``modal_stage_low_mode``): its FRF experiment under the start's controller, with the
stage's disturbance, and again with the disturbance switched off (what is left is estimation error: leakage and
transient); and the same record with the excitation switched off (the disturbance alone, read by Welch: the truth
the estimate aims at). Each is reported as the output-referred RMS (``Phi / |S_0|^2`` integrated) in bands, for the
local polynomial method (:func:`~ift_ros.core.identify.output_noise.estimate_output_noise`) and for the Welch
residual ``S_yy - |S_dy|^2 / S_dd``.

Writes ``docs/bench/output_noise.json`` (``--out`` to change it).

Usage: ``.venv/bin/python benchmarks/output_noise_bench.py [--scenario NAME] [--out FILE]``
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import scipy.signal as sig

from ift_ros.core.emulate.rig import FRF_SETTLE_S, plan_frf
from ift_ros.core.emulate.testbed import SimulatedTestbed
from ift_ros.core.identify.output_noise import estimate_output_noise
from ift_ros.core.model.controllers import realise
from ift_ros.core.model.disturbances import DisturbanceModel
from ift_ros.core.scenario import load_scenario

BANDS_HZ = ((0.0, 30.0), (30.0, 140.0), (140.0, 320.0), (320.0, 1000.0), (1000.0, 5000.0))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="modal_stage_low_mode")
    ap.add_argument("--out", default="docs/bench/output_noise.json")
    a = ap.parse_args()
    sc = load_scenario(a.scenario)
    rig = sc.rig()
    plan = plan_frf(rig.frf_settings, experiment_id=1, ts_s=sc.stage.ts_s)
    d = plan.excitation()
    start = sc.controller
    ts = sc.stage.ts_s
    k0 = round(FRF_SETTLE_S / ts)
    nper = round(1.0 / (plan.resolution_hz * ts))

    def output(stage: object, excitation: np.ndarray) -> np.ndarray:
        tb = SimulatedTestbed(stage, sc.trajectory, start)  # type: ignore[arg-type]
        tr = tb.run(experiment_id=1, kind="frf", u_aux_m=excitation, duration_s=plan.duration_s, reference=False)
        return np.asarray(tr.y_m[k0:])

    frf = rig.identify_frf(experiment_id=1)
    f = frf.f_hz
    s0 = 1.0 / (1.0 + realise(start).response(f) * frf.response)
    df = float(f[1] - f[0])

    def bands(psd: np.ndarray) -> list[float]:
        out = psd / np.abs(s0) ** 2
        return [math.sqrt(max(float(np.sum(out[(f >= lo) & (f < hi)])) * df, 0.0)) * 1e9 for lo, hi in BANDS_HZ]

    def welch_residual(y: np.ndarray) -> np.ndarray:
        dd = d[k0:]
        fw, pdd = sig.welch(dd, fs=1 / ts, nperseg=nper)
        _, pyy = sig.welch(y, fs=1 / ts, nperseg=nper)
        _, pdy = sig.csd(dd, y, fs=1 / ts, nperseg=nper)
        return np.asarray((pyy - np.abs(pdy) ** 2 / pdd)[np.isin(fw, f)])

    quiet = replace(sc.stage, disturbance=DisturbanceModel())
    y_full, y_quiet = output(sc.stage, d), output(quiet, d)
    y_alone = output(sc.stage, np.zeros_like(d))
    fw, p_alone = sig.welch(y_alone, fs=1 / ts, nperseg=nper)
    result = {
        "scenario": a.scenario,
        "bands_hz": BANDS_HZ,
        "unit": "nm RMS at the output, Phi / |S_0|^2 integrated over each band of the FRF's points",
        "disturbance_alone_welch": bands(p_alone[np.isin(fw, f)]),
        "lpm_with_disturbance": bands(estimate_output_noise(d[k0:], y_full, ts_s=ts, f_hz=f).psd_m2_hz),
        "lpm_disturbance_off": bands(estimate_output_noise(d[k0:], y_quiet, ts_s=ts, f_hz=f).psd_m2_hz),
        "welch_residual_with_disturbance": bands(welch_residual(y_full)),
        "welch_residual_disturbance_off": bands(welch_residual(y_quiet)),
    }
    Path(a.out).write_text(json.dumps(result, indent=1) + "\n")
    for k, v in result.items():
        if isinstance(v, list) and k != "bands_hz":
            print(f"{k:34s}", " ".join(f"{x:8.3f}" for x in v))


if __name__ == "__main__":
    main()
