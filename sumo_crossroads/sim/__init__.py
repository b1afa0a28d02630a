"""The SUMO bridge: starting SUMO, background traffic, and the ego vehicle stepped once per
simulation step inside a user's own libsumo / traci loop."""

from .attach import attach_ego, network_of, simulation
from .driver import MpcDriver
from .ego import Driver, EgoState, EgoVehicle, PathFollower
from .fleet import EgoFleet
from .placement import from_front_bumper, sumo_angle, to_front_bumper, yaw
from .safety import LongitudinalSafety, SpeedParams
from .speed_profile import SpeedProfile, speed_profile
from .sumo import close_sumo, start_sumo, sumo_command
from .traffic import background_traffic, read_background

__all__ = [
    "Driver",
    "EgoFleet",
    "EgoState",
    "EgoVehicle",
    "LongitudinalSafety",
    "MpcDriver",
    "PathFollower",
    "SpeedParams",
    "SpeedProfile",
    "attach_ego",
    "background_traffic",
    "close_sumo",
    "from_front_bumper",
    "network_of",
    "read_background",
    "simulation",
    "speed_profile",
    "start_sumo",
    "sumo_angle",
    "sumo_command",
    "to_front_bumper",
    "yaw",
]
