r"""The force-feedback outer loop on the tracked rows λ̂ (for a robot with a force sensor)."""

from __future__ import annotations

import numpy as np

from ..errors import GainsError


class ForceFeedback:
    r"""An outer loop on the tracked force rows, for when a force sensor exists:

        λ̂_cmd = λ̂_ref + K_p e + K_i ∫ e dt,   e = λ̂_ref − λ̂_meas,

    with anti-windup: the integral action is clamped to |K_i ∫ e dt| ≤ ``i_max`` [N].

    Stability.  The flat law makes the plant's force a static map of the command,
    λ̂_meas = G λ̂_cmd + d (G = I on the controller's own model; a model error moves G and d),
    and the sensor's sample is one control period T old.  Then
    e_k = (I − G) λ̂_ref − d − G (K_p e_{k−1} + K_i I_{k−1}),  I_k = I_{k−1} + T e_k,
    which converges to e = 0 (the force is tracked despite G ≠ I and d) iff both roots of

        z² − (1 − G K_p − T G K_i) z − G K_p

    lie inside the unit circle (scalar G; each eigenvalue of G for a matrix): for small T K_i,
    |G K_p| < 1 and 0 < T G K_i < 2 (1 + G K_p).  A proportional gain K_p ≥ 1 makes the loop
    oscillate against the sample delay; tests/test_perturbation.py checks the condition.

    Args:
        kp: K_p [1] (scalar or one per tracked row).
        ki: K_i [1/s].
        i_max: the clamp of the integral action [N].
    """

    def __init__(self, kp=0.0, ki=0.0, i_max: float = 1e3):
        self.kp, self.ki, self.i_max = np.asarray(kp, float), np.asarray(ki, float), float(i_max)
        if np.any(self.kp < 0) or np.any(self.ki < 0) or not self.i_max > 0:
            raise GainsError(f"force_feedback: kp, ki must be >= 0 and i_max > 0, got {kp}, {ki}, {i_max}")
        self.reset()

    def reset(self) -> None:
        self.e = self.integral = 0.0
        self.t_last = None

    def update(self, t: float, lam_ref: np.ndarray, lam_meas: np.ndarray) -> None:
        """Take a measurement λ̂_meas at time t [s]."""
        e = np.asarray(lam_ref, float) - np.asarray(lam_meas, float)
        if self.t_last is not None:
            self.integral = self.integral + e * (t - self.t_last)
            if np.any(self.ki > 0):
                cap = self.i_max / np.maximum(self.ki, 1e-300)
                self.integral = np.clip(self.integral, -cap, cap)
        self.e, self.t_last = e, t

    def command(self, lam_ref: np.ndarray) -> np.ndarray:
        """λ̂_cmd for the reference λ̂_ref."""
        return lam_ref + self.kp * self.e + self.ki * self.integral
