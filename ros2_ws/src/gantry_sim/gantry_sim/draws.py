"""
The seeded random inputs of a trial: the non-repeating force and the encoder noise.

Both are drawn in Python with numpy when the plant is reset for a trial, from
``(random_seed, trial)``, and passed to the kernels, so every layout (the node, the
per-sample loop, the offline trial kernel) uses the same numbers.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from gantry_common.spec import ConfigError
from gantry_common.timing import Timing


class SeededParams(Protocol):
    """What the draws read of :class:`gantry_sim.plant.PlantParams`."""

    random_seed: int
    random_force_std: float
    encoder_noise: float


def non_repeating_force(params: SeededParams, timing: Timing, trial: int) -> np.ndarray | None:
    """
    Return the seeded non-repeating force, shape (N, 3) in N, or None when it is off.

    It depends only on ``(random_seed, trial)``, so every layout draws the same numbers,
    and it differs from trial to trial, so learning cannot cancel it.
    """
    if params.random_force_std == 0.0:
        return None
    if trial < 1:
        raise ConfigError(f'trial = {trial}: trials are numbered from 1')
    rng = np.random.default_rng([params.random_seed, trial])
    return rng.normal(0.0, params.random_force_std, size=(timing.samples_per_trial, 3))


def encoder_noise_draws(params: SeededParams, timing: Timing,
                        trial: int) -> np.ndarray | None:
    """
    Return the encoder noise of every sample, shape (N, 3) in m, or None when it is off.

    Seeded like :func:`non_repeating_force` by ``(random_seed, trial)``, from a stream of
    its own (a third seed word), so that turning one on leaves the other's numbers alone.
    """
    if params.encoder_noise == 0.0:
        return None
    if trial < 1:
        raise ConfigError(f'trial = {trial}: trials are numbered from 1')
    rng = np.random.default_rng([params.random_seed, trial, 1])
    return rng.normal(0.0, params.encoder_noise, size=(timing.samples_per_trial, 3))
