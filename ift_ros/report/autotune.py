"""What an autotune campaign did, as tables and JSON: the resonances found on the measured FRF and the notches
placed, ``max |S|`` on the FRF at each stage against ``S_b``, ``J_e`` at each stage, and the refinement."""

from __future__ import annotations

from typing import Any

import numpy as np

from ift_ros.core.model.controllers import FEEDFORWARD_NAMES, ControllerParams, realise
from ift_ros.core.model.lti import FloatArray
from ift_ros.core.tune.autotune import AutotuneResult
from ift_ros.core.tune.ift import SensitivityBound
from ift_ros.core.tune.tuning import TuningStep


def table_sb_db(bound: SensitivityBound) -> float:
    """``S_b`` as the one number the tables show (dB): the constant bound, or NaN for a curve."""
    return float("nan") if bound.is_curve else bound.constant_db


def _controller(p: ControllerParams) -> dict[str, Any]:
    return {
        "kp": p.kp,
        "fd_hz": p.fd_hz,
        "fi_hz": p.fi_hz,
        "lowpass": {"f_hz": p.lowpass.f_hz, "zeta": p.lowpass.zeta},
        "notches": [{"fz_hz": n.fz_hz, "zeta_z": n.zeta_z, "fp_hz": n.fp_hz, "zeta_p": n.zeta_p} for n in p.notches],
    }


def autotune_dict(res: AutotuneResult, *, sb_db: float) -> dict[str, Any]:
    """The campaign as plain data (JSON-ready)."""
    pl = res.placement
    return {
        "stopped": res.stopped,
        "sb_db": sb_db,
        "rigid_body": None
        if pl is None
        else {"mass_kg": pl.rigid.mass_kg, "band_hz": [pl.rigid.f_lo_hz, pl.rigid.f_hi_hz]},
        "resonances": []
        if pl is None
        else [
            {
                "f_hz": r.f_hz,
                "damping": r.damping,
                "peak_db": r.peak_db,
                "confidence": r.confidence,
                "coherence": r.coherence,
                "trusted": r.trusted,
                "reason": r.reason,
                "notched": i in pl.notched,
                "fitted_through_welch_kernel": r.fit is not None,
            }
            for i, r in enumerate(pl.resonances)
        ],
        "cost_e_m2": {"start": res.cost_e_start, "placed": res.cost_e_placed, "final": res.cost_e_final},
        "max_s_frf_db": res.s_max_db,
        "shaping_filters": 0 if pl is None else len(pl.shaping_filters),
        "controllers": {
            "start": _controller(res.start),
            "placed": _controller(res.placed),
            "final": _controller(res.final),
        },
        "steps": [
            {
                "iteration": s.iteration,
                "cost_e_m2": s.cost_e,
                "trust_radius": s.gamma,
                "accepted": s.accepted,
                "note": s.note,
                "rho": dict(zip(s.parameter_names, s.rho.tolist(), strict=True)),
                "rho_next": dict(zip(s.parameter_names, s.rho_next.tolist(), strict=True)),
                "experiment_ids": list(s.experiment_ids),
            }
            for s in res.steps
        ],
        "applied": len(res.applied),
    }


def _feedforward(step: TuningStep) -> bool:
    """Whether ``step`` is one of the feedforward parts' (it tunes feedforward gains only)."""
    return all(n in FEEDFORWARD_NAMES for n in step.parameter_names)


def autotune_tables(res: AutotuneResult, *, sb_db: float) -> list[tuple[str, list[str], list[list[str]]]]:
    """``(title, head, rows)`` of each table of the campaign."""
    out: list[tuple[str, list[str], list[list[str]]]] = []
    pl = res.placement
    if pl is not None:
        rows = [
            [f"{r.f_hz:.1f}", f"{r.damping:.4f}", f"{r.peak_db:.1f}", f"{r.confidence:.0f}", f"{r.coherence:.2f}",
             "fitted" if r.fit is not None else "points",
             "notch" if i in pl.notched else ("trusted" if r.trusted else "refused")]
            for i, r in enumerate(pl.resonances)
            if r.trusted
        ]  # fmt: skip
        refused = sum(1 for r in pl.resonances if not r.trusted)
        title = (
            f"resonances on the measured FRF (rigid body {pl.rigid.mass_kg:.3g} kg; {refused} peaks refused as noise)"
        )
        head = ["f [Hz]", "damping", "peak [dB]", "confidence", "coherence", "read from", "placed"]
        out.append((title, head, rows))
    stages = [("start", res.start, res.cost_e_start), ("placed", res.placed, res.cost_e_placed)]
    stages.append(("final", res.final, res.cost_e_final))
    rows = []
    n_shaping = len(res.placement.shaping_filters) if res.placement is not None else 0
    for name, p, j in stages:
        s = res.s_max_db.get(name, float("nan"))
        first = len(p.notches) - (n_shaping if name != "start" else 0)  # the placed set's last: shaping filters
        notches = (
            ", ".join(
                f"{n.fz_hz:.0f}/{n.fp_hz:.0f} Hz" + (" (shaping)" if i >= first else "")
                for i, n in enumerate(p.notches)
            )
            or "-"
        )
        rows.append([name, f"{p.kp:.4g}", f"{p.fd_hz:.2f}", f"{p.fi_hz:.2f}", f"{p.lowpass.f_hz:.0f}", notches,
                     f"{s:.2f}", f"{j:.3g}"])  # fmt: skip
    out.append((f"controllers (S_b = {sb_db:g} dB)", ["", "kp [N/m]", "fd [Hz]", "fi [Hz]", "lp [Hz]", "notches fz/fp",
                "max|S| FRF [dB]", "J_e [m^2]"], rows))  # fmt: skip
    # a feedforward step has no trust radius (its gamma is paper 2's step size)
    rows = [[str(s.iteration), f"{s.cost_e:.3g}", "-" if _feedforward(s) else f"{s.gamma:.3g}",
             "yes" if s.accepted else "no", s.note] for s in res.steps]  # fmt: skip
    out.append(("feedforward and refinement", ["it", "J_e [m^2]", "trust radius", "step applied", "decision"], rows))
    return out


def autotune_curves(res: AutotuneResult) -> dict[str, FloatArray]:
    """What the autotune figure draws, on the measured FRF's frequencies (Hz): ``|P|`` (dB re 1 m/N), the rigid-body
    line, the coherence, and ``|S|`` (dB) of the start, the placed and the final controller. Empty without an FRF."""
    if res.frf is None:
        return {}
    f = res.frf.f_hz
    out = {"f_hz": f, "p_db": res.frf.magnitude_db, "coherence": res.frf.coherence}
    if res.placement is not None:
        out["rigid_db"] = np.asarray(20.0 * np.log10(res.placement.rigid.magnitude(f)))
    for name, p in (("start", res.start), ("placed", res.placed), ("final", res.final)):
        c = realise(p).response(f)
        out[f"s_{name}_db"] = np.asarray(-20.0 * np.log10(np.abs(1.0 + c * res.frf.response)))
    return out
