"""
The control laws a controller runs, found by name: five built in, more from plugins.

A law is a :class:`Law`: the dataclass of its gains (one block of the scenario, validated
by its field specs like every other value), a pure per-sample controller for one axis
(``reset()`` and ``step(y, y_dot, r, r_dot, memory) -> AxisOutput``), and, for a learning
law, its memory update between trials (``update(gains, signals) -> m_{i+1}``, shape
(N, 3)). The controller nodes and the offline loop build the axis controllers through
:meth:`Law.axis_controller`; the manager and the offline loop both learn through
:meth:`Law.next_profile`. The scenario's ``controller.law`` names the law:

===========  =================  ============================================================
name         gain block         what
===========  =================  ============================================================
``gist``     ``controller.*``   the paper's GIST-ILC (the default); learns m_{i+1} = u_ilc,i
``st``       ``st.*``           classic super-twisting (the GIST kernel with kc = q = 0)
``gst``      ``gst.*``          generalized super-twisting (the GIST kernel with q = 0)
``pid``      ``pid.*``          PID by pole placement on a stated design model
``pid_ilc``  ``pid_ilc.*``      that PID plus the PD-type ILC with a zero-phase Q-filter
===========  =================  ============================================================

**Plugins.** A distribution adds a law with an entry point in the group
:data:`ENTRY_POINT_GROUP` whose name is the law's name and whose object is a :class:`Law`
(see the README, "Write your own law"). A plugin cannot take a built-in name, and is
loaded only when a scenario names it or holds its gain block.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from importlib.metadata import entry_points
from typing import Any, Callable, Protocol

import numpy as np

from gantry_common.spec import ConfigError, param, validate_fields
from gist_controller.baselines import (PdIlcDesign, PidAxisController, PidDesign,
                                       design_pid_gains, pd_ilc_update)
from gist_controller.law import AxisOutput, ControllerGains, GistAxisController

ENTRY_POINT_GROUP = 'gantry.laws'
"""The entry-point group where plugin laws are found."""
DEFAULT_LAW = 'gist'


@dataclass(frozen=True)
class TrialSignals:
    """What a learning law sees of a finished trial i; arrays (N, 3) in axis order."""

    trial: int
    error: np.ndarray        # e = y - r, m
    error_rate: np.ndarray   # e' = y' - r', m/s
    u_ilc: np.ndarray        # the u_ilc diagnostic the controllers applied, A
    memory: np.ndarray       # m_i, A
    sample_time: float       # Ts, s


class AxisLaw(Protocol):
    """One axis' controller: what the nodes and the offline loop step."""

    def reset(self) -> None:
        """Start a trial."""

    def step(self, y: float, y_dot: float, r: float, r_dot: float,
             memory: float) -> AxisOutput:
        """Return this sample's output; ``memory`` is m_i(k) (A)."""


@dataclass(frozen=True)
class Law:
    """
    A control law: its gains, its per-axis controller and its learning between trials.

    ``make_controller(gains, axis_index, sample_time)`` returns a fresh :class:`AxisLaw`;
    ``update(gains, signals)`` returns m_{i+1} (N, 3), or is None for a law that does not
    learn (its memory stays zero). ``block`` is the prefix of the gain parameters (by
    default the law's name).
    """

    name: str
    gains_type: type
    make_controller: Callable[[Any, int, float], AxisLaw]
    update: Callable[[Any, TrialSignals], np.ndarray] | None = None
    block: str = ''

    def __post_init__(self) -> None:
        """Default the block to the name; check that the gains type is a dataclass."""
        if not self.block:
            object.__setattr__(self, 'block', self.name)
        if not dataclasses.is_dataclass(self.gains_type):
            raise TypeError(f'law {self.name!r}: gains_type must be a dataclass')

    def axis_controller(self, gains: Any, axis_index: int, sample_time: float) -> AxisLaw:
        """Return the controller of one axis (0, 1, 2 = X1, X2, Y) with these gains."""
        self.check_gains(gains)
        return self.make_controller(gains, axis_index, sample_time)

    def next_profile(self, gains: Any, signals: TrialSignals) -> np.ndarray:
        """Return m_{i+1} (N, 3) after trial ``signals.trial``; zeros if it does not learn."""
        if self.update is None:
            return np.zeros_like(signals.memory)
        profile = np.asarray(self.update(gains, signals), dtype=float)
        if profile.shape != signals.memory.shape:
            raise ValueError(f'law {self.name!r}: update returned shape {profile.shape}, '
                             f'expected {signals.memory.shape}')
        return profile

    def check_gains(self, gains: Any) -> None:
        """Raise TypeError unless ``gains`` is this law's gains type."""
        if type(gains) is not self.gains_type:
            raise TypeError(f'law {self.name!r} takes {self.gains_type.__name__}, got '
                            f'{type(gains).__name__}')


