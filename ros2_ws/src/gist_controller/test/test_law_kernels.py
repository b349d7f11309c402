"""
The laws' kernels: compiled, as plain Python (GANTRY_JIT=0) and as first written, bit for bit.

:func:`step_all` steps the GIST law and the PID through random inputs with the edge
cases (s = 0, |s| = eps, saturation, NaN, -0.0). It runs here (compiled) and in a
subprocess with ``GANTRY_JIT=0``; both must also equal the laws' original object code,
transcribed below as the oracle (the equations of ``laws/gist.py`` and ``laws/pid.py``).
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path
from typing import Callable

import numpy as np
import pytest

from gantry_common import jit
from gist_controller.kernels import GS_V, LAW_PID
from gist_controller.laws import KernelAxisController
from gist_controller.laws.gist import LAW as GIST, GistGains
from gist_controller.laws.pid import PidGains, kernel_params as pid_kernel_params

TS = 1e-3
PAPER = GistGains(lam=5.0, k1=0.1, k2=0.1, kc=0.1, q=1.5, beta=0.1, epsilon=1e-3,
                  u_max=10.0, learning_lead=0)
GIST_CASES = [{}, {'epsilon': 0.0, 'kc': 0.0}, {'epsilon': 0.05, 'kc': 2.0},
              {'u_max': 0.5}, {'q': 0.0}]
PID_GAINS = [PidGains(kp=3000.0, ki=5e4, kd=40.0, tau_d=5e-4),
             PidGains(kp=50.0, ki=0.0, kd=0.0, tau_d=1e-3)]


def inputs(seed: int, epsilon: float) -> list[tuple[float, float, float, float, float]]:
    """Return (y, y_dot, r, r_dot, memory) samples with the edge cases mixed in."""
    rng = np.random.default_rng(seed)
    rows = []
    for k in range(500):
        y, y_dot, r, r_dot, m = (rng.standard_normal(5) * [0.05, 0.3, 0.05, 0.3, 3.0]).tolist()
        if k % 7 == 0:
            y, y_dot = r, r_dot  # s = 0
        if k % 11 == 0:
            y, y_dot = r, r_dot + epsilon  # |s| = eps (where it rounds so)
        if k % 13 == 0:
            m = 50.0  # saturates
        if k % 17 == 0:
            y, y_dot, m = -0.0, -0.0, -0.0
        if k in (101, 303):
            y = math.nan
        rows.append((y, y_dot, r, r_dot, m))
    return rows


def oracle_gist(gains: GistGains) -> Callable[..., tuple]:
    """Return the GIST law's step as first written: a closure over v, k and the last u_ilc."""
    state = {'v': 0.0, 'k': 0, 'last': 0.0}

    def sgn(x: float) -> float:
        return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)

    def step(y: float, y_dot: float, r: float, r_dot: float, memory: float) -> tuple:
        g = gains
        s = g.lam * (y - r) + (y_dot - r_dot)
        phi = math.sqrt(abs(s)) * sgn(s) + g.kc * s
        sign = sgn(s)
        rho = 0.5 * sign + 1.5 * g.kc * math.sqrt(abs(s)) * sign + g.kc * g.kc * s
        v = state['v']
        u_st = -g.k1 * phi + g.k2 * v
        if abs(s) > g.epsilon:
            u_ilc = memory - 2.0 * g.q * g.beta * rho
        else:
            u_ilc = memory if state['k'] == 0 else state['last']
        u = min(max(u_st + u_ilc, -g.u_max), g.u_max)
        state.update(v=v - TS * rho, last=u_ilc, k=state['k'] + 1)
        return s, phi, rho, v, u_st, u_ilc, u
    return step


