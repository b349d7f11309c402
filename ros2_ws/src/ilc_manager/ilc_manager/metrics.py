"""
The Table II indices of one trial, plus the chattering measure tv_u.

Every index is over samples k = 0..N-1, each taken before u(k) is applied::

    x   = (y1 + y2) / 2          e_x = x - r        e_y = yy - r
    e_d = |x - yy| / sqrt(2)     (distance from the line y = x: the trajectory error)
    tv_u_j = sum_{k=1}^{N-1} |u_j(k) - u_j(k-1)|
"""

from __future__ import annotations

import math

import numpy as np

METRIC_KEYS = (
    'rmse', 'maxae', 'rmse_ex', 'maxae_ex', 'rmse_ey', 'maxae_ey',
    'rmssv_s1', 'rmssv_s2', 'rmssv_sy', 'maxasv_s1', 'maxasv_s2', 'maxasv_sy',
    'tv_u_x1', 'tv_u_x2', 'tv_u_y',
)
"""The per-iteration keys of summary.json and metrics.csv, in order."""


def rms(signal: np.ndarray) -> float:
    """Return the root-mean-square value of a 1-D signal."""
    return float(np.sqrt(np.mean(np.square(signal))))


def max_abs(signal: np.ndarray) -> float:
    """Return the maximum absolute value of a 1-D signal."""
    return float(np.max(np.abs(signal)))


def total_variation(signal: np.ndarray) -> float:
    """Return sum |u(k) - u(k-1)| over k = 1..N-1."""
    return float(np.sum(np.abs(np.diff(signal))))


def trial_metrics(position: np.ndarray, reference: np.ndarray, sliding: np.ndarray,
                  command: np.ndarray) -> dict[str, float]:
    """
    Return the indices of one trial.

    ``position``, ``sliding`` and ``command`` have shape (N, 3) in axis order (x1, x2, y);
    ``reference`` has shape (N,).
    """
    x = 0.5 * (position[:, 0] + position[:, 1])
    yy = position[:, 2]
    e_x = x - reference
    e_y = yy - reference
    e_d = np.abs(x - yy) / math.sqrt(2.0)
    out = {
        'rmse': rms(e_d), 'maxae': max_abs(e_d),
        'rmse_ex': rms(e_x), 'maxae_ex': max_abs(e_x),
        'rmse_ey': rms(e_y), 'maxae_ey': max_abs(e_y),
    }
    for j, name in enumerate(('s1', 's2', 'sy')):
        out[f'rmssv_{name}'] = rms(sliding[:, j])
    for j, name in enumerate(('s1', 's2', 'sy')):
        out[f'maxasv_{name}'] = max_abs(sliding[:, j])
    for j, name in enumerate(('x1', 'x2', 'y')):
        out[f'tv_u_{name}'] = total_variation(command[:, j])
    return {key: out[key] for key in METRIC_KEYS}
