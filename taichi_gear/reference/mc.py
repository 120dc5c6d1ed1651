"""Plain-numpy twin of ``taichi_gear.kernels.rng`` and ``taichi_gear.kernels.mc`` (vectorised over paths).

The counter RNG is reproduced bit for bit (uint64 arithmetic with wraparound; see kernels/rng.py for
the construction), its two normal generators (``gen='icdf'``: AS241; ``'ziggurat'``: ``zig_from_bits``, the
same accept/reject decisions as the kernel) to a few ulp; the ensemble step uses the numpy flow maps of ``taichi_gear.reference.flow``.
The tabulated stepper's twin is ``reference.mc_tab``.
"""
from __future__ import annotations

import math

import numpy as np

from taichi_gear.model import backlash
from taichi_gear.numerics import (AS241_A, AS241_B, AS241_C, AS241_CONST1, AS241_CONST2, AS241_D, AS241_E, AS241_F,
                                  AS241_SPLIT1, AS241_SPLIT2, COUNTER_SALT, DRAW_INIT, DRAW_NOISE, DRAWS_PER_COUNTER,
                                  GOLDEN, MIX_M1, MIX_M2, SEED_SALT, ZIG_F, ZIG_LAYERS, ZIG_R, ZIG_RETRY, ZIG_X)
from taichi_gear.params import GearParams
from taichi_gear.reference import flow, rk4

__all__ = ["mix64", "path_key", "bits64", "uniform", "normal", "inv_normal_cdf", "init_paths", "step_em", "advance",
           "histogram", "SCHEMES"]

SCHEMES = {"exact": 0, "rk4": 1, "em": 2}   # same codes as kernels.flow / kernels.mc
_U = np.uint64


def _u64(x):
    return np.asarray(x, dtype=np.uint64)


def mix64(x):
    """SplitMix64 finaliser, elementwise on uint64 arrays (wraps mod 2^64)."""
    x = _u64(x)
    with np.errstate(over="ignore"):
        x = (x ^ (x >> _U(30))) * _U(MIX_M1)
        x = (x ^ (x >> _U(27))) * _U(MIX_M2)
    return x ^ (x >> _U(31))


def path_key(seed, path):
    """Per-path key: mix(mix(seed ^ SEED_SALT) + (path + 1)·GOLDEN); path may be an array."""
    with np.errstate(over="ignore"):
        return mix64(mix64(_u64(seed) ^ _U(SEED_SALT)) + (_u64(path) + _U(1)) * _U(GOLDEN))


def bits64(key, counter, draw):
    with np.errstate(over="ignore"):
        c = _u64(counter) * _U(DRAWS_PER_COUNTER) + _u64(draw) + _U(COUNTER_SALT)
        return mix64(_u64(key) ^ mix64(c))


def uniform(key, counter, draw):
    """Uniform in (0, 1): ((bits >> 12) + 1/2)·2^-52, bit-identical to the kernel."""
    return ((bits64(key, counter, draw) >> _U(12)).astype(np.float64) + 0.5) * (1.0 / 4503599627370496.0)


def _poly7(c, x):
    s = c[7]
    for k in range(6, -1, -1):
        s = s * x + c[k]
    return s


def inv_normal_cdf(p):
    """Φ⁻¹(p), AS241 PPND16 written as the kernel writes it (elementwise, both branches evaluated)."""
    p = np.asarray(p, dtype=np.float64)
    q = p - 0.5
    central = np.abs(q) <= AS241_SPLIT1
    r = AS241_CONST1 - q * q
    zc = q * _poly7(AS241_A, r) / _poly7(AS241_B, r)
    rt = np.where(q > 0.0, 1.0 - p, p)
    rt = np.sqrt(-np.log(np.where(central, 0.5, rt)))
    near = rt <= AS241_SPLIT2
    t1, t2 = rt - AS241_CONST2, rt - AS241_SPLIT2
    v = np.where(near, _poly7(AS241_C, t1) / _poly7(AS241_D, t1), _poly7(AS241_E, t2) / _poly7(AS241_F, t2))
    return np.where(central, zc, np.where(q < 0.0, -v, v))


