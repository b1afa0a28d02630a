"""The sweep spec (TOML): scenarios x routes x matrix, the run options and the pass criteria,
validated whole before any run, and expanded into one `RunTask` per run.

    [defaults]     any `run` option by its long name (speed, model, max-time, figures, ...)
    [[scenario]]   name, net ("fig1" or a .net.xml path) or sumocfg, routes, route_files and
                   additional_files (added to the config's), and run options
    [matrix]       run options, each a non-empty list of values, crossed with every route
    [criteria]     metric = value (equality) or metric = { max = .., min = .. }

Paths are relative to the spec file. Any error is a SpecError naming the key."""

from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import random
import re
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path

import networkx as nx

from ..errors import CrossroadsError
from ..network import RoadNetwork, fig1_net_path, load_network
from ..planning import plan
from ..sim import cli as run_cli
from ..sim.scenario import RunConfig, RunMetrics
from ..sim.sumo import read_sumocfg

SPEC_TABLES = ("defaults", "scenario", "matrix", "criteria")
SCENARIO_KEYS = ("name", "net", "sumocfg", "routes", "route_files", "additional_files")
# `run` options that make no sense in a headless sweep
_EXCLUDED_OPTIONS = ("gui", "traci", "quiet")
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")
_MAX_RANDOM_TRIES = 50


class SpecError(CrossroadsError):
    """A sweep spec that cannot be run: unknown key or metric, bad value, missing file."""


# ---- run options: the `run` command's own parser, so the sweep takes every option `run` takes ----

class _OptionParser(argparse.ArgumentParser):
    def error(self, message: str):
        raise SpecError(message)


def _run_option_parser() -> argparse.ArgumentParser:
    parser = _OptionParser(add_help=False, prog="run")
    run_cli._add_run_options(parser, traffic=0, seed=42)
    return parser


_PARSER = _run_option_parser()
_FLAGS = {a.option_strings[0][2:]: a for a in _PARSER._actions if a.option_strings}
RUN_OPTIONS = tuple(sorted([*(n for n in _FLAGS if n not in _EXCLUDED_OPTIONS), "figures"]))


def _option_name(key: str) -> str:
    return key.replace("_", "-")


def _option_argv(key: str, value, where: str) -> list[str]:
    """`run` command-line arguments for option `key` = `value` of the spec."""
    name = _option_name(key)
    if name not in RUN_OPTIONS:
        raise SpecError(f"{where}: unknown option {key!r} (run options: {', '.join(RUN_OPTIONS)})")
    if name == "figures":
        name, value = "no-figures", _bool(value, key, where) is False
    action = _FLAGS[name]
    if action.nargs == 0:
        return [f"--{name}"] if _bool(value, key, where) else []
    if isinstance(value, (bool, list, dict)):
        raise SpecError(f"{where}: {key} = {_toml(value)}: expected a {'number' if action.type else 'name'}")
    return [f"--{name}={value}"]


def _bool(value, key: str, where: str) -> bool:
    if not isinstance(value, bool):
        raise SpecError(f"{where}: {key} = {_toml(value)}: expected true or false")
    return value


def _toml(value) -> str:
    return json.dumps(value) if not isinstance(value, bool) else str(value).lower()


def run_config(task: RunTask, out_dir: str | Path) -> RunConfig:
    """The RunConfig of a task's run, its outputs in `out_dir`."""
    argv = [a for k, v in task.options.items() for a in _option_argv(k, v, task.run_id)]
    args = _PARSER.parse_args(argv)
    args.net = task.net
    overrides = dict(origin=task.origin, destination=task.destination, out_dir=str(out_dir))
    if task.sumocfg is not None:
        overrides["sumocfg"] = task.sumocfg
    overrides["route_files"] = tuple(task.route_files)
    overrides["additional_files"] = tuple(task.additional_files)
    return run_cli._config(args, **overrides)


# ---- criteria ----

METRICS = tuple(f.name for f in fields(RunMetrics))
# metrics that max/min apply to: those the dataclass declares as numbers (bool excluded)
NUMERIC_METRICS = tuple(f.name for f in fields(RunMetrics)
                        if re.search(r"\b(int|float)\b", str(f.type)) and "bool" not in str(f.type))


