"""The points of a sweep: a Cartesian grid of parameter values over a base GearParams, their keys, and
the canonical JSON that identifies a point's settings.
"""
from __future__ import annotations
import itertools
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
import numpy as np
from taichi_gear.params import PAPER_NAMES, PARAM_NAMES, GearParams, ParamError
from taichi_gear.sweep.jobs import JOBS


# --------------------------------------------------------------------------------------------------
# points
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SweepPoint:
    """One point: ``index`` into the varied axes, the varied ``values``, the full ``params``, the file ``key``."""

    index: tuple
    values: dict
    params: GearParams
    key: str

    @property
    def label(self) -> str:
        return ", ".join(f"{k}={v:g}" for k, v in self.values.items())


def _number(name, text):
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise ParamError(f"`vary` = {name}: {text!r} is not a number") from None
    if not math.isfinite(v):
        raise ParamError(f"`vary` = {name}: {text!r} is not a finite number")
    return v


def validate_vary(vary: Mapping) -> dict:
    """``{name: [values]}`` checked and converted to ``{name: tuple of float}`` (order kept).

    Raises ``ParamError`` for an unknown name (the valid names are listed), an empty list, a value that is
    not a finite number, or a repeated value.
    """
    if not isinstance(vary, Mapping) or not vary:
        raise ParamError(f"`vary`: give at least one NAME=V1,V2,...; valid names: {', '.join(PARAM_NAMES)}")
    out = {}
    for name, values in vary.items():
        if name not in PARAM_NAMES:
            raise ParamError(f"`vary`: unknown parameter {name!r}; valid names: {', '.join(PARAM_NAMES)}")
        if isinstance(values, (str, bytes)) or np.ndim(values) == 0:
            values = [values]
        vals = tuple(_number(name, v) for v in values)
        if not vals:
            raise ParamError(f"`vary` = {name}: empty list of values; give NAME=V1,V2,...")
        if len(set(vals)) != len(vals):
            raise ParamError(f"`vary` = {name}: repeated value in {list(vals)}; each value once")
        out[name] = vals
    return out


def parse_vary(items) -> dict:
    """Repeatable CLI strings ``NAME=V1,V2,...`` -> ``{name: tuple of float}`` (see ``validate_vary``)."""
    out = {}
    for item in items or ():
        if "=" not in item:
            raise ParamError(f"`vary` expects NAME=V1,V2,..., got {item!r}; valid names: {', '.join(PARAM_NAMES)}")
        name, text = (s.strip() for s in item.split("=", 1))
        if name in out:
            raise ParamError(f"`vary` = {name} given twice; give all its values in one NAME=V1,V2,...")
        parts = [s.strip() for s in text.split(",")] if text.strip() else []
        if any(s == "" for s in parts):
            raise ParamError(f"`vary` = {name}: empty entry in {text!r}; give NAME=V1,V2,...")
        out[name] = parts
    return validate_vary(out)


def point_key(params: GearParams) -> str:
    """File key of a point: all parameter values, exactly (``repr`` of the float), e.g. ``beta=0.0006__delta=...``;
    the mesh-stiffness parameters only where they are not 0 (so keys of the paper's model stay as they were)."""
    return "__".join(f"{n}={getattr(params, n)!r}" for n in PARAM_NAMES
                     if n in PAPER_NAMES or getattr(params, n) != 0.0)


def sweep_points(base: GearParams, vary: Mapping) -> list:
    """The Cartesian product of ``vary`` around ``base`` as ``SweepPoint``s, C order (last name fastest).

    Every point is validated by ``GearParams``; an invalid one raises ``ParamError`` naming the point.
    """
    vary = validate_vary(vary)
    names = list(vary)
    pts = []
    for index in itertools.product(*(range(len(v)) for v in vary.values())):
        values = {n: vary[n][i] for n, i in zip(names, index)}
        try:
            p = base.replace(**values)
        except ParamError as e:
            raise ParamError(f"`vary` point {', '.join(f'{k}={v!r}' for k, v in values.items())}: {e}") from None
        pts.append(SweepPoint(index=tuple(index), values=values, params=p, key=point_key(p)))
    return pts


# --------------------------------------------------------------------------------------------------
# JSON helpers (NaN kept as NaN: metrics may be NaN; numpy scalars/arrays converted)
# --------------------------------------------------------------------------------------------------
def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (Path, GearParams)):
        return str(o) if isinstance(o, Path) else o.to_dict()
    if isinstance(o, (set, frozenset)):
        return sorted(o)
    raise TypeError(f"{type(o).__name__} is not JSON-serialisable")


def canon_dumps(o, sort_keys=True, **kw) -> str:
    return json.dumps(o, default=_json_default, sort_keys=sort_keys, **kw)


def canon_options(options) -> dict:
    """Options as their JSON round trip (tuples -> lists), so stored and requested options compare equal."""
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ParamError(f"options must be a dict, got {type(options).__name__}")
    try:
        return json.loads(canon_dumps(dict(options)))
    except TypeError as e:
        raise ParamError(f"options must be JSON-serialisable (numbers, strings, lists, dicts): {e}") from None


def resolve_job(job):
    """(name, function) of ``job`` given as a JOBS name or a module-level callable."""
    if isinstance(job, str):
        if job not in JOBS:
            raise ParamError(f"`job` = {job!r} is unknown; valid jobs: {', '.join(JOBS)}")
        return job, JOBS[job]
    if callable(job):
        for name, fn in JOBS.items():
            if fn is job:
                return name, fn
        qual = getattr(job, "__qualname__", "")
        if "<locals>" in qual or "<lambda>" in qual or not getattr(job, "__module__", None):
            raise ParamError(f"job {job!r} must be a module-level function (worker processes import it by name)")
        return f"{job.__module__}.{qual}", job
    raise ParamError(f"job must be a name ({', '.join(JOBS)}) or a function, got {job!r}")
