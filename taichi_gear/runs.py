"""What every long run shares (PI time stepping, the stationary solver, Monte Carlo): the step Δt = 1/K of
the forcing period, progress lines, and time formatting.

The forcing of eq. (11) has period 1, so every run steps with Δt = 1/K and the phases k·Δt repeat each
period (the PI cache and the Monte Carlo tables rely on it). ``steps_per_period`` is the one check of Δt.
"""
from __future__ import annotations

import math
import sys
import time

from taichi_gear.params import ParamError

__all__ = ["steps_per_period", "Progress", "hms", "DT_RTOL", "PROGRESS_SECONDS"]

DT_RTOL = 1e-9            # Δt is accepted as 1/K when |K·Δt − 1| < DT_RTOL
PROGRESS_SECONDS = 5.0    # a progress line on stderr at most this often


def steps_per_period(dt) -> int:
    """K = 1/Δt; ParamError (naming --dt) unless 0 < Δt <= 1 divides the forcing period 1."""
    if isinstance(dt, bool):
        raise ParamError(f"--dt {dt!r} is not a number; allowed: 1/K for an integer K >= 1")
    try:
        dt = float(dt)
    except (TypeError, ValueError):
        raise ParamError(f"--dt {dt!r} is not a number; allowed: 1/K for an integer K >= 1") from None
    if not math.isfinite(dt) or dt <= 0 or dt > 1:
        raise ParamError(f"--dt {dt!r} is out of range; allowed: 0 < dt <= 1 with 1/dt an integer (e.g. 0.25, 0.01)")
    K = round(1.0 / dt)
    if abs(K * dt - 1.0) > DT_RTOL:
        raise ParamError(f"--dt {dt!r} does not divide the forcing period 1; allowed: 1/K, e.g. "
                         f"{1.0 / max(K, 1):g} or {1.0 / (K + 1):g}")
    return int(K)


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
