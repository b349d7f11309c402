"""
The point-to-point reference: a quintic (minimum-jerk) S-curve.

``r(t) = D (10 tau^3 - 15 tau^4 + 6 tau^5)`` with ``tau = min(t / T_move, 1)``;
the velocity is its analytic derivative. All three carriages track the same r. The
arithmetic is :func:`gantry_sim.kernels.reference_sample`, compiled.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gantry_common.spec import param, validate_fields
from gantry_common.timing import Timing
from gantry_sim import kernels


@dataclass(frozen=True)
class ReferenceParams:
    """Stroke and move time of the S-curve."""

    distance: float = param('Stroke D of the S-curve', 'm', low=-10.0, high=10.0)
    move_time: float = param('Move time T_move of the S-curve', 's', low=0.0, low_open=True)

    def __post_init__(self) -> None:
        """Validate every field."""
        validate_fields(self, 'reference')


def reference_sample(t: float, params: ReferenceParams) -> tuple[float, float]:
    """Return ``(r, r_dot)`` at time t (m, m/s)."""
    return kernels.reference_sample(float(t), params.distance, params.move_time)


def reference_profile(params: ReferenceParams, timing: Timing) -> tuple[np.ndarray, np.ndarray]:
    """Return r and r_dot at every sample k = 0..N-1, with the same floats as the nodes."""
    n = timing.samples_per_trial
    r = np.empty(n)
    r_dot = np.empty(n)
    for k in range(n):
        r[k], r_dot[k] = reference_sample(timing.time_of(k), params)
    return r, r_dot
