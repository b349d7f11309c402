"""Run gantry-report: ``python -m gantry_experiments.report``."""

from gantry_experiments.report import main

raise SystemExit(main())
