"""The record of one experiment, as a testbed returns it."""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from ift_ros.core.model.lti import FloatArray

TRACE_SIGNALS = ("t_s", "r_m", "y_m", "e_m", "u_aux_m", "u_fb_n", "u_ff_n", "force_n", "v_m", "noise_m")


@dataclass(frozen=True)
class Trace:
    """One experiment, every signal sampled at ``ts_s``; each array has shape (N,).

    Attributes
    ----------
    t_s : time in s.
    r_m : reference position (m).
    y_m : measured position (m) = plant output + output disturbance + sensor noise.
    e_m : servo error ``r - u_aux - y`` (m), what the controller sees.
    u_aux_m : auxiliary input (m), IFT experiment II.
    u_fb_n : feedback controller output (N).
    u_ff_n : feedforward plus ripple compensation (N).
    force_n : total force on the plant, including force ripple and cable force (N).
    v_m, noise_m : output disturbance and sensor noise (m), emulator truth; a tuner must not use them.
    status : "ok" or "aborted"; message says why.
    """

    t_s: FloatArray
    r_m: FloatArray
    y_m: FloatArray
    e_m: FloatArray
    u_aux_m: FloatArray
    u_fb_n: FloatArray
    u_ff_n: FloatArray
    force_n: FloatArray
    v_m: FloatArray
    noise_m: FloatArray
    ts_s: float
    experiment_id: int = 0
    kind: str = "nominal"
    controller_version: int = 0
    status: str = "ok"
    message: str = ""
    meta: dict[str, float | str] = field(default_factory=dict, compare=False)

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def window(self, t0_s: float, t1_s: float) -> slice:
        """Index slice of the samples with ``t0_s <= t < t1_s``."""
        i0 = int(np.searchsorted(self.t_s, t0_s - 0.5 * self.ts_s))
        i1 = int(np.searchsorted(self.t_s, t1_s - 0.5 * self.ts_s))
        return slice(i0, i1)

    def equals(self, other: Trace, *, rtol: float = 0.0) -> bool:
        """True when every signal agrees within ``rtol`` of its largest magnitude."""
        for f in fields(self):
            if f.name in TRACE_SIGNALS:
                a, b = getattr(self, f.name), getattr(other, f.name)
                if a.shape != b.shape:
                    return False
                scale = max(float(np.max(np.abs(a), initial=0.0)), 1e-300)
                if float(np.max(np.abs(a - b), initial=0.0)) > rtol * scale:
                    return False
        return True
