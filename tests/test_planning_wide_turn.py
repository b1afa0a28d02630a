"""A sharp turn that leaves its lanes on SUMO's connection (and along the internal lane too) is
taken wide: from the drivable lane farthest from the turn's inside onto the farthest one, with
the lane changes before and after on the roads."""

from __future__ import annotations

import pytest

from planning_properties import check_plan
from sumo_crossroads.errors import PlanningError
from sumo_crossroads.network import build_spider, load_network, shortest_route
from sumo_crossroads.planning import PlannerParams
from sumo_crossroads.planning.planner import _plan_route, plan_route


@pytest.fixture(scope="module")
def spider(tmp_path_factory):
    return load_network(build_spider(tmp_path_factory.mktemp("spider"), 5, 3, turnarounds=True))


def test_sharp_right_turn_is_taken_wide(spider):
    route = shortest_route(spider, "D3D2", "C3C2")
    assert route.turns[0] == "r"  # a right turn of about 126 degrees at D2
    with pytest.raises(PlanningError, match="junction D2"):  # on SUMO's connection, lane 0 to lane 0
        _plan_route(spider, route, PlannerParams(), None, None, True, frozenset({"D2"}))
    p = plan_route(spider, route)
    (turn,) = [m for m in p.maneuvers if m.junction == "D2"]
    assert (turn.from_lane, turn.to_lane) == (1, 1)  # the left lanes: the widest right turn
    assert any(m.kind == "lane_change" and m.road == "D3D2" for m in p.maneuvers) or p.lane_plan.roads[0].entry_lane == 1
    check_plan(spider, p, heading_tol=0.05, on_lane_tol=0.05)
