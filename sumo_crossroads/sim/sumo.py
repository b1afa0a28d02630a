"""Starting and stopping SUMO for a co-simulation: the command line the notes ask for, libsumo
(in-process, headless) or traci (socket, for sumo-gui), and SUMO's own errors as SimulationError."""

from __future__ import annotations

import atexit
import hashlib
import gzip
import itertools
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import time
import xml.parsers.expat
from collections.abc import Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from xml.sax import SAXException

import sumolib
import sumolib.options

from ..errors import SimulationError

FCD_FILE = "fcd.xml"
COLLISION_FILE = "collisions.xml"
SUMO_LOG_FILE = "sumo.log"
TRIPINFO_FILE = "tripinfo.xml"
STATISTICS_FILE = "statistics.xml"
SSM_FILE = "ssm.xml"
# SSM device measures and thresholds (SUMO's defaults: TTC 3 s, DRAC 3 m/s^2, PET 2 s)
SSM_MEASURES = "TTC DRAC PET"
FCD_MODES = ("ego", "all", "none")
# vType parameter that gives a vehicle the fcd device when --device.fcd.probability is 0.
FCD_DEVICE_PARAM = "has.fcd.device"

_labels = itertools.count()
# How long a traci close waits for SUMO to write its outputs and exit before it is killed.
CLOSE_TIMEOUT_S = 10.0
# How long SUMO may take to load before its traci socket answers.
CONNECT_TIMEOUT_S = 120.0

_alias_dir: str | None = None


def comma_free_path(path: str | os.PathLike) -> str:
    """`path` as a string SUMO reads as one file name. SUMO splits the values of its file options
    (net, route and additional files) at commas, so a path with a comma is replaced by a symlink
    to it in a private temporary folder (removed at exit)."""
    text = str(path)
    if "," not in text:
        return text
    global _alias_dir
    if _alias_dir is None:
        folder = tempfile.mkdtemp(prefix="sumo-crossroads-aliases-")
        if "," in folder:
            shutil.rmtree(folder, ignore_errors=True)
            raise SimulationError(f"SUMO cannot read {text}: its name has a comma (a list separator for SUMO) "
                                  f"and the temporary folder {folder} has one too; rename it or set TMPDIR")
        _alias_dir = folder
        atexit.register(shutil.rmtree, folder, True)
    absolute = os.path.abspath(text)
    name = os.path.basename(absolute).replace(",", "_")
    alias = os.path.join(_alias_dir, hashlib.sha1(absolute.encode("utf-8", "surrogateescape")).hexdigest()[:16] + "-" + name)
    if not os.path.islink(alias):
        os.symlink(absolute, alias)
    return alias


@dataclass(frozen=True)
class SumoConfig:
    """What sumo_crossroads needs of a SUMO configuration file (.sumocfg), paths made absolute
    (relative to the file, as SUMO reads them); SUMO itself reads the file's other options."""

    file: Path
    net: Path | None
    route_files: tuple[Path, ...]
    additional_files: tuple[Path, ...]
    step_length_s: float | None
    begin_s: float


_CONFIG_NAMES = {"n": "net-file", "r": "route-files", "a": "additional-files", "b": "begin"}


def read_sumocfg(path: str | os.PathLike) -> SumoConfig:
    """The SumoConfig of a .sumocfg (read with sumolib); SimulationError when it cannot be read."""
    file = Path(path)
    if not file.is_file():
        raise SimulationError(f"SUMO configuration {file} does not exist")
    try:
        options = sumolib.options.readOptions(str(file))
    except (SAXException, OSError, ValueError) as exc:
        raise SimulationError(f"SUMO configuration {file} cannot be read: {exc}") from None
    values = {_CONFIG_NAMES.get(o.name, o.name): o.value for o in options}
    base = file.absolute().parent

    def files(name: str) -> tuple[Path, ...]:
        return tuple(base / f.strip() for f in values.get(name, "").split(",") if f.strip())

    def number(name: str) -> float | None:
        text = values.get(name)
        if text is None:
            return None
        try:
            return float(sumolib.miscutils.parseTime(text))
        except ValueError:
            raise SimulationError(f"SUMO configuration {file}: {name} {text!r} is not a time") from None

    nets = files("net-file")
    return SumoConfig(file.absolute(), nets[0] if nets else None, files("route-files"), files("additional-files"),
                      number("step-length"), number("begin") or 0.0)


