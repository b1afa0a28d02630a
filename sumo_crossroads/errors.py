"""Exception types of the public API. The CLI turns any of them into one `error: ...` line."""


class CrossroadsError(Exception):
    """Base class of every error this package raises on bad input or an impossible request."""


class NetworkError(CrossroadsError):
    """A network file is missing, malformed, or cannot be built."""


class UnknownRoadError(NetworkError, KeyError):
    """A road (edge) name that the network does not have."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class NoRouteError(NetworkError):
    """No route connects the departure road to the destination road."""


class GeometryError(CrossroadsError, ValueError):
    """An infeasible or invalid geometric request (turn, lane change, path)."""


class PlanningError(CrossroadsError):
    """A route cannot be turned into a drivable continuous-curvature path."""


class PlanningAt(PlanningError):
    """A PlanningError located on a road or in a junction of the route (`road`, `junction`: names
    or None), so that the planner can look for a route avoiding it."""

    def __init__(self, message: str, road: str | None = None, junction: str | None = None):
        super().__init__(message)
        self.road, self.junction = road, junction


class LaneChangeRoomError(PlanningAt):
    """The lane changes planned on `road` do not fit on it."""

    def __init__(self, message: str, road: str):
        super().__init__(message, road=road)


class ControlError(CrossroadsError):
    """The controller cannot produce a valid input (empty bounds, failed solve)."""


class SimulationError(CrossroadsError):
    """SUMO failed to start, or reported an error during a run."""


class OutputError(CrossroadsError):
    """An output cannot be written: its path is a directory, a device or a symlink (only regular
    files are replaced), its folder is missing or read-only, or the disk is full."""


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM while the CLI runs (see `cli.main`): a KeyboardInterrupt, so that every
    `except KeyboardInterrupt` cleanup runs for both; `signum` says which one."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum
