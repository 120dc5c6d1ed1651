"""Stationary solver routes against 100 periods of time stepping on the same grid, Δt and scheme, in one process.

For each case the script builds one PIOperator, times 100 periods of stepping, solves the fixed point p = P p with
every route, and times 100 periods again: the baseline is the mean of the two (the machine's speed drifts during a
run). It prints one row per route:

    route | period-equivalents (applications of P) | wall | wall / 100-period stepping | residual |
    P(Θ > β) at phase 0 | L1 to the reference (Arnoldi fixed point of the same operator; exact PDF for ε = 0)

Cases:
  table1  Table 1 (ε = 1e-4, λ = 1e-5), default box, --grid (default 256x128), Δt --dt (default 0.25)
  eps0    ε = 0, λ = 1e-4 on the anchor box (±2.25e-3, ±0.0245), 128², Δt 0.1: L1 to the exact Boltzmann PDF
  table1auto  Table 1 on the grid and Δt of pi --stationary (autogrid.stationary_choice: 343x147 on the stationary
          support, 16 cells per σ, Δt 0.25)
  quick   Table 1 on a 96×64 box around the contact blob (Θ 3e-4..8e-4, Φ ±2.5e-3), Δt 0.25 (~2 min)
  run     the parameters, grid and Δt of a saved ``pi --stationary`` result (--run-dir DIR): the grid the default
          box growth and refinement end on (Table 1: 559×225)
  checked:NAME[:k=v,...]  the whole ``pi --stationary`` (``checked.run_stationary_checked``: pilots, fine solve,
          error estimate, refinement, gear metrics, physics) on preset NAME with parameters k=v replaced; then 100
          periods of stepping on the grid and Δt it ended on, in the same process. Prints its stages (applications,
          wall) and the ratio of its wall to the 100 periods; --routes is ignored. --save-dir DIR writes each run's
          PDF and meta (DIR/<case>.npz, .json) to compare two versions (--compare-dir DIR: L1 to the saved PDF on
          the same grid, ΔP(Θ > β), the estimates side by side). E.g. checked:table1, checked:table1:delta=1.5e-4,
          checked:table1:delta=3e-3,eps=1e-3, checked:unforced:delta=3e-3,lam=1e-4 (~2-6 min each)

Routes (--routes):
  arnoldi    restarted Arnoldi on P (route of stationary.dominant_eigenpair)
  twolevel   the two-level energy-shell cycles from the Boltzmann start (the default solver, route 1)
  shells-H   twolevel with shells of H itself, not of H averaged along the flow (aggregation.averaged_energy, the
             default for a forced operator), and without the outer shells' second build: what the two gain
  nested     twolevel on half the cells first, its fixed point prolonged as the start (coarse periods count at their
             node fraction)
  nested-deflated  nested, and the half-cells solve's slow error (its iterate at residual 2e-5 minus its fixed
             point, aggregation.KEEP_RESIDUAL) prolonged as a deflation vector of the fine solve's coarse space
  averaging  route 2, first-order stochastic averaging in energy: the ε = 0 Boltzmann PDF exp(−2δH/λ²) taken as the
             answer (0 applications; the forcing averages out at first order); its residual under P is measured
  corrected  route 4 as shipped: the twolevel fixed point with half a noise step removed
             (checked.half_noise_correction, the stationary PDF of the Strang splitting N½ T N½)
  strang     route 4 built: twolevel on the Strang operator itself (half-step noise, transport, half-step noise; the
             half steps are numpy convolutions, so its wall is not comparable)
  coarse-deflated  twolevel deflated by the slow eigenvectors of the direct route on 0.1x the cells (trial d_j,
             tests d_j/p_c; not the default: 1 stall in 6 coarse settings measured, see _coarse_deflated)
  direct     route 3: shift-invert on one sparse LU of the block-cyclic period system (density.direct; exact to
             the residual ~1e-15; skipped above direct.MAX_UNKNOWNS = K·cells, scripts/direct_fill.py says why)
  warm-eps, warm-delta  route 5: twolevel started from the fixed point of the sweep neighbour (ε/2 or δ/2, the
             landscape's spacing, same grid); period-equivalents count the warm solve only (the neighbour's solve is
             a sweep point of its own)

Command: python scripts/bench_stationary.py [--cases table1,eps0] [--grid 256x128] [--dt 0.25]
         [--twolevel-tol 1e-7] [--coarse-deflation 0.1,6] [--out outputs/bench_stationary.json]
         python scripts/bench_stationary.py --cases "checked:table1;checked:table1:delta=1.5e-4" [--save-dir D]
         [--compare-dir D] [--warmup]    (checked cases: separated by ';', as their parameters contain commas)
Run time on 2 shared cores: quick ~2 min; table1 at 256×128 ~10-20 min (Arnoldi dominates); eps0 ~3 min.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

from taichi_gear import backend
from taichi_gear.metrics import l1_distance, region_masses
from taichi_gear.grid import Grid, default_grid, parse_grid
from taichi_gear.model import exact_stationary_pdf
from taichi_gear.params import preset
from taichi_gear.density.pathint import PIOperator
from taichi_gear.density.stationary import solve_pi_stationary
from taichi_gear.density.direct import MAX_UNKNOWNS as DIRECT_MAX_UNKNOWNS, fits as direct_fits
from taichi_gear.stencils import prolong

BASELINE_PERIODS = 100


RUN_DIR = None     # --run-dir: the case 'run' takes its parameters, grid and Δt from a saved pi --stationary result


def _case(name, grid_shape, dt):
    if name == "run":
        import json as _json
        from taichi_gear.params import GearParams
        if RUN_DIR is None:
            raise SystemExit("case 'run' needs --run-dir DIR (a pi --stationary output with meta.json)")
        m = _json.loads((Path(RUN_DIR) / "meta.json").read_text())
        return GearParams(**m["params"]), Grid.from_dict(m["grid"]), float(m["dt"])
    if name == "table1":
        p = preset("table1")
        return p, default_grid(p, grid_shape), dt
    if name == "table1auto":
        from taichi_gear.density.autogrid import stationary_choice
        p = preset("table1")
        c = stationary_choice(p)
        return p, c.grid, c.dt
    if name == "quick":
        p = preset("table1")
        return p, Grid(theta_min=3e-4, theta_max=8e-4, n_theta=96, phi_min=-2.5e-3, phi_max=2.5e-3, n_phi=64), 0.25
    if name == "eps0":
        p = preset("unforced").replace(lam=1e-4)
        return p, Grid(theta_min=-2.25e-3, theta_max=2.25e-3, n_theta=128, phi_min=-0.0245, phi_max=0.0245,
                       n_phi=128), 0.1
    raise SystemExit(f"unknown case {name!r}; allowed: table1, table1auto, eps0, quick, run")


def _nested(p, g, dt, op, tol, deflate=False):
    """Nested iteration: the two-level solve on half the cells per axis (same box), its fixed point prolonged
    (cubic B-splines) as the start of the two-level solve on the grid. Period-equivalents count the coarse periods
    at their node fraction of the fine grid's cost."""
    from taichi_gear.density.autogrid import coarse_of
    from taichi_gear.density.checked import warm_start
    from taichi_gear.stencils import prolong
    gc = coarse_of(g, 0.5)
    rc = solve_pi_stationary(PIOperator(p, gc, dt, "bspline", "exact"), method="twolevel", tol=tol, progress=True)
    extra = [prolong(rc.slow, gc, g)] if deflate and rc.slow is not None else None
    r = solve_pi_stationary(op, method="twolevel", tol=tol, p0=warm_start(rc.pdf, gc, g), progress=True,
                            extra=extra)
    frac = gc.n_theta * gc.n_phi / (g.n_theta * g.n_phi)
    return dataclasses.replace(r, periods_applied=r.periods_applied + frac * rc.periods_applied)


