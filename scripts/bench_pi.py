"""Benchmark of the PI step (eqs. 12-18): ns per node update of the Taichi step against a plain numba step.

Computes, for each interpolation (bilinear, cubic B-spline) on a grid of Table 1 (λ = 1e-5, default box):
* the Taichi step (``PIOperator.advance``, with its bookkeeping) with the periodic cache (pre-images of all K
  phases computed once; its build time) and without it (the flow per node per step, backward and forward),
* a plain numba step of the same method (``numba_step``: one Thomas solve per grid line, weights from the stored
  pre-images, gather, Φ convolution and the row sums, ``prange`` over lines), on pre-images of the numpy twin
  (``reference.pi.preimages``) for ``NUMBA_PHASES`` phases taken in turn, so that it streams them from memory as the
  cached step streams its K phases; its result is checked against the Taichi step (the largest relative difference),
* optionally (``--numpy``) the vectorised numpy twin ``reference.pi.pi_step``,
in the same process and interleaved: ``--repeats`` rounds, each timing the Taichi cached step and then the numba
step for ``MIN_SECONDS``. It prints ns per node update of each as min..max over the rounds and the ratio
numba/Taichi of each round (min..max). Neither side's first (compiling) call is timed.

Run time: about 2 minutes on 2 cores with the defaults (256x128 and 512x512 at Δt 0.01, 3 rounds; most of it the
twin's pre-images and the cache build); ``--quick`` a few seconds (64x32, one short round; the test suite's smoke run).

``--threads N`` runs both sides on N threads (Taichi's ``cpu_max_num_threads`` through ``TI_CPU_MAX_NUM_THREADS``,
numba's ``set_num_threads``; default: all cores): on a machine shared with other jobs one thread per side gives the
ratio of the work per core, which the others' load leaves alone (with all cores both sides wait for the threads that
lose their core, numba's far more).

Needs numba (not a dependency of the package: ``pip install numba``).

    python scripts/bench_pi.py [--quick] [--grid 512x512] [--dt 0.01] [--repeats 3] [--numpy] [--arch cpu] [--threads N]
"""
from __future__ import annotations

import argparse
import os
import time

import numba as nb
import numpy as np

from taichi_gear import backend
from taichi_gear.density.pathint import PIOperator, thomas_pivots
from taichi_gear.grid import default_grid, parse_grid
from taichi_gear.initial import default_init
from taichi_gear.noise import noise_leak
from taichi_gear.params import preset
from taichi_gear.reference import pi as rpi

MIN_SECONDS = 1.0     # time each side for at least this long per round
NUMBA_PHASES = 10     # distinct pre-image sets the numba step cycles through (16 B per node each)


# ---- the plain numba step ---------------------------------------------------------------------------------------
@nb.njit(parallel=True, cache=True)
def _nb_prefilter(p, c, m_th, m_ph):
    """Zero-padded cubic B-spline coefficients: Thomas along Θ (a column per iteration), then along Φ (a row)."""
    nth, nph = p.shape
    for j in nb.prange(nph):
        c[0, j] = 6.0 * p[0, j] * m_th[0]
        for i in range(1, nth):
            c[i, j] = (6.0 * p[i, j] - c[i - 1, j]) * m_th[i]
        for i in range(nth - 2, -1, -1):
            c[i, j] -= m_th[i] * c[i + 1, j]
    for i in nb.prange(nth):
        c[i, 0] = 6.0 * c[i, 0] * m_ph[0]
        for j in range(1, nph):
            c[i, j] = (6.0 * c[i, j] - c[i, j - 1]) * m_ph[j]
        for j in range(nph - 2, -1, -1):
            c[i, j] -= m_ph[j] * c[i, j + 1]


@nb.njit(inline="always")
def _nb_weights(u, n, S, w):
    """Base index of the S-point stencil at fractional index u (weights into w); -1 << 30 outside the box."""
    if not (u >= -0.5 and u <= n - 0.5):
        return -(1 << 30)
    f = np.floor(u)
    t = u - f
    if S == 2:
        w[0] = 1.0 - t
        w[1] = t
        return int(f)
    s = 1.0 - t
    w[0] = s * s * s / 6.0
    w[1] = ((3.0 * t - 6.0) * t * t + 4.0) / 6.0
    w[2] = (((-3.0 * t + 3.0) * t + 3.0) * t + 1.0) / 6.0
    w[3] = t * t * t / 6.0
    return int(f) - 1


