"""Periodic orbits P(m, n+, n-) of the deterministic model (eq. 10): table, Floquet multipliers, JSON.

Newton shooting on the m-period stroboscopic map from grids of phase-0 starts (``taichi_gear.dynamics.orbits``).
n+ / n- count the entries into Theta > beta / Theta < -beta during one orbit period (m forcing periods);
|floquet| are the moduli of the eigenvalues of D S^m; stable = all below 1.

Example:
  taichi-gear orbits --preset low-damping --max-period 4 --json outputs/orbits.json
"""
from __future__ import annotations

import sys
import time

from taichi_gear import backend
from taichi_gear.commands.common import check_out_file
from taichi_gear.dynamics.orbits import MAX_PERIOD_LIMIT, SEARCH_SHAPE, find_orbits, format_table, orbits_to_json
from taichi_gear.params import ParamError

USES_PARAMS = True
DEFAULT_MAX_PERIOD = 4


def parse_shape(text, name):
    try:
        a, b = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ParamError(f"{name} {text!r} is not NTHxNPHI (e.g. 100x140)") from None
    if a < 3 or b < 3:
        raise ParamError(f"{name} {text!r}: allowed: at least 3x3")
    return a, b


def add_arguments(p):
    p.add_argument("--max-period", type=int, default=DEFAULT_MAX_PERIOD, metavar="M",
                   help=f"largest period m searched, 1..{MAX_PERIOD_LIMIT} (default {DEFAULT_MAX_PERIOD})")
    p.add_argument("--json", default=None, metavar="PATH", help="write the orbits as a JSON list to PATH")
    p.add_argument("--search-grid", default=None, metavar="NTHxNPHI",
                   help=f"main start grid (default {SEARCH_SHAPE[0]}x{SEARCH_SHAPE[1]})")
    p.add_argument("--quiet", action="store_true", help="no progress lines")


def run(args) -> int:
    if not 1 <= args.max_period <= MAX_PERIOD_LIMIT:
        raise ParamError(f"--max-period {args.max_period} is out of range; allowed: 1..{MAX_PERIOD_LIMIT}")
    shape = parse_shape(args.search_grid, "--search-grid") if args.search_grid else SEARCH_SHAPE
    if args.json:
        check_out_file(args.json, "--json")
    backend.ensure(args.arch)
    say = None if args.quiet else (lambda s: print(f"orbits: {s}", file=sys.stderr, flush=True))
    tic = time.perf_counter()
    res = find_orbits(args.params, args.max_period, shape=shape, progress=say)
    print(format_table(res.orbits))
    print(f"orbits: {res.message}; {time.perf_counter() - tic:.1f} s on {backend.info().get('arch', '?')}")
    if args.json:
        orbits_to_json(res.orbits, args.json)
        print(f"orbits: wrote {args.json}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    from taichi_gear.cli import main
    sys.exit(main(["orbits"] + sys.argv[1:]))
