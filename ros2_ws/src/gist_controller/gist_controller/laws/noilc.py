"""
The PID of :mod:`gist_controller.laws.pid` plus lifted norm-optimal ILC on its design model.

Between trials j and j + 1 the feedforward current u (the memory, added to the PID's
command by the compiled kernel) minimises, per axis group and with ``e = y - r``::

    J(u_{j+1}) = ||e_{j+1} / 1 um||_Q^2 + r ||u_{j+1} / 1 A||^2
                 + s ||(u_{j+1} - u_j) / 1 A||^2,     e_{j+1} = e_j + G (u_{j+1} - u_j)

whose minimiser is ``u_{j+1} = (G'QG + R + S)^-1 [(G'QG + S) u_j - G'Q e_j]``, computed in
the equal increment form ``u_{j+1} = u_j - M^-1 (R u_j + G'Q e_j)``, ``M = G'QG + R + S``
(``R = r I``, ``S = s I``, ``Q = I``). ``sync_weight`` q_s > 0 stacks X1 and X2 into one
2n system with ``Q_eff = I + C_s' q_s C_s``, ``C_s = [I, -I]`` (cross-coupled ILC: it also
weighs the synchronisation error e1 - e2 in um); Y is always on its own.

**The lifted model G** is the nominal linear loop, not the plant: per axis
``m x'' + gamma x' = Kf (u_pid + u_ff)`` with the block's ``model_mass``,
``model_damping``, ``model_k_f``, the current through the drive's current loop of
``model_amplifier_bandwidth`` (0 = ideal), a structural mode per axis if
``model_mode_frequency`` is on (:func:`gist_controller.laws.loop_model.axis_matrices`),
discretised exactly with a zero-order hold, the
command delayed by ``model_delay`` samples, closed by the PID exactly as the kernel computes
it: :func:`gist_controller.laws.loop_model.impulse_response` steps the compiled PID kernel
with r = 0 and a 1 A impulse in the memory (the loop is linear below saturation; a design
loop that saturates on it, as the default 30 Hz PID does with a delay of 2 samples or more,
is unstable and refused).

**The lead.** y(k) is measured before u(k) acts, so the first ``lead = 1 + model_delay``
Markov parameters are zero and the lifted system pairs u(k) with y(k + lead):
``G`` is the (N - lead) square lower-triangular Toeplitz matrix of h(lead), h(lead + 1),
..., invertible since h(lead) = Kf Ts^2 / (2 m) (about; with a current loop of bandwidth
w_c about Kf w_c Ts^3 / (6 m), smaller) is not zero. The last ``lead`` samples of u act on
no measured sample: they hold u(N - lead - 1).

**Numerics.** Errors are scaled to um and currents are in A: at the defaults the singular
values of G run from about 0.01 um/A (the loop's zero at z = 1 from the integrator and
the sampling zero near z = -1) to 110 um/A, so cond(M) is about 1 + 1.2e4 / (r + s): 1e4
at s = 1, 1e8 for the pure inverse r = s = 0, both well inside float64. M is
Cholesky-factorised once per (gains, N, Ts) (:func:`plans`, cached); a trial's update
is one matrix-vector product and one ``cho_solve`` per group. N = 1500 (3000 stacked)
is fine dense; for much longer trials the O(N) route is the Riccati sweep of the same
cost (not built).

**Determinism.** The manager on the graph and the offline loop call the same
:func:`update`. OpenBLAS rounds a Cholesky factorisation, a matrix-vector product and a
triangular solve differently on different thread counts (measured: other bits under
``OPENBLAS_NUM_THREADS=1`` than 2), so the factorisation and the update run under
:func:`gantry_common.blas_threads.one_blas_thread`; the tests check the bits across thread
counts. Its gain block is ``noilc.*``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy.linalg import cho_factor, cho_solve, toeplitz

from gantry_common.blas_threads import one_blas_thread
from gantry_common.spec import ConfigError, param, validate_fields
from gist_controller.laws import pid
from gist_controller.laws.base import Law, TrialSignals
from gist_controller.laws.loop_model import (RIGID, Mode, friction_damping, impulse_response,
                                             linearised_responses)

__all__ = ['NormOptimalDesign', 'impulse_response', 'lifted_model',
           'model_mode', 'plans', 'update']

MICROMETRE = 1e-6
"""The error unit of the cost, m: the error weight is 1 on ||e / 1 um||^2."""
WEIGHT_LIMIT = 1e9
"""The largest weight accepted (beyond it the cost is all penalty)."""
X_AXES, Y_AXES = (0, 1), (2,)


def weight_field(what: str) -> float:
    """Return the field of one nonnegative weight of the cost J."""
    return param(what, '', low=0.0, high=WEIGHT_LIMIT, read_only=False)


@dataclass(frozen=True)
class NormOptimalDesign(pid.PidDesign):
    """The ``noilc`` gain block: that PID plus norm-optimal ILC (see the module docstring)."""

    input_weight: float = weight_field('NO-ILC weight r on ||u/1A||^2 (error: 1 on ||e/1um||^2)')
    change_weight: float = weight_field('NO-ILC weight s on ||(u_{j+1} - u_j)/1A||^2')
    sync_weight: float = weight_field('NO-ILC weight q_s on ||(e1 - e2)/1um||^2; 0 = X1, X2 '
                                      'independent')
    model_delay: int = param('NO-ILC design model: delay of the command', 'samples', low=0,
                             high=1000, read_only=False)
    model_amplifier_bandwidth: float = param(
        "NO-ILC design model: bandwidth of the drive's current loop di/dt = 2 pi f (u - i); "
        '0 = ideal current source', 'Hz', low=0.0, high=1e7, read_only=False)
    model_coulomb_friction: tuple[float, ...] = param(
        'NO-ILC design model: Coulomb friction Fc of (X1, X2, Y), linearised along the '
        'reference; 0 = none (a time-invariant model)', 'N', low=0.0, length=3,
        read_only=False)
    model_friction_velocity: float = param(
        'NO-ILC design model: velocity scale vs of its tanh friction', 'm/s', low=0.0,
        low_open=True, read_only=False)
    model_mode_frequency: tuple[float, ...] = param(
        'NO-ILC design model: structural mode of (X1, X2, Y), as the plant models one (the '
        'motor side takes the force, the mode adds to the measured position); 0 = rigid',
        'Hz', low=0.0, length=3, read_only=False)
    model_mode_damping: tuple[float, ...] = param(
        "NO-ILC design model: damping ratio of each axis's mode", '', low=0.0, length=3,
        read_only=False)
    model_mode_mass_fraction: tuple[float, ...] = param(
        "NO-ILC design model: fraction of each axis's mass beyond its mode, in (0, 1) where "
        'the mode is on', '', low=0.0, high=1.0, length=3, read_only=False)
    q_cutoff: float = param("Cutoff of NO-ILC's zero-phase Q-filter on the memory; 0 = Q is 1",
                            'Hz', low=0.0, read_only=False)
    q_passes: int = param('How many times the zero-phase Q is applied: |Q| = 1 / (1 + (f / '
                          'q_cutoff)^4)^q_passes, a steeper roll-off', '', low=1, high=8,
                          read_only=False)

    def __post_init__(self) -> None:
        """Validate every field."""
        validate_fields(self, 'noilc')
        for j, (f, mu) in enumerate(zip(self.model_mode_frequency,
                                        self.model_mode_mass_fraction)):
            if f != 0.0 and not 0.0 < mu < 1.0:
                raise ConfigError(f'noilc.model_mode_mass_fraction[{j}] = {mu!r}: must be in '
                                  f'(0, 1) while noilc.model_mode_frequency[{j}] = {f!r} Hz '
                                  'is on')


def model_mode(design: NormOptimalDesign, axis: int) -> Mode:
    """Return the design model's structural mode of ``axis`` (:data:`RIGID` if off)."""
    frequency = design.model_mode_frequency[axis]
    if frequency == 0.0:
        return RIGID
    return (frequency, design.model_mode_damping[axis], design.model_mode_mass_fraction[axis])


