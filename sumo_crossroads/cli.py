"""The `sumo-crossroads` command. Each subcommand lives beside the API it calls and registers
itself here; the CLI calls the same functions users call."""

from __future__ import annotations

import argparse
import sys

from .errors import CrossroadsError
from .signals import exit_status, received, signals_as_interrupts

# Each module provides `register(subparsers)`, adding its subcommand(s) with `set_defaults(func=...)`;
# `func(args)` returns an exit status (0 on success).
_COMMAND_MODULES = [
    ".network.cli",
    ".planning.cli",
    ".sim.cli",
    ".sweep.cli",
]


def whole_number(minimum: int):
    """An argparse type: a whole number >= minimum."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {value}")
        return value

    return parse


class _Parser(argparse.ArgumentParser):
    """Usage errors as one line `error: ...` on stderr, exit status 2. A word of one leading "-"
    that names none of the parser's options is an argument, not an option: SUMO's ids of
    reverse roads start with "-" (`-E0`, OSM's `-318210371#2`), so `run -E0 E1` works without
    `--` (a mistyped long option is still an error)."""

    def error(self, message: str):
        self.exit(2, f"error: {self.prog}: {message} (see {self.prog} --help)\n")

    def _parse_optional(self, arg_string):
        found = super()._parse_optional(arg_string)
        if len(arg_string) > 1 and arg_string[0] == "-" and arg_string[1] != "-" and found is not None:
            unknown = [found] if isinstance(found, tuple) else list(found)
            if unknown and all(option[0] is None for option in unknown):
                return None
        return found


def build_parser() -> argparse.ArgumentParser:
    import importlib

    parser = _Parser(
        prog="sumo-crossroads",
        description=(
            "An autonomous ego vehicle for SUMO: Dijkstra routing over a road digraph, "
            "continuous-curvature (clothoid) path planning, MPC path tracking, and "
            "co-simulation via moveToXY among SUMO background traffic "
            "(Silva, Caldas, Grassi 2017)."
        ),
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True, parser_class=_Parser)
    for name in _COMMAND_MODULES:
        importlib.import_module(name, __package__).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Exit status 0 on success, 1 when a run failed its goal, 2 on bad input or an error, 130 on
    SIGINT (Ctrl-C) and 143 on SIGTERM."""
    with signals_as_interrupts():
        try:
            return _main(argv)
        except KeyboardInterrupt as exc:
            print("interrupted", file=sys.stderr)
            return exit_status(exc)
        except Exception:
            if received() is None:
                raise
            print("interrupted", file=sys.stderr)  # the signal surfaced as another exception
            return exit_status(received())


def _main(argv: list[str] | None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except BrokenPipeError:  # output piped into e.g. head, which stopped reading
        sys.stderr.close()
        return 0
    except (CrossroadsError, ValueError, OSError) as exc:
        if received() is not None:  # the signal, surfaced as another exception
            raise
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
