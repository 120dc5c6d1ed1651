"""Continuation along a map: the points of a sweep as chains, each point's solve started from its neighbour's.

A stationary solve converges from any start, but how many applications of the period operator it takes depends
on how far the start is from the fixed point. Neighbouring points of a map have similar stationary PDFs, so
each chain (the points along the last varied axis, at fixed values of the others) is solved in order, and a
point starts from the phase-0 PDF of the point before it, prolonged onto its own grids (``run_stationary_checked``
``warm``). The chains run in parallel; a point whose predecessor failed starts cold. A resumed sweep starts a
chain's first missing point from the saved point before it.

It is off unless asked for (``run_sweep(continuation=True)``, ``sweep --continuation``): the fixed point does not
depend on the start (to the solver tolerance), and the saving in operator periods, measured by
``scripts/bench_continuation.py``, is none overall (docs/numerics.md). ``run_stationary_checked`` uses the neighbour's PDF only
for a forced point whose fine solve has no pilot (a given box). An unforced point's own start, the Boltzmann
density, is its exact answer. A forced point's automatic box comes from pilots converged only to their looser
tolerance, so pilots started elsewhere could choose another box, grid and status than the point solved alone;
they start from the Boltzmann density, and the forced point equals the point solved alone.
"""
from __future__ import annotations

from collections import defaultdict

import numpy as np

from taichi_gear.grid import Grid

WARM_KEY = "_warm"       # the per-call option holding (pdf, grid dict) of the predecessor; not part of the options


def chains(points) -> list:
    """The points grouped into chains: same indices except the last, ordered along the last axis."""
    groups = defaultdict(list)
    for pt in points:
        groups[pt.index[:-1]].append(pt)
    return [sorted(g, key=lambda p: p.index[-1]) for _, g in sorted(groups.items())]


def warm_of(rec) -> tuple | None:
    """(pdf, grid dict) of a finished point's record to start its successor from, or None (no PDF on a grid)."""
    if rec is None:
        return None
    pdf = rec.get("arrays", {}).get("pdf")
    th, ph = (np.asarray(rec.get("coords", {}).get(k, ())) for k in ("theta", "phi"))
    if pdf is None or th.size < 2 or ph.size < 2 or np.shape(pdf) != (th.size, ph.size):
        return None
    if not (np.all(np.isfinite(pdf)) and np.any(pdf > 0)):
        return None
    return np.asarray(pdf, dtype=np.float64), grid_of_nodes(th, ph).to_dict()


def grid_of_nodes(theta, phi) -> Grid:
    """The Grid whose cell-centred nodes are ``theta``, ``phi`` (uniform)."""
    ht, hp = float(theta[1] - theta[0]), float(phi[1] - phi[0])
    return Grid(theta_min=float(theta[0]) - 0.5 * ht, theta_max=float(theta[-1]) + 0.5 * ht, n_theta=len(theta),
                phi_min=float(phi[0]) - 0.5 * hp, phi_max=float(phi[-1]) + 0.5 * hp, n_phi=len(phi))


class Chains:
    """Which point comes next in its chain, and the options it is called with.

    ``todo``: the points to compute; ``records``: finished points (index -> record) of this or an earlier run.
    ``first()`` gives the calls to start with (the first missing point of each chain, warm from the saved point
    before it); ``after(pt, rec)`` the call that follows a finished point (rec None when it failed).
    """

    def __init__(self, points, todo, records, options):
        want = {pt.index for pt in todo}
        self.options = options
        self.next, self.prev = {}, {}
        self.heads = []
        for ch in chains(points):
            missing = [pt for pt in ch if pt.index in want]
            for a, b in zip(missing, missing[1:]):
                self.next[a.index] = b
            if missing:
                self.heads.append(missing[0])
                k = ch.index(missing[0])
                self.prev[missing[0].index] = ch[k - 1].index if k > 0 else None
        self.records = records

    def _call(self, pt, warm):
        return pt, (self.options if warm is None else dict(self.options, **{WARM_KEY: warm}))

    def first(self) -> list:
        return [self._call(pt, warm_of(self.records.get(self.prev[pt.index])) if self.prev[pt.index] else None)
                for pt in self.heads]

    def after(self, pt, rec) -> list:
        nxt = self.next.get(pt.index)
        return [] if nxt is None else [self._call(nxt, warm_of(rec))]


def independent(todo, options) -> list:
    """The calls of a sweep without continuation: every point at once, cold."""
    return [(pt, options) for pt in todo]


def take_warm(options: dict):
    """(options without the warm start, (pdf, Grid) or None): what a job receives."""
    opts = dict(options)
    w = opts.pop(WARM_KEY, None)
    return opts, None if w is None else (np.asarray(w[0], dtype=np.float64), Grid.from_dict(w[1]))