def time_varying(design: NormOptimalDesign) -> bool:
    """Return whether the design model has friction (then it is linearised along r')."""
    return any(design.model_coulomb_friction)


def lifted_model(design: NormOptimalDesign, axis: int, sample_time: float,
                 n_samples: int, reference_rate: np.ndarray | None = None) -> np.ndarray:
    """
    Return G (n x n, m/A), n = N - lead: u(0..n-1) to y(lead..N-1) of the nominal loop.

    With friction in the model G is the loop linearised along ``reference_rate`` (N,), m/s
    (:func:`gist_controller.laws.loop_model.linearised_responses`); otherwise Toeplitz.
    """
    lead = 1 + design.model_delay
    if design.model_coulomb_friction[axis] > 0.0:
        if reference_rate is None:
            raise ConfigError('noilc.model_coulomb_friction: a design model with friction is '
                              "linearised along the reference's rate, which was not given")
        damping = friction_damping(design, axis, design.model_coulomb_friction[axis],
                                   design.model_friction_velocity, reference_rate)
        full = linearised_responses(design, axis, sample_time, damping, design.model_delay,
                                    design.model_amplifier_bandwidth, model_mode(design, axis))
        return full[lead:, :n_samples - lead].copy()
    markov = impulse_response(design, axis, sample_time, n_samples, design.model_delay,
                              design.model_amplifier_bandwidth, mode=model_mode(design, axis))
    column = markov[lead:]
    return toeplitz(column, np.zeros_like(column))


