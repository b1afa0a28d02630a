"""The via repair: at a junction named in `via` the legs follow the connection's internal lane
(SUMO's via lane) instead of meeting at one corner; the path keeps every property and runs
along that internal lane through the junction."""

from __future__ import annotations

import numpy as np
import pytest

from planning_properties import LANE_TOL_M, check_plan, distance_to_polyline
from sumo_crossroads.network import build_spider, load_network
from sumo_crossroads.planning import plan, plan_route
from sumo_crossroads.planning.legs import via_shape


@pytest.fixture(scope="module")
def spider(tmp_path_factory):
    return load_network(build_spider(tmp_path_factory.mktemp("spider"), 7, 2))


@pytest.mark.parametrize("origin, destination", [("B7C7", "B1B2"), ("B6C6", "C2C3"), ("B3A1", "C1C7")])
def test_turn_along_the_internal_lane(spider, origin, destination):
    corner = plan(spider, origin, destination)
    j = next(j for j in corner.lane_plan.junctions if j.direction in "lr")
    p = plan_route(spider, corner.route, via={j.junction})
    check_plan(spider, p, heading_tol=0.05, on_lane_tol=0.05)
    lane_in = np.asarray(spider.edge(j.from_road).getLane(j.from_lane).getShape())[:, :2]
    lane_out = np.asarray(spider.edge(j.to_road).getLane(j.to_lane).getShape())[:, :2]
    shape = np.vstack([lane_in, via_shape(spider, j), lane_out])  # incoming lane, internal lane, outgoing lane
    width = spider.edge(j.to_road).getLane(j.to_lane).getWidth()
    inner = [m for m in p.maneuvers if m.junction == j.junction]
    assert inner
    s = np.linspace(inner[0].s_start, inner[-1].s_end, 200)
    x, y, _, _ = p.path.evaluate(s)
    along_via, _ = distance_to_polyline(np.c_[x, y], shape)
    assert np.max(along_via) <= 0.5 * width + LANE_TOL_M  # within the lanes and the internal lane
    if j.direction == "l":  # SUMO's internal lane of a left turn bends at several vertices: several turns
        assert len(inner) > len([m for m in corner.maneuvers if m.junction == j.junction])
