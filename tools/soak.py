"""Soak: many seeded co-simulation runs, and a figure of collisions, arrival and time stopped by
seed. By default Fig. 1 with the paper's routes and 150-300 background vehicles; --net adds a
real network with seeded random routable pairs (lights with hand-switched phases cut to 30 s).

    python tools/soak.py --seeds 100 --out soak            # Fig. 1, the paper's routes
    python tools/soak.py --seeds 10 --net NET --random 5   # a real network
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from vs_sumo_driver import random_pairs, run_jobs, summarise  # noqa: E402

from sumo_crossroads.errors import CrossroadsError  # noqa: E402

PAPER_ROUTES = (("r1", "r6"), ("r17", "r13"), ("r16", "r14"), ("r10", "r20"), ("r11", "r15"))


def soak_figure(rows: list[dict], out_file: Path) -> None:
    from matplotlib.figure import Figure

    seeds = sorted({r["seed"] for r in rows})
    fig = Figure(figsize=(9, 6))
    axes = fig.subplots(3, 1, sharex=True)
    for ax, key, label in ((axes[0], "collisions_ego", "ego collisions"), (axes[1], "arrived", "arrived share")):
        vals = [sum(float(r.get(key) or 0) for r in rows if r["seed"] == s) / (1 if key == "collisions_ego" else
                max(1, sum(1 for r in rows if r["seed"] == s))) for s in seeds]
        ax.bar(seeds, vals)
        ax.set_ylabel(label)
        ax.set_ylim(0, max(1.0, max(vals, default=0.0)))
    stopped = [sum(sum((r.get("stopped_time_by_reason_s") or {}).values()) for r in rows if r["seed"] == s) for s in seeds]
    axes[2].bar(seeds, stopped)
    axes[2].set_ylabel("time stopped s\n(all routes)")
    axes[2].set_xlabel("seed")
    fig.tight_layout()
    fig.savefig(out_file, dpi=110)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=10, help="seeds 1..SEEDS, background traffic spread over them")
    ap.add_argument("--first-seed", type=int, default=1,
                    help="run only seeds FIRST_SEED..SEEDS (each with the traffic it has in the whole sweep): "
                         "a sweep continued or split")
    ap.add_argument("--traffic", type=int, nargs=2, default=(150, 300), metavar=("MIN", "MAX"),
                    help="background vehicles per run, spread from MIN to MAX over the seeds (default 150 300)")
    ap.add_argument("--net", help="a real network instead of Fig. 1")
    ap.add_argument("--random", type=int, default=5, help="random routable pairs on --net")
    ap.add_argument("--speed", type=float, default=3.0, metavar="V", help="the ego's speed cap [m/s] (default 3)")
    ap.add_argument("--workers", type=int, default=2, help="runs in parallel processes (default 2)")
    ap.add_argument("--out", default="soak", metavar="DIR",
                    help="run directories, the table and the figure go under DIR (default soak)")
    args = ap.parse_args(argv)
    if not 1 <= args.first_seed <= args.seeds:
        ap.error(f"--first-seed must be from 1 to --seeds ({args.seeds}), got {args.first_seed}")
    try:
        pairs = random_pairs(args.net, args.random, 7) if args.net else PAPER_ROUTES
    except CrossroadsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    lo, hi = args.traffic
    jobs = []
    for seed in range(args.first_seed, args.seeds + 1):
        traffic = lo + (hi - lo) * (seed - 1) // max(args.seeds - 1, 1)
        for a, b in pairs:
            jobs.append({"net": args.net, "from": a, "to": b, "traffic": traffic, "seed": seed, "speed": args.speed,
                         "max_phase_s": 30.0, "reference": False,
                         "out": str(Path(args.out) / f"s{seed:03d}_{a}_{b}".replace("/", "_"))})
    rows = run_jobs(jobs, args.workers)
    out = Path(args.out)
    (out / "soak.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    soak_figure(rows, out / "soak.png")
    summary = summarise(rows)
    summary["collisions_ego"] = sum(r.get("collisions_ego") or 0 for r in rows)
    print(json.dumps(summary))
    return 0 if summary["collisions_ego"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
