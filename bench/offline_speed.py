"""
Benchmark: speed of the offline runner as a real-time factor.

The figure is simulated seconds per wall second for the default 8-trial experiment
(12,000 samples): the loop alone, and the whole ``gantry-experiment`` run that also
writes the results folder. Prints figures; asserts nothing.
"""

import statistics
import sys
import tempfile
import time
from pathlib import Path

from gantry_experiments.cli import run_offline_experiment
from gantry_experiments.scenario_file import load_scenario
from gantry_experiments.offline import run_offline

REPEATS = 5
TRIALS = 8


def main() -> int:
    """Time the loop and the full run; print real-time factors."""
    scenario = load_scenario()
    simulated = TRIALS * scenario.timing.duration
    loop_times = []
    for _ in range(REPEATS):
        start = time.perf_counter()
        run_offline(scenario, TRIALS)
        loop_times.append(time.perf_counter() - start)
    full_times = []
    for i in range(REPEATS):
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            run_offline_experiment(scenario, TRIALS, Path(tmp) / f'run{i}', quiet=True)
            full_times.append(time.perf_counter() - start)
    print(f'offline runner, {TRIALS} trials = {simulated:.1f} s simulated, '
          f'{TRIALS * scenario.timing.samples_per_trial} samples, {REPEATS} repeats, '
          f'Python {sys.version.split()[0]}')
    for name, times in (('loop only', loop_times), ('with results folder', full_times)):
        med = statistics.median(times)
        print(f'  {name:20s} median {med:.3f} s = {simulated / med:5.1f}x real time '
              f'(best {simulated / min(times):5.1f}x)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
