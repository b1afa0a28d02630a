"""Scenario-matrix sweeps for headless CI: a TOML spec of scenarios x routes x matrix values
with pass criteria, each run in its own process (a local pool or a Dask cluster), results as
JSON lines, CSV, JSON summary, JUnit XML and figures. `sweep(spec, out_dir)` is what the
`sumo-crossroads sweep` command calls."""

from .results import SweepResult, distributions_figure, junit_xml, pass_rate_figure, summary
from .runner import Shard, SweepInterrupted, merge_shards, sweep
from .spec import Criterion, RunTask, SpecError, SweepSpec, load_spec, random_routes, run_config

__all__ = [
    "Criterion",
    "RunTask",
    "Shard",
    "SpecError",
    "SweepInterrupted",
    "SweepResult",
    "SweepSpec",
    "distributions_figure",
    "junit_xml",
    "load_spec",
    "merge_shards",
    "pass_rate_figure",
    "random_routes",
    "run_config",
    "summary",
    "sweep",
]
