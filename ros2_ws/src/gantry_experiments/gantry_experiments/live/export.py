"""
A finished run, as MCAP files that the live view's Foxglove layout shows whole.

    python -m gantry_experiments.live.export results/run1 [--out DIR]

For every trial with a bag, ``<run>/foxglove/trial_NNNN.mcap`` (or ``DIR/...``) holds
the bag's messages, CDR unchanged, under the same topics and message definitions, and
the two channels the live view derives: /gantry/live/trial from the trial's series
(the same arrays the live view builds from the records) and /gantry/live/table2 with
every iteration of summary.json up to this one, at the trial's end, and the stage in 3D on
/gantry/scene (:mod:`gantry_experiments.live.scene`, from the series and the run's
``plant.cross_arm_length``). The bags are only read; a file that exists is not overwritten.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

import foxglove
import numpy as np
from rosbags.rosbag2 import Reader

from gantry_common.interface import AXES
from gantry_experiments.live.channels import (LIVE_TABLE2, LIVE_TRIAL, TABLE2_SCHEMA,
                                              TRIAL_SCHEMA, effort_metadata,
                                              ros2msg_definition, series_message)
from gantry_experiments.live.scene import SCENE, SCENE_TYPE, scene_messages
from ilc_core.metrics import METRIC_KEYS
from ilc_core.results import BAGS_DIR, SERIES_DIR, load_summary, read_series, series_file_name

EXPORT_DIR = 'foxglove'


def export_trial(bag: Path, series: Path, iterations: list[dict], trial: int,
                 out: Path, sample_time: float, cross_arm_length: float) -> int:
    """Write one trial's MCAP file; return the number of messages written."""
    context = foxglove.Context()
    channels: dict[str, foxglove.Channel] = {}
    written = 0
    options = foxglove.mcap.MCAPWriteOptions(compression=None, use_chunks=False)
    with foxglove.open_mcap(out, context=context, writer_options=options), \
            Reader(bag) as reader:
        end_ns = 0
        for connection, stamp, data in reader.messages():
            channel = channels.get(connection.topic)
            if channel is None:
                channel = channels[connection.topic] = foxglove.Channel(
                    connection.topic, message_encoding='cdr', context=context,
                    metadata=effort_metadata(connection.topic),
                    schema=foxglove.Schema(name=connection.msgtype, encoding='ros2msg',
                                           data=ros2msg_definition(connection.msgtype)))
            channel.log(bytes(data), log_time=stamp)
            end_ns = max(end_ns, stamp)
            written += 1
        columns = read_series(series)
        live = foxglove.Channel(LIVE_TRIAL, schema=TRIAL_SCHEMA, context=context)
        live.log(series_message(trial, columns), log_time=end_ns)
        scene = foxglove.Channel(SCENE, message_encoding='cdr', context=context,
                                 schema=foxglove.Schema(name=SCENE_TYPE, encoding='ros2msg',
                                                        data=ros2msg_definition(SCENE_TYPE)))
        stamps = np.round(columns['t'] * 1e9).astype(np.int64)
        for stamp, cdr in scene_messages(
                stamps, *(columns[f'pos_{a}'] for a in AXES), columns['r'],
                sample_time, cross_arm_length):
            scene.log(cdr, log_time=stamp)
            written += 1
        table2 = foxglove.Channel(LIVE_TABLE2, schema=TABLE2_SCHEMA, context=context)
        for entry in iterations:
            if entry['iteration'] <= trial:
                table2.log({'iteration': entry['iteration'],
                            **{key: entry[key] for key in METRIC_KEYS}}, log_time=end_ns)
                written += 1
    return written + 1


def export_run(run: Path, out: Path | None = None) -> list[Path]:
    """Export every trial of a run that has a complete bag; return the files written."""
    run = Path(run)
    out = run / EXPORT_DIR if out is None else Path(out)
    summary = load_summary(run)
    iterations = summary.get('iterations', [])
    config = summary['config']
    geometry = (float(config['sample_time']), float(config['plant']['cross_arm_length']))
    bags = sorted(p for p in (run / BAGS_DIR).glob('trial_[0-9][0-9][0-9][0-9]') if p.is_dir())
    if not bags:
        raise FileNotFoundError(f'{run}: no complete bag under bags/ (a run with '
                                '--bag-storage none has none)')
    out.mkdir(mode=0o750, parents=True, exist_ok=True)
    written = []
    for bag in bags:
        trial = int(bag.name.split('_')[1])
        target = out / f'{bag.name}.mcap'
        if target.exists():
            raise FileExistsError(f'{target}: exists; nothing is overwritten')
        export_trial(bag, run / SERIES_DIR / series_file_name(trial), iterations, trial, target,
                     *geometry)
        target.chmod(0o600)  # as the results folder's own files
        written.append(target)
    return written


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    parser = argparse.ArgumentParser(prog='python -m gantry_experiments.live.export',
                                     description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('run', type=Path, help='results folder of a graph run')
    parser.add_argument('--out', type=Path, default=None,
                        help=f'folder of the MCAP files (default: <run>/{EXPORT_DIR})')
    args = parser.parse_args(argv)
    try:
        for path in export_run(args.run, args.out):
            print(path)
    except (OSError, ValueError, KeyError, RuntimeError) as exc:
        print(f'live_export: {exc}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