@dataclass(frozen=True)
class Criterion:
    """`metric` compared with `expected`: op "max" (actual <= expected), "min" (actual >=
    expected) or "eq" (actual == expected)."""

    metric: str
    op: str
    expected: object

    def failure(self, metrics: dict) -> dict | None:
        """None when the criterion holds for these metrics.json values, else {criterion, actual,
        expected}. A metric the run did not measure fails."""
        actual = metrics.get(self.metric)
        try:
            holds = actual is not None and {
                "max": lambda: actual <= self.expected,
                "min": lambda: actual >= self.expected,
                "eq": lambda: actual == self.expected,
            }[self.op]()
        except TypeError:  # not comparable with the expected value
            holds = False
        if holds:
            return None
        return {"criterion": self.metric, "actual": actual, "expected": self.describe()}

    def describe(self) -> str:
        return {"max": "<= ", "min": ">= ", "eq": "== "}[self.op] + _toml(self.expected)


def _criteria(table: dict) -> tuple[Criterion, ...]:
    out = []
    for metric, rule in table.items():
        if metric not in METRICS:
            raise SpecError(f"[criteria]: unknown metric {metric!r} (metrics: {', '.join(METRICS)})")
        if isinstance(rule, dict):
            if not rule or set(rule) - {"max", "min"}:
                raise SpecError(f"[criteria]: {metric} = {_toml(rule)}: give max, min or both")
            if metric not in NUMERIC_METRICS:
                raise SpecError(f"[criteria]: {metric} is not a number: max and min do not apply (use equality)")
            for op, value in rule.items():
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise SpecError(f"[criteria]: {metric}.{op} = {_toml(value)}: expected a number")
                out.append(Criterion(metric, op, value))
        elif isinstance(rule, (bool, int, float, str)):
            out.append(Criterion(metric, "eq", rule))
        else:
            raise SpecError(f"[criteria]: {metric} = {_toml(rule)}: expected a value or {{ max = .., min = .. }}")
    return tuple(out)


# ---- scenarios and tasks ----

@dataclass(frozen=True)
class RunTask:
    """One run of the sweep: plain data (it travels to worker processes and Dask workers).
    `options` are `run` options by long name; `matrix` the matrix values of this run."""

    run_id: str
    scenario: str
    origin: str
    destination: str
    net: str | None
    sumocfg: str | None
    options: dict
    matrix: dict
    params_hash: str
    route_files: tuple[str, ...] = ()
    additional_files: tuple[str, ...] = ()

    def parameters(self) -> dict:
        return {"scenario": self.scenario, "origin": self.origin, "destination": self.destination,
                "net": self.net, "sumocfg": self.sumocfg, "route_files": list(self.route_files),
                "additional_files": list(self.additional_files), "options": self.options}


@dataclass(frozen=True)
class Scenario:
    name: str
    net: str | None  # None: the bundled Fig. 1 network
    sumocfg: str | None
    routes: tuple[tuple[str, str], ...]
    options: dict
    net_digest: str
    route_files: tuple[str, ...] = ()
    additional_files: tuple[str, ...] = ()


@dataclass(frozen=True)
class SweepSpec:
    path: Path
    defaults: dict
    scenarios: tuple[Scenario, ...]
    matrix: dict
    criteria: tuple[Criterion, ...]

    def tasks(self) -> list[RunTask]:
        """Every run, in a fixed order: scenario, route, then the matrix crossed in spec order."""
        out, seen = [], set()
        keys = list(self.matrix)
        for sc in self.scenarios:
            for (a, b), values in itertools.product(sc.routes, itertools.product(*self.matrix.values())):
                matrix = dict(zip(keys, values))
                options = {**self.defaults, **sc.options, **matrix}
                run_id = _run_id(sc.name, a, b, matrix)
                if run_id in seen:
                    raise SpecError(f"scenario {sc.name}: route {a} -> {b} is listed twice")
                seen.add(run_id)
                params = {"net": sc.net_digest, "origin": a, "destination": b, "options": options}
                digest = hashlib.sha256(json.dumps(params, sort_keys=True).encode()).hexdigest()[:16]
                out.append(RunTask(run_id, sc.name, a, b, sc.net, sc.sumocfg, options, matrix, digest,
                                   sc.route_files, sc.additional_files))
        return out


