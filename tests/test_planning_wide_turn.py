"""A sharp turn that leaves its lanes on SUMO's connection (and along the internal lane too) is
taken wide where SUMO connects other lanes for it: from the connection farthest from the turn's
inside, with the lane changes before and after on the roads; never from a lane SUMO does not
connect."""

from __future__ import annotations

import pytest

from planning_properties import check_plan
from sumo_crossroads.errors import PlanningError
from sumo_crossroads.network import build_spider, load_network, shortest_route
from sumo_crossroads.planning import plan
from sumo_crossroads.planning.planner import plan_route


@pytest.fixture(scope="module")
def spider(tmp_path_factory):
    return load_network(build_spider(tmp_path_factory.mktemp("spider"), 5, 3, turnarounds=True))


def test_sharp_right_turn_is_taken_wide_only_on_a_sumo_connection(spider, monkeypatch):
    """The spider's 126 degree right turn at D2 leaves its lanes on SUMO's connection (lane 0 to
    lane 0), and SUMO connects no other lane for it: a turn from the left lanes would not be
    allowed there, and SUMO, which maps the ego onto its lanes, held it at that lane's end (a
    minGap collision in the driving evaluation). It is taken to the outside within lane 0 (a
    lane shift of at most 1 m before and after it; the ego's centre stays on lane 0), and
    refused, naming the junction, where that does not fit either."""
    import sumo_crossroads.planning.planner as planner

    route = shortest_route(spider, "D3D2", "C3C2")
    assert route.turns[0] == "r"
    conns = spider.edge("D3D2").getOutgoing()[spider.edge("D2C2")]
    assert {(c.getFromLane().getIndex(), c.getToLane().getIndex()) for c in conns} == {(0, 0)}
    p = plan_route(spider, route)
    check_plan(spider, p, heading_tol=0.05, on_lane_tol=0.05)
    d2 = p.lane_plan.junctions[0]
    assert (d2.junction, d2.from_lane, d2.to_lane) == ("D2", 0, 0)
    assert [m.road for m in p.maneuvers if m.kind == "lane_shift"][:2] == ["D3D2", "D2C2"]
    assert not any(m.kind == "lane_change" and m.road in ("D3D2", "D2C2") for m in p.maneuvers)
    monkeypatch.setattr(planner, "_SHIFTS_M", (0.01,))  # no room to the outside: refused at the junction
    with pytest.raises(PlanningError, match="junction D2"):
        plan_route(spider, route)


def test_every_turn_of_a_plan_is_a_sumo_connection(spider):
    """Whatever the planner widens or reroutes, each junction's lanes (turnarounds aside) are a
    connection SUMO has."""
    import random

    rng = random.Random(5)
    names = sorted(spider.roads)
    checked = 0
    for _ in range(60):
        a, b = rng.sample(names, 2)
        try:
            p = plan(spider, a, b)
        except PlanningError:
            continue
        for j in p.lane_plan.junctions:
            if j.direction == "t":
                continue
            conns = spider.edge(j.from_road).getOutgoing()[spider.edge(j.to_road)]
            assert (j.from_lane, j.to_lane) in {(c.getFromLane().getIndex(), c.getToLane().getIndex()) for c in conns}
            checked += 1
    assert checked > 50
