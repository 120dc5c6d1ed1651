#!/usr/bin/env python
"""Deterministic figures of the paper: Fig. 2 (backlash B, β = 6e-4), Fig. 3 (Table 1 orbits, m = 1, 2: with
β = 6e-4 no period-2 orbit exists, so a second panel shows β = 8e-4, the top of Table 1's range), Fig. 4
(δ = 0.5e-4, P(m, 1, 0) for m = 1..4), stroboscopic plots and the basin-of-attraction map (Table 1).

Computes (eq. 10, λ = 0): periodic orbits P(m, n+, n−) by Newton shooting on the stroboscopic map with
Floquet multipliers (``taichi_gear.dynamics.orbits``), phase-0 clouds of many trajectories after a transient and the
basin map of the stable orbits (``taichi_gear.dynamics.deterministic``, Taichi kernels), saves them, then plots.

Run time on 2 CPU cores: full about 6.5 min (measured 392 s) (basin map 48x48 x 30000 periods ~3 min, stroboscopic clouds
2/δ periods ~2 min), ``--quick`` about 15 s.
Run: ``python scripts/deterministic_figures.py [--out outputs/deterministic] [--quick] [--arch cpu]``
(the same as ``taichi-gear figures``).
"""
import sys

from taichi_gear.cli import main

if __name__ == "__main__":
    sys.exit(main(["figures"] + sys.argv[1:]))
