"""
``gantry-bag``: inspect trial bags and export a topic to CSV; no ROS install is needed.

Example::

    gantry-bag info results/run1/bags/trial_0001
    gantry-bag export results/run1/bags/trial_0001 /joint_states --out trial_0001.csv
    gantry-bag export results/run1/bags/trial_0001 /gantry/trial_status
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Sequence

from gantry_common.files import make_private
from gantry_experiments.bags.read import bag_info, export_csv, EXPORTERS
from gantry_experiments.cli import new_parser
from ilc_manager.bag_writer import BagError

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


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    parser = new_parser('gantry-bag', DESCRIPTION)
    verbs = parser.add_subparsers(dest='verb', required=True, metavar='{info,export}',
                                  help='info: a summary of the bag; export: one topic as CSV')
    info = verbs.add_parser('info', help='print topics, types, counts, duration, storage',
                            description='Print the topics (with types and message counts), '
                                        'time span and storage id of a bag. ' + DESCRIPTION)
    info.add_argument('bag', type=Path, metavar='BAG', help='bag folder')
    export = verbs.add_parser(
        'export', help='write the messages of one topic as CSV',
        description='Write the messages of one topic as CSV (floats exact, with repr). '
                    f'Supported types: {", ".join(EXPORTERS)}. ' + DESCRIPTION)
    export.add_argument('bag', type=Path, metavar='BAG', help='bag folder')
    export.add_argument('topic', metavar='TOPIC', help='topic name, e.g. /joint_states')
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
            sys.stdout.write(info_text(bag_info(args.bag)))
        else:
            rows = export_csv(args.bag, args.topic,
                              args.out if args.out is not None else sys.stdout)
            if args.out is not None:
                make_private(args.out)
                print(f'gantry-bag: wrote {rows} rows of {args.topic} to {args.out}',
                      file=sys.stderr)
    except BagError as exc:
        print(f'gantry-bag: error: {exc}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
