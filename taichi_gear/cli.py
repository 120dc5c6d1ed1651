"""The ``taichi-gear`` command. Each subcommand lives in ``taichi_gear/commands/<name>.py`` and
provides ``add_arguments(parser)`` and ``run(args) -> int``. This module adds the options every
command shares (``--preset``, ``--set``, ``--arch``), resolves them into ``args.params`` before the
command runs, and turns bad input (``ParamError``) into one line on stderr and exit code 2.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from taichi_gear.params import GearParams, ParamError, PRESETS, apply_sets, preset
from taichi_gear.backend import ARCHES

__all__ = ["main", "build_parser", "COMMANDS"]

# subcommand name -> module in taichi_gear.commands
COMMANDS = {
    "orbits": "orbits",
    "pi": "pi",
    "mc": "mc",
    "compare": "compare",
    "animate": "animate",
    "figures": "figures",
    "demo": "demo",
    "sweep": "sweep",
    "paper": "paper",
}


class _Parser(argparse.ArgumentParser):
    """argparse that raises ParamError instead of printing usage, so bad input is one line."""

    def error(self, message):
        raise ParamError(f"{self.prog}: {message}")


def add_common(p: argparse.ArgumentParser, params: bool = True):
    if params:
        p.add_argument("--preset", default="table1", help=f"parameter preset ({', '.join(PRESETS)}); default table1")
        p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                       help="override a parameter (beta, delta, eps, kappa, lam); repeatable")
    p.add_argument("--arch", default=None, choices=ARCHES,
                   help="Taichi arch (default: $TAICHI_GEAR_ARCH or cpu)")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="taichi-gear", description="Stochastic spur-gear dynamics with backlash (path integration, Monte Carlo).")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)
    for name, modname in COMMANDS.items():
        try:
            mod = importlib.import_module(f"taichi_gear.commands.{modname}")
        except ModuleNotFoundError as e:  # a command not built yet
            if e.name and e.name.startswith("taichi_gear.commands"):
                continue
            raise
        sp = sub.add_parser(name, help=(mod.__doc__ or "").strip().splitlines()[0] if mod.__doc__ else None,
                            description=mod.__doc__)
        add_common(sp, params=getattr(mod, "USES_PARAMS", True))
        mod.add_arguments(sp)
        sp.set_defaults(_run=mod.run)
    return parser


def resolve_params(args) -> GearParams:
    return apply_sets(preset(args.preset), args.set)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if not getattr(args, "command", None):
            parser.print_help()
            return 2
        if hasattr(args, "preset"):
            args.params = resolve_params(args)
        return int(args._run(args) or 0)
    except ParamError as e:
        print(f"taichi-gear: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("taichi-gear: interrupted (checkpoints, if any, are kept; rerun with --resume)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
