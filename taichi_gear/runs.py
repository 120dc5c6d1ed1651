"""What every long run shares (PI time stepping, the stationary solver, Monte Carlo): the step Δt = 1/K of
the forcing period, progress lines, time formatting, and checkpoints with the fingerprint of their settings.

The forcing of eq. (11) has period 1, so every run steps with Δt = 1/K and the phases k·Δt repeat each
period (the PI cache and the Monte Carlo tables rely on it). ``steps_per_period`` is the one check of Δt.

A checkpoint (``save_checkpoint``) is one ``.npz`` written atomically (temporary file + rename): the run's
arrays, its ``fingerprint`` (the settings that must agree with the run that resumes it, as canonical JSON)
and optionally a ``config`` entry (JSON) with the run's own bookkeeping. ``load_checkpoint`` refuses a
checkpoint of other settings with a ParamError that names each setting that differs. ``CheckpointOptions``
(every how many periods, resume) is the checked value object of both PI and Monte Carlo runs.
"""
from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from taichi_gear.io import atomic_save_npz, jsonable, read_npz, version
from taichi_gear.params import ParamError

__all__ = ["steps_per_period", "Progress", "hms", "fingerprint", "diff_settings", "save_checkpoint",
           "load_checkpoint", "CheckpointOptions", "whole_number", "true_or_false", "gear_phase_steps", "DT_RTOL",
           "PROGRESS_SECONDS", "GEAR_PHASES"]

DT_RTOL = 1e-9            # Δt is accepted as 1/K when |K·Δt − 1| < DT_RTOL
PROGRESS_SECONDS = 5.0    # a progress line on stderr at most this often
GEAR_PHASES = 16          # gear metrics: phases per period (a 4-phase mean aliases: -1.1 % mean force at a = 0.3)


def steps_per_period(dt) -> int:
    """K = 1/Δt; ParamError (naming the argument ``dt``) unless 0 < Δt <= 1 divides the forcing period 1."""
    if isinstance(dt, bool):
        raise ParamError(f"`dt` = {dt!r} is not a number; allowed: 1/K for an integer K >= 1")
    try:
        dt = float(dt)
    except (TypeError, ValueError):
        raise ParamError(f"`dt` = {dt!r} is not a number; allowed: 1/K for an integer K >= 1") from None
    if not math.isfinite(dt) or dt <= 0 or dt > 1:
        raise ParamError(f"`dt` = {dt!r} is out of range; allowed: 0 < dt <= 1 with 1/dt an integer (e.g. 0.25, 0.01)")
    K = round(1.0 / dt)
    if abs(K * dt - 1.0) > DT_RTOL:
        raise ParamError(f"`dt` = {dt!r} does not divide the forcing period 1; allowed: 1/K, e.g. "
                         f"{1.0 / max(K, 1):g} or {1.0 / (K + 1):g}")
    return int(K)


