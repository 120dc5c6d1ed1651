"""The options of a path-integration run (``pathint.run_pi``) as small checked value objects.

* ``Scheme``: how one PI step of eqs. (12)-(18) is computed: the interpolation at the pre-images, the flow map
  (exact, or RK4 with switch location, Sect. 5.2), the periodic cache and the clipping of negative values;
* ``SaveOptions``: what the run keeps and writes: output directory, snapshots, the numerical-diffusion diagnostic;
* ``runs.CheckpointOptions``: checkpoints and resume (shared with Monte Carlo).

Each object checks its values once, when it is made (ParamError naming the argument and its allowed range);
``pi_options`` builds the three from the keyword form of ``run_pi`` (``interp=``, ``out_dir=``,
``checkpoint_every=``, ...), so both spellings stay valid.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from taichi_gear.numerics import INTERPS
from taichi_gear.params import ParamError
from taichi_gear.runs import CheckpointOptions, true_or_false, whole_number

__all__ = ["Scheme", "SaveOptions", "CheckpointOptions", "pi_options", "FLOWS", "CACHE_CHOICES",
           "DEFAULT_INTERP", "DEFAULT_FLOW"]

FLOWS = ("exact", "rk4")
CACHE_CHOICES = ("auto", True, False)
DEFAULT_INTERP = "bspline"     # measured: 10-100x smaller error than bilinear (scripts/accuracy_eps0.py)
DEFAULT_FLOW = "exact"


def check_choice(name: str, value, allowed) -> None:
    """ParamError naming the argument ``name`` unless ``value`` is one of ``allowed``."""
    if value not in allowed:
        raise ParamError(f"`{name}` = {value!r}; allowed: {', '.join(map(str, allowed))}")


@dataclass(frozen=True, kw_only=True)
class Scheme:
    """How one PI step (eqs. 12-18) is computed.

    Parameters
    ----------
    interp : {'bspline', 'linear'}
        Interpolation of p_old at the pre-images: prefiltered cubic B-spline (default) or bilinear.
    flow : {'exact', 'rk4'}
        Deterministic flow map over one step: exact piecewise-linear, or RK4 with switch location (Sect. 5.2).
    cache : {'auto', True, False}
        Periodic cache of the stencils of all K phases (``pathint.PIOperator``): 'auto' when it fits under the
        cache limit; True always; False never. It changes the run time, not the numbers.
    clip_negative : bool
        Zero negative values after every step (the operator is then nonlinear; the mass added is recorded).
    """

    interp: str = DEFAULT_INTERP
    flow: str = DEFAULT_FLOW
    cache: object = "auto"
    clip_negative: bool = False

    def __post_init__(self):
        check_choice("interp", self.interp, INTERPS)
        check_choice("flow", self.flow, FLOWS)
        check_choice("cache", self.cache, CACHE_CHOICES)
        object.__setattr__(self, "clip_negative", true_or_false("clip_negative", self.clip_negative))


@dataclass(frozen=True, kw_only=True)
class SaveOptions:
    """What a PI run keeps and writes.

    Parameters
    ----------
    out_dir : path or None
        Where ``result.npz``/``meta.json`` (``io.save_result``) and checkpoints go; None: nothing is written.
    snapshots_per_period : int, 0 <= S <= K
        Snapshots of the PDF taken S times per period (and at t = 0); the bound K = 1/Δt is checked by the run
        (``check_steps``).
    snapshot_every : int >= 1
        Take the snapshots only in every this-many-th period, for long runs.
    diagnostics : bool
        Measure the numerical diffusion of the interpolation at the start and at the end of the run
        (``diagnostics.numerical_diffusion``).
    """

    out_dir: Path | None = None
    snapshots_per_period: int = 2
    snapshot_every: int = 1
    diagnostics: bool = True

    def __post_init__(self):
        if self.out_dir is not None:
            if not isinstance(self.out_dir, (str, os.PathLike)):
                raise ParamError(f"`out_dir` = {self.out_dir!r}; allowed: a directory path or None")
            object.__setattr__(self, "out_dir", Path(self.out_dir))
        object.__setattr__(self, "snapshots_per_period",
                           whole_number("snapshots_per_period", self.snapshots_per_period, 0))
        object.__setattr__(self, "snapshot_every", whole_number("snapshot_every", self.snapshot_every, 1, unit=" periods"))
        object.__setattr__(self, "diagnostics", true_or_false("diagnostics", self.diagnostics))

    def check_steps(self, K: int) -> None:
        """ParamError unless the snapshots fit the K = 1/Δt steps of a period."""
        whole_number("snapshots_per_period", self.snapshots_per_period, 0, K, unit=" (= 1/dt)")


_FIELDS = {Scheme: {f: f for f in ("interp", "flow", "cache", "clip_negative")},
           SaveOptions: {f: f for f in ("out_dir", "snapshots_per_period", "snapshot_every", "diagnostics")},
           CheckpointOptions: {"checkpoint_every": "every", "resume": "resume"}}


def pi_options(scheme: Scheme | None = None, save: SaveOptions | None = None,
               checkpoint: CheckpointOptions | None = None, **options) -> tuple:
    """(Scheme, SaveOptions, CheckpointOptions) of a PI run from the objects given and the keyword form.

    ``options`` are the keyword names of ``run_pi`` (interp, flow, cache, clip_negative; out_dir,
    snapshots_per_period, snapshot_every, diagnostics; checkpoint_every, resume); each goes into the object it
    belongs to (a given object or the default one). A keyword for an object that is also given is a ParamError;
    an unknown keyword a TypeError, as for any Python function.
    """
    owner = {kw: cls for cls, fields in _FIELDS.items() for kw in fields}
    unknown = [k for k in options if k not in owner]
    if unknown:
        raise TypeError(f"run_pi() got an unexpected keyword argument {unknown[0]!r}")
    out = []
    for cls, given, arg in ((Scheme, scheme, "scheme"), (SaveOptions, save, "save"),
                            (CheckpointOptions, checkpoint, "checkpoint")):
        if given is not None and not isinstance(given, cls):
            raise ParamError(f"`{arg}` = {given!r}; allowed: a {cls.__name__} or None")
        kw = {_FIELDS[cls][k]: v for k, v in options.items() if owner[k] is cls}
        if given is not None and kw:
            first = next(k for k in options if owner[k] is cls)
            raise ParamError(f"`{first}` given both as a keyword and in `{arg}`; allowed: one of the two")
        out.append(given if given is not None else cls(**kw))
    return tuple(out)

