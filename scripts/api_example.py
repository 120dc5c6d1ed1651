"""The README's Python example: a stationary PDF and a Monte Carlo run from Python, a figure, the metrics.

Computes: the stationary periodic PDF of eq. (11) at ε = 0, δ = 3e-3, λ = 1e-4 (box, grid and step chosen
from the physics, with an error estimate and a status), then 100 periods of Monte Carlo on the same grid from a
Gaussian at the contact equilibrium (β + 2πδ/κ, with the σΘ, σΦ of the exact ε = 0 PDF), and draws the stationary
result. Well under a minute on 2 CPU cores.
Command: ``python scripts/api_example.py [--out outputs/api]``.
"""
import argparse


def main(out="outputs/api", shape=None, paths=100_000, periods=100):
    # --8<-- README example
    import taichi_gear as tg
    p = tg.GearParams(eps=0.0, delta=3e-3, lam=1e-4)               # dimensionless, Table 1 otherwise
    st = tg.run_stationary_checked(p, shape=shape, out_dir=f"{out}/stationary")
    print(st.status, st.message)                                   # ok / warning / unreliable, and why
    print({k: round(v, 4) for k, v in st.meta["metrics"].items() if k.startswith("mass_")})
    grid = st.grid                                                 # the grid the solver chose
    start = f"gauss:{p.beta + p.contact_offset},0,{p.sigma_theta},{p.sigma_phi}"   # near the contact equilibrium
    mc = tg.run_mc(p, grid, dt=0.05, periods=periods, paths=paths, init=start, out_dir=f"{out}/mc")
    print(mc.status, "MC region masses lower/free/upper:", mc.arrays["region_mass"])
    fig, _ = tg.result_figure(f"{out}/stationary")                # PDF, marginals, status in the title
    fig.savefig(f"{out}/stationary.png")
    saved = tg.load_result(f"{out}/stationary")                    # the saved result, later or elsewhere
    print(saved.status_line, saved.grid.shape, saved.params.delta)
    # --8<--
    return st, mc


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="outputs/api")
    main(ap.parse_args().out)
