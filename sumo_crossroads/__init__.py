"""sumo-crossroads: an autonomous ego vehicle with clothoid path planning and MPC tracking in SUMO.

Implements Silva, Caldas, Grassi (2017), "Piecewise linear continuous-curvature path planning
and tracking for autonomous vehicles in crossroads", and plugs the ego into SUMO via moveToXY.
"""

__version__ = "0.1.0"

# The one-call API, imported on first use (so that `import sumo_crossroads` stays light):
#     with sumo_crossroads.simulation(["-n", "my.net.xml"]) as sim:
#         ego = sumo_crossroads.attach_ego(sim, "ego", "r11", "r15")
_LAZY = {
    "attach_ego": ".sim.attach",
    "simulation": ".sim.attach",
    "EgoVehicle": ".sim.ego",
    "EgoFleet": ".sim.fleet",
    "MpcDriver": ".sim.driver",
    "RunConfig": ".sim.scenario",
    "run_scenario": ".sim.scenario",
    "plan": ".planning",
    "load_network": ".network",
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value
    return value
