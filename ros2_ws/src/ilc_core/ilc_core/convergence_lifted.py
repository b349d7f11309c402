"""
NO-ILC's convergence in the lifted domain: the trial-to-trial operator of its memory.

Per axis (sync_weight taken as 0), with the design's lifted model G_d (n x n, um/A,
n = N - lead, lead = 1 + model_delay, :func:`gist_controller.laws.noilc.lifted_model`)
and the lifted response G of the loop the memory acts on, the update
``u_{j+1} = u_j - M^-1 (r u_j + G_d' e_j)``, ``M = G_d'G_d + (r + s) I``,
``e_j = e_0 + G u_j`` gives::

    u_{j+1} = T u_j + const,     T = I - M^-1 (r I + G_d' G)

and the error ``e_j - e_inf = G (u_j - u_inf)`` follows the same T. The memory converges
for every start iff the spectral radius of T is below 1 (the verdict); an induced 2-norm
below 1 makes it converge monotonically. On the design model itself ``T = s M^-1``, whose
radius ``s / (sigma_min(G_d)^2 + r + s)`` is below 1 for every r + s > 0.

G is the design model (source ``design``) or the scenario's plant linearised at rest with
the PID (source ``plant``): its Markov parameters are the inverse FFT of PS_jj
(:func:`plant_responses`) on a grid of 8 N points, the true delay in
them; the last ``lead`` samples of u, which hold u(n - 1), act through G too (they reach
the trial when the plant's delay is shorter than the model's). A plant loop whose response
has not settled on that grid is unstable: radius and norm infinite. The learning block's
memory filter and NO-ILC's own Q (``q_cutoff``) are not in T (|Q| <= 1: leaving them out is
conservative). A design model with friction (``model_coulomb_friction``) is linearised
along the reference by the law; here G_d is its time-invariant part, friction left out, as
G is the plant at rest without its friction slope: the check is of the loop's dynamics, not
of the friction's.
T is formed dense (two O(n^3) steps); its radius and norm come from ARPACK
(``scipy.sparse.linalg``): a few seconds per axis at N = 1500.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import cho_factor, cho_solve, toeplitz
from scipy.sparse.linalg import ArpackError, eigs, svds

from gist_controller.laws.loop_model import impulse_response
from gist_controller.laws.noilc import MICROMETRE, model_mode
from ilc_core import frf_model
from ilc_core.scenario import Scenario

GRID_FACTOR = 8
"""The plant's Markov parameters come from an FFT grid of this many times N points."""
KRYLOV = 48
"""ARPACK's basis size: its default 20 stalls on the clustered spectra of T (measured)."""
ARPACK_RESTARTS = 30
"""ARPACK's restarts before the dense eigenvalues take over: a spectrum clustered near 1
(a Q-filtered, strongly weighted design: radius 0.974) does not converge in 1000 (60 s per
axis, measured at N = 1500), where the dense ones take a few seconds."""
DENSE_BELOW = 400
"""Below this many samples T's radius and norm are computed dense (ARPACK needs room)."""
SETTLED = 1e-6
"""A plant loop whose response's last N samples exceed this share of its peak: unstable."""


