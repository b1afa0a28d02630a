"""The `sumo-crossroads` command. Each subcommand lives beside the API it calls and registers
itself here; the CLI calls the same functions users call."""

from __future__ import annotations

import argparse
import sys

from .errors import CrossroadsError

# Each module provides `register(subparsers)`, adding its subcommand(s) with `set_defaults(func=...)`;
# `func(args)` returns an exit status (0 on success).
_COMMAND_MODULES = [
    ".network.cli",
    ".planning.cli",
    ".sim.cli",
    ".sweep.cli",
]


class _Parser(argparse.ArgumentParser):
    """Usage errors as one line `error: ...` on stderr, exit status 2."""

    def error(self, message: str):
        self.exit(2, f"error: {self.prog}: {message} (see {self.prog} --help)\n")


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
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except BrokenPipeError:  # output piped into e.g. head, which stopped reading
        sys.stderr.close()
        return 0
    except (CrossroadsError, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