@nb.njit(parallel=True, cache=True)
def _nb_transport(src, q, ut, up, growth, S):
    nth, nph = q.shape
    for i in nb.prange(nth):
        wt = np.empty(S)
        wp = np.empty(S)
        for j in range(nph):
            bt = _nb_weights(ut[i, j], nth, S, wt)
            bp = _nb_weights(up[i, j], nph, S, wp)
            val = 0.0
            if bt != -(1 << 30) and bp != -(1 << 30):
                for a in range(S):
                    ia = bt + a
                    if 0 <= ia < nth:
                        row = 0.0
                        for b in range(S):
                            jb = bp + b
                            if 0 <= jb < nph:
                                row += wp[b] * src[ia, jb]
                        val += wt[a] * row
            q[i, j] = growth * val


@nb.njit(parallel=True, cache=True)
def _nb_convolve_stats(q, out, g, leak, p_old, flag, rows):
    nth, nph = q.shape
    K = (g.shape[0] - 1) // 2
    for i in nb.prange(nth):
        mass = 0.0
        out_t = 0.0
        out_n = 0.0
        mn = 1e300
        neg = 0.0
        for j in range(nph):
            s = 0.0
            for m in range(2 * K + 1):
                jj = j + K - m
                if 0 <= jj < nph:
                    s += g[m] * q[i, jj]
            out[i, j] = s
            mn = min(mn, s)
            if s < 0.0:
                neg -= s
            mass += s
            out_n += q[i, j] * leak[j]
            if flag[i, j]:
                out_t += p_old[i, j]
        rows[i, 0] = mass
        rows[i, 1] = out_t
        rows[i, 2] = out_n
        rows[i, 3] = mn
        rows[i, 4] = neg


class NumbaStep:
    """The plain numba PI step on ``NUMBA_PHASES`` pre-image sets of the numpy twin (step n uses set n mod that)."""

    def __init__(self, params, grid, dt, interp, weights, phases):
        K = round(1 / dt)
        self.interp, self.S, self.growth, self.g = interp, rpi.STENCIL_SIZE[interp], np.exp(params.delta * dt), weights
        self.leak = noise_leak(grid.n_phi, weights)
        self.m_th, self.m_ph = thomas_pivots(grid.n_theta), thomas_pivots(grid.n_phi)
        self.ks = [int(round(k)) for k in np.linspace(0, K - 1, min(phases, K))]
        self.u, self.flag = [], []
        for k in self.ks:
            th, ph = rpi.preimages(grid, params, k * dt, dt, "exact")
            self.u.append((rpi.index_coord(th, grid.theta_min, grid.dtheta),
                           rpi.index_coord(ph, grid.phi_min, grid.dphi)))
            self.flag.append(rpi.forward_outside(grid, params, k * dt, dt, "exact"))
        self.q, self.c = np.empty(grid.shape), np.empty(grid.shape)
        self.rows = np.empty((grid.n_theta, 5))

    def step(self, p, n):
        """Step with pre-image set n mod NUMBA_PHASES (its phase ``ks[n % len(ks)]``); returns p_new, row sums."""
        slot = n % len(self.ks)
        src = p
        if self.interp == "bspline":
            _nb_prefilter(p, self.c, self.m_th, self.m_ph)
            src = self.c
        _nb_transport(src, self.q, self.u[slot][0], self.u[slot][1], self.growth, self.S)
        out = np.empty_like(p)
        _nb_convolve_stats(self.q, out, self.g, self.leak, p, self.flag[slot], self.rows)
        return out, self.rows


# ---- timing -------------------------------------------------------------------------------------------------------
def _time_taichi(op, p0, min_s):
    op.load(p0)
    op.advance(0)                        # compile / warm up
    n, t0 = 0, time.perf_counter()
    while True:
        op.advance(n % op.K)
        n += 1
        el = time.perf_counter() - t0
        if el >= min_s:
            return el / n


def _time_numba(ns, p0, min_s):
    x, _ = ns.step(p0, 0)                # compile / warm up
    n, t0 = 0, time.perf_counter()
    while True:
        x, _ = ns.step(x, n)
        n += 1
        el = time.perf_counter() - t0
        if el >= min_s:
            return el / n


def _time_numpy(p, grid, p0, dt, g, interp, steps):
    t0 = time.perf_counter()
    x = p0
    for s in range(steps):
        x, _ = rpi.pi_step(x, grid, p, (s % round(1 / dt)) * dt, dt, g, interp, "exact")
    return (time.perf_counter() - t0) / steps


