"""
The point-to-point reference: a quintic (minimum-jerk) S-curve.

``r(t) = D (10 tau^3 - 15 tau^4 + 6 tau^5)`` with ``tau = min(t / T_move, 1)``;
the velocity is its analytic derivative. All three carriages track the same r. The
arithmetic is :func:`quintic_sample`, compiled (the offline trial kernel calls it too).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gantry_common.jit import jit
from gantry_common.spec import param, validate_fields
from gantry_common.timing import Timing


@dataclass(frozen=True)
class ReferenceParams:
    """Stroke and move time of the S-curve."""

    distance: float = param('Stroke D of the S-curve', 'm', low=-10.0, high=10.0)
    move_time: float = param('Move time T_move of the S-curve', 's', low=0.0, low_open=True)

    def __post_init__(self) -> None:
        """Validate every field."""
        validate_fields(self, 'reference')


@jit
def quintic_sample(t: float, distance: float, move_time: float) -> tuple[float, float]:
    """Return ``(r, r_dot)`` of the quintic S-curve at time t (m, m/s)."""
    tau = t / move_time
    if tau >= 1.0:
        return distance, 0.0
    if tau <= 0.0:
        return 0.0, 0.0
    tau2 = tau * tau
    r = distance * tau2 * tau * (10.0 - 15.0 * tau + 6.0 * tau2)
    r_dot = distance / move_time * 30.0 * tau2 * (1.0 - 2.0 * tau + tau2)
    return r, r_dot


def reference_sample(t: float, params: ReferenceParams) -> tuple[float, float]:
    """Return ``(r, r_dot)`` at time t (m, m/s)."""
    return quintic_sample(float(t), params.distance, params.move_time)


def reference_profile(params: ReferenceParams, timing: Timing) -> tuple[np.ndarray, np.ndarray]:
    """Return r and r_dot at every sample k = 0..N-1, with the same floats as the nodes."""
    n = timing.samples_per_trial
    r = np.empty(n)
    r_dot = np.empty(n)
    for k in range(n):
        r[k], r_dot[k] = reference_sample(timing.time_of(k), params)
    return r, r_dot
