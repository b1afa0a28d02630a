"""Planning on other networks: generated grids of other sizes, netgenerate spider networks (junction
angles other than 90 degrees) and SUMO's example networks (real roads, curved lanes). A sweep of
random routes: each either gives a path with the properties of planning_properties.check_plan or
raises PlanningError with a reason; nothing else."""

from __future__ import annotations

import os
import random
import subprocess
from pathlib import Path

import pytest
import sumolib

from planning_properties import check_plan
from sumo_crossroads.errors import NoRouteError, PlanningError
from sumo_crossroads.network import build_grid, load_network
from sumo_crossroads.planning import plan
from sumo_crossroads.planning.lanes import drivable_lanes


def _sumo_examples() -> Path:
    import sumo

    return Path(os.path.dirname(sumo.__file__)) / "tools" / "game"


EXAMPLES = ["cross/cross.net.xml", "grid6/grid6.net.xml", "square/square.net.xml", "kuehne/kuehne.net.xml",
            "A10KW/osm.net.xml"]


def _spider(tmp: Path, arms: int, circles: int) -> Path:
    out = tmp / f"spider{arms}x{circles}.net.xml"
    subprocess.run(
        [sumolib.checkBinary("netgenerate"), "--spider", f"--spider.arm-number={arms}",
         f"--spider.circle-number={circles}", "--spider.space-radius=80", "--default.lanenumber=2",
         "--no-turnarounds", "-o", str(out)],
        check=True, capture_output=True, timeout=120,
    )
    return out


@pytest.fixture(scope="module")
def networks(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("nets")
    nets = {
        "grid 3x5": load_network(build_grid(tmp / "g35", 3, 5)),
        "grid 2x2, 3 lanes, 60 m": load_network(build_grid(tmp / "g22", 2, 2, length=60.0, lanes=3)),
        "spider 5 arms": load_network(_spider(tmp, 5, 3)),
        "spider 7 arms": load_network(_spider(tmp, 7, 2)),
    }
    for rel in EXAMPLES:
        nets[rel] = load_network(_sumo_examples() / rel)
    return nets


def _sweep(network, count: int, seed: int) -> tuple[int, int, list[str]]:
    rng = random.Random(seed)
    names = sorted(r for r in network.roads if drivable_lanes(network, r))
    planned = failed = 0
    reasons = []
    while planned + failed < count:
        origin, destination = rng.sample(names, 2)
        try:
            p = plan(network, origin, destination)
        except NoRouteError:
            continue
        except PlanningError as exc:
            message = str(exc)
            assert message and (origin in message or destination in message or "road" in message or "junction" in message)
            failed += 1
            reasons.append(message)
            continue
        check_plan(network, p, heading_tol=0.05, on_lane_tol=0.05)
        planned += 1
    return planned, failed, reasons


@pytest.mark.parametrize("name", ["grid 3x5", "grid 2x2, 3 lanes, 60 m"])
def test_generated_grids_plan_every_route(networks, name):
    network = networks[name]
    planned, failed, reasons = _sweep(network, 25, seed=3)
    assert failed == 0, reasons[:3]
    # exact geometry on axis-aligned grids: headings along the lanes to rounding
    rng = random.Random(5)
    names = sorted(network.roads)
    for _ in range(5):
        try:
            p = plan(network, *rng.sample(names, 2))
        except NoRouteError:
            continue
        check_plan(network, p)


@pytest.mark.parametrize("name", ["spider 5 arms", "spider 7 arms", *EXAMPLES])
def test_sweep_random_routes(networks, name):
    planned, failed, _ = _sweep(networks[name], 25, seed=11)
    assert planned > 0  # every network plans some of its routes


def test_spider_turns_at_other_angles(networks):
    """A spider network's junctions are not right angles: its turns deflect by other angles and
    stay within kappa_max."""
    network = networks["spider 7 arms"]
    rng = random.Random(2)
    names = sorted(network.roads)
    deflections = set()
    for _ in range(30):
        try:
            p = plan(network, *rng.sample(names, 2))
        except (NoRouteError, PlanningError):
            continue
        for m in p.maneuvers:
            if m.kind == "turn":
                _, _, theta, _ = p.path.evaluate([m.s_start, m.s_end])
                deflections.add(round(abs(theta[1] - theta[0]), 2))
                assert m.peak_kappa <= p.params.kappa_max + 1e-12
    assert any(abs(d - 1.5708) > 0.1 for d in deflections), deflections
