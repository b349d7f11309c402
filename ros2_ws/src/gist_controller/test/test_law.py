"""
Unit tests of the GIST law (paper eqs. 5-8 and 21) in gist_controller.laws.gist.

Expected values come from the paper's formulas, written out here independently.
"""

import dataclasses
import math

import numpy as np
import pytest

from gantry_common.spec import ConfigError
from gist_controller.kernels import GS_V, phi_of, rho_of, sgn
from gist_controller.laws import DIAGNOSTIC_FIELDS, AxisOutput
from gist_controller.laws.gist import LAW as GIST, GistGains

TS = 1e-3
PAPER = GistGains(lam=5.0, k1=0.1, k2=0.1, kc=0.1, q=1.5, beta=0.1, epsilon=0.001,
                  u_max=10.0, learning_lead=0)


def paper_phi(s, kc):
    """
    Return phi = |s|^(1/2) sgn(s) + kc s (paper eq. 7).
    """
    return math.copysign(math.sqrt(abs(s)), s) + kc * s if s != 0.0 else 0.0


def paper_rho(s, kc):
    """
    Return rho = 1/2 sgn(s) + 3/2 kc |s|^(1/2) sgn(s) + kc^2 s (paper eq. 8).
    """
    if s == 0.0:
        return 0.0
    sign = math.copysign(1.0, s)
    return 0.5 * sign + 1.5 * kc * math.sqrt(abs(s)) * sign + kc * kc * s


# Python floats: the law is written for float inputs (see test_sgn_of_numpy_scalar).
S_VALUES = np.concatenate([np.logspace(-6, 2, 41), -np.logspace(-6, 2, 41)]).tolist()


@pytest.mark.parametrize('kc', [0.0, 0.1, 2.0])
def test_rho_is_phi_prime_times_phi(kc):
    """
    rho = (d phi / ds) phi, with d phi / ds from central differences away from s = 0.

    h = 1e-5 |s| keeps the difference on one side of 0. The truncation error is
    ~(h / s)^2 ~ 1e-10 relative and the round-off ~eps / 1e-5 ~ 1e-11, so rel 1e-7 is
    tight against a wrong coefficient (e.g. 3/2 -> 1) which is an O(1) change.
    """
    for s in S_VALUES:
        h = 1e-5 * abs(s)
        dphi = (phi_of(s + h, kc) - phi_of(s - h, kc)) / (2.0 * h)
        assert rho_of(s, kc) == pytest.approx(dphi * phi_of(s, kc), rel=1e-7), s


@pytest.mark.parametrize('kc', [0.0, 0.1, 2.0])
def test_phi_and_rho_match_paper(kc):
    """
    phi_of and rho_of are the paper's eqs. 7 and 8, and are odd in s.
    """
    for s in S_VALUES:
        assert phi_of(s, kc) == pytest.approx(paper_phi(s, kc), rel=1e-14)
        assert rho_of(s, kc) == pytest.approx(paper_rho(s, kc), rel=1e-14)
        assert phi_of(-s, kc) == -phi_of(s, kc)
        assert rho_of(-s, kc) == -rho_of(s, kc)


def test_sgn():
    """
    sgn is the signum with sgn(0) = 0; phi(0) = rho(0) = 0.
    """
    assert sgn(0.0) == 0
    assert sgn(-0.0) == 0
    assert sgn(3.2) == 1
    assert sgn(1e-300) == 1
    assert sgn(-7.0) == -1
    assert phi_of(0.0, 0.1) == 0.0
    assert rho_of(0.0, 0.1) == 0.0


def test_sgn_of_numpy_scalar():
    """
    sgn accepts numpy float64, which is a subclass of float.
    """
    assert isinstance(np.float64(2.0), float)
    assert sgn(np.float64(2.0)) == 1
    assert sgn(np.float64(-2.0)) == -1


def random_samples(count, seed):
    """
    Return a list of (y, y_dot, r, r_dot) with |s| spread over several decades.
    """
    rng = np.random.default_rng(seed)
    scale = 10.0 ** rng.uniform(-5, 0, size=(count, 1))
    return (rng.normal(size=(count, 4)) * scale).tolist()