def _row(fp, **over) -> dict:
    """What a route's row keeps of a ``FixedPoint`` (the routes that are no ``solve_pi_stationary`` call give the same
    keys): its PDF, periods applied, residual and status, with ``over`` replacing or adding entries."""
    return dict(dict(pdf=fp.pdf, periods_applied=fp.periods_applied, residual=fp.residual, status=fp.status), **over)


COARSE_DEFLATION = (0.1, 6)   # route coarse-deflated: coarse grid factor, eigenvalues asked of its direct solve


def _coarse_deflated(p, g, dt, op, tol):
    """Route coarse-deflated: the direct route on COARSE_DEFLATION[0] x the cells (same box) gives the slow
    eigenvectors d_j of its period map; prolonged, they join the 12 hats as trial vectors of the two-level solve
    from the Boltzmann start, with test vectors d_j/p_c (p_c the coarse fixed point, floored at 1e-3 of its
    peak). The coarse solve's wall counts (``wall_only`` is the whole)."""
    from taichi_gear.density import aggregation as agg
    from taichi_gear.density.autogrid import coarse_of
    from taichi_gear.density.direct import solve_direct
    from taichi_gear.stencils import prolong
    t = time.perf_counter()
    gc = coarse_of(g, COARSE_DEFLATION[0])
    oc = PIOperator(p, gc, dt, "bspline", "exact")
    rd = solve_direct(oc, agg.boltzmann_start(gc, p), k=COARSE_DEFLATION[1])
    pc = np.abs(prolong(rd["p"], gc, g))
    pc = np.maximum(pc / pc.max(), 1e-3)
    D = [prolong(v, gc, g) for v in rd["vectors"]]
    D = [d / np.abs(d).max() for d in D]
    S = [d / pc for d in D]
    S = [s_ / np.abs(s_).max() for s_ in S]
    print(f"coarse-deflated: {gc.n_theta}x{gc.n_phi} direct solve {time.perf_counter() - t:.1f} s, "
          f"{len(D)} vectors", file=sys.stderr, flush=True)
    r = solve_pi_stationary(op, method="twolevel", tol=tol, progress=True, extra=D, extra_tests=S)
    return _row(r, wall_only=time.perf_counter() - t)