@dataclass(frozen=True)
class StGains:
    """Gains of the classic super-twisting law (the GIST kernel with kc = q = 0)."""

    lam: float = param('Slope lambda of s = lambda e + de/dt', '1/s', low=0.0, low_open=True,
                       read_only=False)
    k1: float = param('Super-twisting gain k1 on |s|^(1/2) sgn(s)', 'A*s^0.5/m^0.5',
                      low=0.0, low_open=True, read_only=False)
    k2: float = param('Super-twisting gain k2 on the integral state v', 'A', low=0.0,
                      low_open=True, read_only=False)
    u_max: float = param('Current saturation |u| <= u_max', 'A', low=0.0, low_open=True,
                         read_only=False)

    def __post_init__(self) -> None:
        """Validate every field."""
        validate_fields(self, 'st')


@dataclass(frozen=True)
class GstGains:
    """Gains of the generalized super-twisting law (the GIST kernel with q = 0)."""

    lam: float = param('Slope lambda of s = lambda e + de/dt', '1/s', low=0.0, low_open=True,
                       read_only=False)
    k1: float = param('Super-twisting gain k1 on phi', 'A*s^0.5/m^0.5', low=0.0,
                      low_open=True, read_only=False)
    k2: float = param('Super-twisting gain k2 on the integral state v', 'A', low=0.0,
                      low_open=True, read_only=False)
    kc: float = param('Linear-term gain kc', '1/(m/s)^0.5', low=0.0, read_only=False)
    u_max: float = param('Current saturation |u| <= u_max', 'A', low=0.0, low_open=True,
                         read_only=False)

    def __post_init__(self) -> None:
        """Validate every field."""
        validate_fields(self, 'gst')


def gist_without_learning(gains: StGains | GstGains) -> ControllerGains:
    """Return the GIST gains of a super-twisting law: no learning (q = beta = eps = 0)."""
    return ControllerGains(lam=gains.lam, k1=gains.k1, k2=gains.k2,
                           kc=getattr(gains, 'kc', 0.0), q=0.0, beta=0.0, epsilon=0.0,
                           u_max=gains.u_max)


def _gist_update(gains: ControllerGains, signals: TrialSignals) -> np.ndarray:
    return signals.u_ilc.copy()  # the paper: m_{i+1} = the u_ilc profile applied


def _pid_controller(design: PidDesign, axis: int, sample_time: float) -> PidAxisController:
    return PidAxisController(design_pid_gains(design)[axis], sample_time, design.u_max,
                             design.lam)


def _pd_ilc_update(design: PdIlcDesign, signals: TrialSignals) -> np.ndarray:
    gains = design_pid_gains(design)
    lp = np.array([design.learning_gain * g.kp for g in gains])
    ld = np.array([design.learning_gain * g.kd for g in gains])
    return pd_ilc_update(signals.memory, signals.error, signals.error_rate, lp, ld,
                         design.lead, design.q_cutoff, signals.sample_time)


BUILT_IN_LAWS: dict[str, Law] = {law.name: law for law in (
    Law('gist', ControllerGains,
        lambda g, axis, ts: GistAxisController(g, ts), _gist_update, block='controller'),
    Law('st', StGains, lambda g, axis, ts: GistAxisController(gist_without_learning(g), ts)),
    Law('gst', GstGains, lambda g, axis, ts: GistAxisController(gist_without_learning(g), ts)),
    Law('pid', PidDesign, _pid_controller),
    Law('pid_ilc', PdIlcDesign, _pid_controller, _pd_ilc_update),
)}
"""The laws every install has."""


@functools.lru_cache(maxsize=1)
def _plugin_entry_points() -> dict[str, Any]:
    found = {}
    for point in entry_points(group=ENTRY_POINT_GROUP):
        if point.name in BUILT_IN_LAWS:
            raise ConfigError(f'entry point {point.name} = {point.value} ({ENTRY_POINT_GROUP}):'
                              ' that name is a built-in law; choose another')
        found[point.name] = point
    return found


def law_names() -> tuple[str, ...]:
    """Return every law's name: the built-in ones, then the plugins'."""
    return tuple(BUILT_IN_LAWS) + tuple(sorted(_plugin_entry_points()))


@functools.lru_cache(maxsize=None)
def law_named(name: str) -> Law:
    """Return the law ``name``; ConfigError names the known laws or the broken plugin."""
    if name in BUILT_IN_LAWS:
        return BUILT_IN_LAWS[name]
    point = _plugin_entry_points().get(name)
    if point is None:
        raise ConfigError(f'controller.law = {name!r}: unknown law; known: '
                          f'{", ".join(law_names())}')
    try:
        law = point.load()
    except Exception as exc:  # a plugin's import error, whatever it is, is its own
        raise ConfigError(f'law {name!r}: loading {point.value} failed: {exc}') from exc
    if not isinstance(law, Law) or law.name != name:
        raise ConfigError(f'law {name!r}: {point.value} must be a gist_controller.laws.Law '
                          f'named {name!r}')
    return law


def law_of_block(block: str) -> Law | None:
    """Return the law whose gain block is ``block`` (None: no law has it)."""
    for law in BUILT_IN_LAWS.values():
        if law.block == block:
            return law
    if block in _plugin_entry_points():
        law = law_named(block)
        return law if law.block == block else None
    return None

