"""The law registry: built-in laws against independent arithmetic, plugins, bad names."""

from __future__ import annotations

import dataclasses
import math
from importlib.metadata import EntryPoint

import numpy as np
import pytest

from gantry_common.spec import ConfigError
from ilc_core.scenario_file import load_scenario
from gist_controller import laws
from gist_controller.laws.pid import design_pid_gains
from gist_controller.laws import BUILT_IN_LAWS, Law, TrialSignals, law_named

SCENARIO = load_scenario()
TS = SCENARIO.timing.sample_time


def test_unknown_law_names_the_known_ones():
    """A misspelt law is refused with the list of laws."""
    with pytest.raises(ConfigError, match="'pdi': unknown law; known: gist, st, gst, pid"):
        law_named('pdi')


def test_a_law_needs_its_gain_block():
    """controller.law = pid without a pid block is refused, naming the block."""
    with pytest.raises(ConfigError, match=r'needs its gain block pid\.\*'):
        dataclasses.replace(SCENARIO, law='pid', gain_blocks={})


def test_wrong_gains_type_is_refused():
    """A law's controller is built only from its own gains type."""
    with pytest.raises(TypeError, match='takes PidDesign'):
        BUILT_IN_LAWS['pid'].axis_controller(SCENARIO.law_gains, 0, TS)


def test_super_twisting_first_samples_match_the_formula():
    """st: u = -k1 |s|^(1/2) sgn(s) + k2 v + m(k), v(k+1) = v(k) - Ts sgn(s)/2 (q = 0)."""
    gains = SCENARIO.gain_blocks['st']
    axis = BUILT_IN_LAWS['st'].axis_controller(gains, 0, TS)
    axis.reset()
    v = 0.0
    for y, y_dot in ((1e-3, -2e-3), (-4e-4, 1e-3), (2e-5, 0.0)):
        s = gains.lam * y + y_dot
        sign = math.copysign(1.0, s)
        out = axis.step(y, y_dot, 0.0, 0.0, 0.7)  # feedforward only: the law never learns
        assert out.u == pytest.approx(-gains.k1 * math.sqrt(abs(s)) * sign + gains.k2 * v
                                      + 0.7, rel=1e-12)
        assert out.u_ilc == 0.7
        v -= TS * 0.5 * sign


def test_pid_design_places_a_triple_pole():
    """The pid block's gains put all three closed-loop poles of each axis at -2 pi f."""
    design = SCENARIO.gain_blocks['pid']
    w = 2.0 * math.pi * design.bandwidth
    for g, mass, damping in zip(design_pid_gains(design), design.model_mass,
                                design.model_damping):
        kf = design.model_k_f
        roots = np.roots([mass, damping + kf * g.kd, kf * g.kp, kf * g.ki])
        assert np.allclose(roots.real, -w, rtol=1e-3) and np.allclose(roots.imag, 0, atol=2.0)
        assert g.tau_d == pytest.approx(1.0 / (design.derivative_filter * w))


def test_the_pid_design_model_is_the_nominal_plant():
    """The default file designs the PID on the nominal plant's per-axis models, exactly."""
    p = SCENARIO.plant
    for block in ('pid', 'pid_ilc', 'noilc'):
        design = SCENARIO.gain_blocks[block]
        assert design.model_mass == (p.mass_x1, p.mass_x2, p.m_e)
        assert design.model_damping == (p.gamma_1, p.gamma_2, p.gamma_e)
        assert design.model_k_f == p.k_f


def test_learning_laws_and_the_others():
    """gist proposes the u_ilc applied, pid keeps zero, pid_ilc moves against the error."""
    n = 50
    rng = np.random.default_rng(1)
    error = rng.normal(0, 1e-5, (n, 3))
    signals = TrialSignals(1, error, np.zeros((n, 3)), rng.normal(0, 1, (n, 3)),
                           np.zeros((n, 3)), TS)
    assert np.array_equal(BUILT_IN_LAWS['gist'].next_profile(SCENARIO.law_gains, signals),
                          signals.u_ilc)
    assert not np.any(BUILT_IN_LAWS['pid'].next_profile(SCENARIO.gain_blocks['pid'], signals))
    ilc = SCENARIO.gain_blocks['pid_ilc']
    unfiltered = dataclasses.replace(ilc, q_cutoff=0.0)
    step = BUILT_IN_LAWS['pid_ilc'].next_profile(unfiltered, signals)
    kp = np.array([g.kp for g in design_pid_gains(ilc)])
    assert np.allclose(step[:-1], -ilc.learning_gain * kp * error[1:], rtol=1e-12)


def test_a_plugin_cannot_take_a_built_in_name(monkeypatch):
    """An entry point named like a built-in law is an error, not a silent override."""
    point = EntryPoint('pid', 'somebody.law:LAW', laws.ENTRY_POINT_GROUP)
    monkeypatch.setattr(laws, 'entry_points', lambda group: [point])
    laws._plugin_entry_points.cache_clear()
    try:
        with pytest.raises(ConfigError, match='that name is a built-in law'):
            laws.law_names()
    finally:
        monkeypatch.undo()
        laws._plugin_entry_points.cache_clear()


def test_a_broken_plugin_is_named(monkeypatch):
    """A plugin that does not import, or is not a Law, is refused with its entry point."""
    points = [EntryPoint('broken', 'no_such_module_here:LAW', laws.ENTRY_POINT_GROUP),
              EntryPoint('notalaw', 'math:pi', laws.ENTRY_POINT_GROUP)]
    monkeypatch.setattr(laws, 'entry_points', lambda group: points)
    laws._plugin_entry_points.cache_clear()
    laws.law_named.cache_clear()
    try:
        with pytest.raises(ConfigError, match='no_such_module_here:LAW failed'):
            law_named('broken')
        with pytest.raises(ConfigError, match='must be a gist_controller.laws.Law'):
            law_named('notalaw')
    finally:
        monkeypatch.undo()
        laws._plugin_entry_points.cache_clear()
        laws.law_named.cache_clear()


def test_an_update_of_the_wrong_shape_is_refused():
    """A law whose update returns another shape fails loudly, before anything is stored."""
    bad = Law('bad', type(SCENARIO.law_gains), lambda g, a, ts: None,
              lambda g, s: np.zeros((3, 3)))
    signals = TrialSignals(1, *(np.zeros((10, 3)) for _ in range(4)), TS)
    with pytest.raises(ValueError, match=r'shape \(3, 3\), expected \(10, 3\)'):
        bad.next_profile(SCENARIO.law_gains, signals)
