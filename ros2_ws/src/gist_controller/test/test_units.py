"""
The unit of every gain, derived from its law's equations and compared with its spec.

A unit is a vector of exponents over kg, m, s and A (N = kg m / s^2, Hz = 1/s). The spec's
unit string is parsed here; the expected unit is built from the law's equations, not read
from the code: e in m, s = lam e + e', phi = |s|^(1/2) sgn(s) + kc s, rho = phi' phi,
v(k+1) = v(k) - Ts rho, u_st = -k1 phi + k2 v, u_ilc = m - 2 q beta rho (u in A), and the
PID's design model Kf u = M y'' + Gamma y'.
"""

import dataclasses
import re
from fractions import Fraction

import pytest

from gist_controller.laws import BUILT_IN_LAWS

BASE = ('kg', 'm', 's', 'A')
DERIVED = {'N': {'kg': 1, 'm': 1, 's': -2}, 'Hz': {'s': -1}, 'samples': {}}
ONE: dict = {}


def times(*units, power=1):
    """Return the product of units (exponent dicts), raised to ``power``."""
    out: dict = {}
    for unit in units:
        for base, exp in unit.items():
            out[base] = out.get(base, 0) + Fraction(exp) * Fraction(power)
    return {b: e for b, e in out.items() if e != 0}


def per(a, b):
    """Return the unit a / b."""
    return times(a, times(b, power=-1))


def parse(text):
    """Parse a spec's unit: products (*), quotients (/), powers (^x) and parentheses."""
    tokens = re.findall(r'[A-Za-z]+|\d+(?:\.\d+)?|[*/^()]', text)
    position = 0

    def peek():
        return tokens[position] if position < len(tokens) else None

    def take():
        nonlocal position
        position += 1
        return tokens[position - 1]

    def factor():
        token = take()
        if token == '(':
            unit = product()
            assert take() == ')', text
        elif token == '1':
            unit = ONE
        elif token in BASE:
            unit = {token: 1}
        else:
            unit = DERIVED[token]
        if peek() == '^':
            take()
            unit = times(unit, power=Fraction(take()))
        return unit

    def product():
        unit = factor()
        while peek() in ('*', '/'):
            unit = times(unit, factor()) if take() == '*' else per(unit, factor())
        return unit

    unit = product() if tokens else ONE
    assert position == len(tokens), text
    return unit


def spec_units(law):
    """Return {field: parsed unit} of a law's gain fields."""
    gains = BUILT_IN_LAWS[law].gains_type
    return {f.name: parse(f.metadata['spec'].unit) for f in dataclasses.fields(gains)
            if 'spec' in f.metadata}


M, S, AMP = {'m': 1}, {'s': 1}, {'A': 1}
E = M                                      # e = y - r
E_RATE = per(M, S)                         # e'
LAM = per(E_RATE, E)                       # s = lam e + e': lam e has the unit of e'
SLIDING = E_RATE                           # s
PHI = times(SLIDING, power=Fraction(1, 2))  # |s|^(1/2) sgn(s)
KC = per(PHI, SLIDING)                     # kc s has the unit of |s|^(1/2)
RHO = times(per(PHI, SLIDING), PHI)        # phi' phi
V = times(S, RHO)                          # v(k+1) = v(k) - Ts rho
U = AMP                                    # the command: a current
SLIDING_UNITS = {'lam': LAM, 'k1': per(U, PHI), 'k2': per(U, V), 'kc': KC, 'u_max': U,
                 'epsilon': SLIDING}


def test_the_parser_reads_what_the_specs_write():
    """The parser itself: N*s/m is kg/s, 1/(m/s)^0.5 is s^0.5/m^0.5, a blank unit is one."""
    assert parse('N*s/m') == {'kg': 1, 's': -1}
    assert parse('1/(m/s)^0.5') == {'m': Fraction(-1, 2), 's': Fraction(1, 2)}
    assert parse('A*s^0.5/m^0.5') == {'A': 1, 's': Fraction(1, 2), 'm': Fraction(-1, 2)}
    assert parse('') == ONE and parse('Hz') == {'s': -1}


def test_the_internals_have_the_units_the_glossary_states():
    """rho has no unit (each of its three terms), so v is in seconds and k2 in A/s."""
    assert RHO == ONE
    assert times(KC, PHI) == ONE and times(KC, KC, SLIDING) == ONE  # rho's other terms
    assert V == S
    assert per(U, V) == {'A': 1, 's': -1}


@pytest.mark.parametrize('law', ['gist', 'st', 'gst'])
def test_each_super_twisting_gain_has_the_unit_of_its_equation(law):
    """lam, k1, k2, kc, epsilon, u_max of gist, st and gst: each as its term requires."""
    units = spec_units(law)
    for name, unit in units.items():
        if name in SLIDING_UNITS:
            assert unit == SLIDING_UNITS[name], (law, name, unit)
    assert {'lam', 'k1', 'k2', 'u_max'} <= set(units)


def test_the_learning_step_is_a_current():
    """u_ilc = m - 2 q beta rho: q beta is in A (the split is the spec's: q none, beta A)."""
    units = spec_units('gist')
    assert times(units['q'], units['beta'], RHO) == U


@pytest.mark.parametrize('law', ['pid', 'pid_ilc', 'noilc'])
def test_the_pid_design_model_is_consistent(law):
    """Kf u = M y'' + Gamma y': each term a force; the bandwidth a rate; lam as in s."""
    units = spec_units(law)
    force = times(units['model_k_f'], U)
    assert force == DERIVED['N']
    assert times(units['model_mass'], per(M, times(S, S))) == force
    assert times(units['model_damping'], per(M, S)) == force
    assert units['bandwidth'] == per(ONE, S)
    assert units['lam'] == LAM and units['u_max'] == U
