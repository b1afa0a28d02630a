"""`sumo-crossroads sweep SPEC --out DIR`: a scenario-matrix sweep with pass criteria."""

from __future__ import annotations

import sys

from ..cli import whole_number
from ..signals import exit_status
from .runner import SweepInterrupted, merge_shards, sweep


def _cmd_sweep(args) -> int:
    try:
        if args.merge:
            result = merge_shards(args.spec, args.merge, args.out, plots=not args.no_plots)
        else:
            result = sweep(args.spec, args.out, workers=args.workers, shard=args.shard, scheduler=args.scheduler,
                           resume=not args.no_resume, plots=not args.no_plots,
                           progress=False if args.quiet else None)
    except SweepInterrupted as exc:
        c = exc.result.counts
        print(f"interrupted: workers stopped; {c['runs']} finished run(s) kept in {args.out}", file=sys.stderr)
        return exit_status(exc)
    c = result.counts
    rate = "n/a" if c["pass_rate"] is None else f"{100 * c['pass_rate']:.0f}%"
    print(f"{c['runs']} runs: {c['passed']} passed, {c['failed']} failed, {c['errors']} errors ({rate} passed)")
    for r in result.rows:
        if r["status"] == "failed":
            print(f"FAILED {r['id']}: " + "; ".join(f"{f['criterion']} = {f['actual']} (expected {f['expected']})"
                                                    for f in r["failures"]))
        elif r["status"] == "error":
            print(f"ERROR  {r['id']}: {r['error']}")
    print(f"results: {args.out}/ (results.jsonl, summary.csv, summary.json, junit.xml, runs/)")
    return result.exit_status


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "sweep", help="run a scenario matrix (TOML spec) with pass criteria: JUnit, JSON, CSV results",
        description=(
            "Run every scenario route of SPEC crossed with its [matrix], each run in its own process "
            "(a local pool, or a Dask cluster with --scheduler), judge each run by the spec's [criteria] and "
            "write DIR/results.jsonl, summary.csv, summary.json, junit.xml, figures/ and runs/<run id>/. "
            "Finished runs are not run again (unless --no-resume). Exit status: 0 when every run passed, 1 "
            "when any failed or ended in an error, 2 on a bad spec or option, 130 on Ctrl-C (SIGINT), 143 on SIGTERM. See docs/ci.md."))
    p.add_argument("spec", metavar="SPEC", help="the sweep spec (TOML)")
    p.add_argument("--out", required=True, metavar="DIR", help="sweep directory")
    p.add_argument("--workers", type=whole_number(1), default=None, metavar="N",
                   help="local worker processes (default: the number of cores)")
    p.add_argument("--shard", default=None, metavar="K/N",
                   help="run only shard K of N (a deterministic 1/N of the runs), e.g. one per CI job")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="submit the runs to this Dask scheduler (e.g. tcp://host:8786) instead of local workers; "
                        "needs the 'distributed' extra")
    p.add_argument("--no-resume", action="store_true", help="run again the runs already finished in DIR")
    p.add_argument("--merge", nargs="+", default=None, metavar="SHARD_DIR",
                   help="run nothing: gather the shard directories' runs into DIR and write the results of the whole")
    p.add_argument("--no-plots", action="store_true", help="do not draw DIR/figures/")
    p.add_argument("--quiet", action="store_true", help="no progress bar (it is shown only on a terminal anyway)")
    p.set_defaults(func=_cmd_sweep)