def sumo_command(
    net: str | os.PathLike,
    run_dir: str | os.PathLike,
    *,
    step_length: float | None = 0.05,
    seed: int = 42,
    routes: Sequence[str | os.PathLike] = (),
    gui: bool = False,
    fcd: str = "ego",
    lateral_resolution: float | None = 0.8,
    extra: Sequence[str] = (),
    config: str | os.PathLike | None = None,
    additional: Sequence[str | os.PathLike] = (),
    trips: bool = False,
) -> list[str]:
    """SUMO's command line for a co-simulation writing its outputs into `run_dir`.

    `fcd`: "ego" records only vehicles whose vType has the fcd device parameter (EgoVehicle sets
    it), "all" every vehicle, "none" no fcd-output. Positions are written with 4 decimals.

    `lateral_resolution` (m) turns on SUMO's sublane model: vehicles then occupy the sublanes
    their bodies cover, so background traffic sees the ego while it straddles two lanes in a
    lane change or swings its front out of a tight turn (without it, measured on Fig. 1 with 150
    vehicles, 2 of 11 seeds had a background vehicle drive into the ego; with 0.8 m, 0 of 20).
    None keeps SUMO's plain lane model (faster).

    SUMO's own teleporting of vehicles that wait too long (--time-to-teleport: its default 300 s,
    or the config's, or `extra`'s; -1 turns it off) clears gridlocks of the background traffic;
    EgoVehicle reads it and ends the ego's run before SUMO would teleport the ego.

    `config` (a .sumocfg) gives SUMO the rest of its options (begin, end, ...; `step_length` None
    takes the config's or SUMO's default); `routes` and `additional` replace the config's lists,
    so pass the config's files with them (SumoConfig) to append. `trips` writes tripinfo.xml,
    statistics.xml and the SSM device's ssm.xml (for the vehicles that have the device)."""
    if step_length is not None and not step_length > 0:
        raise ValueError(f"step length must be positive, got {step_length}")
    if fcd not in FCD_MODES:
        raise ValueError(f"fcd must be one of {', '.join(FCD_MODES)}, got {fcd!r}")
    if lateral_resolution is not None and not lateral_resolution > 0:
        raise ValueError(f"lateral resolution must be positive (m) or None, got {lateral_resolution!r}")
    run_dir = Path(comma_free_path(run_dir))  # SUMO splits output paths at commas too
    cmd = [sumolib.checkBinary("sumo-gui" if gui else "sumo")]
    if config is not None:
        cmd += ["--configuration-file", comma_free_path(config)]
    cmd += ["--net-file", comma_free_path(net)]
    if step_length is not None:
        cmd += ["--step-length", repr(float(step_length))]
    cmd += [
        "--seed", str(int(seed)),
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
        cmd += ["--route-files", ",".join(comma_free_path(r) for r in routes)]
    if additional:
        cmd += ["--additional-files", ",".join(comma_free_path(a) for a in additional)]
    if trips:
        cmd += ["--tripinfo-output", str(run_dir / TRIPINFO_FILE),
                "--statistic-output", str(run_dir / STATISTICS_FILE),
                "--device.ssm.file", str(run_dir / SSM_FILE),
                "--device.ssm.measures", SSM_MEASURES]
    if fcd != "none":
        cmd += ["--fcd-output", str(run_dir / FCD_FILE)]
    if fcd == "ego":
        cmd += ["--device.fcd.probability", "0"]
    if gui:
        cmd += ["--start", "true", "--quit-on-end", "true"]
    return cmd + [str(a) for a in extra]


def _option_files(cmd: Sequence[str], *names: str, split: bool = True) -> list[str]:
    """The values of the options `names` in cmd; input file options are comma-separated lists."""
    files = []
    for i, arg in enumerate(cmd[:-1]):
        if arg in names:
            files += [f for f in cmd[i + 1].split(",") if f] if split else [cmd[i + 1]]
    return files


def _check_inputs(cmd: Sequence[str]) -> None:
    """SUMO crashes (segfault, taking libsumo's process with it) on a malformed XML input: check
    that the net and route files exist and are well-formed XML before starting it."""
    for name in _option_files(cmd, "-c", "--configuration-file", "-n", "--net-file", "-r", "--route-files", "-a",
                              "--additional-files"):
        parser = xml.parsers.expat.ParserCreate()
        try:
            with (gzip.open if name.endswith(".gz") else open)(name, "rb") as fh:
                parser.ParseFile(fh)
        except (OSError, EOFError) as exc:  # EOFError: a truncated .gz
            raise SimulationError(f"SUMO cannot read {name}: {getattr(exc, 'strerror', None) or exc}") from None
        except xml.parsers.expat.ExpatError as exc:
            raise SimulationError(f"SUMO input {name} is not well-formed XML: {exc}") from None
    for name in _option_files(cmd, "--fcd-output", "--collision-output", "--error-log", "--tripinfo-output",
                              "--statistic-output", "--device.ssm.file", split=False):
        folder = os.path.dirname(os.path.abspath(name))
        if not os.path.isdir(folder) or not os.access(folder, os.W_OK):
            raise SimulationError(f"SUMO output folder {folder} does not exist or is not writable")


@contextmanager
def _stderr_to(path: str):
    """Send file descriptor 2 (SUMO's C++ std::cerr inside libsumo) to `path`."""
    saved = os.dup(2)
    try:
        with open(path, "wb") as fh:
            os.dup2(fh.fileno(), 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def _sumo_errors(text: str) -> str:
    """SUMO's (or a SUMO tool's) error message, whole, on one line: everything from the first
    `Error:` line on (an error's reason often follows on the next line), without warnings and the
    closing `Quitting (on error).`"""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    first = next((i for i, ln in enumerate(lines) if ln.startswith("Error:")), None)
    if first is not None:
        lines = lines[first:]
    lines = [ln.removeprefix("Error:").strip() for ln in lines
             if not ln.startswith(("Quitting", "Warning:", "Retrying", "Could not connect", "Step #"))]
    return " ".join(ln for ln in lines if ln)


def libsumo_running() -> bool:
    """Whether a libsumo simulation is open in this process."""
    import libsumo

    try:
        return bool(libsumo.simulation.isLoaded())
    except Exception:  # noqa: BLE001 - an older libsumo without isLoaded
        return False


def start_sumo(cmd: Sequence[str], *, backend: str = "libsumo", label: str | None = None):
    """Start SUMO with `cmd` (e.g. from `sumo_command`) and return the simulation handle: the
    `libsumo` module, or a `traci` Connection (backend "traci", required for sumo-gui).

    libsumo runs one simulation per process: starting a second one while the first is open is a
    SimulationError (close it with `close_sumo` first, or use traci). A traci SUMO runs in its own
    process group, so that a Ctrl-C or SIGTERM sent to the terminal's group reaches only this
    process, which then closes SUMO properly (`close_sumo`). A failure to start raises
    SimulationError carrying SUMO's own message."""
    if backend not in ("libsumo", "traci"):
        raise ValueError(f"backend must be 'libsumo' or 'traci', got {backend!r}")
    cmd = [str(a) for a in cmd]
    _check_inputs(cmd)
    if backend == "libsumo" and libsumo_running():
        raise SimulationError("a libsumo simulation is already open in this process (libsumo runs one at a "
                              "time): close it with close_sumo first, or use the traci backend")
    with tempfile.TemporaryDirectory(prefix="sumo-start-") as tmp:
        capture = os.path.join(tmp, "stderr.txt")
        try:
            if backend == "libsumo":
                with _stderr_to(capture):
                    return _start_libsumo(cmd)
            return _start_traci(cmd, label, capture)
        except (Exception, KeyboardInterrupt) as exc:  # libsumo.TraCIException, OSError, a signal
            if backend == "libsumo":
                _close_quietly_libsumo()
            if not isinstance(exc, Exception):
                raise
            with open(capture, errors="replace") as fh:
                message = _sumo_errors(fh.read()) or str(exc)
            raise SimulationError(f"SUMO failed to start: {message}") from None


def _start_libsumo(cmd: list[str]):
    import libsumo

    libsumo.start(cmd)
    return libsumo


_STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}


def _unblock_stop_signals() -> None:  # in the child, before exec
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOP_SIGNALS)


