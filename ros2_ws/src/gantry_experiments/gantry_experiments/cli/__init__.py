"""
The command-line entry points: each parses its arguments and calls the library.

:func:`done`, :func:`refuse` and :func:`interrupted` print a command's closing line and give
its exit status, so every tool ends the same way. :func:`new_parser` gives every tool the
same ``--version`` and a description free of the docstring's reST markup.
"""

from __future__ import annotations

import argparse
import re
import sys
from importlib import metadata

from gantry_common.spec import ConfigError

PACKAGE = 'gantry_experiments'


def package_version() -> str:
    """Return the installed version of the tools' package (that of its package.xml)."""
    try:
        return metadata.version(PACKAGE)
    except metadata.PackageNotFoundError:  # run from a source tree that is not installed
        return 'unknown'


def plain_text(text: str) -> str:
    """Return reST text as the console shows it: ``code`` and :role:`target` unmarked."""
    text = re.sub(r':[a-z]+:`~?([^`]+)`', r'\1', text)
    return re.sub(r'``([^`]*)``', r'\1', text)


def description_of(doc: str | None) -> str:
    """Return the first paragraph of a tool's docstring without ``prog``: and markup."""
    first = ' '.join((doc or '').strip().split('\n\n')[0].split())
    first = re.sub(r'^``[^`]+``:\s*', '', first)
    first = plain_text(first)
    return first[:1].upper() + first[1:]


def new_parser(prog: str, description: str, **kwargs: object) -> argparse.ArgumentParser:
    """Return a tool's parser, with ``--version``."""
    parser = argparse.ArgumentParser(prog=prog, description=plain_text(description),
                                     **kwargs)  # type: ignore[arg-type]
    parser.add_argument('--version', action='version',
                        version=f'%(prog)s {package_version()}',
                        help='print the version of the tools and exit')
    return parser


def done(line: str) -> int:
    """Print the closing line of a command that did its work (where it wrote); return 0."""
    print(line)
    return 0


def refuse(prog: str, why: object) -> int:
    """Print ``<prog>: <why>`` on stderr; return 2, the status of an unusable request."""
    print(f'{prog}: {why}', file=sys.stderr)
    return 2


def interrupted(prog: str, note: str = '') -> int:
    """Print ``<prog>: interrupted<note>`` on stderr; return 130, as after Ctrl-C."""
    print(f'{prog}: interrupted{note}', file=sys.stderr)
    return 130


def print_listing(args: argparse.Namespace, tool: str) -> int:
    """Print the listing ``args`` asks for (or refuse, as ``tool``); return the exit status."""
    from gantry_experiments.params import listing  # the specs: only when listing
    try:
        text = listing(args)
    except ConfigError as exc:
        return refuse(tool, exc)
    sys.stdout.write(text)
    return 0