@dataclass(frozen=True)
class GroupPlan:
    """One lifted system (Y, X1, X2, or X1 and X2 stacked): what a trial's update needs."""

    axes: tuple[int, ...]
    gain_q: np.ndarray       # G'Q_eff in um/A, (m, m), m = n len(axes)
    factor: tuple            # cho_factor of M = G'Q_eff G + (r + s) I
    input_weight: float


def toeplitz_gram(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """
    Return ``A'B`` of the lower-triangular Toeplitz A, B with first columns ``first``, ``second``.

    ``(A'B)_ij = sum_{k >= max(i, j)} a_{k-i} b_{k-j}`` depends, along each diagonal
    d = j - i, only on how many terms remain, so each diagonal is one cumulative sum:
    O(n^2) where the dense product is O(n^3) (seconds per design at n = 3000, which a
    tuning study pays for every candidate).
    """
    n = first.shape[0]
    gram = np.empty((n, n))
    flat = gram.reshape(-1)  # a view: diagonal d is flat[d::n + 1], subdiagonal flat[d n::n + 1]
    for d in range(n):
        flat[d::n + 1][:n - d] = np.cumsum(first[d:] * second[:n - d])[::-1]
        if d:
            flat[d * n::n + 1] = np.cumsum(first[:n - d] * second[d:])[::-1]
    return gram


def group_plan(design: NormOptimalDesign, axes: tuple[int, ...], sample_time: float,
               n_samples: int, reference_rate: np.ndarray | None = None) -> GroupPlan:
    """Return the factorised plan of one group of axes (X1 and X2: stacked)."""
    blocks = [lifted_model(design, a, sample_time, n_samples, reference_rate) / MICROMETRE
              for a in axes]
    q_s = design.sync_weight if len(axes) == 2 else 0.0
    weight = np.array([[1.0 + q_s, -q_s], [-q_s, 1.0 + q_s]])[:len(axes), :len(axes)]
    gain_q = np.block([[weight[i, j] * blocks[i].T for j in range(len(axes))]
                       for i in range(len(axes))])
    columns = [block[:, 0] for block in blocks]
    # G_j'G_i = (G_i'G_j)': each off-diagonal gram once, the lower block its transpose.
    # A time-varying G is not Toeplitz: its grams are dense products.
    gram = ((lambda i, j: blocks[i].T @ blocks[j]) if time_varying(design)
            else (lambda i, j: toeplitz_gram(columns[i], columns[j])))
    grams = {(i, j): gram(i, j) for i in range(len(axes)) for j in range(i, len(axes))}
    normal = np.block([[weight[i, j] * (grams[i, j] if i <= j else grams[j, i].T)
                        for j in range(len(axes))] for i in range(len(axes))])
    normal[np.diag_indices_from(normal)] += design.input_weight + design.change_weight
    return GroupPlan(axes, gain_q, cho_factor(normal, lower=True), design.input_weight)


def plans(design: NormOptimalDesign, n_samples: int, sample_time: float,
          reference_rate: np.ndarray | None = None) -> tuple[GroupPlan, ...]:
    """Return the factorised groups of a design (cached: one factorisation per key)."""
    if not time_varying(design) or reference_rate is None:  # lifted_model refuses the latter
        return _plans(design, n_samples, sample_time, None)
    return _plans(design, n_samples, sample_time,
                  np.asarray(reference_rate, dtype=float).tobytes())


@functools.lru_cache(maxsize=2)
def _plans(design: NormOptimalDesign, n_samples: int, sample_time: float,
           rate: bytes | None) -> tuple[GroupPlan, ...]:
    """Return :func:`plans` for a hashable key (the reference rate as its bytes, or None)."""
    if 1 + design.model_delay >= n_samples:
        raise ConfigError(f'noilc.model_delay = {design.model_delay}: must be below '
                          f'samples_per_trial - 1 = {n_samples - 1}')
    reference_rate = None if rate is None else np.frombuffer(rate, dtype=float)
    if reference_rate is not None and reference_rate.shape[0] != n_samples:
        raise ConfigError(f'noilc: the reference rate has {reference_rate.shape[0]} samples, '
                          f'the trial {n_samples}')
    groups = [X_AXES] if design.sync_weight > 0.0 else [(0,), (1,)]
    with one_blas_thread():
        return tuple(group_plan(design, axes, sample_time, n_samples, reference_rate)
                     for axes in groups + [Y_AXES])


def group_update(plan: GroupPlan, memory: np.ndarray, error: np.ndarray,
                 lead: int) -> np.ndarray:
    """Return u_{j+1} (N, len(axes)) of one group from u_j (A) and e_j (m), both (N, ...)."""
    n = memory.shape[0] - lead
    u = memory[:n, plan.axes].T.reshape(-1)
    e = error[lead:, plan.axes].T.reshape(-1) / MICROMETRE
    step = cho_solve(plan.factor, -(plan.gain_q @ e + plan.input_weight * u))
    learned = (u + step).reshape(len(plan.axes), n).T
    return np.concatenate([learned, np.repeat(learned[-1:], lead, axis=0)])


def update(design: NormOptimalDesign, signals: TrialSignals) -> np.ndarray:
    """Return u_{j+1} (N, 3) from trial j's error and memory (see the module docstring)."""
    n_samples = signals.memory.shape[0]
    lead = 1 + design.model_delay
    out = np.empty_like(signals.memory, dtype=float)
    group_plans = plans(design, n_samples, float(signals.sample_time), signals.reference_rate)
    with one_blas_thread():
        for plan in group_plans:
            out[:, plan.axes] = group_update(plan, signals.memory, signals.error, lead)
    if design.q_cutoff != 0.0:
        # Imported here: scipy.signal is heavy, and a controller that only steps the kernel
        # never updates the memory (docs/performance.md: memory per process).
        from gantry_common.filters import zero_phase_lowpass
        for _ in range(design.q_passes):
            out = zero_phase_lowpass(out, design.q_cutoff, signals.sample_time)
    if not np.all(np.isfinite(out)):
        raise ValueError(f'noilc: non-finite memory after trial {signals.trial}')
    return out


LAW = Law('noilc', NormOptimalDesign, update=update, kernel=pid.kernel)