def popen_whole(cmd: Sequence[str], **kwargs) -> subprocess.Popen:
    """subprocess.Popen in a new session, with SIGINT and SIGTERM held back while it runs: a
    signal arriving between the fork and Popen's return would otherwise leave a child nobody
    knows of (a SUMO waiting for its traci client forever). The signal is delivered right after."""
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)
    proc = None
    try:
        proc = subprocess.Popen(cmd, start_new_session=True, preexec_fn=_unblock_stop_signals, **kwargs)
    finally:
        try:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)  # a held-back signal is raised here
        except BaseException:
            if proc is not None:
                _end_process(proc, 0.0)
            raise
    return proc


def _start_traci(cmd: list[str], label: str | None, capture: str):
    """SUMO as a child in its own session, then a traci Connection to it (as traci.start does,
    without its retry messages on stdout)."""
    from sumolib.miscutils import getFreeSocketPort
    from traci.connection import Connection

    label = label or f"sumo-crossroads-{os.getpid()}-{next(_labels)}"
    port = getFreeSocketPort()
    with open(capture, "wb") as err:
        proc = popen_whole([*cmd, "--remote-port", str(port)], stdin=subprocess.DEVNULL,
                           stdout=subprocess.DEVNULL, stderr=err)
    try:
        deadline = time.monotonic() + CONNECT_TIMEOUT_S
        while True:
            if proc.poll() is not None:
                raise SimulationError(f"SUMO exited with status {proc.returncode}")
            try:
                conn = Connection("localhost", port, proc, None, True, label)
            except OSError:
                if time.monotonic() > deadline:
                    raise SimulationError(f"no traci connection to SUMO within {CONNECT_TIMEOUT_S:g} s") from None
                time.sleep(0.05)
                continue
            try:  # SUMO answers once it has loaded everything and opened its outputs
                conn.getVersion()
            except BaseException:
                _forget_connection(conn)
                raise
            return conn
    except BaseException:
        _end_process(proc, 0.0)
        raise


