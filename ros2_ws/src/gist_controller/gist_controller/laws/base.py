"""
What every law is made of: its gains, its axis controller, its learning, its kernel.

A :class:`Law` names its gains dataclass, how to build one axis's controller (an
:class:`AxisLaw`), and, for a learning law, its memory update between trials. A law whose
step is one of the compiled kernels of :mod:`gist_controller.kernels` states it with
``kernel(gains, axis_index, sample_time) -> (kind, parameters)``: its controllers are then
:class:`KernelAxisController` objects, which the offline trial kernel runs in one compiled
call (:class:`CompiledAxisLaw`); any other controller is stepped sample by sample.

The gain fields that several laws share are declared once here (:func:`lam_field`,
:func:`k1_field`, ...), each with one description; the super-twisting laws' gains extend
:class:`SlidingGains`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Callable, ClassVar, NamedTuple, Protocol, runtime_checkable

import numpy as np

from gantry_common.interface import DIAGNOSTIC_FIELDS as INTERFACE_FIELDS
from gantry_common.spec import param, validate_fields
from gist_controller import kernels


def lam_field(note: str = '') -> Any:
    """Return the field of lambda, the slope of the sliding variable (``note``: its use)."""
    return param('Slope lambda of the sliding variable s = lambda e + de/dt' + note, '1/s',
                 low=0.0, low_open=True, read_only=False)


def k1_field() -> Any:
    """Return the field of the super-twisting gain k1."""
    return param('Super-twisting gain k1 on phi = |s|^(1/2) sgn(s) + kc s', 'A*s^0.5/m^0.5',
                 low=0.0, low_open=True, read_only=False)


def k2_field() -> Any:
    """Return the field of the super-twisting gain k2."""
    return param('Super-twisting gain k2 on the integral state v (in s)', 'A/s', low=0.0,
                 low_open=True, read_only=False)


def kc_field() -> Any:
    """Return the field of the linear-term gain kc of phi."""
    return param('Linear-term gain kc of phi (0 = classic super-twisting)', '1/(m/s)^0.5',
                 low=0.0, read_only=False)


def u_max_field() -> Any:
    """Return the field of the current saturation."""
    return param('Current saturation |u| <= u_max', 'A', low=0.0, low_open=True,
                 read_only=False)


@dataclass(frozen=True)
class SlidingGains:
    """
    The gains every super-twisting law starts with: lam, k1, k2 (st, gst and gist add theirs).

    A subclass names its scenario block in ``BLOCK``; its fields follow these, in order.
    """

    BLOCK: ClassVar[str] = ''
    lam: float = lam_field()
    k1: float = k1_field()
    k2: float = k2_field()

    def __post_init__(self) -> None:
        """Validate every field (errors name the block's parameters)."""
        validate_fields(self, self.BLOCK)


class AxisOutput(NamedTuple):
    """The command of one sample and the law's internals that produced it."""

    s: float
    phi: float
    rho: float
    v: float
    u_st: float
    u_ilc: float
    u: float


DIAGNOSTIC_FIELDS = AxisOutput._fields
"""Names of the per-sample diagnostics, in message and file order."""
if DIAGNOSTIC_FIELDS != INTERFACE_FIELDS:
    raise ImportError('AxisOutput fields are out of step with gantry_common.interface')


@dataclass(frozen=True)
class TrialSignals:
    """What a learning law sees of a finished trial i; arrays (N, 3) in axis order."""

    trial: int
    error: np.ndarray        # e = y - r, m
    error_rate: np.ndarray   # e' = y' - r', m/s
    u_ilc: np.ndarray        # the u_ilc diagnostic the controllers applied, A
    memory: np.ndarray       # m_i, A
    sample_time: float       # Ts, s
    reference_rate: np.ndarray | None = None  # r' (N,), m/s: for a model linearised along it


class AxisLaw(Protocol):
    """One axis' controller: what the nodes and the offline loop step."""

    def reset(self) -> None:
        """Start a trial."""

    def step(self, y: float, y_dot: float, r: float, r_dot: float,
             memory: float) -> AxisOutput:
        """Return this sample's output; ``memory`` is m_i(k) (A)."""


@runtime_checkable
class CompiledAxisLaw(Protocol):
    """An axis controller that the offline trial kernel can run in its compiled loop."""

    def kernel(self) -> tuple[int, np.ndarray]:
        """Return its kernel kind and parameter array (:mod:`gist_controller.kernels`)."""


KernelOf = Callable[[Any, int, float], tuple[int, np.ndarray]]
"""``kernel(gains, axis_index, sample_time) -> (kind, parameters)`` of a compiled law."""


class KernelAxisController:
    """
    One carriage's law stepped by a compiled kernel: its parameters and its state.

    A trial is :meth:`reset` followed by one :meth:`step` per sample k = 0..N-1; each
    step is one call of the kernel's step function (``gist_step`` or ``pid_step``).
    """

    def __init__(self, kind: int, params: np.ndarray) -> None:
        """Hold the kernel kind and its parameters (read only), compile, and reset."""
        self.kind = kind
        self.params = params
        self._reset, self._step = kernels.KERNEL_FUNCTIONS[kind]
        self._state = np.zeros(kernels.LAW_STATE_LEN)
        kernels.warm_up(kind, params)
        self._reset(self._state)

    def kernel(self) -> tuple[int, np.ndarray]:
        """Return the kernel kind and parameters (:class:`CompiledAxisLaw`)."""
        return self.kind, self.params

    @property
    def state(self) -> np.ndarray:
        """Return a copy of the kernel's state array (its ``GS_*`` or ``PS_*`` entries)."""
        return self._state.copy()

    @property
    def k(self) -> int:
        """Return the number of samples stepped in this trial."""
        return int(self._state[kernels.STATE_K])

    def reset(self) -> None:
        """Start a trial: the kernel's state back to its start."""
        self._reset(self._state)

    def step(self, y: float, y_dot: float, r: float, r_dot: float,
             memory: float) -> AxisOutput:
        """
        Return the command for this sample and advance the law by one sample.

        ``y, y_dot`` are the measurement (m, m/s), ``r, r_dot`` the reference sample and
        ``memory`` the previous trial's memory at this sample, m_i(k) (A).
        """
        return AxisOutput(*self._step(self.params, self._state, float(y), float(y_dot),
                                      float(r), float(r_dot), float(memory)))


@dataclass(frozen=True)
class Law:
    """
    A control law: its gains, its per-axis controller and its learning between trials.

    ``make_controller(gains, axis_index, sample_time)`` returns a fresh :class:`AxisLaw`;
    a compiled law gives ``kernel`` instead, and its controllers are
    :class:`KernelAxisController` objects. ``update(gains, signals)`` returns m_{i+1}
    (N, 3), or is None for a law that does not learn (its memory stays zero). ``block`` is
    the prefix of the gain parameters (by default the law's name).
    """

    name: str
    gains_type: type
    make_controller: Callable[[Any, int, float], AxisLaw] | None = None
    update: Callable[[Any, TrialSignals], np.ndarray] | None = None
    block: str = ''
    kernel: KernelOf | None = None

    def __post_init__(self) -> None:
        """Default the block to the name; check the gains type and the controller maker."""
        if not self.block:
            object.__setattr__(self, 'block', self.name)
        if not dataclasses.is_dataclass(self.gains_type):
            raise TypeError(f'law {self.name!r}: gains_type must be a dataclass')
        if (self.make_controller is None) == (self.kernel is None):
            raise TypeError(f'law {self.name!r}: give make_controller or kernel (one)')

    def axis_controller(self, gains: Any, axis_index: int, sample_time: float) -> AxisLaw:
        """Return the controller of one axis (0, 1, 2 = X1, X2, Y) with these gains."""
        self.check_gains(gains)
        if self.kernel is not None:
            return KernelAxisController(*self.kernel(gains, axis_index, sample_time))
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
