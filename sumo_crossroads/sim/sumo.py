"""Starting and stopping SUMO for a co-simulation: the command line the notes ask for, libsumo
(in-process, headless) or traci (socket, for sumo-gui), and SUMO's own errors as SimulationError."""

from __future__ import annotations

import itertools
import os
import tempfile
import xml.parsers.expat
from collections.abc import Sequence
from contextlib import contextmanager
from pathlib import Path

import sumolib

from ..errors import SimulationError

FCD_FILE = "fcd.xml"
COLLISION_FILE = "collisions.xml"
SUMO_LOG_FILE = "sumo.log"
FCD_MODES = ("ego", "all", "none")
# vType parameter that gives a vehicle the fcd device when --device.fcd.probability is 0.
FCD_DEVICE_PARAM = "has.fcd.device"

_labels = itertools.count()


def sumo_command(
    net: str | os.PathLike,
    run_dir: str | os.PathLike,
    *,
    step_length: float = 0.05,
    seed: int = 42,
    routes: Sequence[str | os.PathLike] = (),
    gui: bool = False,
    fcd: str = "ego",
    lateral_resolution: float | None = 0.8,
    extra: Sequence[str] = (),
) -> list[str]:
    """SUMO's command line for a co-simulation writing its outputs into `run_dir`.

    `fcd`: "ego" records only vehicles whose vType has the fcd device parameter (EgoVehicle sets
    it), "all" every vehicle, "none" no fcd-output. Positions are written with 4 decimals.

    `lateral_resolution` (m) turns on SUMO's sublane model: vehicles then occupy the sublanes
    their bodies cover, so background traffic sees the ego while it straddles two lanes in a
    lane change or swings its front out of a tight turn (without it, measured on Fig. 1 with 150
    vehicles, 2 of 11 seeds had a background vehicle drive into the ego; with 0.8 m, 0 of 20).
    None keeps SUMO's plain lane model (faster)."""
    if not step_length > 0:
        raise ValueError(f"step length must be positive, got {step_length}")
    if fcd not in FCD_MODES:
        raise ValueError(f"fcd must be one of {', '.join(FCD_MODES)}, got {fcd!r}")
    if lateral_resolution is not None and not lateral_resolution > 0:
        raise ValueError(f"lateral resolution must be positive (m) or None, got {lateral_resolution!r}")
    run_dir = Path(run_dir)
    cmd = [
        sumolib.checkBinary("sumo-gui" if gui else "sumo"),
        "--net-file", str(net),
        "--step-length", repr(float(step_length)),
        "--seed", str(int(seed)),
        "--time-to-teleport", "-1",
        "--collision.action", "warn",
        "--collision.check-junctions", "true",
        "--collision-output", str(run_dir / COLLISION_FILE),
        "--error-log", str(run_dir / SUMO_LOG_FILE),
        "--precision", "4",
        "--no-step-log", "true",
        "--duration-log.disable", "true",
    ]
    if lateral_resolution is not None:
        cmd += ["--lateral-resolution", repr(float(lateral_resolution))]
    if routes:
        cmd += ["--route-files", ",".join(str(r) for r in routes)]
    if fcd != "none":
        cmd += ["--fcd-output", str(run_dir / FCD_FILE)]
    if fcd == "ego":
        cmd += ["--device.fcd.probability", "0"]
    if gui:
        cmd += ["--start", "true", "--quit-on-end", "true"]
    return cmd + [str(a) for a in extra]


def _option_files(cmd: Sequence[str], *names: str) -> list[str]:
    files = []
    for i, arg in enumerate(cmd[:-1]):
        if arg in names:
            files += [f for f in cmd[i + 1].split(",") if f]
    return files


