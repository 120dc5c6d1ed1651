"""The ``taichi-gear`` command. Each subcommand lives in ``taichi_gear/commands/<name>.py`` and
provides ``add_arguments(parser)`` and ``run(args) -> int``. This module adds the options every
command shares (``--preset``, ``--set``, ``--arch``), resolves them into ``args.params`` before the
command runs, and turns bad input (``ParamError``) into one line on stderr and exit code 2; there the
arguments a library error names are written as the flags that set them (``params_cli.as_flags``).

Before a command runs, ``--arch`` (or ``$TAICHI_GEAR_ARCH``) is resolved to the arch that will actually be
used (``backend.resolve_arch``), so a GPU that cannot start is an error before any output is written.
"""
from __future__ import annotations

import argparse
import importlib
import os
import re
import sys

from taichi_gear import backend
from taichi_gear.backend import ARCHES
from taichi_gear.commands.outdir import claim
from taichi_gear.io import version
from taichi_gear.params import GearParams, ParamError, preset
from taichi_gear.params_cli import add_physical_argument, apply_sets, as_flags, param_glossary

__all__ = ["main", "build_parser", "COMMANDS", "join_negative_values"]

_NEG_VALUE = re.compile(r"^-(\d|\.\d)")


def join_negative_values(argv) -> list:
    """``['--theta-range', '-1e-3,1e-3']`` -> ``['--theta-range=-1e-3,1e-3']``.

    argparse takes a token that starts with '-' and is not a plain negative number for an option, so
    the space form of a range with a negative lower end fails with "expected one argument". Every long
    option followed by a token that starts with a minus and a digit is joined with '='. (No option of
    this program is a flag that could be followed by such a positional argument.)
    """
    out, i, argv = [], 0, list(argv)
    while i < len(argv):
        tok = argv[i]
        if (tok.startswith("--") and "=" not in tok and tok != "--" and i + 1 < len(argv)
                and _NEG_VALUE.match(argv[i + 1])):
            out.append(f"{tok}={argv[i + 1]}")
            i += 2
            continue
        out.append(tok)
        i += 1
    return out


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
    "plot": "plot",
    "summary": "summary",
    "export": "export",
}

PRESET_HELP = ("table1 (Table 1, beta = 6e-4), low-damping (delta = 0.5e-4, Fig. 4), unforced (eps = 0), "
               "fast-relax (eps = 0, delta = 3e-2, lam = 1e-3)")
PARAM_COMMANDS_TEXT = "pi, mc, demo, orbits, sweep"   # the commands that simulate one (base) parameter set


def clean_doc(text: str | None) -> str:
    """A module docstring as help text: no RST markup (double back-quotes, '::')."""
    if not text:
        return ""
    text = text.replace("``", "")
    text = re.sub(r"::\s*$", ":", text, flags=re.M)
    return text.strip("\n")


class _Parser(argparse.ArgumentParser):
    """argparse that raises ParamError instead of printing usage, so bad input is one line."""

    def error(self, message):
        raise ParamError(f"{self.prog}: {message}")


class _NoParams(argparse.Action):
    """--preset/--set on a command that draws fixed parameter sets: a clear error instead of 'unrecognized'."""

    def __call__(self, parser, namespace, values, option_string=None):
        raise ParamError(f"{parser.prog}: {option_string} does not apply: this command uses fixed parameter sets; "
                         f"--preset/--set apply to {PARAM_COMMANDS_TEXT}")


def add_common(p: argparse.ArgumentParser, params: bool = True):
    if params:
        p.add_argument("--preset", default="table1", metavar="NAME",
                       help=f"parameter preset: {PRESET_HELP}; default table1")
        p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                       help="override a parameter (names and defaults below); repeatable")
        add_physical_argument(p)
    else:
        p.add_argument("--preset", action=_NoParams, help=argparse.SUPPRESS)
        p.add_argument("--set", action=_NoParams, help=argparse.SUPPRESS)
        p.add_argument("--physical", action=_NoParams, help=argparse.SUPPRESS)
    p.add_argument("--arch", default=None, choices=ARCHES,
                   help="Taichi arch (default: $TAICHI_GEAR_ARCH or cpu); auto = a GPU if one starts, else the "
                        "CPU (said in one line); gpu/cuda/vulkan that cannot start are an error")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="taichi-gear", formatter_class=argparse.RawDescriptionHelpFormatter,
                     description="Stochastic spur-gear dynamics with backlash (path integration, Monte Carlo), after "
                                 "Naess, Kolnes and Mo, J. Sound Vib. 302 (2007) 936-950.",
                     epilog="Model parameters (--set NAME=VALUE on " + PARAM_COMMANDS_TEXT + "):\n"
                            + param_glossary()
                            + "\n\nRun 'taichi-gear COMMAND --help' for the options of one command.")
    parser.add_argument("--version", action="version", version=f"taichi-gear {version()}")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser, metavar="COMMAND")
    for name, modname in COMMANDS.items():
        try:
            mod = importlib.import_module(f"taichi_gear.commands.{modname}")
        except ModuleNotFoundError as e:  # a command not built yet
            if e.name and e.name.startswith("taichi_gear.commands"):
                continue
            raise
        doc = clean_doc(mod.__doc__)
        uses = getattr(mod, "USES_PARAMS", True)
        first = " ".join(doc.split("\n\n")[0].split())
        sp = sub.add_parser(name, help=first or None, description=doc,
                            formatter_class=argparse.RawDescriptionHelpFormatter,
                            epilog=("Model parameters (--set NAME=VALUE):\n" + param_glossary()) if uses else None)
        add_common(sp, params=uses)
        if name in OUT_DIR_COMMANDS:
            sp.add_argument("--force", action="store_true",
                            help="write into --out even when it holds files taichi-gear did not write")
        mod.add_arguments(sp)
        sp.set_defaults(_run=mod.run)
    return parser


OUT_DIR_COMMANDS = ("pi", "mc", "demo", "sweep", "paper", "figures")   # commands whose --out is a directory


def _run_claimed(args) -> int:
    """Run the command; one that writes a directory runs inside ``outdir.claim`` (ours or empty, one run at a time),
    after its own checks of the arguments."""
    out = getattr(args, "out", None)
    if args.command not in OUT_DIR_COMMANDS or out is None or getattr(args, "plot_only", False):
        return int(args._run(args) or 0)
    with claim(out, force=getattr(args, "force", False), command=f"taichi-gear {args.command}"):
        return int(args._run(args) or 0)


def resolve_params(args) -> GearParams:
    return apply_sets(preset(args.preset), args.set, getattr(args, "physical", None))


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    try:
        parser = build_parser()
        args = parser.parse_args(join_negative_values(argv))
        if not getattr(args, "command", None):
            parser.print_help()
            return 2
        if getattr(args, "preset", None) is not None and hasattr(args, "set"):
            args.params = resolve_params(args)
        if hasattr(args, "arch"):
            args.arch_requested = args.arch
            if args.arch is not None or os.environ.get(backend.ENV_ARCH):
                # the arch actually used; a GPU that cannot start is exit code 2 here, before any output
                args.arch = backend.resolve_arch(args.arch)
        return _run_claimed(args)
    except ParamError as e:
        print(f"taichi-gear: error: {as_flags(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("taichi-gear: interrupted (checkpoints, if any, are kept; rerun with --resume)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
