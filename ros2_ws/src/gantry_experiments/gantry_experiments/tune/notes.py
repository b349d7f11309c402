"""
Optuna's warnings in gantry-tune, as one-line notes of ours or, where they say nothing to a
user, not at all.

Optuna warns through :mod:`warnings`, which prints its source file and line: noise on a
tool's console. :func:`install` (called first by the tool's entry point) routes the known
ones: the parameter-importance evaluator's warnings about a small study become one note
each, naming the figure they concern; ExperimentalWarning (an API that may change) is
dropped, since the Optuna version is locked and our tests run those APIs. Any other
warning is shown as before.
"""

from __future__ import annotations

import re
import sys
import warnings
from typing import Any

IMPORTANCE_NOTE = ('importance.png: too few finished candidates to rank the gains; the plot '
                   'shows them as equal')
NOTES: tuple[tuple[re.Pattern[str], str], ...] = (
    # PedAnovaImportanceEvaluator on a study of 1 candidate, or of a few.
    (re.compile(r'The number of trials is too small to compute importances'), IMPORTANCE_NOTE),
    (re.compile(r'Target and region quantiles select the same set of trials'),
     IMPORTANCE_NOTE),
    (re.compile(r'Some regimes for parameter `(\w[\w.]*)` have less than (\d+) trials'),
     r'importance.png: the importance of \1 is rough (fewer than \2 candidates in a '
     'regime)'),
)
EXPERIMENTAL = re.compile(r'.* is experimental \(supported from v')


def note_for(message: str) -> str | None:
    """Return our note for a known Optuna warning, '' to drop it, None if unknown."""
    if EXPERIMENTAL.match(message):
        return ''
    for pattern, note in NOTES:
        found = pattern.search(message)
        if found:
            return found.expand(note)
    return None


def install(prog: str) -> None:
    """Print the known third-party warnings of this process as ``<prog>: note: ...`` lines."""
    shown: set[str] = set()
    original = warnings.showwarning

    def show(message: Any, category: type, filename: str, lineno: int, file: Any = None,
             line: str | None = None) -> None:
        note = note_for(str(message))
        if note is None:
            original(message, category, filename, lineno, file, line)
        elif note and note not in shown:
            shown.add(note)
            print(f'{prog}: note: {note}', file=sys.stderr, flush=True)

    if getattr(original, 'gantry_notes', False):
        return  # already routed
    show.gantry_notes = True  # type: ignore[attr-defined]
    warnings.showwarning = show