def plant_responses(scenario: Scenario, freqs_hz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return (PS_jj, PS_v,jj) (F, 3) of the scenario's plant at rest with the law's PID."""
    ts = scenario.timing.sample_time
    p_y, p_v = frf_model.plant_response(scenario.plant, ts, freqs_hz)
    c_y, c_v = frf_model.pid_response(frf_model.pid_kernel_rows(scenario), ts, freqs_hz)
    sensitivity = np.linalg.inv(np.eye(3)[None] + c_y[:, :, None] * p_y
                                + c_v[:, :, None] * p_v)
    return (np.diagonal(p_y @ sensitivity, axis1=1, axis2=2).copy(),
            np.diagonal(p_v @ sensitivity, axis1=1, axis2=2).copy())



def plant_markov(scenario: Scenario, n_samples: int) -> list[np.ndarray | None]:
    """Return each axis's PS_jj impulse response (N,) in m/A, or None if it has not settled."""
    ts = scenario.timing.sample_time
    size = GRID_FACTOR * n_samples
    freqs = np.fft.rfftfreq(size, ts)
    freqs[0] = 1e-3 * freqs[1]  # the rigid plant has a pole at DC; PS is continuous there
    ps, _ = plant_responses(scenario, freqs)
    out: list[np.ndarray | None] = []
    for axis in range(3):
        markov = np.fft.irfft(ps[:, axis], size)
        settled = np.max(np.abs(markov[-n_samples:])) <= SETTLED * np.max(np.abs(markov))
        out.append(markov[:n_samples] if settled else None)
    return out


def lifted_truth(markov: np.ndarray, lead: int) -> np.ndarray:
    """Return G (n x n): u(0..n-1), u(n..N-1) holding u(n-1), to y(lead..N-1)."""
    n_samples = markov.shape[0]
    n = n_samples - lead
    full = toeplitz(markov, np.zeros_like(markov))[lead:]      # (n, N)
    out = full[:, :n].copy()
    out[:, n - 1] += full[:, n:].sum(axis=1)
    return out


def operator_radius_norm(design_markov: np.ndarray, truth: np.ndarray, lead: int,
                         input_weight: float, change_weight: float) -> tuple[float, float]:
    """
    Return (spectral radius, induced 2-norm) of ``T = I - M^-1 (r I + G_d' G)``.

    ``design_markov`` (N,) is the design loop's impulse response and ``truth`` the lifted
    G (n x n), both in um/A; ``lead`` pairs u(k) with y(k + lead).
    """
    column = design_markov[lead:]
    model = toeplitz(column, np.zeros_like(column))
    n = model.shape[0]
    normal = model.T @ model
    normal[np.diag_indices(n)] += input_weight + change_weight
    factor = cho_factor(normal, lower=True)
    # T dense (two O(n^3) steps, about a second at n = 1500); ARPACK then needs only products.
    product = model.T @ truth
    product[np.diag_indices(n)] += input_weight
    operator = -cho_solve(factor, product)
    operator[np.diag_indices(n)] += 1.0
    if n <= DENSE_BELOW:
        return (float(np.max(np.abs(np.linalg.eigvals(operator)))),
                float(np.linalg.norm(operator, 2)))
    start = np.ones(n) / np.sqrt(n)
    try:
        radius = float(np.max(np.abs(eigs(operator, k=1, which='LM', v0=start,
                                          ncv=KRYLOV, return_eigenvectors=False,
                                          tol=1e-9, maxiter=ARPACK_RESTARTS))))
    except ArpackError:  # dense: slower, always answers
        radius = float(np.max(np.abs(np.linalg.eigvals(operator))))
    try:
        norm = float(svds(operator, k=1, v0=start, return_singular_vectors=False,
                          tol=1e-9)[0])
    except ArpackError:
        norm = float(np.linalg.norm(operator, 2))
    return radius, norm


def lifted_check(scenario: Scenario, source: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Return NO-ILC's (radius, norm) per axis on the design model or the plant."""
    design, ts = scenario.law_gains, scenario.timing.sample_time
    n_samples = scenario.timing.samples_per_trial
    lead = 1 + design.model_delay
    truths = plant_markov(scenario, n_samples) if source == 'plant' else None
    radii, norms = [], []
    for axis in range(3):
        markov = impulse_response(design, axis, ts, n_samples, design.model_delay,
                                  design.model_amplifier_bandwidth,
                                  mode=model_mode(design, axis)) / MICROMETRE
        if truths is None:
            truth = lifted_truth(markov, lead)
        elif truths[axis] is None:
            radii.append(float('inf'))
            norms.append(float('inf'))
            continue
        else:
            truth = lifted_truth(truths[axis] / MICROMETRE, lead)
        radius, norm = operator_radius_norm(markov, truth, lead, design.input_weight,
                                            design.change_weight)
        radii.append(radius)
        norms.append(norm)
    return tuple(radii), tuple(norms)
