"""Integration tests of the co-simulation on the bundled Fig. 1 network: `run_scenario` end to end
and the MPC ego (EgoVehicle + MpcDriver) in a libsumo loop among scripted SUMO vehicles. Real
SUMO (libsumo, one simulation at a time); expensive runs are shared by module-scoped fixtures."""

from __future__ import annotations

import csv
import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from scipy.spatial import cKDTree

from sumo_crossroads.control import VehicleParams
from sumo_crossroads.control.vehicle import front_offset_m, vehicle_model
from sumo_crossroads.network import fig1_net_path, load_network
from sumo_crossroads.planning import plan
from sumo_crossroads.sim.driver import MpcDriver
from sumo_crossroads.sim.ego import EgoVehicle
from sumo_crossroads.sim.placement import to_front_bumper
from sumo_crossroads.sim.scenario import RunConfig, RunMetrics, lane_changes_of, run_scenario
from sumo_crossroads.sim.sumo import close_sumo, start_sumo, sumo_command

PAPER_MAX_ERROR_M = 0.4  # Figs. 11-12: max |lateral error| within 0.4 m
KAPPA_MAX = VehicleParams().kappa_max
COLUMNS = ["t", "x", "y", "theta", "phi", "v", "s", "x_ref", "y_ref", "theta_ref", "kappa_ref", "lateral_error"]
METRIC_KEYS = {"max_abs_lateral_error_m", "rms_lateral_error_m", "max_abs_kappa_driven", "reached_destination",
               "collisions_ego", "collisions_total", "ego_time_s", "ego_distance_m", "steps", "wall_time_s",
               "sumo_version", "parameters"}


# ---- readers, independent of the package's own ----