def _strang_apply(op):
    """One period of the Strang splitting N½ T N½ per step: numpy half-step noise (exact-variance weights of
    λ²Δt/2, zero padding as the kernel's), the kernel's transport."""
    from scipy.ndimage import convolve1d
    from taichi_gear.noise import noise_weights
    wh = noise_weights(op.params.lam**2 * op.dt / 2.0, op.grid.dphi).weights

    def half(x):
        return convolve1d(x, wh, axis=1, mode="constant", cval=0.0)

    def apply(x):
        for k in range(op.K):
            x = half(op.transport(half(x), k))
        return x
    return apply


def _solve_route(route, p, g, dt, op, tol):
    from taichi_gear.density.aggregation import boltzmann_start
    from taichi_gear.density.checked import half_noise_correction
    if route == "coarse-deflated":
        return _coarse_deflated(p, g, dt, op, tol)
    if route in ("nested", "nested-deflated"):
        return _row(_nested(p, g, dt, op, tol, deflate=route == "nested-deflated"))
    if route == "averaging":
        x = boltzmann_start(g, p)
        x = x / (x.sum() * g.cell_area)
        px = op.period(x)
        res = float(np.abs(px / (px.sum() * g.cell_area) - x).sum() / np.abs(x).sum())
        return dict(pdf=x, periods_applied=1, residual=res, status="model")
    if route == "corrected":
        r = solve_pi_stationary(op, method="twolevel", tol=tol, progress=True)
        return _row(r, pdf=half_noise_correction(r.pdf, p, g, op.dt))
    if route in ("strang", "shells-H"):
        # the two-level cycles on shells of H itself from the Boltzmann start, on the Strang operator or on P
        from taichi_gear.density import aggregation as agg
        from taichi_gear.density.stationary import solver_periods
        apply, many = (_strang_apply(op), None) if route == "strang" else solver_periods(op)
        r = agg.solve_twolevel(apply, agg.boltzmann_start(g, p), agg.unperturbed_energy(g, p), apply_many=many,
                               weights=g.cell_area, tol=tol or 3e-8, progress=True, label=route)
        return dict(pdf=r["p"], periods_applied=r["applications"], residual=r["residual"], status=r["status"])
    if route.startswith("warm-"):
        name = route.split("-", 1)[1]
        nb = p.replace(**{name: getattr(p, name) / 2.0})
        rn = solve_pi_stationary(PIOperator(nb, g, dt, "bspline", "exact"), method="twolevel", tol=tol,
                                 progress=True)
        t = time.perf_counter()
        r = solve_pi_stationary(op, method="twolevel", tol=tol, p0=np.clip(rn.pdf, 0.0, None), progress=True)
        return _row(r, wall_only=time.perf_counter() - t)
    return _row(solve_pi_stationary(op, method=route, tol=None if route in ("arnoldi", "direct") else tol,
                                    progress=True))


