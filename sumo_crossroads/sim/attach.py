"""The one-call API: `simulation(...)` starts SUMO and always closes it, `attach_ego(sim, ...)` plans
and adds an MPC ego to a running simulation and returns it; the user's loop calls `ego.step()`
after each `simulationStep()`, at any step length, with as many egos as it likes."""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import sumolib

from ..control import ActuatorParams, MpcParams, VehicleParams
from ..errors import SimulationError
from ..network import RoadNetwork, load_network
from ..planning import PlannerParams, plan
from .driver import MpcDriver
from .ego import EgoVehicle
from .lanes_along import plan_lane_track
from .safety import SpeedParams
from .speed_profile import DEFAULT_LATERAL_ACCEL_MPS2, check_set_speed, plan_speed_profile
from .sumo import close_sumo, start_sumo, traci_errors

_networks: dict[tuple[str, float], RoadNetwork] = {}


def _is_sumo_binary(arg: str) -> bool:
    name = os.path.basename(str(arg)).lower()
    return name.removesuffix(".exe") in ("sumo", "sumo-gui")


@contextmanager
def simulation(args: Sequence[str], *, backend: str = "libsumo", gui: bool = False) -> Iterator[object]:
    """Start SUMO with `args` (its options, e.g. ["-c", "my.sumocfg"] or ["-n", "net.xml",
    "--step-length", "0.1"]; a full command line starting with the sumo binary works too) and
    yield the simulation handle (the libsumo module, or a traci Connection with backend
    "traci"; `gui` runs sumo-gui over traci). SUMO is closed on leaving the block, whatever
    happens in it. A failure to start is a SimulationError with SUMO's own message."""
    args = [str(a) for a in args]
    if not args or not _is_sumo_binary(args[0]):
        args = [sumolib.checkBinary("sumo-gui" if gui else "sumo"), *args]
    if gui:
        backend = "traci"
    sim = start_sumo(args, backend=backend)
    try:
        yield sim
    finally:
        close_sumo(sim)


def network_of(sim) -> RoadNetwork:
    """The RoadNetwork of a running simulation: the net-file SUMO was started with (read once per
    file and modification time)."""
    try:
        net_file = sim.simulation.getOption("net-file")
    except traci_errors(sim) as exc:
        raise SimulationError(f"cannot ask SUMO for its network file: {exc}") from None
    if not net_file:
        raise SimulationError("the running simulation has no net-file option")
    path = Path(net_file.split(",")[0])
    try:
        key = (str(path.resolve()), path.stat().st_mtime)
    except OSError as exc:
        raise SimulationError(f"SUMO's network {path} cannot be read: {exc.strerror or exc}") from None
    network = _networks.get(key)
    if network is None:
        network = _networks[key] = load_network(path)
    return network


def attach_ego(sim, veh_id: str, origin: str, destination: str, *, speed: float = 3.0,
               lateral_accel: float = DEFAULT_LATERAL_ACCEL_MPS2, model: str = "paper",
               vehicle: VehicleParams = VehicleParams(), mpc: MpcParams = MpcParams(),
               actuator: ActuatorParams | None = None, planner: PlannerParams | None = None,
               depart_pos: float | None = None, depart_lane: int | None = None,
               network: RoadNetwork | None = None, **ego_options) -> EgoVehicle:
    """Plan the route and path from road `origin` to road `destination` on the running
    simulation's network, and add the MPC ego `veh_id` driving it; returns the EgoVehicle. Call
    `ego.step()` after every `sim.simulationStep()` (it returns False once the ego has arrived);
    the controller runs its own period within SUMO's step, whatever the step length.

    speed: the set speed (0 < v <= 70 m/s), under a speed profile that keeps the lateral
    acceleration within `lateral_accel` m/s^2, the steering rate within the vehicle's limit and
    the lane speed limits. depart_pos / depart_lane: where on `origin` the path starts (m, SUMO
    lane index). Further keyword options go to EgoVehicle (e.g. stuck_after_s, color, type_id).
    The returned ego's `plan` is its planning.Plan.
    Raises the planner's errors (UnknownRoadError, NoRouteError, PlanningError), ValueError for a
    bad option and SimulationError when SUMO refuses the ego."""
    check_set_speed(speed)
    if planner is None:
        planner = PlannerParams(kappa_max=vehicle.kappa_max)
    if network is None:
        network = network_of(sim)
    p = plan(network, origin, destination, planner, depart_pos=depart_pos, depart_lane=depart_lane)
    driver = MpcDriver(p.path, model, vehicle, mpc, actuator, p.lane_changes)
    track = plan_lane_track(p, network, driver.path_front_offset_m)
    params = SpeedParams(set_speed_mps=float(speed))
    profile = plan_speed_profile(p, network, track, params, model=model, vehicle=vehicle,
                                 lateral_accel_mps2=lateral_accel, actuator=actuator)
    ego = EgoVehicle(sim, veh_id, p.edges, driver, body=vehicle, speed=params, lane_track=track,
                     speed_profile=profile, **ego_options)
    ego.plan = p
    return ego
