"""
The scores of a run's iterations, beyond the Table II indices of each one.

A run is judged by three errors (:mod:`ilc_core.metrics`): the trajectory error
e_d = |x - y| / sqrt(2) (the distance from the line y = x, which cancels a lag common to both
axes), and the tracking errors e_x = (y1 + y2) / 2 - r of the X carriages and e_y = y - r of
the Y carriage (the paper's Fig. 7). :func:`run_score` condenses the per-iteration rows of
:func:`gantry_experiments.studies.methods.run_method` into one :class:`Score`: the worst
MaxAE of each error from iteration :data:`FIRST_SCORED` on and the final tv_u of each axis;
:func:`judged_by` names the error a verdict judges by (the worst of the three).
:func:`worst_maxae` (of e_d alone) and :func:`tv_u_drift` (how far the chattering grows after
that iteration) take the same rows.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping, Sequence

from gantry_common.interface import AXES

FIRST_SCORED = 4
"""The first iteration the worst-MaxAE score counts (the issue's "iterations 4-N")."""
ERRORS = {'e_d': 'maxae', 'e_x': 'maxae_ex', 'e_y': 'maxae_ey'}
"""Each judged error and its per-iteration MaxAE key (of ``run_method``'s rows)."""
SCORE_KEYS = {'e_d': 'worst_maxae', 'e_x': 'worst_maxae_ex', 'e_y': 'worst_maxae_ey'}
"""Each judged error and the key of its worst MaxAE in a score (and a matrix cell)."""
SCORE_NOTE = (
    f'worst_maxae, worst_maxae_ex, worst_maxae_ey = the highest MaxAE over iterations '
    f'{FIRST_SCORED}..N of the trajectory error e_d = |x - y|/sqrt(2), of the X tracking error '
    'e_x = (y1 + y2)/2 - r and of the Y tracking error e_y = y - r (m); worst_error = the '
    'highest of the three, judged_by = which of them it is (inf = diverged or tripped)')
"""What the score columns of a table mean."""


def worst_of(rows: Sequence[Mapping[str, float]], key: str, first: int = FIRST_SCORED) -> float:
    """Return the highest ``key`` over iterations ``first``..N (all of them if N < first)."""
    scored = [r[key] for r in rows if r['iteration'] >= first] or [r[key] for r in rows]
    if not scored or not all(math.isfinite(v) for v in scored):
        return math.inf
    return max(scored)


def worst_maxae(rows: Sequence[Mapping[str, float]], first: int = FIRST_SCORED) -> float:
    """Return the highest MaxAE of e_d over iterations ``first``..N (all if N < first)."""
    return worst_of(rows, 'maxae', first)


def tv_u_drift(rows: Sequence[Mapping[str, float]], first: int = FIRST_SCORED) -> float:
    """Return max over iterations >= first of tv_u / tv_u(first) - 1 (0 if N < first)."""
    base = [r['tv_u'] for r in rows if r['iteration'] == first]
    if not base:
        return 0.0
    later = [r['tv_u'] for r in rows if r['iteration'] >= first]
    return max(later) / base[0] - 1.0 if base[0] > 0.0 else math.inf


def judged_by(worst: Mapping[str, float]) -> str:
    """
    Return the error a verdict judges by: the one of ``worst`` ({error: worst MaxAE}) that is
    highest, the first of e_d, e_x, e_y on a tie (all inf: a run that diverged is e_d's).
    """
    missing = set(ERRORS) - set(worst)
    if missing:
        raise ValueError(f'judged_by: no worst MaxAE of {", ".join(sorted(missing))}')
    return max(ERRORS, key=lambda error: (worst[error], -list(ERRORS).index(error)))


@dataclasses.dataclass(frozen=True)
class Score:
    """The score of one run: the worst MaxAE of each error and the final tv_u of each axis."""

    worst_maxae: float
    """The highest MaxAE of e_d over the scored iterations (m; inf: diverged or tripped)."""
    worst_maxae_ex: float
    """The same of the X carriages' tracking error e_x (m)."""
    worst_maxae_ey: float
    """The same of the Y carriage's tracking error e_y (m)."""
    final_tv_u: Mapping[str, float]
    """tv_u of each axis (x1, x2, y) in the last iteration (A; nan without iterations)."""

    def worst(self) -> dict[str, float]:
        """Return {error: worst MaxAE} of e_d, e_x and e_y."""
        return {error: getattr(self, key) for error, key in SCORE_KEYS.items()}

    @property
    def judged_by(self) -> str:
        """Return the error a verdict judges this run by (:func:`judged_by`)."""
        return judged_by(self.worst())

    @property
    def worst_error(self) -> float:
        """Return the highest worst MaxAE of the three errors (m)."""
        return self.worst()[self.judged_by]

    def as_dict(self) -> dict[str, Any]:
        """Return the score as the columns of a matrix cell."""
        return {**{key: value for key, value in dataclasses.asdict(self).items()
                   if key != 'final_tv_u'},
                'worst_error': self.worst_error, 'judged_by': self.judged_by,
                **{f'final_tv_u_{a}': self.final_tv_u[a] for a in AXES}}


def run_score(rows: Sequence[Mapping[str, float]], complete: bool = True,
              first: int = FIRST_SCORED) -> Score:
    """Return the :class:`Score` of a run's rows; a run that is not complete scores inf."""
    worst = {key: worst_of(rows, ERRORS[error], first) if complete else math.inf
             for error, key in SCORE_KEYS.items()}
    return Score(**worst, final_tv_u={a: rows[-1][f'tv_u_{a}'] if rows else math.nan
                                      for a in AXES})