def _run_id(scenario: str, origin: str, destination: str, matrix: dict) -> str:
    parts = [scenario, f"{origin}-{destination}", *(f"{k}={_toml(v).strip(chr(34))}" for k, v in matrix.items())]
    return re.sub(r"[^A-Za-z0-9._=-]", "-", "__".join(parts))


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate the spec at `path`: every route planned, every run's options accepted by
    `run`, every criterion a metric of RunMetrics. Raises SpecError."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as exc:
        raise SpecError(f"cannot read sweep spec {path}: {exc.strerror or exc}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise SpecError(f"{path} is not valid TOML: {exc}") from None
    unknown = set(data) - set(SPEC_TABLES)
    if unknown:
        raise SpecError(f"{path}: unknown table {sorted(unknown)[0]!r} (expected {', '.join(SPEC_TABLES)})")
    defaults = _options(_table(data, "defaults"), "[defaults]")
    matrix = _matrix(data)
    scenarios = data.get("scenario")
    if not isinstance(scenarios, list) or not scenarios:
        raise SpecError(f"{path}: no [[scenario]]: give at least one")
    parsed = tuple(_scenario(s, k, path.parent) for k, s in enumerate(scenarios))
    names = [s.name for s in parsed]
    if len(set(names)) != len(names):
        raise SpecError(f"{path}: scenario name {next(n for n in names if names.count(n) > 1)!r} is used twice")
    for sc in parsed:
        for key in set(matrix) & (set(defaults) | set(sc.options)):
            where = "[defaults]" if key in defaults else f"scenario {sc.name}"
            raise SpecError(f"{key!r} is in both [matrix] and {where}: give it in one place")
    spec = SweepSpec(path, defaults, parsed, matrix, _criteria(_table(data, "criteria")))
    tasks = spec.tasks()
    for task in tasks:  # every option value, through `run`'s own checks
        try:
            run_config(task, "unused")
        except (SpecError, ValueError) as exc:
            raise SpecError(f"run {task.run_id}: {exc}") from None
    return spec


def _table(data: dict, name: str) -> dict:
    table = data.get(name, {})
    if not isinstance(table, dict):
        raise SpecError(f"[{name}] must be a table")
    return table


def _options(table: dict, where: str) -> dict:
    for key, value in table.items():
        _option_argv(key, value, where)  # raises on an unknown option or a bad kind of value
    return {_option_name(k): v for k, v in table.items()}


def _matrix(data: dict) -> dict:
    if "matrix" not in data:
        return {}
    table = _table(data, "matrix")
    if not table:
        raise SpecError("[matrix] is empty: give at least one option with a list of values, or leave it out")
    out = {}
    for key, values in table.items():
        if not isinstance(values, list) or not values:
            raise SpecError(f"[matrix]: {key} must be a non-empty list of values")
        if len(set(map(_toml, values))) != len(values):
            raise SpecError(f"[matrix]: {key} lists a value twice")
        for v in values:
            _option_argv(key, v, "[matrix]")
        out[_option_name(key)] = values
    return out


def _scenario(table, k: int, base: Path) -> Scenario:
    if not isinstance(table, dict):
        raise SpecError(f"[[scenario]] {k + 1} must be a table")
    name = table.get("name")
    where = f"scenario {name}" if isinstance(name, str) else f"[[scenario]] {k + 1}"
    if not isinstance(name, str) or not _NAME.match(name):
        raise SpecError(f"{where}: name must be letters, digits, '.', '_' or '-' (got {_toml(name)})")
    options = _options({key: v for key, v in table.items() if key not in SCENARIO_KEYS}, where)
    if "sumocfg" in table:
        if "net" in table:
            raise SpecError(f"{where}: give net or sumocfg, not both")
    net = table.get("net", "fig1")
    if not isinstance(net, str):
        raise SpecError(f"{where}: net must be \"fig1\" or a .net.xml path")
    net_path = None if net == "fig1" else _existing(base / net, where, "net")
    sumocfg = _existing(base / table["sumocfg"], where, "sumocfg") if "sumocfg" in table else None
    try:
        if sumocfg is None:
            network = load_network(net_path)
        else:  # the config's net, its paths relative to the config file
            cfg_net = read_sumocfg(sumocfg).net
            if cfg_net is None:
                raise SpecError(f"{where}: sumocfg {sumocfg} names no net-file")
            network = load_network(cfg_net)
    except SpecError:
        raise
    except CrossroadsError as exc:
        raise SpecError(f"{where}: {exc}") from None
    routes = _routes(table.get("routes"), network, where)
    files = {key: _file_list(table.get(key, []), base, where, key) for key in ("route_files", "additional_files")}
    digest = hashlib.sha256()  # resume: the network's, the config's and the demand's content are parameters
    for file in ([Path(sumocfg)] if sumocfg else []) + [Path(network.path), *map(Path, files["route_files"]),
                                                         *map(Path, files["additional_files"])]:
        digest.update(file.read_bytes())
    return Scenario(name, net_path, sumocfg, routes, options, digest.hexdigest()[:16],
                    files["route_files"], files["additional_files"])


def _file_list(value, base: Path, where: str, key: str) -> tuple[str, ...]:
    """A scenario's list of SUMO input files, each relative to the spec file and existing."""
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise SpecError(f"{where}: {key} must be a file name or a list of them")
    return tuple(_existing(base / v, where, key) for v in value)


def _existing(path: Path, where: str, key: str) -> str:
    if not path.is_file():
        raise SpecError(f"{where}: {key} file {path} does not exist")
    return str(path.resolve())


def _routes(value, network: RoadNetwork | None, where: str) -> tuple[tuple[str, str], ...]:
    if isinstance(value, dict):
        if set(value) != {"random", "seed"} or not all(isinstance(v, int) and not isinstance(v, bool)
                                                        for v in value.values()) or value["random"] < 1:
            raise SpecError(f"{where}: routes = {{ random = N, seed = S }} with whole numbers N >= 1 and S")
        if network is None:
            raise SpecError(f"{where}: random routes need a net")
        return random_routes(network, value["random"], value["seed"], where)
    if not isinstance(value, list) or not value or not all(
            isinstance(r, list) and len(r) == 2 and all(isinstance(x, str) for x in r) for r in value):
        raise SpecError(f"{where}: routes must be a list of [FROM, TO] road pairs or {{ random = N, seed = S }}")
    routes = tuple((a, b) for a, b in value)
    if network is not None:
        for a, b in routes:
            try:
                plan(network, a, b)
            except CrossroadsError as exc:
                raise SpecError(f"{where}: route {a} -> {b}: {exc}") from None
    return routes


def random_routes(network: RoadNetwork, n: int, seed: int, where: str = "random routes") -> tuple[tuple[str, str], ...]:
    """`n` distinct (origin, destination) pairs drawn with `seed` among the roads of the network's
    road graph, each with a route and a plannable path; the same for the same network and seed."""
    rng = random.Random(seed)
    roads = sorted(network.graph.nodes)
    n_pairs = len(roads) * (len(roads) - 1)
    found: list[tuple[str, str]] = []
    tried: set[tuple[str, str]] = set()
    while len(found) < n and len(tried) < min(n_pairs, _MAX_RANDOM_TRIES * n):
        a, b = rng.sample(roads, 2)
        if (a, b) in tried:
            continue
        tried.add((a, b))
        if not nx.has_path(network.graph, a, b):
            continue
        try:
            plan(network, a, b)
        except CrossroadsError:
            continue
        found.append((a, b))
    if len(found) < n:
        raise SpecError(f"{where}: found only {len(found)} of {n} routable pairs (seed {seed})")
    return tuple(found)