def _checked_params(name):
    """GearParams of a case 'checked:NAME[:k=v,...]'."""
    parts = name.split(":")
    p = preset(parts[1] if len(parts) > 1 else "table1")
    if len(parts) > 2 and parts[2]:
        p = p.replace(**{k: float(v) for k, v in (kv.split("=") for kv in parts[2].split(","))})
    return p


def _safe(name):
    return name.replace(":", "_").replace(",", "_").replace("=", "")


def run_checked(name, save_dir=None, compare_dir=None):
    """Case 'checked:...': the whole run_stationary_checked, its stages, and the ratio of its wall to 100 periods of
    stepping on the grid and Δt it ended on (same process, after the run: the kernels are compiled)."""
    from taichi_gear.density.checked import run_stationary_checked
    p = _checked_params(name)
    t = time.perf_counter()
    r = run_stationary_checked(p, progress=None)
    wall = time.perf_counter() - t
    m = r.meta
    g, dt = Grid.from_dict(m["choice"]["grid"]), float(m["choice"]["dt"])
    op = PIOperator(p, g, dt, "bspline", "exact")
    x = op.period(np.asarray(r.arrays["pdf"]))
    base, x = _stepping_seconds(op, x)
    est = m.get("error_estimate") or {}
    row = dict(case=name, grid=[g.n_theta, g.n_phi], dt=dt, wall_s=wall, baseline_100_periods_s=base,
               ratio_to_100_periods=wall / base, status=r.status, upper=m["metrics"]["mass_upper"],
               upper_pm=(est.get("metrics") or {}).get("mass_upper"), l1_estimate=est.get("l1"),
               l1_resolution=est.get("l1_resolution"), box=est.get("box"), stages=m["stages"],
               applications=sum(s_["applications"] for s_ in m["stages"]), timings=m["timings"],
               refined=m["choice"].get("refined"), pilot_estimate=m["choice"].get("pilot_estimate"))
    nodes = g.n_theta * g.n_phi
    # applications weighted by each stage's nodes: the cost in periods of the final grid, without the load's noise
    row["fine_equivalents"] = sum(s_["applications"] * s_["grid"][0] * s_["grid"][1] / nodes for s_ in m["stages"])
    row["other_s"] = wall - sum(s_["wall_s"] for s_ in m["stages"])     # orbit search, side terms, gear, physics
    if p.eps == 0 and p.kappa_amp == 0:
        row["l1_exact"] = l1_distance(r.arrays["pdf"], exact_stationary_pdf(g.theta, g.phi, p), g.theta,
                                      g.phi)["joint"]
    if compare_dir is not None and (Path(compare_dir) / f"{_safe(name)}.npz").exists():
        old = np.load(Path(compare_dir) / f"{_safe(name)}.npz")
        og = Grid.from_dict(json.loads((Path(compare_dir) / f"{_safe(name)}.json").read_text())["grid"])
        row["old"] = json.loads((Path(compare_dir) / f"{_safe(name)}.json").read_text())["row"]
        row["same_grid"] = og == g
        row["l1_to_old"] = (l1_distance(r.arrays["pdf"], old["pdf"], g.theta, g.phi)["joint"] if og == g else
                            l1_distance(r.arrays["pdf"], prolong(old["pdf"], og, g), g.theta, g.phi)["joint"])
    if save_dir is not None:
        Path(save_dir).mkdir(parents=True, exist_ok=True)
        np.savez(Path(save_dir) / f"{_safe(name)}.npz", pdf=r.arrays["pdf"], pdf_mean=r.arrays["pdf_mean"])
        keep = {k: v for k, v in row.items() if k != "old"}
        (Path(save_dir) / f"{_safe(name)}.json").write_text(json.dumps(dict(grid=g.to_dict(), row=keep), indent=1,
                                                                      default=str))
    print(f"{name}: {json.dumps(row, default=str)}", file=sys.stderr, flush=True)
    return row