def gear_phase_steps(K: int, n: int = GEAR_PHASES) -> list:
    """Steps j (1 <= j <= K) of a period of K steps after which the gear metrics sample the PDF or the ensemble
    (time stepping: the last period of the run): n equally spaced phases when n divides K, every step when K <= n,
    else the largest divisor of K below n (equally spaced phases; an equal-weight mean over d phases is exact for
    the harmonics of the period below d)."""
    if K <= n:
        return list(range(1, K + 1))
    d = max(m for m in range(1, n + 1) if K % m == 0)
    return [j * (K // d) for j in range(1, d + 1)]


def hms(s: float) -> str:
    """Seconds as 'MmSSs' (or 'HhMMmSSs'); '?' when not finite."""
    if not math.isfinite(s):
        return "?"
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m{s % 60:02d}s" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


class Progress:
    """Progress lines on stderr, at most every ``every`` seconds: ``PREFIX: period p/P (x%), <extra>,
    elapsed, ETA``. ``total`` and the ``done`` passed to ``update`` count steps; ``start`` steps were done
    before this process (a resumed run), so the rate and the ETA use only the steps done here.
    """

    def __init__(self, prefix: str, total: int, steps_per_period: int, *, enabled: bool = True, start: int = 0,
                 every: float = PROGRESS_SECONDS, stream=None):
        self.prefix, self.total, self.spp = prefix, int(total), int(steps_per_period)
        self.enabled, self.start, self.every = bool(enabled), int(start), float(every)
        self.stream = stream
        self.t0 = self.last = time.perf_counter()
        self.printed = -1

    def rate(self, done: int) -> float:
        """Steps per second done in this process."""
        el = time.perf_counter() - self.t0
        return (done - self.start) / el if el > 0 else 0.0

    def update(self, done: int, extra: str = "", force: bool = False) -> bool:
        """Print a line when due (or ``force``); True when one was printed."""
        if not self.enabled or done == self.printed:
            return False
        now = time.perf_counter()
        if not force and now - self.last < self.every:
            return False
        self.last, self.printed = now, done
        el = now - self.t0
        r = self.rate(done)
        eta = (self.total - done) / r if r > 0 else float("nan")
        frac = 100.0 * done / max(self.total, 1)
        text = (f"{self.prefix}: period {done / self.spp:.4g}/{self.total / self.spp:g} ({frac:.0f}%)"
                + (f", {extra}" if extra else "") + f", elapsed {hms(el)}, ETA {hms(eta)}")
        print(text, file=self.stream or sys.stderr, flush=True)
        return True


# ---- checkpoints -------------------------------------------------------------------------------------
def fingerprint(settings: dict) -> str:
    """The settings of a run (what must agree between a checkpoint and the run that resumes it) as canonical
    JSON: sorted keys, numpy scalars and arrays as plain numbers and lists."""
    return json.dumps(jsonable(settings), sort_keys=True)


def _versioned(settings: dict) -> dict:
    """The settings a checkpoint keeps: with the package version, so that a checkpoint of other code is not
    continued."""
    return dict(settings, package_version=version())


def _range_text(r):
    return ",".join(f"{v:.6g}" if isinstance(v, float) else str(v) for v in r)


def _differences(old: dict, new: dict) -> list:
    """[(name, phrase)] of the settings that differ; the phrase marks the argument it names (``ParamError``):
    '`interp` 'bspline' in the checkpoint, 'linear' now'. A model parameter is named by itself (lam), the grid by
    its shape (grid) and box (theta_range, phi_range), the steps per period by ``dt``."""
    out = []
    for k in sorted(set(old) | set(new)):
        a, b = old.get(k), new.get(k)
        if a == b:
            continue
        if k == "grid" and isinstance(a, dict) and isinstance(b, dict):
            if (a.get("n_theta"), a.get("n_phi")) != (b.get("n_theta"), b.get("n_phi")):
                out.append(("grid", f"`grid` {a.get('n_theta')}x{a.get('n_phi')} in the checkpoint, "
                                    f"{b.get('n_theta')}x{b.get('n_phi')} now"))
            for ax in ("theta", "phi"):
                ra, rb = (a.get(f"{ax}_min"), a.get(f"{ax}_max")), (b.get(f"{ax}_min"), b.get(f"{ax}_max"))
                if ra != rb:
                    out.append((f"{ax}_range", f"`{ax}_range` {_range_text(ra)} in the checkpoint, {_range_text(rb)} now"))
        elif isinstance(a, dict) and isinstance(b, dict):
            for kk in sorted(set(a) | set(b)):
                if a.get(kk) != b.get(kk):
                    name = kk if k == "params" else f"{k}.{kk}"
                    out.append((name, f"{name} {a.get(kk)!r} in the checkpoint, {b.get(kk)!r} now"))
        elif k == "steps_per_period" and isinstance(a, int) and isinstance(b, int):
            out.append(("dt", f"`dt` {1 / a:g} in the checkpoint, {1 / b:g} now"))
        else:
            out.append((k, f"`{k}` {a!r} in the checkpoint, {b!r} now"))
    return out


def diff_settings(old: dict, new: dict) -> list:
    """Names of the settings that differ between two fingerprinted settings dicts (``fingerprint``): the
    argument names of the run (a model parameter by its own name, the grid as grid/theta_range/phi_range,
    the steps per period as dt)."""
    return [name for name, _ in _differences(old, new)]


def save_checkpoint(path, arrays: dict, settings: dict, config: dict | None = None) -> Path:
    """Write the checkpoint ``path`` (.npz) atomically: ``arrays``, the ``fingerprint`` of ``settings`` and,
    when given, ``config`` (JSON) with the run's own bookkeeping. Returns the path."""
    path = Path(path)
    extra = dict(fingerprint=np.array(fingerprint(_versioned(settings))))
    if config is not None:
        extra["config"] = np.array(json.dumps(jsonable(config)))
    atomic_save_npz(path, **arrays, **extra)
    return path


def load_checkpoint(path, expected_settings: dict) -> tuple:
    """(arrays, config) of the checkpoint ``path``; ParamError naming every setting in which it differs from
    ``expected_settings`` (compared as JSON, ``fingerprint``). Also reads the earlier Monte Carlo layout, whose
    ``config`` entry held the settings under 'fingerprint'."""
    path = Path(path)
    arrays = read_npz(path, "checkpoint (rerun without --resume to start afresh)")
    config = json.loads(str(arrays.pop("config"))) if "config" in arrays else {}
    if "fingerprint" in arrays:
        settings = json.loads(str(arrays.pop("fingerprint")))
    else:
        settings = config.pop("fingerprint", None)
    if not isinstance(settings, dict):
        raise ParamError(f"`resume`: {str(path)!r} holds no settings fingerprint; allowed: a checkpoint written by "
                         f"this program, or a fresh run without `resume`")
    diffs = _differences(settings, json.loads(fingerprint(_versioned(expected_settings))))
    if diffs:
        raise ParamError(f"`resume`: the checkpoint {str(path)!r} was made with other settings: "
                         f"{'; '.join(phrase for _, phrase in diffs)}; allowed: the same settings as that run, "
                         f"or a fresh run without `resume`")
    return arrays, config


def whole_number(name: str, v, lo: int, hi: int | None = None, unit: str = "", strict: bool = False) -> int:
    """``v`` as an int when it is a whole number in lo..hi (no bool; with ``strict`` an integer type only, 2.0
    refused); ParamError naming the argument ``name`` otherwise."""
    types = (int, np.integer) if strict else (int, float, np.integer, np.floating)
    ok = (not isinstance(v, bool) and isinstance(v, types) and math.isfinite(v)
          and int(v) == v and v >= lo and (hi is None or v <= hi))
    if not ok:
        rng = f">= {lo}" if hi is None else f"{lo}..{hi}"
        raise ParamError(f"`{name}` = {v!r}; allowed: integer {rng}{unit}")
    return int(v)


def true_or_false(name: str, v) -> bool:
    """``v`` as a bool when it is one (numpy's too); ParamError naming the argument ``name`` otherwise."""
    if not isinstance(v, (bool, np.bool_)):
        raise ParamError(f"`{name}` = {v!r}; allowed: True or False")
    return bool(v)


@dataclass(frozen=True, kw_only=True)
class CheckpointOptions:
    """Checkpoints of a long run (PI time stepping, Monte Carlo), checked when made.

    Parameters
    ----------
    every : int >= 1 or None
        Write ``out_dir/checkpoint.npz`` every this many forcing periods (the ``checkpoint_every`` of ``run_pi`` and
        ``run_mc``); None: no periodic checkpoints.
    resume : bool
        Continue from ``out_dir/checkpoint.npz`` (the same settings, ``load_checkpoint``).
    """

    every: int | None = None
    resume: bool = False

    def __post_init__(self):
        if self.every is not None:
            object.__setattr__(self, "every", whole_number("checkpoint_every", self.every, 1, unit=" periods"))
        object.__setattr__(self, "resume", true_or_false("resume", self.resume))

    @property
    def wanted(self) -> bool:
        """True when the run writes or reads a checkpoint (it then needs an output directory)."""
        return self.every is not None or self.resume

    def check_out_dir(self, out_dir) -> None:
        """ParamError when checkpoints are wanted but ``out_dir`` is None."""
        if self.wanted and out_dir is None:
            raise ParamError("`checkpoint_every` and `resume` need an output directory (`out_dir`)")