def normal(key, counter, draw, gen="icdf"):
    """Standard normal of (key, counter, draw): Φ⁻¹(uniform(key, counter, draw)) (``normal='icdf'``) or the
    ziggurat of bits64(key, counter, draw) (``gen='ziggurat'``); agrees with the kernel to a few ulp."""
    if gen == "ziggurat":
        return zig_from_bits(bits64(key, counter, draw))
    return inv_normal_cdf(uniform(key, counter, draw))


_ZX = np.array(ZIG_X)
_ZF = np.array(ZIG_F)
_MASK = _U(ZIG_LAYERS - 1)
_INV_2_52 = 1.0 / 4503599627370496.0


def _word(b, j):
    with np.errstate(over="ignore"):
        return mix64(b + _u64(j) * _U(ZIG_RETRY))


def _unit(w):
    return ((w >> _U(12)).astype(np.float64) + 0.5) * _INV_2_52


def zig_from_bits(b):
    """Ziggurat normals from 64-bit words b (any shape), the kernel's ``rng.zig_from_bits`` step for step: the
    fast test vectorised, the rare wedge / tail / fresh tries on the shrinking set of undecided draws."""
    b = _u64(b)
    shape = b.shape
    b = b.ravel()
    i = (b & _MASK).astype(np.int64)
    x = (b >> _U(12)).astype(np.float64) * _INV_2_52 * _ZX[i]
    slow = np.nonzero(x >= _ZX[i + 1])[0]
    # undecided draws: index into b, layer, abscissa, next word j
    idx, li, xs, j = slow, i[slow], x[slow], np.ones(slow.size, np.uint64)
    while idx.size:
        done = np.zeros(idx.size, bool)
        tail = li == 0
        if tail.any():                                   # tail: repeat until accepted, per draw
            for m in np.nonzero(tail)[0]:
                bm, jm = b[idx[m]:idx[m] + 1], j[m]
                while True:
                    xt = -np.log(_unit(_word(bm, jm)))[0] / ZIG_R
                    y = -np.log(_unit(_word(bm, jm + _U(1))))[0]
                    jm += _U(2)
                    if 2.0 * y > xt * xt:
                        break
                xs[m], j[m], done[m] = ZIG_R + xt, jm, True
        w = ~tail
        fy = _ZF[li[w]] + ((_word(b[idx[w]], j[w]) >> _U(12)).astype(np.float64) * _INV_2_52) * (
            _ZF[li[w] + 1] - _ZF[li[w]])
        j[w] += _U(1)
        done[w] = fy < np.exp(-0.5 * xs[w] * xs[w])
        x[idx[done]] = xs[done]
        r = ~done                                        # rejected: a fresh layer and abscissa
        idx, li, xs, j = idx[r], li[r], xs[r], j[r]
        wd = _word(b[idx], j)
        j += _U(1)
        li = (wd & _MASK).astype(np.int64)
        xs = (wd >> _U(12)).astype(np.float64) * _INV_2_52 * _ZX[li]
        acc = xs < _ZX[li + 1]
        x[idx[acc]] = xs[acc]
        idx, li, xs, j = idx[~acc], li[~acc], xs[~acc], j[~acc]
    x = np.where((b & _U(ZIG_LAYERS)) != _U(0), -x, x)
    return x.reshape(shape)


def init_paths(n, seed, init, path0=0, gen="icdf"):
    """Initial states of paths path0 .. path0 + n − 1 from a GaussInit: (theta (n,), phi (n,)); ``gen`` the
    normal generator ('icdf' or 'ziggurat')."""
    key = path_key(seed, np.arange(path0, path0 + n, dtype=np.uint64))
    th = init.mt + init.st * normal(key, 0, DRAW_INIT, gen)
    ph = init.mp + init.sp * normal(key, 0, DRAW_INIT + 1, gen)
    return th, ph


