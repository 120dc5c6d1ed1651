"""The deterministic study of Sect. 3 (Figs. 3-4): orbit searches, stroboscopic clouds and basin maps of named
runs, computed and saved for ``viz.dynamics`` to plot (compute and plot are separate steps).
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

from taichi_gear.dynamics import basins
from taichi_gear.dynamics import deterministic as det
from taichi_gear.dynamics.orbits import SEARCH_SHAPE, WALL_SHAPE, find_orbits, orbits_to_json
from taichi_gear.params import preset

__all__ = ["RUNS", "QUICK", "FULL", "STROBE_RELAX", "STROBE_MAX", "run_params", "compute_deterministic"]

# Orbit searches: run name -> (preset, parameter overrides). "table1-beta8e-4": Table 1 gives β = 4..8e-4;
# with β = 6e-4 (Fig. 2) there is no period-2 orbit (a P(2,1,0) needs its reach πδ(2 − t_c)²/2 < 2β, i.e.
# β > 7.5e-4), so Fig. 3's m = 2 orbit is shown for β = 8e-4 beside the β = 6e-4 orbits.
RUNS = {"table1": ("table1", {}), "table1-beta8e-4": ("table1", {"beta": 8e-4}), "low-damping": ("low-damping", {})}
# What each mode computes: orbit searches {run: max period}, search grids (None: the orbits defaults),
# stroboscopic clouds (starts, transient or None for "auto", recorded periods), basin maps {run: (grid, periods)}.
# An "auto" transient is STROBE_RELAX/δ periods (at most STROBE_MAX): the foci attract by e^(−δ/2) per period.
STROBE_RELAX = 2.0
STROBE_MAX = 20000
QUICK = dict(orbits={"table1": 2, "table1-beta8e-4": 2, "low-damping": 2}, search=(48, 64), wall=(24, 24),
             strobe=(300, 50, 20), basins={"table1": ((16, 16), 300)})
FULL = dict(orbits={"table1": 4, "table1-beta8e-4": 2, "low-damping": 4}, search=None, wall=None,
            strobe=(1000, None, 50), basins={"table1": ((48, 48), 30000)})


def run_params(run: str):
    """GearParams of a named run of ``RUNS``."""
    name, over = RUNS[run]
    return preset(name).replace(**over) if over else preset(name)


def compute_deterministic(out, quick=False, progress=print, basin_periods=None, basin_grid=None):
    """Compute step: orbit searches (``orbits_<run>.json``, full records), stroboscopic clouds and basin maps
    (``strobe_<run>/``, ``basin_<run>/`` result directories) under ``out``; ``timings.json`` with wall times."""
    cfg = QUICK if quick else FULL
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    timings, found = {}, {}
    for run, M in cfg["orbits"].items():
        p = run_params(run)
        t = time.perf_counter()
        res = find_orbits(p, M, shape=cfg["search"] or SEARCH_SHAPE, wall_shape=cfg["wall"] or WALL_SHAPE)
        timings[f"orbits_{run}"] = time.perf_counter() - t
        orbits_to_json(res.orbits, out / f"orbits_{run}.json", full=True)
        found[run] = res.orbits
        progress(f"orbits {run} (m <= {M}): {res.message} in {timings[f'orbits_{run}']:.1f} s")
    n, tr0, rec = cfg["strobe"]
    for run in ("table1", "low-damping"):
        p = run_params(run)
        tr = tr0 if tr0 is not None else int(min(STROBE_MAX, math.ceil(STROBE_RELAX / max(p.delta, 1e-12))))
        t = time.perf_counter()
        ens = det.stroboscopic_cloud(p, n, tr, rec)
        det.save_ensemble(out / f"strobe_{run}", ens, p, extra=dict(run=run, transient=tr))
        timings[f"strobe_{run}"] = time.perf_counter() - t
        progress(f"stroboscopic cloud {run}: {n} starts, {ens.n_periods} periods in {timings[f'strobe_{run}']:.1f} s")
    for run, (shape, periods) in cfg["basins"].items():
        p = run_params(run)
        shape = tuple(basin_grid) if basin_grid else shape
        periods = int(basin_periods) if basin_periods else periods
        t = time.perf_counter()
        bm = basins.basin_map(p, found[run], shape=shape, n_periods=periods, chunks=1 if quick else 8, progress=progress)
        basins.save_basin(out / f"basin_{run}", bm, p)
        timings[f"basin_{run}"] = time.perf_counter() - t
        progress(f"basin map {run}: {shape[0]}x{shape[1]} starts, <= {periods} periods in "
                 f"{timings[f'basin_{run}']:.1f} s; " + ", ".join(f"{k} {100 * v:.0f} %" for k, v in bm.fractions().items()))
    (out / "timings.json").write_text(json.dumps(timings, indent=2) + "\n")
    return timings
