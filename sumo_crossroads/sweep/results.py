"""A sweep's results: each run's record judged against the criteria, and the files written from
them into the sweep directory: results.jsonl, summary.csv, summary.json, junit.xml and the
figures (figures/pass_rate.png, figures/distributions.png). The figures are built as
matplotlib Figure objects (`pass_rate_figure`, `distributions_figure`) without pyplot, so a
caller's backend is left alone."""

from __future__ import annotations

import csv
import io
import json
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..fileio import write_atomic
from .spec import METRICS, Criterion, SweepSpec

RESULT_FILES = ("results.jsonl", "summary.csv", "summary.json", "junit.xml")
FIGURE_FILES = ("figures/pass_rate.png", "figures/distributions.png")
_NOT_IN_CSV = {"origin", "destination", "route", "ego_collisions", "parameters", "figures", "outputs"}
CSV_METRICS = tuple(m for m in METRICS if m not in _NOT_IN_CSV)  # the scalar metrics, in RunMetrics order


def status_of(record: dict, criteria: tuple[Criterion, ...]) -> tuple[str, list[dict]]:
    """("passed" | "failed" | "error", the failed criteria) of one run record."""
    if record.get("outcome") != "finished":
        return "error", []
    failures = [f for c in criteria if (f := c.failure(record["metrics"])) is not None]
    return ("failed" if failures else "passed"), failures


def _row(record: dict, criteria) -> dict:
    status, failures = status_of(record, criteria)
    task = record["task"]
    return {"id": record["id"], "scenario": task["scenario"], "origin": task["origin"],
            "destination": task["destination"], "matrix": task["matrix"], "parameters": task["options"],
            "params_hash": record["params_hash"], "status": status, "passed": status == "passed",
            "failures": failures, "error": record.get("error") if status == "error" else None,
            "wall_time_s": record.get("wall_time_s"), "metrics": record.get("metrics")}


@dataclass(frozen=True)
class SweepResult:
    """The judged runs (`rows`, in the spec's order) of a sweep or of one shard of it."""

    spec: SweepSpec
    rows: list[dict]
    shard: object = None
    counts: dict = field(default_factory=dict)

    @property
    def all_passed(self) -> bool:
        return all(r["passed"] for r in self.rows)

    @property
    def exit_status(self) -> int:
        """0 when every run passed, 1 when any failed or ended in an error."""
        return 0 if self.all_passed else 1


def evaluate(spec: SweepSpec, records: list[dict], shard=None) -> SweepResult:
    rows = [_row(r, spec.criteria) for r in records]
    return SweepResult(spec, rows, shard, _counts(rows))


def _counts(rows: list[dict]) -> dict:
    n = len(rows)
    passed = sum(r["status"] == "passed" for r in rows)
    return {"runs": n, "passed": passed, "failed": sum(r["status"] == "failed" for r in rows),
            "errors": sum(r["status"] == "error" for r in rows), "pass_rate": passed / n if n else None}


def summary(result: SweepResult) -> dict:
    """Counts and pass rate overall, per scenario, per matrix value and per failed criterion."""
    rows, spec = result.rows, result.spec
    by_criterion: dict[str, int] = {}
    for r in rows:
        for f in r["failures"]:
            by_criterion[f["criterion"]] = by_criterion.get(f["criterion"], 0) + 1
    return {
        **result.counts,
        "all_passed": result.all_passed,
        "shard": None if result.shard is None else f"{result.shard.k}/{result.shard.n}",
        "spec": str(spec.path),
        "criteria": {c.metric + ("" if c.op == "eq" else f".{c.op}"): c.describe() for c in spec.criteria},
        "scenarios": {s.name: _counts([r for r in rows if r["scenario"] == s.name]) for s in spec.scenarios},
        "matrix": {key: {_label(v): _counts([r for r in rows if r["matrix"][key] == v]) for v in values}
                   for key, values in spec.matrix.items()},
        "failed_criteria": by_criterion,
    }


def _label(value) -> str:
    return str(value).lower() if isinstance(value, bool) else str(value)


# ---- files ----

def write_results(result: SweepResult, out_dir: Path, plots: bool = True) -> list[Path]:
    """Write every results file into out_dir (each atomically); returns their paths."""
    files = [
        write_atomic(out_dir / "results.jsonl", "".join(json.dumps(r) + "\n" for r in result.rows)),
        write_atomic(out_dir / "summary.csv", _csv(result)),
        write_atomic(out_dir / "summary.json", json.dumps(summary(result), indent=1) + "\n"),
        write_atomic(out_dir / "junit.xml", junit_xml(result)),
    ]
    if plots:
        (out_dir / "figures").mkdir(exist_ok=True)
        for name, fig in (("pass_rate.png", pass_rate_figure(result)), ("distributions.png", distributions_figure(result))):
            buf = io.BytesIO()
            fig.savefig(buf, format="png", dpi=100)
            files.append(write_atomic(out_dir / "figures" / name, buf.getvalue()))
    return files


