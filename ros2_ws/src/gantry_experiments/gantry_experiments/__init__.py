"""The tools: scenario, launch, gantry-experiment, offline backend, report, compare, bags."""
