"""
``gantry-bag``: inspect trial bags and export a topic to CSV; no ROS install is needed.

Example::

    gantry-bag info results/run1/bags                 # the run's bags
    gantry-bag info results/run1/bags/trial_0001
    gantry-bag export results/run1/bags/trial_0001 /gantry/joint_states --out states.csv
    gantry-bag export results/run1/bags/trial_0001 /gantry/command | head -3
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from pathlib import Path
from typing import Any, Sequence

from gantry_common import interface as api
from gantry_common.files import make_private
from gantry_experiments.bags.read import bag_info, bags_in, export_csv, EXPORTERS
from gantry_experiments.cli import new_parser
from ilc_manager.bag_writer import METADATA_FILE, BagError

DESCRIPTION = (
    'Inspect a rosbag2 bag (mcap or sqlite3) and export a topic to CSV. The bag is read with '
    'the pure-Python rosbags library, the ROS 2 Jazzy message types it bundles and the '
    'gantry_interfaces .msg files of this install: no ROS install (and no ros2 CLI) is '
    'needed. An incomplete bag (a <name>.partial folder left by an interrupted writer) is '
    'refused.')


def format_ns(ns: int) -> str:
    """Return nanoseconds as exact seconds, like '1.500000000 s'."""
    sign = '-' if ns < 0 else ''
    whole, frac = divmod(abs(ns), 1_000_000_000)
    return f'{sign}{whole}.{frac:09d} s'


def info_text(info: dict[str, Any]) -> str:
    """Return the report of ``gantry-bag info``."""
    lines = [
        f'Bag:          {info["path"]}',
        f'Storage id:   {info["storage_id"]}',
        f'Version:      {info["version"]}',
        f'Duration:     {format_ns(info["duration_ns"])} ({info["duration_ns"]} ns)',
    ]
    if info['start_ns'] is not None:
        lines += [f'Start:        {format_ns(info["start_ns"])} ({info["start_ns"]} ns)',
                  f'End:          {format_ns(info["end_ns"])} ({info["end_ns"]} ns)']
    lines += [f'Messages:     {info["message_count"]}',
              f'Topics:       {len(info["topics"])}']
    width_topic = max((len(name) for name in info['topics']), default=0)
    width_type = max((len(t['type']) for t in info['topics'].values()), default=0)
    for name, topic in info['topics'].items():
        lines.append(f'  {name:<{width_topic}}  {topic["type"]:<{width_type}}  '
                     f'{topic["count"]} msgs')
    return '\n'.join(lines) + '\n'


def folder_text(folder: Path, bags: Sequence[Path]) -> str:
    """Return the report of ``gantry-bag info`` on a folder of bags: one line per bag."""
    lines = [f'Folder:       {folder} ({len(bags)} bags; gantry-bag info {folder / bags[0].name} '
             'for one)']
    width = max(len(bag.name) for bag in bags)
    for bag in bags:
        info = bag_info(bag)
        lines.append(f'  {bag.name:<{width}}  {info["message_count"]} msgs, '
                     f'{len(info["topics"])} topics, {format_ns(info["duration_ns"])}')
    return '\n'.join(lines) + '\n'


BAG_TOPICS_HELP = (
    f'A trial bag holds {api.JOINT_STATES}, {api.REFERENCE} and {api.COMMAND} '
    '(sensor_msgs/msg/JointState; the command is a message per axis, exported as one row per '
    f'sample with a column per axis), {api.diagnostics_topic("<axis>")} '
    f'(gantry_interfaces/msg/AxisDiagnostics), {api.TRIAL_STATUS} '
    f'(gantry_interfaces/msg/TrialStatus) and {api.TRIAL_SUMMARY} (std_msgs/msg/String); '
    'gantry-bag info lists those of a bag.')
"""The topics of the trial bags (ilc_manager.graph_backend.BAG_TOPICS), for the help."""


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    parser = new_parser('gantry-bag', DESCRIPTION)
    verbs = parser.add_subparsers(dest='verb', required=True, metavar='{info,export}',
                                  help='info: a summary of the bag; export: one topic as CSV')
    info = verbs.add_parser('info', help='print topics, types, counts, duration, storage',
                            description='Print the topics (with types and message counts), '
                                        'time span and storage id of a bag; of a folder of '
                                        "bags (a run's bags/), each bag's counts and "
                                        'duration. ' + DESCRIPTION)
    info.add_argument('bag', type=Path, metavar='BAG',
                      help="bag folder (trial_NNNN), or a folder of bags (a run's bags/)")
    export = verbs.add_parser(
        'export', help='write the messages of one topic as CSV',
        description='Write the messages of one topic as CSV (floats exact, with repr). '
                    f'{BAG_TOPICS_HELP} Types it can export: {", ".join(EXPORTERS)}. '
                    + DESCRIPTION)
    export.add_argument('bag', type=Path, metavar='BAG', help='bag folder (trial_NNNN)')
    export.add_argument('topic', metavar='TOPIC',
                        help='topic name, e.g. /gantry/joint_states or /gantry/command')
    export.add_argument('--out', type=Path, metavar='FILE.csv', default=None,
                        help='output file, which must not exist (default: standard output)')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``gantry-bag``; return the exit status (2 on any error)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error (2), already printed
        return int(exc.code or 0)
    try:
        if args.verb == 'info':
            inside = [] if (args.bag / METADATA_FILE).is_file() else bags_in(args.bag)
            sys.stdout.write(folder_text(args.bag, inside) if inside
                             else info_text(bag_info(args.bag)))
        else:
            rows = export_csv(args.bag, args.topic,
                              args.out if args.out is not None else sys.stdout)
            if args.out is not None:
                make_private(args.out)
                print(f'gantry-bag: wrote {rows} rows of {args.topic} to {args.out}',
                      file=sys.stderr)
        sys.stdout.flush()
    except BrokenPipeError:
        # The reader left (| head): no traceback, and none at exit when Python flushes again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 128 + signal.SIGPIPE
    except BagError as exc:
        print(f'gantry-bag: error: {exc}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
