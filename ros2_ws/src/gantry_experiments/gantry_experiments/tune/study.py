"""
The Optuna side of ``gantry-tune``: the study, its objective, the outputs and the plots.

See :mod:`gantry_experiments.cli.tune` for what is tuned and how it is scored.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import fcntl
import json
import math
import os
import shlex
import sys
import time
import warnings
from pathlib import Path
from typing import Any, Iterator

import yaml

from gantry_common.interface import AXES
from gantry_common.spec import ConfigError, to_mapping
from gantry_experiments.studies import parallel
from gantry_experiments.studies.gains import GainSet, gain_set
from gantry_experiments.studies.outputs import TV_U_SUM_NOTE, write_table
from gantry_experiments.studies.scores import SCORE_KEYS, SCORE_NOTE
from ilc_core.scenario_file import SHARED_BLOCK, default_scenario_path, load_yaml, parse_override
from gantry_experiments.tune import two_stage
from gantry_experiments.tune.objective import (DIVERGED, Settings, evaluate,
                                               evaluation_scenarios, objective_value,
                                               start_values, training_scenarios)
from ilc_core.scenario import LAW_BLOCK, LAW_KEY, Scenario

SETTINGS_FILE = 'tune-settings.json'
GAIN_FILES = ('gains.yaml', 'tuned.yaml')
WORSE_THAN_START = 3
"""Exit status when the tuned gains are worse than the start on the held-out scenarios."""
ALL_SCREENED = 4
"""Exit status when the screen rejected every candidate: none ran, no gain file is written."""


def settings_record(settings: Settings) -> dict[str, Any]:
    """Return the settings as JSON-ready values."""
    return json.loads(json.dumps(dataclasses.asdict(settings)))


def is_own_study(out: Path, settings: Settings) -> bool:
    """Return True when ``out`` holds a study of exactly these settings (to continue it)."""
    path = Path(out) / SETTINGS_FILE
    if not path.is_file():
        return False
    if json.loads(path.read_text()) != settings_record(settings):
        raise ConfigError(f'{out}: holds a study of other settings ({path}); use a new --out')
    return True


def make_sampler(name: str, seed: int) -> Any:
    """Return the seeded TPE or CMA-ES sampler."""
    import optuna
    if name == 'cmaes':
        return optuna.samplers.CmaEsSampler(seed=seed, warn_independent_sampling=False)
    return optuna.samplers.TPESampler(seed=seed)


@contextlib.contextmanager
def folder_lock(folder: Path) -> Iterator[None]:
    """Hold an exclusive advisory lock on ``folder`` itself, so no lock file is left over."""
    handle = os.open(folder, os.O_RDONLY)
    try:
        fcntl.flock(handle, fcntl.LOCK_EX)  # released when the descriptor is closed
        yield
    finally:
        os.close(handle)


def open_study(name: str, storage: str, sampler: Any) -> Any:
    """
    Create the study, or load it if it exists.

    Two processes that start on a new SQLite file at once would race to create its tables:
    the creation is serialised by an advisory lock on the folder that holds the file (a
    ``<file>.lock`` beside it, which older versions left behind, is removed).
    """
    import optuna
    prefix = 'sqlite:///'
    database = Path(storage[len(prefix):]) if storage.startswith(prefix) else None
    with contextlib.ExitStack() as stack:
        if database is not None and database.parent.is_dir():
            stack.enter_context(folder_lock(database.parent))
            Path(f'{database}.lock').unlink(missing_ok=True)
        return optuna.create_study(study_name=name, storage=storage, sampler=sampler,
                                   direction='minimize', load_if_exists=True)


def held_out_worst(scores: list[dict[str, Any]]) -> float:
    """Return the worst error (of e_d, e_x, e_y) over the held-out scenarios (nan: none)."""
    return max((s['worst_error'] for s in scores), default=math.nan)


def run(args: argparse.Namespace, settings: Settings, base: Scenario,
        runner: parallel.Runner, screen: two_stage.Screen | None = None) -> int:
    """
    Run (or continue) the study, evaluate, write the outputs; return the exit status.

    ``screen`` judges each candidate before it runs; one it rejects is not run and not
    counted in the budget, but recorded as screened out (:mod:`.two_stage`).
    """
    import optuna
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / SETTINGS_FILE).write_text(json.dumps(settings_record(settings), indent=1) + '\n')
    storage = args.storage or f'sqlite:///{(out / "study.db").resolve()}'
    study = open_study(args.study_name or f'tune-{settings.law}', storage,
                       make_sampler(args.sampler, args.seed))
    start = start_values(base, settings)
    # The scenario's gains come first (a value outside its range, such as a shaping that is
    # off, is left to the sampler).
    study.enqueue_trial({name: start[name] for name, low, high, _ in settings.space
                         if low <= start[name] <= high}, skip_if_exists=True)
    training = training_scenarios(base, settings)
    integers = two_stage.integer_names(settings.law)

    def objective(candidate: Any) -> float:
        params = two_stage.suggest(candidate, settings.space, integers)
        try:
            gains = gain_set(base, settings.law, params)
        except ConfigError as exc:
            candidate.set_user_attr('refused', str(exc))
            return DIVERGED
        if screen is not None:
            ok, reason = screen(gains.apply(base, settings.law))
            if not ok:
                candidate.set_user_attr(two_stage.SCREENED, reason)
                raise optuna.TrialPruned(reason)
        scores = evaluate(settings.law, gains, training, settings.trials, runner)
        candidate.set_user_attr('scores', scores)
        return objective_value(scores, settings)

    started = time.perf_counter()

    def progress(study: Any, candidate: Any) -> None:
        if args.quiet:
            return
        elapsed = f'elapsed {time.perf_counter() - started:.1f} s'
        if candidate.value is not None:
            print(f'candidate {candidate.number + 1}/{args.budget}: objective '
                  f'{candidate.value:.3e} m (best {study.best_value:.3e} m), {elapsed}',
                  flush=True)
        elif two_stage.SCREENED in candidate.user_attrs:
            print(f'candidate {candidate.number + 1}: screened out, not run: '
                  f'{candidate.user_attrs[two_stage.SCREENED]}; {elapsed}', flush=True)

    complete = (optuna.trial.TrialState.COMPLETE,)
    remaining = args.budget - len(study.get_trials(deepcopy=False, states=complete))
    if remaining > 0:
        # Other processes may share the study: stop when it holds the budget, whoever ran it.
        # Screened-out candidates are not in the budget, but a limit of their own.
        budget = optuna.study.MaxTrialsCallback(args.budget, states=complete)
        limit = two_stage.ScreenLimit(two_stage.SCREENED_LIMIT_FACTOR * args.budget, len(
            two_stage.screened_record(study.get_trials(deepcopy=False))))
        study.optimize(objective, n_trials=remaining + limit.left,
                       callbacks=[progress, budget, limit])
    screened_out = two_stage.screened_record(study.get_trials(deepcopy=False))
    finished_values = [t.value for t in study.get_trials(deepcopy=False, states=complete)]
    if not finished_values:
        return all_screened(out, settings, screened_out)
    best = study.best_trial
    tuned = gain_set(base, settings.law, best.params)
    held_out = evaluation_scenarios(base, settings)
    evaluation = {
        'start': evaluate(settings.law, None, held_out, settings.trials, runner),
        'tuned': evaluate(settings.law, tuned, held_out, settings.trials, runner)}
    if isinstance(settings, two_stage.TwoStageSettings):  # the fixed feedback alone
        fixed = {name: getattr(base.with_law(settings.law).law_gains, name)
                 for name in two_stage.feedback_fields(settings.law)}
        evaluation['feedback'] = evaluate(
            settings.feedback_law, two_stage.feedback_gain_set(base, settings.law, fixed),
            held_out, settings.trials, runner)
    worst = {side: held_out_worst(scores) for side, scores in evaluation.items()}
    worse = bool(worst['tuned'] > worst['start'])
    report = {
        'format': 'gist-ilc-tune/3', 'settings': settings_record(settings),
        'command': 'gantry-tune ' + shlex.join(sys.argv[1:]), 'storage': storage,
        'study_name': study.study_name, 'sampler': args.sampler, 'seed': args.seed,
        'finished_candidates': len(finished_values),
        'diverged_candidates': two_stage.diverged_count(finished_values),
        'screened': screened_out,
        'design': design_record(settings),
        'best': {'candidate': best.number + 1, 'number': best.number, 'value': best.value,
                 'params': best.params},
        'start': start,
        'tuned_gains': to_mapping(tuned.gains),
        'tuned_learning': tuned.learning and to_mapping(tuned.learning),
        'training': best.user_attrs.get('scores'),
        'evaluation': evaluation,
        'held_out_worst_error': worst,
        'worse_than_start': worse,
        'gain_files_written': not worse or args.force,
    }
    write_outputs(out, args, settings, base, tuned, report, study)
    print(f'best objective {best.value:.3e} m after {report["finished_candidates"]} '
          f'candidates: {best.params}')
    if worse:
        print(f'gantry-tune: WARNING: the tuned gains are WORSE than the start on the held-out '
              f'scenarios: worst error {worst["tuned"]:.3e} m tuned vs {worst["start"]:.3e} m '
              f'start; ' + ('gains.yaml and tuned.yaml written anyway (--force)' if args.force
                            else 'gains.yaml and tuned.yaml NOT written (--force writes them)'),
              file=sys.stderr, flush=True)
    if report['gain_files_written']:
        print(f'gain file: {out / "gains.yaml"}; scenario: {out / "tuned.yaml"}; '
              f'report: {out / "tune.md"}')
        return 0
    print(f'report: {out / "tune.md"}')
    return WORSE_THAN_START


def design_record(settings: Settings) -> dict[str, Any]:
    """Return how the study designs: two-stage on a fixed feedback, or one joint search."""
    if not isinstance(settings, two_stage.TwoStageSettings):
        return {'kind': 'joint', 'feedback_law': '', 'feedback_file': '', 'feedback': {}}
    return {'kind': 'two-stage', 'feedback_law': settings.feedback_law,
            'feedback_file': settings.feedback_file, 'feedback': dict(settings.feedback)}


def all_screened(out: Path, settings: Settings, screened: list[dict[str, Any]]) -> int:
    """Report a study whose every candidate was screened out; return :data:`ALL_SCREENED`."""
    for name in GAIN_FILES:
        (out / name).unlink(missing_ok=True)
    report = {'format': 'gist-ilc-tune/3', 'settings': settings_record(settings),
              'command': 'gantry-tune ' + shlex.join(sys.argv[1:]), 'finished_candidates': 0,
              'screened': screened, 'design': design_record(settings)}
    (out / 'tune.json').write_text(json.dumps(report, indent=1) + '\n')
    reasons = '; '.join(sorted({s['reason'] for s in screened})[:3])
    print(f'gantry-tune: every candidate ({len(screened)}) was screened out, none ran '
          f'({reasons}); no gain file written', file=sys.stderr, flush=True)
    return ALL_SCREENED


def gain_block(law_name: str, base: Scenario, tuned: GainSet) -> dict[str, Any]:
    """Return the nested parameters of ``controller.law``, its gain block and shaping."""
    block = base.with_law(law_name).law_definition.block
    out: dict[str, Any] = {LAW_BLOCK: {LAW_KEY: law_name}}
    out.setdefault(block, {}).update(to_mapping(tuned.gains))  # GIST's: beside the law
    if tuned.learning is not None:
        out['learning'] = to_mapping(tuned.learning)
    return out


def tuned_scenario_tree(args: argparse.Namespace, law_name: str, base: Scenario,
                        gains: GainSet) -> dict[str, Any]:
    """Return the base scenario file as a tree, with the overrides and the tuned gains."""
    path = Path(args.config) if args.config else default_scenario_path()
    tree = load_yaml(path.read_text())
    shared = tree[SHARED_BLOCK]['ros__parameters']
    for text in args.overrides:
        name, value = parse_override(text)
        *heads, leaf = name.split('.')
        node = shared
        for head in heads:
            node = node.setdefault(head, {})
        node[leaf] = value
    for block, values in gain_block(law_name, base, gains).items():
        shared.setdefault(block, {}).update(values)
    return tree


def write_outputs(out: Path, args: argparse.Namespace, settings: Settings, base: Scenario,
                  tuned: GainSet, report: dict[str, Any], study: Any) -> None:
    """Write gains.yaml and tuned.yaml (unless refused), tune.json, tune.md, the figures."""
    head = (f'# Tuned by {report["command"]}\n# best objective {report["best"]["value"]!r} '
            f'(candidate {report["best"]["candidate"]} of {report["finished_candidates"]}); '
            'see tune.md\n')
    if report['gain_files_written']:
        gains_tree = {SHARED_BLOCK: {'ros__parameters': gain_block(settings.law, base, tuned)}}
        (out / 'gains.yaml').write_text(head + yaml.safe_dump(gains_tree, sort_keys=False))
        scenario_tree = tuned_scenario_tree(args, settings.law, base, tuned)
        (out / 'tuned.yaml').write_text(head + yaml.safe_dump(scenario_tree, sort_keys=False))
    else:
        for name in GAIN_FILES:  # an earlier run's pair would pass for this result
            (out / name).unlink(missing_ok=True)
    (out / 'tune.json').write_text(json.dumps(report, indent=1) + '\n')
    write_report(out, report)
    if not args.no_figures:
        report['figures'] = plot_study(out, study)
        (out / 'tune.json').write_text(json.dumps(report, indent=1) + '\n')


def write_report(out: Path, report: dict[str, Any]) -> None:
    """Write tune.md (tables through write_table, then joined)."""
    settings = report['settings']
    write_table(out, 'tune_params', ['gain', 'start', 'tuned'],
                [[k, report['start'][k], report['best']['params'][k]] for k in report['start']])
    keys = ('worst_error', 'judged_by', *SCORE_KEYS.values(), 'final_rmse',
            *(f'final_tv_u_{axis}' for axis in AXES), 'max_tv_u', 'tv_u_drift', 'peak_current',
            'status')
    write_table(out, 'tune_training', ['scenario', *keys],
                [[s['scenario'], *(s[k] for k in keys)] for s in report['training'] or []],
                note=TV_U_SUM_NOTE)
    start, tuned = report['evaluation']['start'], report['evaluation']['tuned']
    alone = report['evaluation'].get('feedback')  # two-stage: the fixed feedback alone
    write_table(out, 'tune_evaluation',
                ['scenario', 'worst_error start', 'worst_error tuned', 'judged_by tuned',
                 'max_tv_u_sum start', 'max_tv_u_sum tuned', 'peak start', 'peak tuned',
                 *(['worst_error feedback alone'] if alone else [])],
                [[a['scenario'], a['worst_error'], b['worst_error'], b['judged_by'],
                  a['max_tv_u'], b['max_tv_u'], a['peak_current'], b['peak_current'],
                  *([alone[i]['worst_error']] if alone else [])]
                 for i, (a, b) in enumerate(zip(start, tuned))])
    worst = [report['held_out_worst_error'][side] for side in ('start', 'tuned')]
    verdict = ('**The tuned gains are worse than the start here**: '
               + ('gains.yaml and tuned.yaml were written anyway (--force).'
                  if report['gain_files_written'] else
                  'gains.yaml and tuned.yaml were not written (--force writes them).')
               if report['worse_than_start'] else 'The tuned gains are no worse than the start.')
    text = [f'# gantry-tune: law {settings["law"]}', '',
            f'`{report["command"]}`', '',
            f'Study {report["study_name"]} ({report["sampler"]}, seed {report["seed"]}), '
            f'{report["finished_candidates"]} finished candidates (Optuna trials) of '
            f'{settings["trials"]} experiment trials per scenario; best objective '
            f'{report["best"]["value"]:.3e} m (candidate {report["best"]["candidate"]}): the '
            f'highest worst MaxAE of e_d, e_x and e_y over trials 4..{settings["trials"]} '
            'across the training scenarios.', '', SCORE_NOTE,
            '',
            *two_stage.report_lines(report),
            '## Gains', '', (out / 'tune_params.md').read_text(), '## Training scenarios', '',
            (out / 'tune_training.md').read_text(),
            '## Held-out evaluation (never used in tuning)', '',
            f'Worst over these scenarios: start gains {worst[0]:.3e} m, tuned {worst[1]:.3e} m. '
            + verdict, '', (out / 'tune_evaluation.md').read_text(),
            '![history](history.png)', '', '![importance](importance.png)', '']
    (out / 'tune.md').write_text('\n'.join(text))


def plot_study(out: Path, study: Any) -> dict[str, str]:
    """Write Optuna's history and parameter-importance plots; return what each became."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import optuna
    from optuna.importance import PedAnovaImportanceEvaluator
    from optuna.visualization import matplotlib as views

    done = {}
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', optuna.exceptions.ExperimentalWarning)
        for name, draw in (
                ('history', lambda: views.plot_optimization_history(study)),
                ('importance', lambda: views.plot_param_importances(
                    study, evaluator=PedAnovaImportanceEvaluator()))):
            try:
                axes = draw()
                if name == 'history':
                    axes.set_yscale('log')
                    axes.set_xlabel('candidate (Optuna trial number)')
                axes.figure.tight_layout()
                axes.figure.savefig(out / f'{name}.png', dpi=110)
                plt.close(axes.figure)
                done[name] = f'{name}.png'
            except (ValueError, RuntimeError, ZeroDivisionError) as exc:
                done[name] = f'not drawn: {exc}'
    return done
