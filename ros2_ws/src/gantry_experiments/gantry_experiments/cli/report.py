"""
``gantry-report``: draw the paper's Figs. 3-8 and its Table II from a results folder.

Example::

    gantry-report results/run1              # series/ and summary.json (either backend)
    gantry-report results/run1 --from-bags  # bags/trial_NNNN rosbags of the graph backend
    gantry-report results/matrix            # a gantry-compare --matrix folder

What it writes is :func:`gantry_experiments.report.write_report` (or, for a matrix folder,
:func:`gantry_experiments.studies.matrix.write_matrix_report`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

from gantry_common.files import private_outputs
from gantry_common.spec import ConfigError
from gantry_experiments.cli import description_of, done, interrupted, new_parser, refuse
from gantry_experiments.report import ReportError, write_report
from ilc_core.results import SUMMARY


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    parser = new_parser('gantry-report', description_of(__doc__))
    parser.add_argument('folder', type=Path, help='results folder of gantry-experiment, or '
                        'the folder of gantry-compare --matrix')
    parser.add_argument('--from-bags', action='store_true',
                        help='read the samples and indices from DIR/bags/trial_NNNN instead '
                        'of series/ and summary.json')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit status (2 for an unusable folder)."""
    args = build_parser().parse_args(argv)
    try:
        with private_outputs(args.folder, markers=(SUMMARY, 'matrix.json')):
            path = render(args)
    except (ReportError, ConfigError) as exc:
        return refuse('gantry-report', exc)
    except KeyboardInterrupt:
        return interrupted('gantry-report')
    return done(f'report: {path}')


def render(args: argparse.Namespace) -> Path:
    """Write the report of ``args.folder``; return the path of report.md."""
    if (args.folder / 'matrix.json').is_file():  # a gantry-compare --matrix folder
        from gantry_experiments.studies.matrix import write_matrix_report  # no numpy at start
        return write_matrix_report(args.folder)
    return write_report(args.folder, args.from_bags)


if __name__ == '__main__':
    sys.exit(main())