def _print_checked(row):
    print(f"\n{row['case']}: {row['status']}, {row['grid'][0]}x{row['grid'][1]}, dt {row['dt']:g}: wall "
          f"{row['wall_s']:.1f} s = {row['ratio_to_100_periods']:.2f} x 100 periods of stepping "
          f"({row['baseline_100_periods_s']:.2f} s); {row['applications']} applications in all, "
          f"{row['fine_equivalents']:.0f} periods of the final grid by nodes; {row['other_s']:.1f} s outside the solves")
    print("| stage | grid | applications | wall (s) | deflated | status |")
    print("|---|---|---|---|---|---|")
    for s_ in row["stages"]:
        print(f"| {s_['stage']} | {s_['grid'][0]}x{s_['grid'][1]} | {s_['applications']} | {s_['wall_s']:.1f} | "
              f"{s_['deflated']} | {s_['status']} |")
    pm = row["upper_pm"]
    print(f"P(theta > beta) {row['upper']:.5f} +- {pm if pm is None else f'{pm:.2g}'}, L1 estimate "
          f"{row['l1_estimate']}, resolution part {row['l1_resolution']}, box term {row['box']}"
          + (f", L1 to the exact PDF {row['l1_exact']:.4g}" if "l1_exact" in row else ""))
    if "old" in row:
        o = row["old"]
        print(f"against the saved run: {o['status']}, {o['grid'][0]}x{o['grid'][1]}, ratio "
              f"{o['ratio_to_100_periods']:.2f}, {o['applications']} applications, P(theta > beta) {o['upper']:.5f} "
              f"(diff {row['upper'] - o['upper']:.2g}), L1 estimate {o['l1_estimate']}; L1 new-old "
              f"{row['l1_to_old']:.3g} ({'same grid' if row['same_grid'] else 'old prolonged onto the new grid'})")


def run_case(name, grid_shape, dt, routes, twolevel_tol):
    p, g, dt = _case(name, grid_shape, dt)
    op = PIOperator(p, g, dt, "bspline", "exact")
    from taichi_gear.initial import default_init
    x = default_init(p).pdf(g)
    x = op.period(x)  # compile/warm the kernels outside the timing
    before, x = _stepping_seconds(op, x)
    print(f"{name}: {g.n_theta}x{g.n_phi}, dt {dt}: {BASELINE_PERIODS} periods of stepping {before:.2f} s",
          file=sys.stderr, flush=True)
    rows, sols = [], {}
    for route in routes:
        if route == "direct" and not direct_fits(g.n_theta * g.n_phi, op.K):
            print(f"{name}: direct: skipped ({op.K} x {g.n_theta * g.n_phi} unknowns > direct.MAX_UNKNOWNS = "
                  f"{DIRECT_MAX_UNKNOWNS}; scripts/direct_fill.py extrapolates its cost)", file=sys.stderr)
            continue
        if route.startswith("warm-") and getattr(p, route.split("-", 1)[1]) == 0:
            print(f"{name}: {route}: skipped ({route.split('-', 1)[1]} = 0 has no neighbour at half of it)",
                  file=sys.stderr)
            continue
        t = time.perf_counter()
        r = _solve_route(route, p, g, dt, op, twolevel_tol)
        wall = r.get("wall_only", time.perf_counter() - t)
        sols[route] = r["pdf"]
        rows.append(dict(case=name, route=route, applications=int(r["periods_applied"]), wall_s=wall,
                         ratio_to_100_periods_before=wall / before, residual=r["residual"], status=r["status"],
                         upper=region_masses(r["pdf"], g.theta, g.phi, p.beta)["upper"]))
        print(f"{name}: {route}: {rows[-1]}", file=sys.stderr, flush=True)
    after, x = _stepping_seconds(op, x)     # the machine's speed drifts: the baseline is the mean of both
    base = 0.5 * (before + after)
    for row in rows:
        row["ratio_to_100_periods"] = row["wall_s"] / base
    if p.eps == 0:
        ref, ref_name = exact_stationary_pdf(g.theta, g.phi, p), "exact eps=0 PDF"
    else:
        ref, ref_name = sols.get("arnoldi"), "Arnoldi fixed point"
        if ref is None and "twolevel" in sols:
            ref, ref_name = sols["twolevel"], "two-level fixed point"
    for row in rows:
        row["l1_ref"] = (l1_distance(sols[row["route"]], ref, g.theta, g.phi)["joint"] if ref is not None
                         else float("nan"))
        row["reference"] = ref_name
    return dict(case=name, grid=[g.n_theta, g.n_phi], dt=dt, baseline_100_periods_s=base,
                baseline_before_s=before, baseline_after_s=after, rows=rows)