def read_trajectory(file) -> dict[str, np.ndarray]:
    with open(file, newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == COLUMNS
    data = np.array(rows[1:], dtype=float)
    return {c: data[:, i] for i, c in enumerate(COLUMNS)}


def read_fcd(file) -> dict[str, dict[float, tuple[float, float, float]]]:
    """{vehicle id: {time: (x, y, angle)}}."""
    out: dict[str, dict[float, tuple[float, float, float]]] = {}
    for _, el in ET.iterparse(file):
        if el.tag == "timestep":
            t = round(float(el.get("time")), 3)
            for v in el.iter("vehicle"):
                out.setdefault(v.get("id"), {})[t] = (float(v.get("x")), float(v.get("y")), float(v.get("angle")))
            el.clear()
    return out


def collisions_of(file) -> list[dict]:
    return [c.attrib for c in ET.parse(file).getroot().iter("collision")]


def ego_collisions(file, ego="ego") -> list[dict]:
    return [c for c in collisions_of(file) if ego in (c.get("collider"), c.get("victim"))]


def distance_to_polyline(px, py, points) -> np.ndarray:
    """Distance of each point to the polyline (px, py) extended along its end tangents (the path
    continues on its tangent lines): nearest vertex by cKDTree, then the two segments beside it."""
    t0 = np.array([px[1] - px[0], py[1] - py[0]])
    t1 = np.array([px[-1] - px[-2], py[-1] - py[-2]])
    t0, t1 = t0 / np.linalg.norm(t0), t1 / np.linalg.norm(t1)
    head = np.array([px[0], py[0]]) - 5.0 * t0
    tail = np.array([px[-1], py[-1]]) + 5.0 * t1
    poly = np.vstack([head, np.column_stack([px, py]), tail])
    _, i = cKDTree(poly).query(points)
    best = np.full(len(points), np.inf)
    for a_idx, b_idx in ((i - 1, i), (i, i + 1)):
        ok = (a_idx >= 0) & (b_idx < len(poly))
        a, b = poly[np.clip(a_idx, 0, len(poly) - 1)], poly[np.clip(b_idx, 0, len(poly) - 1)]
        ab = b - a
        u = np.clip(np.einsum("ij,ij->i", points - a, ab) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
        d = np.linalg.norm(points - (a + u[:, None] * ab), axis=1)
        best = np.where(ok, np.minimum(best, d), best)
    return best


def path_samples(p, ds=0.1):
    _s, x, y, _theta, _kappa = p.path.sample(ds)
    return x, y


def driven_curvature(tr) -> np.ndarray:
    """|d theta / d distance| between placements that moved, from positions and yaws only."""
    step = np.hypot(np.diff(tr["x"]), np.diff(tr["y"]))
    dtheta = np.abs(np.remainder(np.diff(tr["theta"]) + np.pi, 2 * np.pi) - np.pi)
    moving = step > 0.05
    return dtheta[moving] / step[moving]


# ---- 1. r11 -> r15 without traffic, both models ----

@pytest.fixture(scope="module", params=["paper", "bicycle"])
def alone(request, tmp_path_factory):
    out = tmp_path_factory.mktemp(f"alone-{request.param}")
    result = run_scenario(RunConfig(out_dir=str(out), model=request.param), progress=False)
    return request.param, result, out


def test_alone_arrives_within_the_papers_error_from_metrics_and_trajectory(alone):
    model, result, out = alone
    m = json.loads((out / "metrics.json").read_text())
    assert METRIC_KEYS <= m.keys()
    assert m["reached_destination"] is True and m["interrupted"] is False and m["error"] is None
    assert m["parameters"]["model"] == model and m["parameters"]["traffic"] == 0
    assert m["collisions_ego"] == 0 and m["collisions_total"] == 0
    assert m["max_abs_lateral_error_m"] <= PAPER_MAX_ERROR_M
    assert 0 < m["rms_lateral_error_m"] <= m["max_abs_lateral_error_m"]
    assert isinstance(m["sumo_version"], str) and m["sumo_version"] != "unknown"
    assert m["wall_time_s"] > 0 and m["failed_solves"] == 0

    tr = read_trajectory(out / "trajectory.csv")
    offset = front_offset_m(vehicle_model(model), VehicleParams())
    arrival_s = m["path_length_m"] - offset  # the front bumper at the path's end
    assert np.all(np.diff(tr["t"]) > 0) and tr["s"][-1] >= arrival_s - 1e-6
    assert m["steps"] >= len(tr["t"]) - 1
    assert m["ego_time_s"] == pytest.approx(tr["t"][-1] - tr["t"][0], abs=1e-6)
    assert m["ego_distance_m"] == pytest.approx(np.sum(np.hypot(np.diff(tr["x"]), np.diff(tr["y"]))), rel=1e-4)
    assert m["ego_distance_m"] == pytest.approx(arrival_s, rel=0.01)
    assert m["max_abs_lateral_error_m"] == pytest.approx(np.abs(tr["lateral_error"]).max(), abs=1e-5)
    assert m["rms_lateral_error_m"] == pytest.approx(np.sqrt(np.mean(tr["lateral_error"] ** 2)), abs=1e-5)

    # recomputed: the guiding points against plan.json's samples, with no package geometry
    samples = json.loads((out / "plan.json").read_text())["samples"]
    dist = distance_to_polyline(np.array(samples["x"]), np.array(samples["y"]), np.column_stack([tr["x"], tr["y"]]))
    assert dist.max() <= PAPER_MAX_ERROR_M
    assert np.abs(dist - np.abs(tr["lateral_error"])).max() < 2e-3
    # the reference columns are the path's points at the progress s
    ref_dist = distance_to_polyline(np.array(samples["x"]), np.array(samples["y"]), np.column_stack([tr["x_ref"], tr["y_ref"]]))
    assert ref_dist.max() < 2e-3


def test_metrics_json_is_the_metrics_dataclass(alone):
    _model, result, out = alone
    m = json.loads((out / "metrics.json").read_text())
    assert m == json.loads(json.dumps(result.metrics)) == json.loads(json.dumps(result.run_metrics.to_json_dict()))
    assert RunMetrics.from_json_dict(m).to_json_dict() == m
    assert list(m) == [f for f in RunMetrics.__dataclass_fields__ if f in m]  # the fields' order
    assert "metrics.json" not in m["outputs"] and "trajectory.csv" in m["outputs"]


def test_metrics_leave_out_what_a_run_did_not_measure(tmp_path):
    """A run cut short before its first step has no tracking metrics: metrics.json leaves them
    out (and keeps "error": null-like fields that every run has)."""
    result = run_scenario(RunConfig(out_dir=str(tmp_path), figures=False, max_time_s=0.01), progress=False)
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["reached_destination"] is False and m["error"] is None and "error" in m
    assert result.run_metrics.steps == m["steps"] <= 1
    if result.run_metrics.max_abs_lateral_error_m is None:
        assert "max_abs_lateral_error_m" not in m and "figures" not in m
    else:
        assert m["max_abs_lateral_error_m"] == result.run_metrics.max_abs_lateral_error_m


def test_alone_curvature_stays_within_kappa_max(alone):
    _model, result, out = alone
    m = json.loads((out / "metrics.json").read_text())
    tr = read_trajectory(out / "trajectory.csv")
    assert m["max_abs_kappa_driven"] <= KAPPA_MAX + 1e-6
    kappa = driven_curvature(tr)
    assert kappa.max() <= KAPPA_MAX * 1.01
    assert kappa.max() >= 0.5 * KAPPA_MAX  # it did drive the turns
    assert np.abs(tr["kappa_ref"]).max() <= KAPPA_MAX + 1e-9


def test_alone_fcd_is_the_trajectory_at_the_front_bumper(alone):
    model, result, out = alone
    tr = read_trajectory(out / "trajectory.csv")
    fcd = read_fcd(out / "fcd.xml")
    assert set(fcd) == {"ego"}  # fcd="ego": only the ego is recorded
    ego = fcd["ego"]
    # the guiding point is the model's: midway between the axles under Eq. 8, the rear axle's middle otherwise
    offset = front_offset_m(vehicle_model(model), VehicleParams())
    assert offset == pytest.approx(VehicleParams().front_bumper_offset_m - (VehicleParams().wheelbase_m / 2 if model == "paper" else 0.0))
    xf, yf, angle = to_front_bumper(tr["x"], tr["y"], tr["theta"], offset)
    times = np.round(tr["t"], 3)
    missing = [t for t in times if t not in ego]
    assert not missing
    sx, sy, sa = (np.array([ego[t][k] for t in times]) for k in range(3))
    assert np.hypot(sx - xf, sy - yf).max() < 0.01
    assert np.abs(np.remainder(sa - angle + 180.0, 360.0) - 180.0).max() < 0.01
    assert max(ego) == pytest.approx(tr["t"][-1])  # left SUMO after its last placement


def test_alone_writes_plan_collisions_and_figures(alone):
    _model, result, out = alone
    m = json.loads((out / "metrics.json").read_text())
    pj = json.loads((out / "plan.json").read_text())
    assert {"route", "maneuvers", "params", "samples"} <= pj.keys()
    roads = pj["route"]["route"]
    assert roads[0] == "r11" and roads[-1] == "r15" and roads == m["route"]
    kinds = {mv["kind"] for mv in pj["maneuvers"]}
    assert {"turn", "lane_change"} <= kinds
    assert pj["params"]["kappa_max"] == KAPPA_MAX
    s = np.array(pj["samples"]["s"])
    assert set(pj["samples"]) >= {"s", "x", "y", "theta", "kappa"}
    assert all(len(pj["samples"][k]) == len(s) for k in ("x", "y", "theta", "kappa"))
    assert np.allclose(np.diff(s)[:-1], 0.1) and 0 < s[-1] - s[-2] <= 0.1 + 1e-9
    assert s[-1] == pytest.approx(m["path_length_m"])
    assert np.abs(pj["samples"]["kappa"]).max() <= KAPPA_MAX + 1e-9
    assert collisions_of(out / "collisions.xml") == []
    figures = m["figures"]
    assert {"fig11_paths.png", "fig12_lateral_error.png", "fig13_heading.png", "fig14_curvature.png"} <= set(figures)
    for name in figures:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert {"trajectory.csv", "plan.json", "fcd.xml", "collisions.xml"} <= set(m["outputs"])


# ---- 2. among ~150 background vehicles ----

@pytest.mark.parametrize("seed", [1, 2, 3])
def test_traffic_ego_arrives_without_collisions(tmp_path, seed):
    result = run_scenario(RunConfig(out_dir=str(tmp_path), traffic=150, seed=seed, figures=False), progress=False)
    m = result.metrics
    assert m["reached_destination"]
    assert ego_collisions(tmp_path / "collisions.xml") == []
    assert m["collisions_ego"] == 0
    background = tmp_path / "background.rou.xml"
    vehicles = [v for v in ET.parse(background).getroot().iter("vehicle")]
    assert 135 <= len(vehicles) <= 150  # unroutable trips may be dropped
    assert "ego" not in {v.get("id") for v in vehicles}
    tr = read_trajectory(tmp_path / "trajectory.csv")
    samples = json.loads((tmp_path / "plan.json").read_text())["samples"]
    dist = distance_to_polyline(np.array(samples["x"]), np.array(samples["y"]), np.column_stack([tr["x"], tr["y"]]))
    assert dist.max() <= PAPER_MAX_ERROR_M


# ---- a libsumo loop with the MPC ego on Fig. 1 ----

@pytest.fixture(scope="module")
def fig1():
    return load_network()


def _mpc_ego(sim, p, veh_id="ego"):
    return EgoVehicle(sim, veh_id, p.edges, MpcDriver(p.path, "paper", lane_changes=lane_changes_of(p)))


def _link_state(sim, tls, from_lane, to_lane) -> str:
    """The signal of the link from_lane -> to_lane of traffic light tls."""
    state = sim.trafficlight.getRedYellowGreenState(tls)
    for i, links in enumerate(sim.trafficlight.getControlledLinks(tls)):
        if any(l[0] == from_lane and l[1] == to_lane for l in links):
            return state[i]
    raise AssertionError(f"no link {from_lane} -> {to_lane} at {tls}")


def test_background_brakes_behind_the_ego_and_waits_for_it_at_a_junction(fig1, tmp_path):
    """A vehicle inserted behind the ego on r11 brakes to the ego's speed; at n1_1 (r5 -> r10 straight)
    the crossing road r28 gets green while the ego is still inside the junction, and the
    vehicle waiting there does not go until the ego has crossed."""
    p = plan(fig1, "r11", "r15")
    sim = start_sumo(sumo_command(fig1_net_path(), tmp_path, fcd="none"))
    try:
        ego = _mpc_ego(sim, p)
        sim.route.add("follow", list(p.edges[:3]))
        sim.route.add("cross", ["r28", "r29"])
        follow: list[tuple[float, str | None, float]] = []  # (speed, leader, allowed speed)
        wait_in: list[float] = []  # crossing vehicle's odometer while the ego is in n1_1 on its green
        wait_after: list[float] = []
        added: set[str] = set()
        switched = ego_left_n11 = False
        steps = 0
        while ego.step() and steps < 8000:
            sim.simulationStep()
            steps += 1
            ids = sim.vehicle.getIDList()
            if "ego" not in ids:
                continue
            lane = sim.vehicle.getLaneID("ego")
            pos = sim.vehicle.getLanePosition("ego")
            if "f" not in added and lane == "r11_0" and pos > 30.0:
                added.add("f")
                sim.vehicle.add("f", "follow", depart="now", departPos="0", departSpeed="max", departLane="0")
            if "f" in ids and sim.vehicle.getRoadID("f") == "r11":
                leader = sim.vehicle.getLeader("f", 200.0)
                follow.append((sim.vehicle.getSpeed("f"), leader[0] if leader else None, sim.vehicle.getAllowedSpeed("f")))
                assert sim.vehicle.getRoadID("ego") != "r11" or sim.vehicle.getLanePosition("f") < pos - ego.body.length_m
            if "w" not in added and lane.startswith("r5_") and pos > sim.lane.getLength(lane) - 25.0:
                added.add("w")
                sim.trafficlight.setRedYellowGreenState("n1_1", "GGGrrr")  # the ego's green, r28's red
                sim.vehicle.add("w", "cross", depart="now", departPos="10", departSpeed="max", departLane="0")
            if not switched and lane.startswith(":n1_1"):
                assert sim.vehicle.getSpeed("w") < 0.1 and sim.vehicle.getRoadID("w") == "r28"  # waiting at red
                sim.trafficlight.setRedYellowGreenState("n1_1", "rrrGGG")  # r28 green, ego still inside
                switched = True
                w_accel, w_free = sim.vehicle.getAccel("w"), sim.vehicle.getAllowedSpeed("w")
            if switched and "w" in ids:
                if lane.startswith(":n1_1") and not ego_left_n11:
                    assert _link_state(sim, "n1_1", "r28_0", "r29_0") == "G"
                    wait_in.append(sim.vehicle.getDistance("w"))
                else:
                    ego_left_n11 = True
                    wait_after.append(sim.vehicle.getSpeed("w"))
        assert ego.arrived
    finally:
        close_sumo(sim)
    braked = [(v, allowed) for v, leader, allowed in follow if leader == "ego"]
    assert braked and min(v for v, _ in braked) < 0.5 * braked[0][1]  # braked behind the ego
    assert follow[0][0] > 0.5 * follow[0][2]  # it came in fast
    # on green, it held back while the ego crossed: a quarter of the way a free start would cover
    t_in = 0.05 * len(wait_in)
    assert t_in > 2.0 and wait_in[-1] - wait_in[0] < 0.25 * 0.5 * w_accel * t_in ** 2
    assert max(wait_after) > 0.5 * w_free  # then went on
    assert collisions_of(tmp_path / "collisions.xml") == []


# ---- 4. stop-and-go ----

def test_stop_at_red_keeps_tracking_and_holds_the_steering(tmp_path):
    """A static program holds the ego's light at n2_0 red for 45 s, then green."""
    add = tmp_path / "hold.add.xml"
    add.write_text('<additional>\n  <tlLogic id="n2_0" type="static" programID="hold" offset="0">\n'
                   '    <phase duration="45" state="rrrGGG"/>\n    <phase duration="1000" state="GGGrrr"/>\n'
                   '  </tlLogic>\n</additional>\n')
    out = tmp_path / "run"
    result = run_scenario(RunConfig(out_dir=str(out), figures=False, sumo_args=("--additional-files", str(add))),
                          progress=False)
    m = result.metrics
    assert m["reached_destination"] and m["collisions_ego"] == 0
    assert m["ego_stopped_time_s"] >= 10.0
    assert m["max_abs_lateral_error_m"] <= PAPER_MAX_ERROR_M
    tr = read_trajectory(out / "trajectory.csv")
    standing = tr["v"] == 0.0
    assert standing.sum() * 0.05 >= 10.0
    samples = json.loads((out / "plan.json").read_text())["samples"]
    dist = distance_to_polyline(np.array(samples["x"]), np.array(samples["y"]), np.column_stack([tr["x"], tr["y"]]))
    assert dist.max() <= PAPER_MAX_ERROR_M
    _assert_held_while_standing(tr)
    stop_t = tr["t"][standing]
    assert stop_t.min() < 45.0 < stop_t.max() + 1.0  # it stood at the red and left on green


def _assert_held_while_standing(tr):
    """phi, x, y, theta do not change between consecutive placements at v == 0."""
    still = (tr["v"][1:] == 0.0) & (tr["v"][:-1] == 0.0)
    assert still.any()
    for c in ("phi", "x", "y", "theta"):
        assert np.abs(np.diff(tr[c])[still]).max() <= 1e-9, c


def test_stop_mid_turn_behind_a_standing_vehicle_keeps_tracking(fig1, tmp_path):
    """A vehicle stands at the start of r32: the ego stops inside the right turn at n2_0, steering
    held, and goes on along its path when the vehicle is removed."""
    p = plan(fig1, "r11", "r15")
    sim = start_sumo(sumo_command(fig1_net_path(), tmp_path, fcd="none"))
    try:
        sim.trafficlight.setRedYellowGreenState("n2_0", "GGGrrr")
        sim.route.add("blk", ["r32"])
        sim.vehicle.add("blk", "blk", depart="now", departPos="5", departSpeed="0", departLane="0")
        sim.vehicle.setSpeedMode("blk", 0)
        sim.vehicle.setSpeed("blk", 0.0)
        ego = _mpc_ego(sim, p)
        standing, removed, steps, stop_lane = 0, False, 0, None
        while ego.step() and steps < 6000:
            sim.simulationStep()
            steps += 1
            if not removed and ego.v == 0.0:
                standing += 1
                if standing == 60:
                    stop_lane = sim.vehicle.getLaneID("ego")
                    sim.vehicle.remove("blk")
                    removed = True
        assert ego.arrived
    finally:
        close_sumo(sim)
    assert stop_lane is not None and stop_lane.startswith(":n2_0")  # it stood inside the junction
    tr = ego.trajectory()
    first_stop = np.flatnonzero(tr["v"] == 0.0)
    first_stop = first_stop[: np.argmax(np.diff(first_stop, append=first_stop[-1] + 2) > 1) + 1]
    assert len(first_stop) >= 60
    assert np.abs(tr["phi"][first_stop]).min() > 0.1  # steering into the turn while standing
    _assert_held_while_standing(tr)
    dist = distance_to_polyline(*path_samples(p), np.column_stack([tr["x"], tr["y"]]))
    assert dist.max() <= PAPER_MAX_ERROR_M
    assert collisions_of(tmp_path / "collisions.xml") == []


# ---- 5. two egos in one simulation beside the user's own TraCI calls ----

def test_two_mpc_egos_in_one_user_loop(fig1, tmp_path):
    plans = {"ego_a": plan(fig1, "r11", "r15"), "ego_b": plan(fig1, "r1", "r6")}
    sim = start_sumo(sumo_command(fig1_net_path(), tmp_path, fcd="none"))
    seen: set[str] = set()
    try:
        egos = {vid: _mpc_ego(sim, p, vid) for vid, p in plans.items()}
        active = set(egos)
        steps = 0
        while active and steps < 8000:
            sim.simulationStep()
            steps += 1
            for vid in sorted(active):
                if not egos[vid].step():
                    active.discard(vid)
            seen |= set(sim.vehicle.getIDList())  # the user's own TraCI call in the same loop
        for _ in range(5):
            sim.simulationStep()
        left = set(sim.vehicle.getIDList())
    finally:
        close_sumo(sim)
    assert seen >= {"ego_a", "ego_b"}
    assert all(e.arrived for e in egos.values())
    assert not left & {"ego_a", "ego_b"}
    for vid, e in egos.items():
        tr = e.trajectory()
        assert tr["s"][-1] >= plans[vid].path.length - e.front_offset_m - 1e-6  # front at the end
        dist = distance_to_polyline(*path_samples(plans[vid]), np.column_stack([tr["x"], tr["y"]]))
        assert dist.max() <= PAPER_MAX_ERROR_M, vid
    assert collisions_of(tmp_path / "collisions.xml") == []
