"""The engineering summary of a result: P(contact loss), separations and back-side impacts per period, the mesh
force and its quantiles, the dynamic factor and the transmission error, each with its ± from the result's own error
estimate (or the Monte Carlo standard error) and the paper's symbol beside it; with --gear also in SI units
(N, µm, per second and per hour). The status of the result is the last line.

Examples:
  taichi-gear summary outputs/stationary   (the Table 1 gear of taichi-gear pi --stationary's example)
  taichi-gear summary outputs/stationary --gear docs/examples/gear.toml
  taichi-gear summary outputs/stationary --json
"""
from __future__ import annotations

import json

from taichi_gear.analysis.summary import summary
from taichi_gear.commands.common import check_result_dir
from taichi_gear.physical import read_toml
from taichi_gear.trust import exit_code

USES_PARAMS = False


def add_arguments(p):
    p.add_argument("result_dir", help="a directory written by taichi-gear pi, pi --stationary or mc")
    p.add_argument("--gear", default=None, metavar="FILE.toml",
                   help="the gear in SI units the result was computed for (docs/examples/gear.toml): adds N, µm, "
                        "per s and per h")
    p.add_argument("--json", action="store_true", help="print the summary as JSON instead of lines")


def run(args) -> int:
    gear = read_toml(args.gear) if args.gear else None
    s = summary(check_result_dir(args.result_dir), gear)
    if args.json:
        print(json.dumps(s.to_dict(), indent=1, default=str))
    else:
        for line in s.lines():
            print(line)
    return exit_code(s.status, accept_unreliable=True)