def _stepping_seconds(op, x):
    """Wall seconds of BASELINE_PERIODS periods of stepping, and the PDF they end on. The state stays in Taichi
    memory between the periods (``PIOperator.periods``), as in ``run_pi``'s time stepping."""
    t = time.perf_counter()
    x = op.periods(x, BASELINE_PERIODS)
    return time.perf_counter() - t, x


def main(argv=None):
    global RUN_DIR, COARSE_DEFLATION
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="table1,eps0")
    ap.add_argument("--routes", default="arnoldi,twolevel")
    ap.add_argument("--grid", default="256x128", help="table1 grid (default 256x128)")
    ap.add_argument("--dt", type=float, default=0.25, help="table1 time step (default 0.25)")
    ap.add_argument("--twolevel-tol", type=float, default=None,
                    help="residual target of the two-level routes (default: stationary.DEFAULT_TOL, 1e-7)")
    ap.add_argument("--coarse-deflation", default=None, metavar="F,K",
                    help="route coarse-deflated: coarse grid factor and eigenvalues asked (default "
                         f"{COARSE_DEFLATION[0]:g},{COARSE_DEFLATION[1]})")
    ap.add_argument("--out", default=None, help="write the results as JSON here")
    ap.add_argument("--save-dir", default=None, help="checked cases: write each run's PDF and meta here")
    ap.add_argument("--compare-dir", default=None, help="checked cases: compare with the runs saved here")
    ap.add_argument("--warmup", action="store_true", help="checked cases: a small forced run first, so that no case "
                                                          "pays the kernels' compilation")
    ap.add_argument("--run-dir", default=None, help="case 'run': the parameters, grid and dt of this pi --stationary "
                                                     "output (e.g. the grid its box growth and refinement ended on)")
    a = ap.parse_args(argv)
    RUN_DIR = a.run_dir
    if a.coarse_deflation:
        f_, k_ = a.coarse_deflation.split(",")
        COARSE_DEFLATION = (float(f_), int(k_))
    backend.ensure()
    cases = a.cases.split(";") if ";" in a.cases or a.cases.startswith("checked") else a.cases.split(",")
    if a.warmup and any(c.startswith("checked") for c in cases):
        from taichi_gear.density.checked import run_stationary_checked
        run_stationary_checked(preset("fast-relax").replace(eps=1e-3), progress=None)
    checked = [run_checked(c, a.save_dir, a.compare_dir) for c in cases if c.startswith("checked")]
    for row in checked:
        _print_checked(row)
    res = [run_case(c, parse_grid(a.grid), a.dt, a.routes.split(","), a.twolevel_tol) for c in cases
           if not c.startswith("checked")]
    if not res:
        if a.out:
            Path(a.out).parent.mkdir(parents=True, exist_ok=True)
            Path(a.out).write_text(json.dumps(checked, indent=2, default=str))
        return checked
    print("| case | grid, dt | route | period-equivalents | wall (s) | wall / 100 periods of stepping | residual | "
          "P(theta > beta), phase 0 | L1 to reference |")
    print("|---|---|---|---|---|---|---|---|---|")
    for c in res:
        for r in c["rows"]:
            print(f"| {c['case']} | {c['grid'][0]}x{c['grid'][1]}, {c['dt']:g} | {r['route']} | {r['applications']} | "
                  f"{r['wall_s']:.1f} | {r['ratio_to_100_periods']:.1f} | {r['residual']:.1e} | {r['upper']:.4f} | "
                  f"{r['l1_ref']:.2e} ({r['reference']}) |")
        print(f"baseline {c['case']}: {BASELINE_PERIODS} periods of stepping {c['baseline_100_periods_s']:.2f} s "
              f"(mean of {c['baseline_before_s']:.2f} s before the routes and {c['baseline_after_s']:.2f} s after)")
    if a.out:
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        Path(a.out).write_text(json.dumps(res, indent=2))
    return res


if __name__ == "__main__":
    main()
