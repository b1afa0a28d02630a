"""The planning stage: route -> lane plan -> one continuous-curvature Path on any SUMO network."""

from .lanes import JunctionLanes, LanePlan, RoadLanes, lane_plan
from .params import PlannerParams
from .planner import Plan, plan, plan_route
from .legs import Maneuver

__all__ = ["JunctionLanes", "LanePlan", "Maneuver", "Plan", "PlannerParams", "RoadLanes", "lane_plan", "plan", "plan_route"]
