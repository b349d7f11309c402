"""
The parameter listing: every scenario parameter with its default, unit, range and readers.

``gantry-params`` and ``gantry-experiment --list-params`` print it; ``gantry-params --format
markdown`` is the manual's parameter reference page. :func:`parameter_rows` is the listing
as data (for the docs and the tests); the specs are walked by
:mod:`ilc_core.parameters`, the defaults read from the packaged ``experiment.yaml`` (with each
``--config`` file and ``--set`` layered on it, each value marked with where it is from).
"""

from __future__ import annotations

import argparse
import itertools
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

from gantry_common.spec import ConfigError
from gist_controller.laws import law_named, law_names
from ilc_core.parameters import format_range, format_value, learning_laws, parameter_blocks
from ilc_core.scenario_file import PACKAGED_SOURCE, SCENARIO_FILE, scenario_values

FORMATS = ('text', 'markdown')


@dataclass(frozen=True)
class ParameterRow:
    """One line of the listing; every field is display text."""

    block: str
    name: str
    default: str
    unit: str
    range: str
    laws: str
    description: str
    source: str = PACKAGED_SOURCE
    """Where the default shown comes from: the packaged file, a --config file or --set."""


def readers(laws: Sequence[str]) -> str:
    """Return who reads a parameter: ``every law``, ``the laws that learn: ...`` or names."""
    if tuple(laws) == law_names():
        return 'every law'
    if tuple(laws) == learning_laws() and len(laws) > 1:
        return 'the laws that learn: ' + ', '.join(laws)
    return ('law ' if len(laws) == 1 else 'laws ') + ', '.join(laws)


def block_heading(block: str) -> str:
    """Return the display name of a block: ``plant.*``, or the trial's values (no prefix)."""
    return f'{block}.*' if block else 'sample_time, samples_per_trial'


def parameter_rows(law: str | None = None,
                   configs: Path | Sequence[Path] | None = None,
                   overrides: Iterable[str] = ()) -> list[ParameterRow]:
    """
    Return the listing's rows in file order: every parameter, or those law ``law`` reads.

    The defaults are the ``/**`` values of the packaged scenario file, with each of
    ``configs`` layered on it in order and then ``overrides``; each row says which gave its
    value. A plugin's block that no file holds has none.
    """
    defaults, sources = scenario_values(configs, overrides)
    chosen = None
    if law is not None:
        if law not in law_names():
            raise ConfigError(f'--law {law}: unknown law; known: {", ".join(law_names())}')
        chosen = law_named(law).name
    rows = []
    for block in parameter_blocks():
        for p in block.parameters:
            if chosen is not None and chosen not in p.laws:
                continue
            rows.append(ParameterRow(
                block_heading(block.name), p.name,
                format_value(defaults[p.name]) if p.name in defaults else '',
                p.spec.unit, format_range(p), readers(p.laws), p.spec.description,
                sources.get(p.name, PACKAGED_SOURCE)))
    return rows


def grouped(rows: Sequence[ParameterRow]) -> list[tuple[str, str, list[ParameterRow]]]:
    """Return (block, who reads its gains, its rows) per block, in order."""
    out = []
    for block, group in itertools.groupby(rows, key=lambda r: r.block):
        members = list(group)
        laws = [r.laws for r in members]
        # controller.law is read by every law, the rest of its block by gist alone.
        out.append((block, max(laws, key=laws.count), members))
    return out


TEXT_WIDTH = 99
"""The listing's widest line, in columns."""
COLUMN_CAP = {'name': 30, 'default': 20, 'unit': 14, 'range': 24}
"""The widest a column is padded to; a longer cell pushes the rest of its line right."""


def _row_lines(row: ParameterRow, widths: dict[str, int], laws: str) -> list[str]:
    """Return a parameter's lines: its cells, its description, where its value is from."""
    cells = '  '.join(getattr(row, c).ljust(w) for c, w in widths.items()).rstrip()
    lines = textwrap.wrap(cells, TEXT_WIDTH, initial_indent='  ',
                          subsequent_indent=' ' * (4 + widths['name']))
    note = '' if row.laws == laws else f' [read by {row.laws}]'
    lines += textwrap.wrap(row.description + note, TEXT_WIDTH, initial_indent=' ' * 6,
                           subsequent_indent=' ' * 6)
    if row.source != PACKAGED_SOURCE:
        lines += textwrap.wrap(f'value from {row.source}', TEXT_WIDTH, initial_indent=' ' * 6,
                               subsequent_indent=' ' * 8)
    return lines


def format_text(rows: Sequence[ParameterRow]) -> str:
    """
    Return the listing for a terminal, at most TEXT_WIDTH columns wide.

    A heading per block; per parameter a line of columns (aligned within the block), then
    its description, wrapped and indented, and, for a value that is not the packaged
    file's, where it is from.
    """
    columns = ('name', 'default', 'unit', 'range')
    lines = textwrap.wrap(f'{len(rows)} parameters; set one with --set NAME:=VALUE. Each: '
                          + ', '.join(columns) + ', then what it is.', TEXT_WIDTH)
    for block, laws, members in grouped(rows):
        widths = {c: min(COLUMN_CAP[c], max(len(getattr(r, c)) for r in members))
                  for c in columns}
        lines += ['', *textwrap.wrap(f'{block} (read by {laws})', TEXT_WIDTH)]
        for row in members:
            lines += _row_lines(row, widths, laws)
    return '\n'.join(lines) + '\n'


def _cell(text: str, code: bool = False) -> str:
    """Return text for a Markdown table cell: a code span, or with | * _ escaped."""
    if not text:
        return ''
    if code:
        return f'`{text}`'
    for char in ('\\', '|', '*', '_', '<'):
        text = text.replace(char, '\\' + char)
    return text


def format_markdown(rows: Sequence[ParameterRow]) -> str:
    """Return the manual's parameter reference: a heading and a table per block."""
    lines = ['# Parameter reference', '',
             'Every scenario parameter, generated by `gantry-params --format markdown` from '
             'the specs that validate it. The defaults are those of the packaged '
             f'`{SCENARIO_FILE}`; set a value with `--set NAME:=VALUE` or a `--config` file. '
             'A gain block acts only under its law (`controller.law`).']
    for block, laws, members in grouped(rows):
        lines += ['', f'## `{block}`', '', f'Read by {laws}.', '',
                  '| Name | Default | Unit | Range | Read by | Description |',
                  '| --- | --- | --- | --- | --- | --- |']
        for r in members:
            lines.append('| ' + ' | '.join([
                _cell(r.name, True), _cell(r.default, True), _cell(r.unit, True),
                _cell(r.range), _cell(r.laws), _cell(r.description)]) + ' |')
    return '\n'.join(lines) + '\n'


def add_arguments(parser: argparse.ArgumentParser, flag: str = '') -> None:
    """Add --law and --format (``flag``: the option they go with, for the help)."""
    after = f'with {flag}: ' if flag else ''
    parser.add_argument('--law', default=None, metavar='NAME',
                        help=f'{after}only the parameters law NAME reads ('
                        + ', '.join(law_names()) + ')')
    parser.add_argument('--format', choices=FORMATS, default='text', dest='list_format',
                        help=f'{after}text (default) or a Markdown table per block (the '
                        "manual's parameter reference)")


def listing(args: argparse.Namespace) -> str:
    """Return the listing that ``args`` (--law, --format, --config) ask for."""
    rows = parameter_rows(args.law, getattr(args, 'config', None),
                          getattr(args, 'overrides', ()))
    return format_markdown(rows) if args.list_format == 'markdown' else format_text(rows)
