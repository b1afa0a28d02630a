"""Mixed traffic on real SUMO: EgoFleet of one drives exactly as EgoVehicle.step(), the stacked
(batched) MPC drives as the single-ego code within rounding, egos follow egos (SUMO's leader
query sees an ego placed by moveToXY), and `run --ego-share` under a user's sumocfg with
--take-over: a share of its vehicles driven by egos, egos.csv and the fleet's totals."""

from __future__ import annotations

import csv
import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import sumo_crossroads
from sumo_crossroads.cli import main
from sumo_crossroads.network import fig1_net_path
from sumo_crossroads.sim import EgoFleet
from sumo_crossroads.sim.mixed import FLEET_TYPE

from test_cli_run import _exit_code, _one_error_line
from test_sim_attach import _assert_tracked
from test_sim_scenario import PAPER_MAX_ERROR_M
from test_sim_user_scenario import _long_trip, demand, scenario, trips  # noqa: F401 - the fixture

SUMO_ARGS = ["-n", str(fig1_net_path()), "--step-length", "0.05", "--no-step-log", "--lateral-resolution", "0.8"]


def _drive_r11_r15(step_with: str) -> dict:
    """r11 -> r15 alone on Fig. 1, stepped by EgoVehicle.step ("single"), a fleet of one
    ("fleet") or a fleet of one forced through the stacked MPC ("batched")."""
    with sumo_crossroads.simulation(SUMO_ARGS) as sim:
        ego = sumo_crossroads.attach_ego(sim, "ego", "r11", "r15")
        fleet = None
        if step_with != "single":
            fleet = EgoFleet(sim, batch_min=1 if step_with == "batched" else 4)
            fleet.add(ego)
        for _ in range(10_000):
            sim.simulationStep()
            if not (ego.step() if fleet is None else fleet.step()):
                break
    _assert_tracked(ego)
    return ego.trajectory() | {"solves": ego.driver.controllers[0].solves,
                               "rate": ego.driver.max_steering_rate_rad_s}


def test_a_fleet_of_one_drives_as_the_single_ego_and_the_batch_within_rounding():
    single, fleet, batched = (_drive_r11_r15(w) for w in ("single", "fleet", "batched"))
    for key in ("t", "x", "y", "theta", "s", "v", "phi"):
        assert np.array_equal(single[key], fleet[key]), key  # the same code: identical
        assert single[key].shape == batched[key].shape, key
    for key, tol in (("x", 1e-5), ("y", 1e-5), ("theta", 1e-6), ("s", 1e-5), ("phi", 1e-6), ("v", 1e-6)):
        assert np.max(np.abs(single[key] - batched[key])) <= tol, key
    assert single["solves"] == fleet["solves"] == batched["solves"]
    assert batched["rate"] == pytest.approx(single["rate"], abs=1e-4)


def test_egos_follow_egos_through_the_junctions(tmp_path):
    """Three egos on r11 -> r15, the first at 1.5 m/s and the others at 4 m/s behind it: the
    followers catch up and follow the ego ahead (SUMO's getLeader names it), nobody collides."""
    col = tmp_path / "col.xml"
    with sumo_crossroads.simulation([*SUMO_ARGS, "--collision-output", str(col)]) as sim:
        fleet = EgoFleet(sim, batch_min=1)
        fleet.add(sumo_crossroads.attach_ego(sim, "lead", "r11", "r15", speed=1.5))
        for k, t in enumerate((4.0, 8.0)):
            fleet.add_at(t, f"f{k}", lambda k=k: sumo_crossroads.attach_ego(sim, f"f{k}", "r11", "r15", speed=4.0))
        followed: dict[str, set] = {"f0": set(), "f1": set()}
        gaps = []
        for _ in range(20_000):
            sim.simulationStep()
            if not fleet.step():
                break
            for ego in fleet.active:
                if ego.veh_id in followed and ego.departed and ego.safety.reason == "leader":
                    followed[ego.veh_id].add(ego.safety.foe)
            ids = sim.vehicle.getIDList()
            if "f0" in ids:
                leader = sim.vehicle.getLeader("f0", 50.0)
                if leader and leader[0] == "lead":
                    gaps.append(leader[1])
    assert len(fleet.egos) == 3 and not fleet.refused
    for ego in fleet.egos:
        _assert_tracked(ego)
    assert "lead" in followed["f0"] and "f0" in followed["f1"]
    assert gaps and min(gaps) > 0.0
    assert col.read_text().count("<collision ") == 0
    # the followers arrive behind the leader, held to its pace
    arrival = {e.veh_id: e.t_arrived for e in fleet.egos}
    assert arrival["lead"] < arrival["f0"] < arrival["f1"]


