"""The command-line face of the model parameters: ``--set NAME=VALUE`` overrides, the ``--physical FILE.toml``
option, the parameter glossary of the help texts, and the flag spelling of the arguments a ``ParamError`` names.

Plain Python beside ``params``: ``cli.py``, ``commands/`` and the scripts take their parameters through these.
"""
from __future__ import annotations

from taichi_gear.params import PARAM_NAMES, PARAM_RULES, GearParams, ParamError
from taichi_gear.physical import read_toml, to_params

__all__ = ["PARAM_GLOSSARY", "param_glossary", "FLAGS", "as_flags", "parse_sets", "apply_sets",
           "add_physical_argument"]


PARAM_GLOSSARY = {
    "beta": "β, half backlash: free play is |Θ| <= β (eq. 3)",
    "delta": "δ, damping; also sets the mean driving torque 4πδ (eq. 5)",
    "eps": "ε, amplitude of the eccentricity forcing ε cos 2πt (eq. 8)",
    "kappa": "κ, mesh stiffness: the contact force is 2κ B(Θ)",
    "lam": "λ, strength of the white noise on dΘ/dt (eq. 11)",
    "kappa_amp": "a, mesh-stiffness modulation κ(t) = κ(1 + a cos(2πt + ψ)); 0 is the paper's model",
    "kappa_phase": "ψ, phase of the mesh-stiffness modulation (radians)",
}


def param_glossary(p: GearParams | None = None) -> str:
    """The parameter names of ``--set``/``--vary`` with their meaning, the Table 1 default and the allowed range,
    one per line."""
    p = p or GearParams()
    return "\n".join(f"  {k:<11} {v} (default {getattr(p, k):g}; allowed: {PARAM_RULES[k][1]})"
                      for k, v in PARAM_GLOSSARY.items())


# how the arguments that library errors name (ParamError's marked names) are spelled on the command line
FLAGS = {"dt": "--dt", "periods": "--periods", "out_dir": "--out", "resume": "--resume",
         "checkpoint_every": "--checkpoint-every", "snapshots_per_period": "--snapshots-per-period",
         "snapshot_every": "--snapshot-every", "interp": "--interp", "flow": "--flow", "init": "--init",
         "renormalise": "--renormalise", "clip_negative": "--clip-negative", "grid": "--grid",
         "theta_range": "--theta-range", "phi_range": "--phi-range", "params": "--preset/--set", "paths": "--paths",
         "seed": "--seed", "batches": "--batches", "relax_periods": "--relax", "window_periods": "--window", "mean_periods": "--mean-periods", "mean_phases": "--mean-phases",
         "snapshot_times": "--snapshots", "stepper": "--stepper", "precision": "--precision", "normal": "--normal",
         "chunk_paths": "--chunk-paths", "method": "--method", "arch": "--arch", "workers": "--workers",
         "out": "--out", "plot_only": "--plot-only", "scheduler": "--scheduler", "vary": "--vary", "job": "--job",
         "snapshot": "--snapshot", "time": "--time", "mean": "--mean", "field": "--field"}


def as_flags(e: ParamError) -> str:
    """The message of a library ParamError with the arguments it names spelled as this program's flags
    (``dt = 0.3 does not divide ...`` -> ``--dt 0.3 does not divide ...``): the one place that translates."""
    return e.spelled(FLAGS) if isinstance(e, ParamError) else str(e)


def parse_sets(items) -> dict:
    """Parse repeatable ``NAME=VALUE`` strings (CLI ``--set``) into a dict of floats."""
    out = {}
    for item in items or ():
        if "=" not in item:
            raise ParamError(f"--set expects NAME=VALUE, got {item!r}; valid names: {', '.join(PARAM_NAMES)}")
        name, val = item.split("=", 1)
        name = name.strip()
        if name not in PARAM_NAMES:
            raise ParamError(f"unknown parameter {name!r} in --set; valid names: {', '.join(PARAM_NAMES)}")
        try:
            out[name] = float(val)
        except ValueError:
            raise ParamError(f"parameter {name} must be a number, got {val!r}; allowed: {PARAM_RULES[name][1]}") from None
    return out


def apply_sets(base: GearParams, items, physical=None) -> GearParams:
    """``base`` with the ``NAME=VALUE`` overrides applied and validated; ``physical`` (a ``--physical`` TOML file,
    ``taichi_gear.physical.read_toml``) first replaces β, δ, ε, κ, λ by those of the gear it describes."""
    if physical is not None:
        base = to_params(read_toml(physical), base)
    return base.replace(**parse_sets(items)) if items else base


def add_physical_argument(parser) -> None:
    """The ``--physical FILE.toml`` option of the commands that take parameters (before ``--set``)."""
    parser.add_argument("--physical", default=None, metavar="FILE.toml",
                        help="a gear in SI units (docs/examples/gear.toml, docs/physical_units.md): sets beta, "
                             "delta, eps, kappa, lam; --set overrides on top")
