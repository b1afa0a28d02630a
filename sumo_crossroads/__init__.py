"""sumo-crossroads: an autonomous ego vehicle with clothoid path planning and MPC tracking in SUMO.

Implements Silva, Caldas, Grassi (2017), "Piecewise linear continuous-curvature path planning
and tracking for autonomous vehicles in crossroads", and plugs the ego into SUMO via moveToXY.
"""

__version__ = "0.1.0"