def test_ego_share_under_a_users_config_with_take_over(scenario, tmp_path, capsys):  # noqa: F811
    routes = demand(scenario / "demand.rou.xml")
    veh = _long_trip(routes)
    out = tmp_path / "mixed"
    assert main(["run", "-c", str(scenario / "scn.sumocfg"), "--take-over", veh, "--ego-share", "0.5",
                 "--out", str(out), "--quiet", "--no-figures"]) == 0
    assert "egos:" in capsys.readouterr().out
    m = json.loads((out / "metrics.json").read_text())
    fleet = m["fleet"]
    assert m["reached_destination"] and m["collisions_ego"] == 0
    assert fleet["chosen"] == round(0.5 * (len(routes) - 1))  # the taken-over vehicle is the main ego
    assert fleet["egos"] + fleet["left_to_sumo"] == fleet["chosen"] and fleet["egos"] >= 1
    with open(out / "egos.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == fleet["egos"] and veh not in {r["id"] for r in rows}
    assert fleet["arrived"] == sum(r["arrived"] == "True" for r in rows) == fleet["egos"]
    assert fleet["collisions_any_ego"] == 0
    for r in rows:
        assert r["route"].split() == routes[r["id"]][1]  # its own route
        assert float(r["max_abs_lateral_error_m"]) <= PAPER_MAX_ERROR_M
        assert float(r["rms_lateral_error_m"]) <= float(r["max_abs_lateral_error_m"])
        assert float(r["travel_time_s"]) > 0
    assert fleet["worst_max_abs_lateral_error_m"] == pytest.approx(
        max([float(r["max_abs_lateral_error_m"]) for r in rows] + [m["max_abs_lateral_error_m"]]), abs=1e-6)
    done = trips(out)
    assert set(done) == (set(routes) - {veh}) | {"ego"}  # every vehicle once: egos keep their ids
    for r in rows:  # an ego's trip is its own vType's, departing at the vehicle's time
        assert done[r["id"]]["vType"] == FLEET_TYPE
        assert float(done[r["id"]]["depart"]) == pytest.approx(routes[r["id"]][0], abs=2.0 + 1e-9)
    others = set(routes) - {veh} - {r["id"] for r in rows}
    assert all(done[v]["vType"] != FLEET_TYPE for v in others)
    root = ET.parse(out / "collisions.xml").getroot()
    assert not root.findall("collision")


def test_share_speed_is_the_set_speed_of_the_shares_egos(tmp_path):
    """--share-speed 8: the share's egos drive up to 8 m/s (SUMO's fcd speeds), the main ego at
    its --speed 3; all arrive, tracked, without collisions."""
    out = tmp_path / "fast"
    assert main(["run", "r11", "r15", "--traffic", "20", "--seed", "3", "--ego-share", "0.3", "--share-speed", "8",
                 "--out", str(out), "--quiet", "--no-figures"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    fleet = m["fleet"]
    assert fleet["egos"] >= 3 and fleet["arrived"] == fleet["egos"] and fleet["collisions_any_ego"] == 0
    assert fleet["worst_max_abs_lateral_error_m"] <= 0.4 and m["reached_destination"]
    with open(out / "egos.csv", newline="") as fh:
        egos = {r["id"] for r in csv.DictReader(fh)}
    top: dict[str, float] = {}
    for _ev, el in ET.iterparse(out / "fcd.xml"):
        if el.tag == "vehicle":
            top[el.get("id")] = max(top.get(el.get("id"), 0.0), float(el.get("speed")))
    assert top["ego"] <= 3.0 + 1e-6
    assert egos <= set(top) and all(top[e] <= 8.0 + 1e-6 for e in egos)
    assert max(top[e] for e in egos) > 6.0  # they do go faster than the main ego


@pytest.mark.parametrize("argv", [["--share-speed", "5"], ["--ego-share", "0.2", "--share-speed", "0"],
                                  ["--ego-share", "0.2", "--share-speed", "71"]])
def test_bad_share_speed_is_one_error_line(argv, tmp_path, capsys):
    assert _exit_code(["run", "r11", "r15", *argv, "--out", str(tmp_path / "x")]) == 2
    assert "speed" in _one_error_line(capsys)
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("value", ["1.5", "-0.1", "x", "nan"])
def test_bad_ego_share_is_one_error_line(value, tmp_path, capsys):
    assert _exit_code(["run", "r11", "r15", "--ego-share", value, "--out", str(tmp_path / "x")]) == 2
    assert "--ego-share" in _one_error_line(capsys)
    assert not (tmp_path / "x").exists()


def test_a_vehicle_whose_route_cannot_be_planned_is_left_to_sumo_and_counted(tmp_path):
    """The share's choice is seeded; a vehicle the planner refuses stays in SUMO's demand."""
    from pathlib import Path

    from sumo_crossroads.errors import CrossroadsError
    from sumo_crossroads.network import load_network
    from sumo_crossroads.sim.demand import DemandVehicle
    from sumo_crossroads.sim.mixed import choose, plan_fleet
    from sumo_crossroads.sim.scenario import RunConfig, _plan_ego

    routes = tmp_path / "d.rou.xml"
    routes.write_text('<routes>\n' + "".join(
        f'  <vehicle id="v{k}" depart="{k}"><route edges="r11 r32 r5 r10 r15"/></vehicle>\n' for k in range(10))
        + '  <flow id="f" begin="0" end="10" number="3" from="r11" to="r15"/>\n</routes>\n')
    picked = choose([routes], 0.3, seed=5)
    assert len(picked) == 3 and picked == choose([routes], 0.3, seed=5)  # seeded; the flow is not a candidate
    assert [d.depart_s for d in picked] == sorted(d.depart_s for d in picked)
    network, config = load_network(fig1_net_path()), RunConfig()
    bad = DemandVehicle("nowhere", ("r11", "no_such_edge"), 3.0, True, Path(routes))
    fleet_plan = plan_fleet([*picked, bad], lambda d: _plan_ego(config, network, d, depart_pos=None))
    assert [d.veh_id for d, _p in fleet_plan.planned] == [d.veh_id for d in picked]
    assert list(fleet_plan.unplanned) == ["nowhere"] and "no_such_edge" in fleet_plan.unplanned["nowhere"]
    assert fleet_plan.chosen == 4


def _fleet_on_fig1(egos: int, steps: int, skip: bool) -> dict:
    """`egos` egos starting at once at seeded places on Fig. 1 (every 30 m of each lane), stepped
    by one fleet for `steps` steps; per ego its (t, x, y, theta, s, v, reason, foe) each step."""
    import random

    from sumo_crossroads.errors import CrossroadsError
    from sumo_crossroads.network import load_network
    from sumo_crossroads.sim.safety import LongitudinalSafety

    network = load_network(fig1_net_path())
    rng = random.Random(3)
    roads = sorted(network.roads)
    places = [(r, lane, float(pos)) for r in roads
              for lane in range(network.net.getEdge(network.road(r).edge_id).getLaneNumber())
              for pos in range(5, int(network.net.getEdge(network.road(r).edge_id).getLength()) - 15, 30)]
    rng.shuffle(places)
    log: dict = {}
    was = LongitudinalSafety.skip_out_of_reach
    LongitudinalSafety.skip_out_of_reach = skip
    try:
        with sumo_crossroads.simulation(SUMO_ARGS) as sim:
            fleet = EgoFleet(sim)
            for k, (origin, lane, pos) in enumerate(places):
                if len(fleet) == egos:
                    break
                dest = rng.choice(roads)
                if dest == origin:
                    continue
                try:
                    fleet.add(sumo_crossroads.attach_ego(sim, f"e{k}", origin, dest, depart_pos=pos, depart_lane=lane,
                                                         network=network))
                except CrossroadsError:
                    continue
            for _ in range(steps):
                sim.simulationStep()
                fleet.step()
                for e in fleet.egos:
                    st = e.state
                    log.setdefault(e.veh_id, []).append((e._t_placed, st.x, st.y, st.theta, st.s, e.v,
                                                         e.safety.reason, e.safety.foe))
    finally:
        LongitudinalSafety.skip_out_of_reach = was
    return log


def test_the_safety_layers_skips_change_no_decision():
    """The safety layer leaves out the leaders, lights and lane-change starts beyond the reach
    where SUMO's stop or follow speed could lower the ego's speed (and asks for lights only as
    one may come within it): 40 egos in each other's way on Fig. 1 drive exactly as with every
    check asked every step, for the same reasons behind the same vehicles."""
    skipped, full = _fleet_on_fig1(40, 900, True), _fleet_on_fig1(40, 900, False)
    assert skipped.keys() == full.keys() and len(skipped) == 40
    for veh_id in full:
        assert skipped[veh_id] == full[veh_id], veh_id
    reasons = {row[6] for rows in full.values() for row in rows}
    assert {"leader", "light", "yield", "cruise"} <= reasons


def test_a_follower_sees_the_ego_ahead_turning_off_while_its_back_is_still_on_the_lane(tmp_path):
    """Two egos queue at the red light at the end of r5 on Fig. 1, the first turning right onto
    r29, the second going straight on to r10. On green the first's front enters its turn while its
    back is still on r5: the follower follows it there (the safety layer's overhang check: SUMO
    counts it on r5, where a gap under the minGap is a collision, and getLeader looking along the
    follower's route has named a vehicle further on instead), with the gap getLeader would give."""
    from sumo_crossroads.network import load_network

    col = tmp_path / "col.xml"
    network = load_network(fig1_net_path())
    with sumo_crossroads.simulation([*SUMO_ARGS, "--collision-output", str(col)]) as sim:
        tls = "n1_1"
        links = len(sim.trafficlight.getRedYellowGreenState(tls))
        sim.trafficlight.setRedYellowGreenState(tls, "r" * links)
        fleet = EgoFleet(sim, batch_min=1)
        lead = fleet.add(sumo_crossroads.attach_ego(sim, "lead", "r5", "r29", depart_pos=60.0, depart_lane=0,
                                                    network=network))
        fol = fleet.add(sumo_crossroads.attach_ego(sim, "fol", "r5", "r10", depart_pos=50.0, depart_lane=0,
                                                   network=network))
        lane_end = sim.lane.getLength("r5_0")
        min_gap = sim.vehicle.getMinGap("fol")
        green_at = None
        overhang_steps = 0
        for _ in range(4000):
            sim.simulationStep()
            t = sim.simulation.getTime()
            if green_at is None and fol.departed and fol.v < 1e-3 and lead.v < 1e-3 and t > 5.0:
                green_at = t  # both stand in the queue: green
                sim.trafficlight.setRedYellowGreenState(tls, "G" * links)
            ids = sim.vehicle.getIDList()
            if {"lead", "fol"} <= set(ids) and sim.vehicle.getLaneID("fol") == "r5_0":
                lead_lane = sim.vehicle.getLaneID("lead")
                back = sim.vehicle.getLanePosition("lead") - sim.vehicle.getLength("lead")
                if lead_lane.startswith(":") and back < 0.0:  # the front in the turn, the back on r5
                    overhang_steps += 1
                    gap = lane_end + back - sim.vehicle.getLanePosition("fol") - min_gap
                    named = dict(fol.safety._overhanging_leaders(float("inf")))
                    assert named["lead"] == pytest.approx(gap, abs=1e-9)
                    assert gap > -1e-6, t  # never closer than the minGap to its back
            if not fleet.step():
                break
    assert green_at is not None and overhang_steps > 10
    assert fol.arrived and lead.arrived
    assert "lead" in fol.stop_foes.get("leader", set())
    assert col.read_text().count("<collision ") == 0
