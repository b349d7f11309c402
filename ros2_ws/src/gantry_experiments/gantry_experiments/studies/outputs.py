"""
The output side of ``gantry-compare``: its tables (Markdown and CSV) and its figures.

tv_u is per axis everywhere the tools show it; a key that holds the sum over the 3 axes (the
comparison's ``tv_u``, kept so the recorded JSON stays as it is) is shown as a sum: every
table column through :func:`column`, every line with :data:`TV_U_SUM_NOTE`'s wording.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

LABELS = {
    'pid': 'PID (pole placement)',
    'st': 'Super-twisting (kc = 0), no learning',
    'gst': 'Generalized super-twisting, no learning',
    'pid_ilc': 'PID + PD-ILC (zero-phase Q)',
    'gist_ilc': 'GIST-ILC (paper)',
    'gist_ilc_q': 'GIST-ILC + memory Q-filter and gain decay',
    'noilc': 'PID + norm-optimal ILC (lifted design model)',
}


SUM_COLUMNS = {'tv_u': 'tv_u_sum', 'final_tv_u': 'final_tv_u_sum',
               'max_tv_u': 'max_tv_u_sum'}
"""The keys that hold tv_u summed over the 3 axes, and the column names that say so."""
TV_U_SUM_NOTE = ('tv_u_sum = tv_u summed over the 3 axes (A): the sum over k of '
                 '|u(k) - u(k-1)| of X1, X2 and Y.')


def column(key: str) -> str:
    """Return the column name of a key: a sum over the axes is named as a sum."""
    return SUM_COLUMNS.get(key, key)


def _fmt(value: Any) -> str:
    """Return a table cell: empty for None, 4 significant digits for a float."""
    if value is None:
        return ''
    if isinstance(value, float):
        return 'nan' if not math.isfinite(value) else f'{value:.4g}'
    return str(value)


def write_table(out: Path, name: str, header: Sequence[str],
                rows: Sequence[Sequence[Any]], note: str = '') -> None:
    """Write ``name.csv`` (exact repr floats) and ``name.md`` (4 significant digits)."""
    header = [column(h) for h in header]
    csv_lines = [','.join(header)]
    for row in rows:
        cells = ('' if v is None else repr(v) if isinstance(v, float) else str(v)
                 for v in row)
        csv_lines.append(','.join(cells))
    (out / f'{name}.csv').write_text('\n'.join(csv_lines) + '\n')
    md = ['| ' + ' | '.join(header) + ' |', '|' + ' --- |' * len(header)]
    md += ['| ' + ' | '.join(_fmt(v) for v in row) + ' |' for row in rows]
    text = '\n'.join(md) + '\n'
    if note:
        text = note.strip() + '\n\n' + text
    (out / f'{name}.md').write_text(text)


def per_iteration_table(results: Sequence[dict[str, Any]],
                        key: str) -> tuple[list[str], list[list[Any]]]:
    """Return ``(header, rows)``: one row per iteration, one column per method."""
    trials = max((len(r['rows']) for r in results), default=0)
    header = ['iteration'] + [r['method'] for r in results]
    rows = []
    for i in range(trials):
        rows.append([i + 1] + [r['rows'][i][key] if i < len(r['rows']) else None
                               for r in results])
    return header, rows


def plot_metric(out: Path, name: str, results: Sequence[dict[str, Any]],
                keys: Sequence[tuple[str, str]], log: bool) -> None:
    """Write ``name.png``: one panel per (key, y-label), every method as one line."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    fig, axes = plt.subplots(1, len(keys), figsize=(6.0 * len(keys), 4.0), squeeze=False)
    for ax, (key, label) in zip(axes[0], keys):
        for result in results:
            its = [r['iteration'] for r in result['rows']]
            ax.plot(its, [r[key] for r in result['rows']], marker='o', markersize=3,
                    label=LABELS.get(result['method'], result['method']))
        if log:
            ax.set_yscale('log')
        ax.set_xlabel('iteration')
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_ylabel(label)
        ax.grid(True, which='both', alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / f'{name}.png', dpi=110)
    plt.close(fig)


def plot_convergence(out: Path, summaries: Sequence[dict[str, Any]], factor: float) -> None:
    """
    Write ``convergence.png``: iterations to converge per method (empty bar: never).

    ``factor`` is the convergence band of the title (methods.CONVERGENCE_FACTOR).
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8.0, 4.0))
    names = [s['method'] for s in summaries]
    values = [s['iterations_to_converge'] or 0 for s in summaries]
    ax.bar(names, values, color=['C0' if s['iterations_to_converge'] else 'C3'
                                 for s in summaries])
    for x, s in enumerate(summaries):
        text = str(s['iterations_to_converge']) if s['iterations_to_converge'] else 'never'
        ax.annotate(text, (x, values[x]), ha='center', va='bottom')
    ax.set_ylabel('iterations to converge')
    ax.set_title(f'first iteration after which RMSE <= {factor:g} x best RMSE')
    fig.tight_layout()
    fig.savefig(out / 'convergence.png', dpi=110)
    plt.close(fig)
