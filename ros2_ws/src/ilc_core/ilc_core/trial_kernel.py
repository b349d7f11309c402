"""
One whole offline trial in one compiled call: the plant and three axis laws over N samples.

:func:`run_trial` does per sample what :class:`ilc_core.offline.OfflineLoop`
does through the per-sample API (measure, reference, three law steps, check, step,
check), calling the same kernels of :mod:`gantry_sim.kernels` and
:mod:`gist_controller.kernels`, so its records equal the per-sample loop's bit for bit
(the tests check it). Each axis runs the kernel its law declares (the GIST law's or the
PID's). The seeded non-repeating force and encoder noise are drawn in Python, by the
plant's reset, and passed in; the plant's limits (delay, amplifier, modes) live in its
state and its ``pp``, as in the per-sample kernels.

numba's cache entry of a function is checked against its own source file only, while
:func:`run_trial` compiles in the kernels of three other files: it closes over
:func:`gantry_common.jit.source_digest` of those files, which numba's cache key
includes, so a change there recompiles it.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from gantry_common.interface import DIAGNOSTIC_FIELDS
from gantry_common.jit import jit, source_digest
from gantry_sim import kernels as sim
from gantry_sim import reference as ref
from gantry_sim.kernels import envelope_code, measure, plant_step
from gantry_sim.plant import GantryPlant, envelope_message
from gantry_sim.reference import ReferenceParams, quintic_sample
from gist_controller import kernels as law
from gist_controller.kernels import law_reset, law_step
from gist_controller.laws import CompiledAxisLaw
from ilc_core.trial import TrialRecord

N_OUTPUTS = len(DIAGNOSTIC_FIELDS)
U = DIAGNOSTIC_FIELDS.index('u')


def _build(dependencies: str) -> Callable:
    """Return the compiled run_trial, its cache keyed on ``dependencies`` too."""

    @jit
    def run_trial(pp: np.ndarray, kinds: np.ndarray, gains: np.ndarray, distance: float,
                  move_time: float, memory: np.ndarray, extra: np.ndarray, has_extra: bool,
                  noise: np.ndarray, has_noise: bool, time: np.ndarray,
                  r_out: np.ndarray, r_dot_out: np.ndarray, pos_out: np.ndarray,
                  vel_out: np.ndarray, diag: np.ndarray,
                  final_state: np.ndarray) -> tuple[int, int, int]:
        """
        Run one trial of N = memory.shape[0] samples from rest; fill the record arrays.

        ``kinds`` (3,) and ``gains`` (3, LAW_LEN): each axis's law and parameters;
        ``memory`` (N, 3) is m_i; ``extra`` (N, 3) the non-repeating force, read only when
        has_extra; ``noise`` (N, 3) the encoder noise, read only when has_noise. Outputs,
        for k = 0..K: ``time``, ``r_out``, ``r_dot_out`` (N,); ``pos_out``, ``vel_out``
        (N, 3), the measurement of sample k; ``diag`` (N, 3, 7); ``final_state``, the
        plant's whole state at the end (its length is the state's). Returns ``(code,
        sample, K)``: the envelope code (ENV_OK for a complete trial), the plant's sample
        count at the check that tripped (N when complete) and the last sample recorded.
        """
        dependencies  # referenced so that the digest is in the cache key (module docstring)
        n = memory.shape[0]
        ts = float(pp[sim.PP_TS])
        x = np.zeros(final_state.shape[0])
        last_pos = np.zeros(3)
        pos = np.zeros(3)
        vel = np.zeros(3)
        states = np.zeros((3, law.LAW_STATE_LEN))
        for j in range(3):
            law_reset(kinds[j], states[j])
        for k in range(n):
            noise_k = noise[k] if has_noise else noise[0]
            measure(pp, x, last_pos, noise_k, pos, vel)
            t = k * ts
            r, r_dot = quintic_sample(t, distance, move_time)
            time[k] = t
            r_out[k] = r
            r_dot_out[k] = r_dot
            for j in range(3):
                pos_out[k, j] = pos[j]
                vel_out[k, j] = vel[j]
                out = law_step(kinds[j], gains[j], states[j], float(pos[j]), float(vel[j]),
                               r, r_dot, float(memory[k, j]))
                for i in range(N_OUTPUTS):
                    diag[k, j, i] = out[i]
            u1 = float(diag[k, 0, U])
            u2 = float(diag[k, 1, U])
            uy = float(diag[k, 2, U])
            code = envelope_code(pp, x, u1, u2, uy, True)
            sample = k
            if code == sim.ENV_OK:
                if has_extra:
                    plant_step(pp, x, last_pos, noise_k, u1, u2, uy, float(extra[k, 0]),
                               float(extra[k, 1]), float(extra[k, 2]), True)
                else:
                    plant_step(pp, x, last_pos, noise_k, u1, u2, uy, 0.0, 0.0, 0.0, False)
                code = envelope_code(pp, x, 0.0, 0.0, 0.0, False)
                sample = k + 1
            if code != sim.ENV_OK:
                final_state[:] = x
                return code, sample, k
        final_state[:] = x
        return sim.ENV_OK, n, n - 1

    return run_trial


run_trial = _build(source_digest(sim, ref, law))


def compiled_laws(controllers: Sequence[object]) -> tuple[np.ndarray, np.ndarray] | None:
    """
    Return the kernel's ``(kinds, gains)`` of three controllers, or None.

    Each controller is asked for its kernel (:class:`gist_controller.laws.CompiledAxisLaw`);
    None if any has none, so that its own step runs, sample by sample.
    """
    if not all(isinstance(c, CompiledAxisLaw) for c in controllers):
        return None
    found = [c.kernel() for c in controllers]
    kinds = np.array([kind for kind, _ in found], dtype=np.int64)
    return kinds, np.vstack([params for _, params in found])


def run_compiled_trial(plant: GantryPlant, laws: tuple[np.ndarray, np.ndarray],
                       reference: ReferenceParams, trial: int,
                       memory: np.ndarray) -> tuple[TrialRecord, str | None]:
    """
    Run trial ``trial`` from the plant's reset state; return its record and any violation.

    The plant must have been reset for the trial (that draws the non-repeating force); it
    is left at the trial's end state. On a violation the record holds NaN after the last
    sample run, and the text is the one the per-sample loop's plant gives.
    """
    n = memory.shape[0]
    time = np.full(n, np.nan)
    r = np.full(n, np.nan)
    r_dot = np.full(n, np.nan)
    position = np.full((n, 3), np.nan)
    velocity = np.full((n, 3), np.nan)
    diagnostics = np.full((n, 3, N_OUTPUTS), np.nan)
    final_state = plant.full_state
    extra = plant.extra_force
    noise = plant.encoder_noise
    kinds, gains = laws
    code, sample, last = run_trial(
        plant.kernel_params, kinds, gains, float(reference.distance),
        float(reference.move_time), np.ascontiguousarray(memory, dtype=np.float64),
        np.zeros((1, 3)) if extra is None else extra, extra is not None,
        np.zeros((1, 3)) if noise is None else noise, noise is not None,
        time, r, r_dot, position, velocity, diagnostics, final_state)
    plant.full_state = final_state
    plant.sample = int(sample)
    violation = envelope_message(int(code), int(sample), diagnostics[last, :, U].tolist(),
                                 final_state.tolist(), plant.params)
    record = TrialRecord(trial=trial, time=time, reference=r, reference_rate=r_dot,
                         position=position, velocity=velocity, diagnostics=diagnostics)
    return record, violation