def _csv(result: SweepResult) -> str:
    keys = list(result.spec.matrix)
    metrics = CSV_METRICS
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["id", "scenario", "origin", "destination", *keys, "status", "failed_criteria", "run_error",
                "run_wall_time_s", *metrics])
    for r in result.rows:
        m = r["metrics"] or {}
        w.writerow([r["id"], r["scenario"], r["origin"], r["destination"], *(_label(r["matrix"][k]) for k in keys),
                    r["status"], ";".join(f["criterion"] for f in r["failures"]), r["error"] or "",
                    "" if r["wall_time_s"] is None else f"{r['wall_time_s']:.3f}",
                    *(_cell(m.get(c)) for c in metrics)])
    return buf.getvalue()


def _cell(value) -> str:
    """A CSV cell: empty for a metric not measured, JSON for a dict or list metric."""
    if value is None:
        return ""
    return json.dumps(value, separators=(",", ":")) if isinstance(value, (dict, list)) else _label(value)


def junit_xml(result: SweepResult) -> str:
    """A testsuite per scenario, a testcase per run; a failed criterion is a <failure> naming the
    criterion, the actual and the expected value; a run that ended in an error is an <error>."""
    root = ET.Element("testsuites", name="sumo-crossroads sweep", tests=str(len(result.rows)),
                      failures=str(result.counts["failed"]), errors=str(result.counts["errors"]),
                      time=f"{_time(result.rows):.3f}")
    for sc in result.spec.scenarios:
        rows = [r for r in result.rows if r["scenario"] == sc.name]
        c = _counts(rows)
        suite = ET.SubElement(root, "testsuite", name=sc.name, tests=str(c["runs"]), failures=str(c["failed"]),
                              errors=str(c["errors"]), skipped="0", time=f"{_time(rows):.3f}")
        for r in rows:
            case = ET.SubElement(suite, "testcase", classname=f"sweep.{sc.name}", name=r["id"],
                                 time=f"{r['wall_time_s'] or 0.0:.3f}")
            for f in r["failures"]:
                text = f"{f['criterion']}: actual {json.dumps(f['actual'])}, expected {f['expected']}"
                ET.SubElement(case, "failure", type="criterion", message=text).text = text
            if r["status"] == "error":
                ET.SubElement(case, "error", type="run error", message=r["error"] or "").text = r["error"]
            ET.SubElement(case, "system-out").text = f"outputs: runs/{r['id']}/"
    ET.indent(root)
    return '<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _time(rows: list[dict]) -> float:
    return sum(r["wall_time_s"] or 0.0 for r in rows)


# ---- figures ----

def pass_rate_figure(result: SweepResult):
    """Pass rate of each scenario (rows) for each matrix value (columns, "key=value"; one column
    "all runs" without a matrix), each cell annotated passed/runs."""
    from matplotlib.figure import Figure

    spec = result.spec
    columns = [(k, v) for k, values in spec.matrix.items() for v in values] or [(None, None)]
    rate = np.full((len(spec.scenarios), len(columns)), np.nan)
    fig = Figure(figsize=(max(4.0, 1.1 * len(columns) + 2.5), max(2.5, 0.6 * len(spec.scenarios) + 1.5)),
                 layout="constrained")
    ax = fig.subplots()
    for i, sc in enumerate(spec.scenarios):
        for j, (k, v) in enumerate(columns):
            rows = [r for r in result.rows if r["scenario"] == sc.name and (k is None or r["matrix"][k] == v)]
            if rows:
                passed = sum(r["passed"] for r in rows)
                rate[i, j] = passed / len(rows)
                ax.text(j, i, f"{passed}/{len(rows)}", ha="center", va="center", fontsize=9)
    image = ax.imshow(rate, cmap="RdYlGn", vmin=0.0, vmax=1.0, aspect="auto")
    ax.set_xticks(range(len(columns)), ["all runs" if k is None else f"{k}={_label(v)}" for k, v in columns],
                  rotation=30, ha="right")
    ax.set_yticks(range(len(spec.scenarios)), [s.name for s in spec.scenarios])
    ax.set_title("sweep pass rate (cell: passed/runs)")
    fig.colorbar(image, ax=ax, label="pass rate")
    return fig


def distributions_figure(result: SweepResult):
    """Histograms, per scenario, of the runs' max |lateral error| and of the travel time of the
    runs that reached their destination."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 4), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, metric, label, arrived_only in ((axes[0], "max_abs_lateral_error_m", "max |lateral error| [m]", False),
                                            (axes[1], "ego_time_s", "travel time [s] (arrived runs)", True)):
        for sc in result.spec.scenarios:
            values = [r["metrics"][metric] for r in result.rows
                      if r["scenario"] == sc.name and r["metrics"] and r["metrics"].get(metric) is not None
                      and (r["metrics"].get("reached_destination") or not arrived_only)]
            if values:
                ax.hist(values, bins=min(20, max(3, len(values))), alpha=0.6, label=f"{sc.name} (n={len(values)})")
        ax.set_xlabel(label)
        ax.set_ylabel("runs")
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    fig.suptitle("distributions over the sweep's runs")
    return fig
