"""
Classic super-twisting: the GIST kernel with kc = q = 0 (no learning).

Per sample, ``s = lam e + e'``, ``u = sat(-k1 |s|^(1/2) sgn(s) + k2 v, u_max)`` with
``v(k+1) = v(k) - Ts sgn(s)/2``; the memory stays zero. Its gain block is ``st.*``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from gist_controller import kernels
from gist_controller.laws import gist
from gist_controller.laws.base import Law, SlidingGains, u_max_field


@dataclass(frozen=True)
class StGains(SlidingGains):
    """Gains of the classic super-twisting law: lam, k1, k2, u_max."""

    BLOCK: ClassVar[str] = 'st'
    u_max: float = u_max_field()


def as_gist(gains: SlidingGains, kc: float = 0.0) -> gist.GistGains:
    """Return the GIST gains of a super-twisting law (st, gst): no learning, q = beta = eps = 0."""
    return gist.GistGains(lam=gains.lam, k1=gains.k1, k2=gains.k2, kc=kc, q=0.0, beta=0.0,
                          epsilon=0.0, u_max=gains.u_max, learning_lead=0)


def kernel(gains: StGains, axis: int, sample_time: float) -> tuple[int, np.ndarray]:
    """Return the compiled GIST kernel with these gains and kc = q = 0."""
    return kernels.LAW_GIST, gist.kernel_params(as_gist(gains), sample_time)


LAW = Law('st', StGains, kernel=kernel)
