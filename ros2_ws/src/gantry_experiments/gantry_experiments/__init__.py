"""The tools: scenario file, launch, gantry-experiment, offline backend, report, compare, sweep, bags."""
