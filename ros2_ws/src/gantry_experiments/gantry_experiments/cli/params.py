"""
``gantry-params``: list every scenario parameter (name, default, unit, range, readers).

Example::

    gantry-params                       # every parameter, a block at a time
    gantry-params --law pid             # only what law pid reads
    gantry-params --format markdown     # the manual's parameter reference page

The same listing as ``gantry-experiment --list-params``
(:mod:`gantry_experiments.params`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

from gantry_experiments import params
from gantry_experiments.cli import new_parser, print_listing


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    parser = new_parser('gantry-params', 'List every scenario parameter: name (as --set '
                        'takes it), default, unit, range, the laws that read it, and what it is.')
    params.add_arguments(parser)
    parser.add_argument('--config', type=Path, action='append', default=[], metavar='FILE',
                        help='layer this scenario parameter file on the packaged '
                        'experiment.yaml (repeatable: a later one wins) and show its values')
    parser.add_argument('--set', dest='overrides', action='append', default=[],
                        metavar='NAME:=VALUE', help='and show this value (as gantry-experiment '
                        'takes it)')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit status."""
    return print_listing(build_parser().parse_args(argv), 'gantry-params')


if __name__ == '__main__':
    sys.exit(main())