def step_em(theta, phi, t, dt, p: GearParams):
    """Deterministic part of the Euler–Maruyama step, eq. (15): y + g(y, t)·Δt."""
    k = 2 * p.kappa * (1.0 + p.kappa_amp * math.cos(2 * math.pi * t + p.kappa_phase))   # 2κ(t), as kernels.mc
    g = 4 * math.pi * p.delta - p.delta * phi - k * backlash(theta, p.beta) + p.eps * math.cos(2 * math.pi * t)
    return theta + phi * dt, phi + g * dt


def _det_step(scheme, theta, phi, t, dt, p):
    if scheme == "em":
        return step_em(theta, phi, t, dt, p)
    f = {"exact": flow.flow_exact, "rk4": rk4.flow_rk4}[scheme]
    return f(theta, phi, t, dt, p)


def histogram(theta, phi, grid, lanes=1, lane_of=None, counts=None, outside=None):
    """Cell counts of the states on ``grid`` (same binning as the kernel).

    Returns counts (lanes, Nθ, NΦ) int64 and outside (lanes,) int64 (accumulated into the given arrays
    if passed). ``lane_of`` (n,) gives each state's lane (default 0).
    """
    n_th, n_ph = grid.shape
    if counts is None:
        counts = np.zeros((lanes, n_th, n_ph), np.int64)
    if outside is None:
        outside = np.zeros(lanes, np.int64)
    lane_of = np.zeros(len(theta), np.int64) if lane_of is None else np.asarray(lane_of, np.int64)
    a = (np.asarray(theta) - grid.theta_min) * (1.0 / grid.dtheta)
    b = (np.asarray(phi) - grid.phi_min) * (1.0 / grid.dphi)
    with np.errstate(invalid="ignore"):
        on = (a >= 0) & (a < n_th) & (b >= 0) & (b < n_ph)
    i = np.minimum(np.floor(a[on]).astype(np.int64), n_th - 1)
    j = np.minimum(np.floor(b[on]).astype(np.int64), n_ph - 1)
    np.add.at(counts, (lane_of[on], i, j), 1)
    np.add.at(outside, lane_of[~on], 1)
    return counts, outside


def advance(theta, phi, p: GearParams, *, seed, s0, nsteps, dt, scheme="exact", path0=0, n_total=None,
            grid=None, hist_from=0, hist_stride=0, counts=None, outside=None, gen="icdf"):
    """Twin of ``kernels.mc.advance``: ``nsteps`` steps of eq. (16) from step s0 for paths path0.. , the normals
    by ``gen`` ('icdf' or 'ziggurat').

    theta, phi : (n,) arrays (copies are returned, inputs untouched).
    The state after step s (k = s + 1) is histogrammed into ``counts`` (L, Nθ, NΦ) when
    ``hist_stride > 0``, ``k >= hist_from`` and ``(k − hist_from) % hist_stride == 0``.

    Returns (theta, phi, counts, outside).
    """
    theta = np.array(theta, dtype=np.float64)
    phi = np.array(phi, dtype=np.float64)
    n = len(theta)
    n_total = n if n_total is None else n_total
    gidx = np.arange(path0, path0 + n, dtype=np.int64)
    key = path_key(seed, gidx.astype(np.uint64))
    lanes = 1 if counts is None else counts.shape[0]
    lane_of = gidx * lanes // n_total
    sq = p.lam * math.sqrt(dt)
    for k in range(nsteps):
        s = s0 + k
        theta, phi = _det_step(scheme, theta, phi, s * dt, dt, p)
        phi = phi + sq * normal(key, s, DRAW_NOISE, gen)
        s1 = s + 1
        if hist_stride > 0 and s1 >= hist_from and (s1 - hist_from) % hist_stride == 0:
            counts, outside = histogram(theta, phi, grid, lanes, lane_of, counts, outside)
    return theta, phi, counts, outside
