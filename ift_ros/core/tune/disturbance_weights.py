"""The design objective of a loop shaped for the disturbance the FRF experiment measured.

In the FRF experiment the output's part that the excitation does not explain is ``S_0 v`` (the loop in force during
the experiment, ``S_0 = 1 / (1 + C_0 P)``, acting on the disturbance ``v`` at the output: the stage's disturbance
and its sensor noise; :mod:`ift_ros.core.identify.output_noise`). So ``Phi_v = Phi_{S_0 v} / |S_0|^2``, on the
measured FRF, and a loop ``C`` leaves the servo error a power of

``J(C) = sum_k |S(f_k)|^2 Phi_v(f_k) df_k``,

the part of ``J_e`` feedback decides once the feedforward has removed the reference's. :class:`DisturbanceWeights`
holds ``Phi_v df`` on the noise's grid and the plant there (the FRF's points, and below its first point the fitted
rigid-body line, ``P = -1 / (m w^2)``, where a stage is a mass), and gives ``J`` in dB relative to no feedback
(``S = 1``) and its gradient from ``|S|_dB`` and its gradient.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.identify.output_noise import OutputNoise
from ift_ros.core.model.controllers import ControllerParams, realise
from ift_ros.core.model.lti import ComplexArray, FloatArray
from ift_ros.errors import FrfError

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class DisturbanceWeights:
    """The output disturbance's power per frequency, where a design weighs ``|S|^2``.

    Attributes
    ----------
    f_hz : ndarray, shape (K,)
        Frequencies (Hz).
    plant : ndarray of complex, shape (K,)
        The plant there (m/N).
    weights_m2 : ndarray, shape (K,)
        ``Phi_v df`` (m^2): the disturbance's power each point stands for, non-negative, not all zero.
    """

    f_hz: FloatArray
    plant: ComplexArray
    weights_m2: FloatArray

    @property
    def total_m2(self) -> float:
        """The disturbance's power with no feedback (m^2)."""
        return float(np.sum(self.weights_m2))

    def predicted_db(self, s_db: FloatArray) -> float:
        """``10 log10(J / J(S = 1))`` for ``|S|_dB`` on :attr:`f_hz`, shape (K,)."""
        s2 = 10.0 ** (np.asarray(s_db) / 10.0)
        return float(10.0 * np.log10(self.weights_m2 @ s2 / self.total_m2))

    def predicted_db_gradient(self, s_db: FloatArray, ds_db: FloatArray) -> FloatArray:
        """The gradient of :meth:`predicted_db` from ``|S|_dB`` (shape (K,)) and its gradient (shape (m, K))."""
        ws2 = self.weights_m2 * 10.0 ** (np.asarray(s_db) / 10.0)
        return np.asarray(np.asarray(ds_db) @ ws2 / np.sum(ws2))


def disturbance_weights(
    noise: OutputNoise, frf: FrequencyResponse, in_force: ControllerParams, mass_kg: float
) -> DisturbanceWeights:
    """:class:`DisturbanceWeights` from an FRF experiment's output noise (module docstring).

    Parameters
    ----------
    noise : OutputNoise
        The output's noise in the FRF experiment.
    frf : FrequencyResponse
        The plant FRF the design works on (the debiased one where resonances were fitted): interpolated onto the
        noise's points inside its range.
    in_force : ControllerParams
        The controller in force during the experiment.
    mass_kg : float
        The fitted rigid-body mass, for the plant below the FRF's first point.

    Raises
    ------
    FrfError
        If no noise point lies at or below the FRF's last point, or the noise is zero everywhere.
    """
    f = noise.f_hz
    keep = f <= frf.f_hz[-1]
    if not keep.any():
        raise FrfError("output noise: no point at or below the FRF's last frequency")
    f = f[keep]
    inside = f >= frf.f_hz[0]
    p = np.where(
        inside,
        np.interp(f, frf.f_hz, frf.response.real) + 1j * np.interp(f, frf.f_hz, frf.response.imag),
        -1.0 / (mass_kg * (TWO_PI * f) ** 2),
    )
    s0 = 1.0 / (1.0 + realise(in_force).response(f) * p)
    df = np.gradient(f) if f.size > 1 else np.ones(1)
    w = noise.psd_m2_hz[keep] / np.abs(s0) ** 2 * df
    if not np.any(w > 0.0):
        raise FrfError("output noise: zero at every point")
    return DisturbanceWeights(np.asarray(f), np.asarray(p), np.asarray(w))
