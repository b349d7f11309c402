"""Every tool: help text on every option, --version, plain help text, the modes of its files."""

from __future__ import annotations

import argparse
import os
import re
import stat
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import pytest

from gantry_common.files import DIR_MODE, FILE_MODE
from gantry_experiments.cli import (bag, compare, experiment, identify, params, report,
                                    sweep, tune)

TOOLS = {'gantry-experiment': experiment, 'gantry-compare': compare, 'gantry-sweep': sweep,
         'gantry-tune': tune, 'gantry-report': report, 'gantry-bag': bag,
         'gantry-params': params, 'gantry-identify': identify}
TINY = 'samples_per_trial:=300'
SHORT_OK = 'timing.allow_short_trial:=true'
PACKAGE_XML = Path(__file__).resolve().parents[1] / 'package.xml'


def test_every_installed_tool_is_checked_here():
    """TOOLS is every gantry-* command of the package, so a new tool gets these checks too."""
    from importlib.metadata import entry_points
    installed = {p.name for p in entry_points(group='console_scripts')
                 if p.name.startswith('gantry-') and p.value.startswith('gantry_experiments.')}
    assert installed == set(TOOLS)


def parsers(parser: argparse.ArgumentParser) -> list[argparse.ArgumentParser]:
    """Return ``parser`` and its sub-command parsers."""
    found = [parser]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                found += parsers(sub)
    return found


@pytest.mark.parametrize('prog', sorted(TOOLS))
def test_every_option_has_help(prog):
    """Every action of every parser (sub-commands included) has a help text, -h aside."""
    missing = [f'{p.prog}: {"/".join(a.option_strings) or a.dest}'
               for p in parsers(TOOLS[prog].build_parser()) for a in p._actions
               if not isinstance(a, argparse._HelpAction) and not (a.help or '').strip()]
    assert not missing


@pytest.mark.parametrize('prog', sorted(TOOLS))
def test_help_texts_are_plain(prog):
    """No reST markup (backticks, :mod:) reaches the console; the description is a sentence."""
    for parser in parsers(TOOLS[prog].build_parser()):
        text = parser.format_help()
        assert '`' not in text and ':mod:' not in text and ':func:' not in text, text
        assert parser.description and parser.description[0].isupper()


@pytest.mark.parametrize('prog', sorted(TOOLS))
def test_version(prog, capsys):
    """--version prints the tool and the version of package.xml, and exits 0."""
    version = ElementTree.parse(PACKAGE_XML).getroot().findtext('version')
    try:
        status = TOOLS[prog].main(['--version'])
    except SystemExit as exc:
        status = exc.code
    assert status in (0, None)
    assert capsys.readouterr().out == f'{prog} {version}\n'


def modes_under(root: Path) -> dict[str, str]:
    """Return every path under ``root`` (and root) whose mode breaks the rule, with its mode."""
    wrong = {}
    for path in [root, *root.rglob('*')]:
        mode = stat.S_IMODE(path.lstat().st_mode)
        if not path.is_symlink() and mode != (DIR_MODE if path.is_dir() else FILE_MODE):
            wrong[str(path.relative_to(root))] = oct(mode)
    return wrong


@pytest.fixture
def permissive_umask():
    """Run under umask 0, the worst case for the modes."""
    old = os.umask(0)
    yield
    os.umask(old)


def test_every_file_and_folder_follows_one_mode_rule(tmp_path, permissive_umask, capsys):
    """Results, figures, tables and studies: folders 0750, files 0600, whatever the umask.

    On the way: the progress lines label the elapsed time, and a tv_u summed over the axes
    is labelled as a sum (per axis it is tv_u_x1, tv_u_x2, tv_u_y).
    """
    run = tmp_path / 'run'
    assert experiment.main(['--backend', 'offline', '--trials', '2', '--out', str(run),
                            '--set', TINY, '--set', SHORT_OK]) == 0
    printed = capsys.readouterr().out
    assert re.search(r'trial 2/2: .*tv_u \(x1, x2, y\) .*, elapsed since the first trial '
                     r'\d+\.\d\d s$', printed,
                     re.MULTILINE), printed
    assert report.main([str(run)]) == 0  # PNGs and report.md
    assert list(run.glob('*.png'))
    compared = tmp_path / 'compare'
    assert compare.main(['--out', str(compared), '--trials', '2', '--methods', 'pid',
                         '--jobs', '0', '--quiet', '--set', TINY, '--set', SHORT_OK]) == 0
    assert list(compared.glob('*.png'))
    printed = capsys.readouterr().out
    assert 'tv_u_sum (3 axes) ' in printed and ' tv_u ' not in printed
    assert 'tv_u summed over the 3 axes' in (compared / 'chattering.md').read_text()
    assert (compared / 'convergence.csv').read_text().split('\n')[0].count('final_tv_u_sum') == 1
    tuned = tmp_path / 'tune'
    assert tune.main(['--law', 'pid', '--budget', '1', '--out', str(tuned), '--trials', '4',
                      '--training-draws', '0', '--evaluation-draws', '0', '--jobs', '0',
                      '--set', TINY, '--set', SHORT_OK, '--quiet']) == 0
    assert (tuned / 'study.db').is_file() and (tuned / 'history.png').is_file()
    for root in (run, compared, tuned):
        assert not modes_under(root), modes_under(root)


def test_resume_renders_the_report_again(tmp_path, capsys):
    """--resume extends a run; a report rendered before it is rendered again, figures too."""
    out = tmp_path / 'run'
    args = ['--backend', 'offline', '--out', str(out), '--quiet', '--set', TINY, '--set', SHORT_OK]
    assert experiment.main([*args, '--trials', '2']) == 0
    assert report.main([str(out)]) == 0
    before = (out / 'report.md').read_text()
    figure = out / 'fig7_error_convergence.png'
    drawn = figure.stat().st_mtime_ns
    capsys.readouterr()
    assert experiment.main([*args, '--trials', '3', '--resume']) == 0
    assert 'report rendered again' in capsys.readouterr().out
    after = (out / 'report.md').read_text()
    assert after != before and '| 3 |' in after and '| 3 |' not in before
    assert figure.stat().st_mtime_ns > drawn
