"""One map point's Monte Carlo stand-in, alone: its plan (paths, relaxation, window) and its bracket.

Runs ``sweep.standin.mc_standin`` at (δ, ε) with Table 1's other parameters (β 6e-4, κ 110, λ 1e-5) and the
mixing time 2/δ (what a PI attempt without a finite slowest transient hands the stand-in), and prints the plan,
P(Θ > β) ± its bound, the standard error, the starts' spread and the wall time. ``--paths`` and ``--window`` fix
the paths and the window (periods × δ) instead of the plan, to compare other splits of the same run.

    python scripts/standin_check.py DELTA EPS [--seed 0] [--paths N --window W]
"""
from __future__ import annotations

import argparse
import math
import time

from taichi_gear.params import preset
from taichi_gear.sweep import standin


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("delta", type=float)
    ap.add_argument("eps", type=float)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--paths", type=int, default=None, help="paths per start instead of the plan's")
    ap.add_argument("--window", type=float, default=None, help="window in periods x delta instead of the plan's")
    a = ap.parse_args(argv)
    p = preset("table1").replace(delta=a.delta, eps=a.eps)
    mix = 2.0 / p.delta
    paths, relax, window = standin.plan(p, mix)
    if a.paths is not None or a.window is not None:
        paths = a.paths or paths
        window = math.ceil(a.window / p.delta) if a.window is not None else window
    print(f"delta {p.delta:g} eps {p.eps:g} seed {a.seed}: {paths} paths, relaxed {relax}, window {window} periods",
          flush=True)
    t0 = time.perf_counter()
    s = standin.mc_standin(p, mix, seed=a.seed, split=(paths, relax, window), retry=False)   # the split it names
    est = s["meta"]["stationary_mc"]
    starts = ", ".join(f"{q['p_upper']:.4f}" for q in est["per_start"])
    print(f"{s['status']}: P(Theta > beta) {est['p_upper']:.4f} +- {est['p_upper_bound']:.4f} (se {est['p_upper_se']:.5f}, "
          f"starts {starts}), {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