def _end_process(proc: subprocess.Popen | None, timeout_s: float) -> None:
    """Wait up to timeout_s for SUMO to exit, then kill its process group; never leaves it running."""
    if proc is None:
        return
    try:
        proc.wait(timeout_s)
    except subprocess.TimeoutExpired:
        pass
    finally:
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except OSError:
                proc.kill()
            proc.wait()


def _close_quietly_libsumo() -> None:
    import libsumo

    try:
        libsumo.close()
    except Exception:  # noqa: BLE001 - nothing was running
        pass


def close_sumo(sim) -> None:
    """Close the simulation started by `start_sumo`: SUMO writes and closes its fcd and collision
    outputs and exits. Safe to call twice and after SUMO has already stopped.

    libsumo keeps the moveToXY requests of the last step in a process-wide table that close()
    does not clear: a later simulation in the same process whose vehicle has the same id (an ego
    still waiting for its insertion) would then be moved through a dangling pointer (a
    segfault). One more step applies and clears them first.

    traci: a call cut short by a signal leaves the socket mid-message, so the rest of SUMO's
    answer is read and dropped first; SUMO is given CLOSE_TIMEOUT_S to finish, then killed."""
    if getattr(sim, "__name__", "") == "libsumo":
        try:
            sim.simulationStep()
        except Exception:  # noqa: BLE001 - SUMO may already be gone (or was never started)
            pass
        _close_quietly_libsumo()
        return
    proc = getattr(sim, "_process", None)
    try:
        resync(sim)
        if getattr(sim, "_socket", None) is not None:
            sim._socket.settimeout(CLOSE_TIMEOUT_S)
            sim.close(wait=False)
    except Exception:  # noqa: BLE001 - already closed or the connection is gone
        pass
    finally:
        _forget_connection(sim)
        _end_process(proc, CLOSE_TIMEOUT_S)


def resync(sim) -> None:
    """After a traci call cut short by a signal (Ctrl-C in the socket read, or while the command
    was being packed), read and drop the rest of SUMO's answer and the unsent command, so that
    the next call is read as a command again instead of waiting forever. No-op for libsumo and
    for a connection between calls."""
    sock = getattr(sim, "_socket", None)
    if sock is None or not (getattr(sim, "_string", b"") or getattr(sim, "_queue", None)):
        return
    _drain(sock)
    sim._string, sim._queue = bytes(), []


def _drain(sock: socket.socket, quiet_s: float = 0.5) -> None:
    """Read and drop whatever SUMO still sends until it has been quiet for quiet_s."""
    sock.settimeout(quiet_s)
    try:
        while sock.recv(65536):
            pass
    except OSError:  # socket.timeout: quiet now
        pass
    sock.settimeout(None)


def _forget_connection(sim) -> None:
    """Drop `sim` from traci's table of connections (a close cut short leaves it there)."""
    try:
        from traci import connection

        for key, con in list(connection._connections.items()):
            if con is sim:
                del connection._connections[key]
        if getattr(sim, "_socket", None) is not None:
            sim._socket.close()
            sim._socket = None
    except Exception:  # noqa: BLE001 - best effort
        pass


def internal_lane_junction(lane_id: str) -> str:
    """The junction of a SUMO internal lane (":<junction>_<link>_<index>")."""
    return lane_id[1:].rsplit("_", 2)[0]


def traci_errors(sim) -> tuple[type[BaseException], ...]:
    """The exception types a SUMO call on `sim` raises on a SUMO-side error."""
    if getattr(sim, "__name__", "") == "libsumo":
        import libsumo

        return (libsumo.TraCIException, libsumo.FatalTraCIError)
    import traci

    return (traci.exceptions.TraCIException, traci.exceptions.FatalTraCIError)