def test_kc_zero_is_classic_super_twisting():
    """
    With kc = 0 and q = 0 the law is u = -k1 |s|^0.5 sgn(s) + k2 v, v' = -1/2 sgn(s).

    s = lam (y - r) + (y_dot - r_dot) as the law documents; the reference model is a
    separate plain implementation, stepped in lockstep.
    """
    gains = dataclasses.replace(PAPER, kc=0.0, q=0.0, k1=0.7, k2=1.3)
    controller = GIST.axis_controller(gains, 0, TS)
    controller.reset()
    v = 0.0
    for y, y_dot, r, r_dot in random_samples(300, 1):
        s = gains.lam * (y - r) + (y_dot - r_dot)
        sign = (s > 0) - (s < 0)
        u = -gains.k1 * math.sqrt(abs(s)) * sign + gains.k2 * v
        out = controller.step(y, y_dot, r, r_dot, 0.0)
        assert abs(u) < gains.u_max, 'keep away from saturation for this comparison'
        # Identical operations up to evaluation order: a few ulps.
        assert out.s == pytest.approx(s, rel=1e-13, abs=1e-18)
        assert out.u == pytest.approx(u, rel=1e-12, abs=1e-15)
        assert out.u_ilc == 0.0
        v = v - TS * 0.5 * sign
    assert controller.state[GS_V] == pytest.approx(v, rel=1e-12, abs=1e-15)


def test_feedback_sign_is_negative():
    """
    A carriage ahead of the reference (y > r, s > 0) is pushed back (u < 0), and vice versa.
    """
    gains = dataclasses.replace(PAPER, q=0.0)
    for offset in (1e-4, 0.01):
        ahead = GIST.axis_controller(gains, 0, TS).step(0.05 + offset, 0.0, 0.05, 0.0, 0.0)
        behind = GIST.axis_controller(gains, 0, TS).step(0.05 - offset, 0.0, 0.05, 0.0, 0.0)
        assert ahead.s > 0.0 and ahead.u < 0.0
        assert behind.s < 0.0 and behind.u > 0.0


def learning(out, memory, gains):
    """
    Return the learning update m(k) - 2 q beta rho(k) of paper eq. 21.
    """
    return memory - 2.0 * gains.q * gains.beta * paper_rho(out.s, gains.kc)


def test_hold_rule():
    """
    Paper eq. 21: learn while |s| > eps, otherwise hold the previous sample's u_ilc.

    At k = 0 the hold value is m(0); later it is u_ilc(k-1) of this trial, not m(k).
    The boundary |s| == eps holds.
    """
    gains = dataclasses.replace(PAPER, epsilon=0.01)
    memory = [0.7, -0.4, 2.5, 3.1, 1.9, -0.8]
    # (y, y_dot, r, r_dot): s = lam (y - r) + y_dot - r_dot; y = r keeps s = y_dot - r_dot.
    rows = [
        (0.2, 0.004, 0.2, 0.0),    # k=0 |s| = 0.004 <= eps: m(0)
        (0.2, 0.3, 0.2, 0.0),      # k=1 |s| > eps: m(1) - 2 q beta rho
        (0.2, -0.005, 0.2, 0.0),   # k=2 hold: u_ilc(1)
        (0.2, 0.01, 0.2, 0.0),     # k=3 |s| == eps: hold u_ilc(2) = u_ilc(1)
        (0.2, -0.5, 0.2, 0.0),     # k=4 learn again, s < 0
        (0.2, 0.0, 0.2, 0.0),      # k=5 s = 0: hold u_ilc(4)
    ]
    controller = GIST.axis_controller(gains, 0, TS)
    outs = [controller.step(*row, memory[k]) for k, row in enumerate(rows)]
    assert [abs(o.s) > gains.epsilon for o in outs] == [False, True, False, False, True,
                                                        False]
    assert outs[3].s == gains.epsilon
    assert outs[0].u_ilc == memory[0]
    u1 = learning(outs[1], memory[1], gains)
    assert outs[1].u_ilc == pytest.approx(u1, rel=1e-14)
    assert outs[1].u_ilc != memory[1]
    assert outs[2].u_ilc == outs[1].u_ilc
    assert outs[3].u_ilc == outs[1].u_ilc
    u4 = learning(outs[4], memory[4], gains)
    assert outs[4].u_ilc == pytest.approx(u4, rel=1e-14)
    assert outs[5].u_ilc == outs[4].u_ilc
    # The command sums both parts (no saturation here).
    for o in outs:
        assert o.u == pytest.approx(o.u_st + o.u_ilc, rel=1e-15)