def oracle_pid(g: PidGains, u_max: float, lam: float) -> Callable[..., tuple]:
    """Return the PID's step as first written: a closure over z and d."""
    state = {'z': 0.0, 'd': 0.0}
    alpha = TS / (TS + g.tau_d)

    def step(y: float, y_dot: float, r: float, r_dot: float, memory: float) -> tuple:
        e = y - r
        e_dot = y_dot - r_dot
        state['d'] += alpha * (e_dot - state['d'])
        z = state['z']
        u_fb = -(g.kp * e + g.ki * z + g.kd * state['d'])
        raw = u_fb + memory
        u = min(max(raw, -u_max), u_max)
        if raw == u or (raw > u and e > 0.0) or (raw < u and e < 0.0):
            state['z'] = z + TS * e
        return lam * e + e_dot, 0.0, 0.0, z, u_fb, memory, u
    return step


def step_all(oracle: bool = False) -> dict[str, np.ndarray]:
    """Step every case through the controllers (or the oracles); return the outputs."""
    out = {}
    for i, change in enumerate(GIST_CASES):
        gains = dataclasses.replace(PAPER, **change)
        law = GIST.axis_controller(gains, 0, TS)
        step = oracle_gist(gains) if oracle else law.step
        out[f'gist {i}'] = np.array([step(*row) for row in inputs(i, gains.epsilon)])
        if not oracle:
            out[f'gist {i} v'] = np.array(law.state[GS_V])
    for i, gains in enumerate(PID_GAINS):
        for u_max in (10.0, 0.2):
            pid = KernelAxisController(LAW_PID, pid_kernel_params(gains, TS, u_max, 5.0))
            step = oracle_pid(gains, u_max, 5.0) if oracle else pid.step
            out[f'pid {i} {u_max}'] = np.array([step(*row) for row in inputs(10 + i, 0.0)])
    return out


@pytest.fixture(scope='module')
def compiled() -> dict[str, np.ndarray]:
    """Return :func:`step_all` of this interpreter (compiled kernels)."""
    assert jit.ENABLED, 'run the suite with the kernels compiled (GANTRY_JIT unset or 1)'
    return step_all()


def assert_bits(got: np.ndarray, want: np.ndarray, key: str) -> None:
    """Assert equal arrays, NaN where NaN, and equal bits elsewhere (signed zeros)."""
    assert np.array_equal(got, want, equal_nan=True), key
    # A NaN's sign and payload may differ (numba may commute an addition): not compared.
    number = ~np.isnan(want)
    assert np.array_equal(got[number].view(np.uint64), want[number].view(np.uint64)), key


def test_kernels_equal_the_laws_as_first_written(compiled):
    """Every diagnostic of every sample equals the original object code's."""
    for key, want in step_all(oracle=True).items():
        assert_bits(compiled[key], want, key)
    # The cases reach what they are for: holds, saturation and NaN.
    assert np.any(np.abs(compiled['gist 3'][:, 6]) == 0.5)
    assert np.isnan(compiled['gist 0'][101]).any()


def test_plain_python_gives_the_same_bits(compiled, plain_python):
    """GANTRY_JIT=0 runs the same source as plain Python: every output is equal, bitwise."""
    plain = plain_python(__file__, compiled)
    for key, want in compiled.items():
        assert_bits(plain[key], want, key)


def test_new_gains_give_new_kernel_parameters():
    """A controller built with other gains (as the runtime does between trials) uses them."""
    before = GIST.axis_controller(PAPER, 0, TS).step(0.01, 0.0, 0.0, 0.0, 0.0)
    law = GIST.axis_controller(dataclasses.replace(PAPER, k1=1.0), 0, TS)
    after = law.step(0.01, 0.0, 0.0, 0.0, 0.0)
    assert after.u_st == pytest.approx(10.0 * before.u_st, rel=1e-15)
    assert law.k == 1 and law.kernel()[1][0] == PAPER.lam


if __name__ == '__main__':
    # The GANTRY_JIT=0 side of test_plain_python_gives_the_same_bits.
    np.savez(Path(sys.argv[1]), **step_all(), **{'jit enabled': np.array(jit.ENABLED)})
