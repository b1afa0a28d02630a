"""Gzipped networks (.net.xml.gz, as SUMO writes and reads them) in load_network, `route` and
`plan`: the same roads, routes and paths as the plain file; a corrupt .gz is a NetworkError and
one `error:` line from the CLI."""

from __future__ import annotations

import gzip
import json

import pytest

from sumo_crossroads.cli import main
from sumo_crossroads.errors import NetworkError
from sumo_crossroads.network import build_grid, load_network, shortest_route
from sumo_crossroads.planning import plan


@pytest.fixture(scope="module")
def nets(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("gz")
    plain = build_grid(tmp, 2, 3)
    packed = tmp / (plain.name + ".gz")
    packed.write_bytes(gzip.compress(plain.read_bytes()))
    return plain, packed


def test_load_network_reads_gz(nets):
    plain, packed = (load_network(p) for p in nets)
    assert plain.roads == packed.roads
    assert set(plain.graph.edges) == set(packed.graph.edges)
    a, b = "r1", sorted(plain.roads)[-1]
    assert shortest_route(plain, a, b) == shortest_route(packed, a, b)


def test_route_and_plan_commands_read_gz(nets, tmp_path, capsys):
    plain, packed = nets
    outs = []
    for net in (plain, packed):
        assert main(["route", "--json", "--net", str(net), "r1", "r9"]) == 0
        outs.append(json.loads(capsys.readouterr().out))
    assert outs[0] == outs[1]
    plans = []
    for k, net in enumerate((plain, packed)):
        out = tmp_path / f"p{k}.json"
        assert main(["plan", "--net", str(net), "--out", str(out), "r1", "r9"]) == 0
        plans.append(json.loads(out.read_text()))
    assert plans[0]["samples"] == plans[1]["samples"]
    assert plan(load_network(packed), "r1", "r9").path.length == pytest.approx(plans[0]["length"])


def test_corrupt_gz_is_a_network_error(tmp_path, capsys):
    bad = tmp_path / "bad.net.xml.gz"
    bad.write_bytes(gzip.compress(b"<net><edge id='r1'"))
    with pytest.raises(NetworkError):
        load_network(bad)
    assert main(["route", "--net", str(bad), "r1", "r2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ")


def test_run_command_reads_gz(nets, tmp_path, capsys):
    _plain, packed = nets
    out = tmp_path / "run"
    assert main(["run", "--net", str(packed), "r1", "r9", "--out", str(out), "--no-figures", "--quiet"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["reached_destination"] and m["collisions_ego"] == 0
    broken = tmp_path / "broken.net.xml.gz"
    broken.write_bytes(gzip.compress(packed.read_bytes())[:200])
    capsys.readouterr()
    assert main(["run", "--net", str(broken), "r1", "r9", "--out", str(tmp_path / "run2"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:")