def test_hold_after_learning_at_first_sample_and_after_reset():
    """
    A hold at k = 1 keeps u_ilc(0); after reset() a hold at k = 0 takes m(0) again.
    """
    gains = dataclasses.replace(PAPER, epsilon=0.01)
    controller = GIST.axis_controller(gains, 0, TS)
    first = controller.step(0.0, 0.5, 0.0, 0.0, 1.0)
    assert first.u_ilc == pytest.approx(learning(first, 1.0, gains), rel=1e-14)
    held = controller.step(0.0, 0.0, 0.0, 0.0, -6.0)
    assert held.u_ilc == first.u_ilc
    controller.reset()
    again = controller.step(0.0, 0.0, 0.0, 0.0, -6.0)
    assert again.u_ilc == -6.0


def test_v_integrator():
    """
    The reported v is v(k) before the update; v(k+1) = v(k) - Ts rho(k); reset zeroes it.
    """
    gains = PAPER
    controller = GIST.axis_controller(gains, 0, TS)
    v = 0.0
    for y, y_dot, r, r_dot in random_samples(200, 2):
        out = controller.step(y, y_dot, r, r_dot, 0.0)
        assert out.v == pytest.approx(v, rel=1e-12, abs=1e-15)
        assert out.rho == pytest.approx(paper_rho(out.s, gains.kc), rel=1e-14)
        assert out.phi == pytest.approx(paper_phi(out.s, gains.kc), rel=1e-14)
        assert out.u_st == pytest.approx(-gains.k1 * out.phi + gains.k2 * v, rel=1e-12,
                                         abs=1e-15)
        v = v - TS * out.rho
        assert controller.state[GS_V] == pytest.approx(v, rel=1e-12, abs=1e-15)
    assert controller.state[GS_V] != 0.0
    controller.reset()
    assert controller.state[GS_V] == 0.0
    assert controller.step(0.0, 0.0, 0.0, 0.0, 0.0).v == 0.0


def test_zero_sliding_variable_leaves_v():
    """
    With s = 0 exactly, rho = 0 and v does not change.
    """
    controller = GIST.axis_controller(PAPER, 0, TS)
    controller.step(0.0, 1.0, 0.0, 0.0, 0.0)
    v = controller.state[GS_V]
    assert v != 0.0
    out = controller.step(0.03, 0.0, 0.03, 0.0, 0.0)
    assert out.s == 0.0 and out.rho == 0.0
    assert controller.state[GS_V] == v


def test_saturation():
    """
    The command is clipped to +-u_max; u_st and u_ilc are reported unclipped.
    """
    gains = dataclasses.replace(PAPER, u_max=2.0)
    high = GIST.axis_controller(gains, 0, TS).step(-1e4, 0.0, 0.0, 0.0, 0.0)
    assert high.u_st + high.u_ilc > gains.u_max
    assert high.u == gains.u_max
    low = GIST.axis_controller(gains, 0, TS).step(1e4, 0.0, 0.0, 0.0, 0.0)
    assert low.u_st + low.u_ilc < -gains.u_max
    assert low.u == -gains.u_max
    no_learning = dataclasses.replace(gains, q=0.0)
    fed = GIST.axis_controller(no_learning, 0, TS).step(0.0, 0.0, 0.0, 0.0, 50.0)
    assert fed.u_ilc == 50.0
    assert fed.u == gains.u_max
    inside = GIST.axis_controller(no_learning, 0, TS).step(0.0, 0.0, 0.0, 0.0, 1.5)
    assert inside.u == 1.5


def test_output_fields():
    """
    The diagnostics are s, phi, rho, v, u_st, u_ilc, u in this order.
    """
    assert DIAGNOSTIC_FIELDS == ('s', 'phi', 'rho', 'v', 'u_st', 'u_ilc', 'u')
    assert AxisOutput._fields == DIAGNOSTIC_FIELDS


@pytest.mark.parametrize('change, name', [
    ({'lam': 0.0}, 'controller.lam'),
    ({'lam': -5.0}, 'controller.lam'),
    ({'k1': 0.0}, 'controller.k1'),
    ({'kc': -0.1}, 'controller.kc'),
    ({'q': -1.0}, 'controller.q'),
    ({'epsilon': -1e-3}, 'controller.epsilon'),
    ({'u_max': 0.0}, 'controller.u_max'),
    ({'beta': 'large'}, 'controller.beta'),
])
def test_gains_validation(change, name):
    """
    Out-of-range or mistyped gains raise ConfigError naming the gain.
    """
    with pytest.raises(ConfigError, match=name.replace('.', r'\.')):
        dataclasses.replace(PAPER, **change)


def test_gains_accept_zero_kc_and_q():
    """
    kc = 0 (classic super-twisting) and q = 0 (no learning) are admissible.
    """
    gains = dataclasses.replace(PAPER, kc=0.0, q=0.0)
    assert gains.kc == 0.0 and gains.q == 0.0
