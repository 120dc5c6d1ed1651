#!/usr/bin/env python
"""Reproduce the paper end to end: Figs. 2-12, the noise-intensity check, the (δ, ε) landscape map, REPORT.md.

What it computes (taichi_gear/paper.py): deterministic orbits (Figs. 3-4); PI of eq. (11) by eqs. (12)-(18) from the
Fig. 6 and Fig. 9 starts (snapshots every half period; 3000-period runs for Fig. 10); Monte Carlo beside PI (Fig. 8);
stationary periodic PDFs (dominant eigenvector of the one-period PI operator) for a 5x5 (δ, ε) map through a local
Dask cluster, which also gives Figs. 11-12; the λ check with B-spline and bilinear interpolation; impact rates
(probability flux) against Monte Carlo crossing counts; then figures, animations and REPORT.md.

Run time on 2 shared CPU cores: --tiny about 1-2 min, --quick a few minutes, the full run about 40-60 min (the
measured time is written into REPORT.md and timings.json). Finished results are reused: a rerun only plots.

Run:  python scripts/reproduce_paper.py [--quick | --tiny] [--out DIR] [--arch cpu|gpu] [--curate]
      (the same as ``taichi-gear paper ...``)
"""
import sys

from taichi_gear.cli import main

if __name__ == "__main__":   # the guard matters: the Dask workers are spawned processes
    sys.exit(main(["paper"] + sys.argv[1:]))