def _check_inputs(cmd: Sequence[str]) -> None:
    """SUMO crashes (segfault, taking libsumo's process with it) on a malformed XML input: check
    that the net and route files exist and are well-formed XML before starting it."""
    for name in _option_files(cmd, "-n", "--net-file", "-r", "--route-files", "-a", "--additional-files"):
        parser = xml.parsers.expat.ParserCreate()
        try:
            with open(name, "rb") as fh:
                parser.ParseFile(fh)
        except OSError as exc:
            raise SimulationError(f"SUMO cannot read {name}: {exc.strerror or exc}") from None
        except xml.parsers.expat.ExpatError as exc:
            raise SimulationError(f"SUMO input {name} is not well-formed XML: {exc}") from None
    for name in _option_files(cmd, "--fcd-output", "--collision-output", "--error-log"):
        folder = os.path.dirname(os.path.abspath(name))
        if not os.path.isdir(folder) or not os.access(folder, os.W_OK):
            raise SimulationError(f"SUMO output folder {folder} does not exist or is not writable")


@contextmanager
def _stderr_to(path: str):
    """Send file descriptor 2 (SUMO's C++ std::cerr, and a traci child's stderr) to `path`."""
    saved = os.dup(2)
    try:
        with open(path, "wb") as fh:
            os.dup2(fh.fileno(), 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def _sumo_errors(text: str) -> str:
    lines = [ln.strip() for ln in text.splitlines()]
    errors = [ln.removeprefix("Error:").strip() for ln in lines if ln.startswith("Error:")]
    return "; ".join(errors) or "; ".join(ln for ln in lines if ln and not ln.startswith("Quitting"))


def start_sumo(cmd: Sequence[str], *, backend: str = "libsumo", label: str | None = None):
    """Start SUMO with `cmd` (e.g. from `sumo_command`) and return the simulation handle: the
    `libsumo` module, or a `traci` Connection (backend "traci", required for sumo-gui).

    libsumo runs one simulation per process: close it (`close_sumo`) before starting another.
    A failure to start raises SimulationError carrying SUMO's own message."""
    if backend not in ("libsumo", "traci"):
        raise ValueError(f"backend must be 'libsumo' or 'traci', got {backend!r}")
    cmd = [str(a) for a in cmd]
    _check_inputs(cmd)
    with tempfile.TemporaryDirectory(prefix="sumo-start-") as tmp:
        capture = os.path.join(tmp, "stderr.txt")
        try:
            with _stderr_to(capture):
                handle = _start(cmd, backend, label)
        except Exception as exc:  # libsumo.TraCIException, traci.FatalTraCIError, OSError
            with open(capture, errors="replace") as fh:
                message = _sumo_errors(fh.read()) or str(exc)
            if backend == "libsumo":
                _close_quietly_libsumo()
            raise SimulationError(f"SUMO failed to start: {message}") from None
    return handle


def _start(cmd: list[str], backend: str, label: str | None):
    if backend == "libsumo":
        import libsumo

        libsumo.start(cmd)
        return libsumo
    import traci

    label = label or f"sumo-crossroads-{os.getpid()}-{next(_labels)}"
    traci.start(cmd, label=label, numRetries=20, stdout=open(os.devnull, "w"))  # noqa: SIM115
    return traci.getConnection(label)


def _close_quietly_libsumo() -> None:
    import libsumo

    try:
        libsumo.close()
    except Exception:  # noqa: BLE001 - nothing was running
        pass


def close_sumo(sim) -> None:
    """Close the simulation started by `start_sumo` (flushes fcd and collision outputs). Safe to
    call twice and after SUMO has already stopped.

    libsumo keeps the moveToXY requests of the last step in a process-wide table that close()
    does not clear: a later simulation in the same process whose vehicle has the same id (an ego
    still waiting for its insertion) would then be moved through a dangling pointer (a
    segfault). One more step applies and clears them first."""
    if getattr(sim, "__name__", "") == "libsumo":
        try:
            sim.simulationStep()
        except Exception:  # noqa: BLE001 - SUMO may already be gone
            pass
    try:
        sim.close()
    except Exception:  # noqa: BLE001 - already closed or the connection is gone
        pass


def traci_errors(sim) -> tuple[type[BaseException], ...]:
    """The exception types a SUMO call on `sim` raises on a SUMO-side error."""
    if getattr(sim, "__name__", "") == "libsumo":
        import libsumo

        return (libsumo.TraCIException, libsumo.FatalTraCIError)
    import traci

    return (traci.exceptions.TraCIException, traci.exceptions.FatalTraCIError)