def _agreement(op, ns, p0):
    """Largest |numba − Taichi| / max |Taichi| of one step from p0 at the numba step's first phase."""
    k = ns.ks[0]
    got = op.step(p0, k)
    ref, _ = ns.step(p0, 0)
    return float(np.abs(ref - got).max() / np.abs(got).max())


def _threads():
    """The thread counts in force, as the header says them."""
    import taichi as ti
    return f"threads: Taichi {ti.lang.impl.current_cfg().cpu_max_num_threads}, numba {nb.get_num_threads()}"


def _span(values, scale=1.0, fmt="{:.1f}"):
    v = [x * scale for x in values]
    return f"{fmt.format(min(v))}..{fmt.format(max(v))}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny smoke run")
    ap.add_argument("--grid", action="append", default=None, help="NTHxNPHI (repeatable)")
    ap.add_argument("--dt", type=float, default=0.01)
    ap.add_argument("--repeats", type=int, default=None, help="interleaved rounds (default 3; --quick 1)")
    ap.add_argument("--numpy", action="store_true", help="also time the numpy twin (slow)")
    ap.add_argument("--arch", default=None)
    ap.add_argument("--threads", type=int, default=None, help="threads of each side (default: all cores)")
    a = ap.parse_args(argv)
    grids = [parse_grid(s) for s in (a.grid or (["64x32"] if a.quick else ["256x128", "512x512"]))]
    min_s = 0.05 if a.quick else MIN_SECONDS
    repeats = a.repeats or (1 if a.quick else 3)
    if a.threads:
        os.environ["TI_CPU_MAX_NUM_THREADS"] = str(a.threads)   # read by ti.init (a Taichi started before keeps its)
        nb.set_num_threads(a.threads)
    info = backend.init(a.arch or None)
    params = preset("table1")
    print(f"# PI step benchmark: arch {info['arch']}, f64, Table 1, dt {a.dt}, exact flow; {_threads()}; "
          f"{repeats} interleaved rounds, min..max")
    print(f"{'grid':>9} {'interp':>7} | {'cache ns/node':>13} | {'numba ns/node':>13} | {'numba/taichi':>12} | "
          f"{'no-cache ns/node':>16} | {'cache build s':>13} | {'max rel diff':>12}" + (" | numpy ns/node" if a.numpy else ""))
    rows = []
    for shape in grids:
        grid = default_grid(params, shape)
        p0 = default_init(params).pdf(grid)
        nodes = grid.n_theta * grid.n_phi
        for interp in ("linear", "bspline"):
            opc = PIOperator(params, grid, a.dt, interp, "exact", cache=True)
            ns = NumbaStep(params, grid, opc.dt, interp, opc.noise.weights, NUMBA_PHASES)
            diff = _agreement(opc, ns, p0)
            tc, tn = [], []
            for _ in range(repeats):
                tc.append(_time_taichi(opc, p0, min_s))
                tn.append(_time_numba(ns, p0, min_s))
            ratio = [n / c for n, c in zip(tn, tc)]
            opf = PIOperator(params, grid, a.dt, interp, "exact", cache=False)
            tf = _time_taichi(opf, p0, min_s)
            row = dict(grid=f"{shape[0]}x{shape[1]}", interp=interp, cache_s=min(tc), cache_s_all=tc, numba_s=min(tn),
                       numba_s_all=tn, ratio=ratio, fly_s=tf, build_s=opc.timings["cache_build_s"], nodes=nodes,
                       max_rel_diff=diff)
            line = (f"{row['grid']:>9} {interp:>7} | {_span(tc, 1e9 / nodes):>13} | {_span(tn, 1e9 / nodes):>13} | "
                    f"{_span(ratio, fmt='{:.2f}'):>12} | {1e9 * tf / nodes:16.1f} | {row['build_s']:13.2f} | {diff:12.1e}")
            if a.numpy:
                row["numpy_s"] = _time_numpy(params, grid, p0, opc.dt, opc.noise.weights, interp, 1 if a.quick else 3)
                line += f" | {1e9 * row['numpy_s'] / nodes:.0f}"
            rows.append(row)
            print(line, flush=True)
    print("# numba/taichi: per round, the numba step's time over the Taichi cached step's (> 1: Taichi faster); "
          "max rel diff: one step of each from the same PDF")
    return rows


if __name__ == "__main__":
    main()
