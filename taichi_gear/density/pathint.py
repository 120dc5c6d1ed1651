"""Path integration (PI) of the gear SDE (11): the one-step operator, its periodic cache, and runs.

One PI step from phase t to t + Δt (eqs. 12-18 of the paper): y = F(y') + (0, ξ), ξ ~ N(0, λ²Δt),
F the deterministic flow map over Δt (``kernels.flow``: exact piecewise-linear, or RK4 with switch
location, Sect. 5.2). With det ∂F/∂y' = exp(−δΔt),

    q(y)        = exp(δΔt) · p_old(F⁻¹(y))            (backward flow of each grid node, eq. 12 with 17)
    p_new(Θ, Φ) = Σ_k g_k q(Θ, Φ − k hΦ)               (the Gaussian of eq. 18 as a convolution in Φ)

* Interpolation of p_old at the pre-images: bilinear ('linear') or prefiltered cubic B-spline
  ('bspline', the default: measured 10-100× smaller error at the paper's parameters, see
  ``scripts/accuracy_eps0.py``). Zero padding outside the grid box; a pre-image outside the box gives 0.
  The operator is linear (B-splines give small negative values; they are reported, and clipped only
  on request, ``clip_negative=True``).
* Noise weights ``noise_weights``: a Gaussian shape on the Φ nodes whose width is solved so that the
  discrete variance is exactly λ²Δt. The physical kernel λ√Δt is far below one cell (0.002-0.06 cells):
  cell-integrated Gaussian weights are then the identity to machine precision and the noise would be
  lost entirely (``cell_integrated_weights`` shows it); with the exact-variance weights the step adds
  exactly the diffusion λ²Δt ∂²/∂Φ²/2 (for a sub-cell kernel they are the 3-point [a, 1 − 2a, a],
  a = λ²Δt/(2hΦ²)).
* Periodic cache: with Δt = 1/K the pre-images of the K phases repeat every period; they (as fractional
  node indices, from which the kernels compute the stencil weights on the fly) and the "forward image
  leaves the grid" flags are computed once, when they fit under ``CACHE_LIMIT_BYTES``.

``PIOperator`` is the reusable operator (``step(p, k)``, ``period(p)``, ``linear_operator()``) for a
stationary solver; ``run_pi`` evolves an initial PDF with bookkeeping, snapshots, period mean (Sect. 6.2),
checkpoints and resume (``runs.save_checkpoint``/``load_checkpoint``), and saves through ``io.save_result``.
Its options are the value objects of ``density.options`` (``Scheme``, ``SaveOptions``, ``CheckpointOptions``)
or, equally, their keyword form.
"""
from __future__ import annotations

import json
import math
import os
import sys
import time
import warnings

import numpy as np

from taichi_gear import backend, io
from taichi_gear.backend import available_memory
from taichi_gear.density import diagnostics as diag_mod
from taichi_gear.density.options import (DEFAULT_FLOW, DEFAULT_INTERP, FLOWS, CheckpointOptions,  # noqa: F401
                                         SaveOptions, Scheme, pi_options)
from taichi_gear.grid import Grid
from taichi_gear.initial import GaussInit, default_init
from taichi_gear.metrics import gear_metrics
from taichi_gear.noise import NOISE_SIGMAS, NoiseKernel, cell_integrated_weights, noise_leak, noise_weights  # noqa: F401
from taichi_gear.numerics import INTERPS, INVALID, STENCIL_SIZE
from taichi_gear.params import GearParams, ParamError
from taichi_gear.progress import period_progress
from taichi_gear.runs import (PROGRESS_SECONDS, Progress, gear_phase_steps, load_checkpoint,  # noqa: F401
                              save_checkpoint, steps_per_period, true_or_false, whole_number)

__all__ = ["PIOperator", "PIResult", "run_pi", "noise_weights", "NoiseKernel", "cell_integrated_weights",
           "steps_per_period", "cache_bytes", "INTERPS", "FLOWS", "DEFAULT_INTERP", "DEFAULT_FLOW",
           "CACHE_LIMIT_BYTES", "NOISE_SIGMAS", "CHECKPOINT_NAME", "Scheme", "SaveOptions", "CheckpointOptions"]

# ---- tuning constants -----------------------------------------------------------------------
CACHE_LIMIT_BYTES = int(os.environ.get("TAICHI_GEAR_PI_CACHE_LIMIT", 4 * 2**30))  # periodic cache limit
CHECKPOINT_NAME = "checkpoint.npz"
CPU_ARCHES = ("x64", "arm64")   # Taichi arches that get the row-per-thread kernels
STEP_FIELDS = ("mass", "out_transport", "out_noise", "min_value", "neg_mass", "clip_added", "renorm_factor")


FIELD_ARRAYS = 24        # f64 node arrays of an operator and its driver (PDFs, prefilter, images, stats, host copies)
MEMORY_FRACTION = 0.8    # of the available memory a PI run may plan on


def check_memory(grid: Grid, cache: int = 0) -> None:
    """Refuse (``ParamError``, before any Taichi allocation) a grid whose PI arrays would not fit in memory: the
    figure, what it is made of and the memory available (``backend.available_memory``) are in the message."""
    need = FIELD_ARRAYS * 8 * grid.n_theta * grid.n_phi + int(cache)
    try:
        avail = available_memory()
    except (ValueError, OSError, AttributeError):
        return
    if need > MEMORY_FRACTION * avail:
        raise ParamError(f"`grid` {grid.n_theta}x{grid.n_phi} needs about {need / 2**30:.1f} GiB "
                         f"({FIELD_ARRAYS} arrays of 8 B per node" + (f" + the periodic cache {cache / 2**30:.1f} GiB"
                                                                     if cache else "")
                         + f"); allowed: at most {MEMORY_FRACTION:.0%} of the {avail / 2**30:.1f} GiB available")


def cache_bytes(n_nodes: int, K: int, interp: str) -> int:
    """Memory of the periodic cache: per phase and node the pre-image (2 f64 fractional indices) and 1 int8 flag,
    for either interpolation (``interp`` is kept for the callers: the weights are not stored)."""
    if interp not in INTERPS:
        raise ParamError(f"interp {interp!r}; allowed: {', '.join(INTERPS)}")
    return int(K) * int(n_nodes) * (2 * 8 + 1)


def thomas_pivots(n):
    m = np.empty(n)
    m[0] = 0.25
    for i in range(1, n):
        m[i] = 1.0 / (4.0 - m[i - 1])
    return m


# ---- the operator ---------------------------------------------------------------------------------
class PIOperator:
    """The PI step operator of eqs. (12)-(18) on a grid, for Δt = 1/K (Taichi kernels, f64).

    Parameters
    ----------
    params : GearParams
    grid : Grid
    dt : float
        Step Δt = 1/K (ParamError otherwise).
    interp : {'bspline', 'linear'}
    flow : {'exact', 'rk4'}
    cache : {'auto', True, False}
        Periodic cache of the pre-images of all K phases: 'auto' uses it when ``cache_bytes`` is at most
        ``cache_limit``; True always, False never (the flow is then computed in every step).
    cache_limit : int
        Bytes; default ``CACHE_LIMIT_BYTES`` (environment ``TAICHI_GEAR_PI_CACHE_LIMIT``).
    clip_negative : bool
        Zero negative values after each step (makes the operator nonlinear; reported per step).
    arch : str or None
        Taichi arch for ``backend.ensure`` (None: keep the current one / default).

    Notes
    -----
    The state lives in Taichi ndarrays between steps; ``step``/``period``/``periods``/``transport``/
    ``back_period`` take and return numpy arrays (one copy each way, ``periods(p, n)`` one for all n periods),
    ``load``/``advance``/``state`` are the copy-free path that ``run_pi`` uses. Step k (0 <= k < K) maps
    phase k·Δt to (k + 1)·Δt. After every step (unless ``advance(k, stats=False)``)
    ``last_stats`` holds the bookkeeping: mass, out_transport (mass of nodes whose forward image
    leaves the box), out_noise (mass carried over the Φ edges by the noise), min_value, neg_mass
    (−Σ min(p, 0) hθhΦ), clip_added.
    """

    def __init__(self, params: GearParams, grid: Grid, dt: float, interp: str = DEFAULT_INTERP,
                 flow: str = DEFAULT_FLOW, *, cache="auto", cache_limit: int | None = None,
                 clip_negative: bool = False, arch: str | None = None):
        if not isinstance(params, GearParams):
            raise ParamError("params must be a GearParams")
        if not isinstance(grid, Grid):
            raise ParamError("grid must be a Grid")
        Scheme(interp=interp, flow=flow, cache=cache, clip_negative=bool(clip_negative))   # checks the choices
        self.params, self.grid, self.interp, self.flow = params, grid, interp, flow
        self.K = steps_per_period(dt)
        self.dt = 1.0 / self.K
        self.clip_negative = bool(clip_negative)
        self.S = STENCIL_SIZE[interp]
        self.cache_limit = CACHE_LIMIT_BYTES if cache_limit is None else int(cache_limit)
        self.cache_bytes = cache_bytes(grid.n_theta * grid.n_phi, self.K, interp)
        self.use_cache = bool(cache is True or (cache == "auto" and self.cache_bytes <= self.cache_limit))
        check_memory(grid, self.cache_bytes if self.use_cache else 0)
        self.noise = noise_weights(params.lam**2 * self.dt, grid.dphi)
        self.growth = math.exp(params.delta * self.dt)
        self.last_stats: dict = {}
        self.timings = dict(cache_build_s=0.0)

        self.backend_info = backend.ensure(arch)
        # a thread per Θ row and the one-pass step on the CPU; a thread per node on a GPU (see kernels.pi)
        self.fused_rows = self.backend_info.get("arch") in CPU_ARCHES
        import taichi as ti  # lazy: Taichi (~0.4 s)

        from taichi_gear.kernels import flow as kflow  # lazy: kernels/ imports Taichi (~0.4 s)
        from taichi_gear.kernels import pi as kpi
        self._ti, self._k = ti, kpi
        self._scheme = {"exact": kflow.SCHEME_EXACT, "rk4": kflow.SCHEME_RK4}[flow]
        nth, nph = grid.shape
        f64, i8 = ti.f64, ti.i8
        self._cur = ti.ndarray(f64, (nth, nph))
        self._nxt = ti.ndarray(f64, (nth, nph))
        self._q = ti.ndarray(f64, (nth, nph))
        self._old = ti.ndarray(f64, (nth, nph))
        self._coef = ti.ndarray(f64, (nth, nph)) if interp == "bspline" else None
        self._rows = np.zeros((nth, kpi.NSTAT))     # written in place by the kernels on the CPU (a copy on a GPU)
        g = self.noise.weights
        self._g = ti.ndarray(f64, (len(g),))
        self._g.from_numpy(np.ascontiguousarray(g))
        self._leak = ti.ndarray(f64, (nph,))
        self._leak.from_numpy(noise_leak(nph, g))
        if interp == "bspline":
            self._m_th = ti.ndarray(f64, (nth,))
            self._m_th.from_numpy(thomas_pivots(nth))
            self._m_ph = ti.ndarray(f64, (nph,))
            self._m_ph.from_numpy(thomas_pivots(nph))
        aux = np.concatenate([g, noise_leak(nph, g)])    # step_rows' small arrays in one argument
        self._aux = ti.ndarray(f64, aux.shape)
        self._aux.from_numpy(aux)
        nk = self.K if self.use_cache else 1
        self._flag = ti.ndarray(i8, (nk, nth, nph))
        self._ut = ti.ndarray(f64, (nk, nth, nph))
        self._up = ti.ndarray(f64, (nk, nth, nph))
        self._fw_th = ti.ndarray(f64, (nth, nph))
        self._fw_ph = ti.ndarray(f64, (nth, nph))
        if self.use_cache:
            t = time.perf_counter()
            for k in range(self.K):
                self._flow_nodes(k, k)
            ti.sync()
            self.timings["cache_build_s"] = time.perf_counter() - t

    # -- helpers ---------------------------------------------------------------------------
    def _gridargs(self):
        g = self.grid
        return (float(g.theta_min), float(g.dtheta), float(g.phi_min), float(g.dphi))

    def _pargs(self):
        p = self.params
        return p.kernel_args

    def _flow_nodes(self, k, slot, store_fw=0):
        """Pre-images of step k into _ut/_up[slot], out-of-box flags into _flag[slot]."""
        self._k.flow_nodes(slot, self._scheme, k * self.dt, self.dt, *self._gridargs(), *self._pargs(),
                           self._ut, self._up, self._flag, self._fw_th, self._fw_ph, int(store_fw))

    def _check_pdf(self, p):
        p = np.ascontiguousarray(p, dtype=np.float64)
        if p.shape != self.grid.shape:
            raise ParamError(f"PDF of shape {p.shape}; the grid needs {self.grid.shape}")
        return p

    def _check_k(self, k):
        if int(k) != k or not 0 <= k < self.K:
            raise ParamError(f"step index k = {k}; allowed: integer 0 <= k < K = {self.K}")
        return int(k)

    @property
    def shape(self):
        return self.grid.shape

    def describe(self) -> dict:
        """Metadata of the operator (for result meta)."""
        return dict(dt=self.dt, steps_per_period=self.K, interp=self.interp, flow=self.flow,
                    cache_used=self.use_cache, cache_bytes=self.cache_bytes, cache_limit=self.cache_limit,
                    cache_build_s=self.timings["cache_build_s"], clip_negative=self.clip_negative,
                    noise_half_width=self.noise.half_width, noise_width_cells=self.noise.width,
                    noise_weights=self.noise.weights.tolist(), growth=self.growth)

    # -- copy-free path ----------------------------------------------------------------------
    def load(self, p):
        """Set the internal state to the PDF p (Nθ, NΦ)."""
        self._cur.from_numpy(self._check_pdf(p))

    def state(self) -> np.ndarray:
        """The internal state as a new numpy array (Nθ, NΦ)."""
        return self._cur.to_numpy()

    def scale_state(self, f: float):
        self._k.scale(self._cur, float(f))

    def _source(self, src_nd, k):
        """The interpolated array (node values or their B-spline coefficients) and the pre-image slot of step k
        (computing the pre-images into slot 0 without the cache)."""
        src = src_nd
        if self.interp == "bspline":
            self._k.bspline_prefilter(src_nd, self._coef, self._m_th, self._m_ph)
            src = self._coef
        if self.use_cache:
            return src, k
        self._flow_nodes(k, 0)
        return src, 0

    def _transport(self, src_nd, k, growth=None):
        growth = self.growth if growth is None else float(growth)
        src, slot = self._source(src_nd, k)
        self._k.transport_cached(src, self._q, self._ut, self._up, slot, growth, self.S, self.fused_rows)

    def advance(self, k: int, stats: bool = True) -> dict:
        """Apply step k to the internal state (phase k·Δt → (k + 1)·Δt); returns the bookkeeping.

        stats=False leaves the bookkeeping out (mass, leaks, negative mass: the per-row sums of the step kernel and
        their totals, about a tenth of a step at Table 1's default grid) where nothing reads it, e.g. the stationary
        solver's periods; ``last_stats`` is then empty. With ``clip_negative`` the bookkeeping also clips, so it
        always runs.
        """
        k = self._check_k(k)
        kpi = self._k
        book = bool(stats or self.clip_negative)
        if self.fused_rows:
            src, slot = self._source(self._cur, k)
            kpi.step_rows(self._cur, src, self._q, self._nxt, self._ut, self._up, self._flag, self._aux, self._rows,
                          slot, self.noise.half_width, self.growth, int(self.clip_negative), book, self.S)
        else:
            self._transport(self._cur, k)
            kpi.convolve_phi(self._q, self._nxt, self._g, False)
            if book:
                kpi.row_stats(self._nxt, self._q, self._cur, self._flag, k if self.use_cache else 0, self._leak,
                              self._rows, int(self.clip_negative))
        if not book:
            self.last_stats = {}
            self._cur, self._nxt = self._nxt, self._cur
            return self.last_stats
        r = self._rows
        a = self.grid.cell_area
        neg = float(r[:, 4].sum() * a)
        self.last_stats = dict(mass=float(r[:, 0].sum() * a), out_transport=float(r[:, 1].sum() * a),
                               out_noise=float(r[:, 2].sum() * a), min_value=float(r[:, 3].min()),
                               neg_mass=neg, clip_added=neg if self.clip_negative else 0.0)
        self._cur, self._nxt = self._nxt, self._cur
        return self.last_stats

    # -- numpy in / numpy out ------------------------------------------------------------------
    def step(self, p, k: int = 0) -> np.ndarray:
        """One step k of the period applied to the PDF p (Nθ, NΦ); a new array (Nθ, NΦ)."""
        self.load(p)
        self.advance(k)
        return self.state()

    def period(self, p) -> np.ndarray:
        """All K steps of one period (phase 0 → 1) applied to p; a new array."""
        return self.periods(p, 1)

    def periods(self, p, n: int, stats: bool = True) -> np.ndarray:
        """n periods applied to p, P^n p, with the state kept in Taichi memory between them; a new array.
        stats=False: without the per-step bookkeeping (``advance``)."""
        self.load(p)
        for _ in range(int(n)):
            for k in range(self.K):
                self.advance(k, stats)
        return self.state()

    def back_period(self, f) -> np.ndarray:
        """f∘Φ⁻¹: a function of the state (not a density) carried one period by the deterministic flow.

        The K transports of the period (``transport``) without their growth exp(δΔt) and without the copies
        between them; f is read at the pre-images by the operator's interpolation (zero outside the box)."""
        self._old.from_numpy(self._check_pdf(f))
        for k in range(self.K):
            self._transport(self._old, k, growth=1.0)
            self._old, self._q = self._q, self._old
        return self._old.to_numpy()

    def transport(self, p, k: int = 0) -> np.ndarray:
        """The deterministic part of step k only, q = exp(δΔt) p(F⁻¹(y)), no noise; a new array."""
        k = self._check_k(k)
        self._old.from_numpy(self._check_pdf(p))
        self._transport(self._old, k)
        return self._q.to_numpy()

    def stencil(self, k: int = 0):
        """Stencil of step k as numpy arrays: base_t, base_p (Nθ, NΦ) int32, wt, wp (Nθ, NΦ, S), outflag (Nθ, NΦ)."""
        k = self._check_k(k)
        ti, kpi = self._ti, self._k
        nth, nph = self.grid.shape
        bt, bp = ti.ndarray(ti.i32, (1, nth, nph)), ti.ndarray(ti.i32, (1, nth, nph))
        wt, wp = ti.ndarray(ti.f64, (1, nth, nph, self.S)), ti.ndarray(ti.f64, (1, nth, nph, self.S))
        slot = k if self.use_cache else 0
        if not self.use_cache:
            self._flow_nodes(k, 0)
        kpi.build_stencil(slot, self._ut, self._up, bt, bp, wt, wp, self.S)
        return tuple(a.to_numpy()[0] for a in (bt, bp, wt, wp)) + (self._flag.to_numpy()[slot],)

    def forward_images(self, k: int = 0):
        """Forward images F(y) of all nodes over step k (phase k·Δt → (k + 1)·Δt): (Θ, Φ), each (Nθ, NΦ)."""
        k = self._check_k(k)
        self._flow_nodes(k, 0 if not self.use_cache else k, store_fw=1)
        return self._fw_th.to_numpy(), self._fw_ph.to_numpy()

    def sparse_factors(self, k: int = 0):
        """Step k as sparse matrices on flattened PDFs (row-major, index i·NΦ + j): step = A · B⁻¹.

        A = exp(δΔt) · G · W (G the Φ convolution, W the interpolation weights of the pre-images; CSR),
        B the B-spline interpolation matrix tridiag(1, 4, 1)/6 ⊗ tridiag(1, 4, 1)/6 (bspline) or the
        identity (linear), CSC. For shift-invert: (step − σI)⁻¹ = B (A − σB)⁻¹. Built from the same
        stencils as the kernels (``stencil``).
        """
        import scipy.sparse as sps  # lazy: scipy.sparse, on this solver's path only
        if self.clip_negative:
            raise ParamError("clip_negative=True makes the operator nonlinear; no sparse_factors")
        bt, bp, wt, wp, _ = self.stencil(k)
        nth, nph = self.grid.shape
        N = nth * nph
        node = np.arange(N).reshape(nth, nph)
        rows, cols, vals = [], [], []
        for a in range(self.S):
            for b in range(self.S):
                ia, jb = bt + a, bp + b
                ok = (bt != INVALID) & (bp != INVALID) & (ia >= 0) & (ia < nth) & (jb >= 0) & (jb < nph)
                rows.append(node[ok])
                cols.append((ia * nph + jb)[ok])
                vals.append((wt[..., a] * wp[..., b])[ok])
        W = sps.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(N, N))
        g = self.noise.weights
        Kh = self.noise.half_width
        G1 = sps.diags([np.full(nph - abs(m), g[m + Kh]) for m in range(-Kh, Kh + 1)], list(range(-Kh, Kh + 1)),
                       shape=(nph, nph))
        G = sps.kron(sps.identity(nth), G1, format="csr")
        A = (self.growth * (G @ W)).tocsr()
        if self.interp == "bspline":
            def tri(n):
                return sps.diags([np.full(n - 1, 1 / 6), np.full(n, 4 / 6), np.full(n - 1, 1 / 6)], [-1, 0, 1])
            B = sps.kron(tri(nth), tri(nph), format="csc")
        else:
            B = sps.identity(N, format="csc")
        return A, B

    def linear_operator(self, what: str = "step", k: int = 0):
        """scipy LinearOperator on flattened PDFs: one step k ('step') or one period ('period').

        For ε = 0 every step is the same operator; its dominant eigenvector is the stationary PDF.
        """
        from scipy.sparse.linalg import LinearOperator  # lazy: scipy.sparse, on this solver's path only
        if self.clip_negative:
            raise ParamError("clip_negative=True makes the operator nonlinear; no linear_operator")
        if what not in ("step", "period"):
            raise ParamError(f"what={what!r}; allowed: step, period")
        k = self._check_k(k)
        n = self.grid.n_theta * self.grid.n_phi
        shape = self.grid.shape

        def mv(x):
            x = np.asarray(x).reshape(shape)
            if np.iscomplexobj(x):
                return (mv(x.real) + 1j * mv(x.imag)).ravel()
            y = self.step(x, k) if what == "step" else self.period(x)
            return y.ravel()
        return LinearOperator((n, n), matvec=mv, dtype=np.float64)


# ---- runs --------------------------------------------------------------------------------------
PIResult = io.RunResult  # the shared result type (status, message, arrays, meta, out_dir)


def _settings(params, grid, K, scheme: Scheme, init_spec, renormalise, save: SaveOptions) -> dict:
    """What must agree between a checkpoint and the run that resumes it (``runs.fingerprint``)."""
    return dict(params=params.to_dict(), grid=grid.to_dict(), steps_per_period=K, interp=scheme.interp,
                flow=scheme.flow, init=init_spec, renormalise=bool(renormalise), clip_negative=scheme.clip_negative,
                snapshots_per_period=save.snapshots_per_period, snapshot_every=save.snapshot_every)


def _snapshot_steps(K, snaps):
    """Step indices (1..K) within a period after which a snapshot is taken."""
    if snaps <= 0:
        return set()
    return {int(round(j * K / snaps)) for j in range(1, snaps + 1)}


def _marginals(pdf, grid):
    return pdf.sum(axis=1) * grid.dphi, pdf.sum(axis=0) * grid.dtheta


def _gear_of_run(params, grid, pdfs, times, pdf, N, K) -> dict:
    """``analysis.gear_metrics`` of a time-stepping run: over its last period, from the PDFs at the phases
    ``runs.gear_phase_steps(K)`` collected while stepping; at the final time alone when they are missing (a run
    resumed from the checkpoint at its end). ``window`` [t0, t1], ``phases``, ``times`` and ``rule`` say which."""
    dt = 1.0 / K
    if len(pdfs) == len(gear_phase_steps(K)):
        g = gear_metrics(np.stack(pdfs), times, grid.theta, grid.phi, params)
        g.update(window=[(N - K) * dt, N * dt], phases=len(pdfs), times=list(times),
                 rule="last forcing period: period means over the PDFs at equally spaced phases (runs.gear_phase_steps)")
    else:
        g = gear_metrics(pdf[None], [N * dt], grid.theta, grid.phi, params)
        g.update(window=[N * dt, N * dt], phases=1, times=[N * dt],
                 rule="final time only: the phases of the last period were not stepped in this run (resumed at its end)")
    return g


def run_pi(params: GearParams, grid: Grid, *, dt: float, periods: int, init=None, scheme: Scheme | None = None,
           save: SaveOptions | None = None, checkpoint: CheckpointOptions | None = None, renormalise: bool = False,
           progress: bool | str = True, arch: str | None = None, **options) -> PIResult:
    """Evolve an initial PDF by ``periods`` forcing periods of PI steps (eqs. 12-18).

    Parameters
    ----------
    params, grid : GearParams, Grid
    dt : float
        Δt = 1/K.
    periods : int >= 1
        Total number of periods (also when resuming: the run continues up to this total).
    init : GaussInit, (Nθ, NΦ) array or None
        Initial PDF; None is the Fig. 6 start (``initial.default_init``).
    scheme : Scheme or None
        How a step is computed: interp, flow, cache, clip_negative (default ``Scheme()``: bspline, exact, 'auto',
        no clipping). Clipping zeroes negative values after every step and records the mass added per step.
    save : SaveOptions or None
        What is kept and written: out_dir (``result.npz``/``meta.json`` through ``io.save_result``, and the
        checkpoints), snapshots_per_period S (0 <= S <= K: snapshots S times per period and at t = 0),
        snapshot_every (only in every this-many-th period), diagnostics (the numerical diffusion of the
        interpolation at the start and at the end, ``diagnostics.numerical_diffusion``; a warning when it is not
        small against the noise). Default ``SaveOptions()``: nothing written, 2 snapshots per period.
    checkpoint : CheckpointOptions or None
        every: write ``out_dir/checkpoint.npz`` every this many periods (and at the end); resume: continue from
        it (same run settings; bitwise the same result as an uninterrupted run; without a checkpoint the run
        starts at t = 0 and says so). Both need out_dir. Default: no checkpoints.
    renormalise : bool
        Rescale the PDF after every step to the initial on-grid mass; the factor is recorded per step.
    progress : bool or {'bar', 'lines', 'none', 'auto'}
        Progress on stderr (``taichi_gear.progress``): a line every ``PROGRESS_SECONDS``, a tqdm bar, or nothing;
        True is 'auto' (a bar on a terminal, else lines), False 'none'.
    arch : str or None
        Taichi arch for ``backend.ensure``.
    **options
        The keyword form of the three objects: interp, flow, cache, clip_negative; out_dir, snapshots_per_period,
        snapshot_every, diagnostics; checkpoint_every, resume (``options.pi_options``).

    Returns
    -------
    PIResult
        arrays: theta (Nθ,), phi (NΦ,), pdf (Nθ, NΦ) final, pdf_mean (mean over the K steps of the last
        period), mass and the other per-step bookkeeping (N,) with N = periods·K (``STEP_FIELDS``),
        step_times (N,), snapshots (S', Nθ, NΦ), snapshot_times (S',), marg_theta, marg_phi (final),
        marg_theta_mean, marg_phi_mean, snap_marg_theta (S', Nθ), snap_marg_phi (S', NΦ).
        meta["gear"]: ``analysis.gear_metrics`` over the last period (``_gear_of_run``: the PDFs at the
        ``runs.gear_phase_steps`` phases, collected while stepping and not saved; ``window``, ``phases``, ``times``).
    """
    run = _PIRun(params, grid, dt=dt, periods=periods, init=init, scheme=scheme, save=save, checkpoint=checkpoint,
                 renormalise=renormalise, **options)       # every check before any kernel runs
    run.allocate(arch)
    N = run.N
    prog = period_progress("pi", N, run.K, mode=progress, start=run.n0)
    t_start = time.perf_counter()
    for n in range(run.n0, N):
        run.advance(n)
        run.collect(n)
        run.checkpoint(n, t_start)
        prog.update(n + 1, f"mass {run.rec['mass'][n] if not run.renormalise else run.mass0:.6f}")
    prog.update(N, f"mass {run.rec['mass'][N - 1] if N else run.mass0:.6f}", force=True)
    arrays, meta, warn_msgs = run.assemble(time.perf_counter() - t_start)
    for m in warn_msgs:
        warnings.warn(m, RuntimeWarning, stacklevel=2)
    status = "warning" if warn_msgs else "ok"
    if run.out is not None:
        io.save_result(run.out, arrays, meta)
    return PIResult(status=status, message=run.message(warn_msgs), arrays=arrays, meta=meta,
                    out_dir=str(run.out) if run.out is not None else None)


def _pi_start(params, grid, init):
    """(p0, spec) of ``run_pi``'s ``init``: a GaussInit (checked on the grid), an array or None (Fig. 6 start)."""
    if init is None:
        init = default_init(params)
    if isinstance(init, GaussInit):
        init.check_on(grid)
        return init.pdf(grid), init.spec
    p0 = np.ascontiguousarray(init, dtype=np.float64)
    if p0.shape != grid.shape or not np.all(np.isfinite(p0)):
        raise ParamError(f"`init` array of shape {p0.shape}; the grid needs {grid.shape}, finite values")
    return p0, "array"


class _PIRun:
    """The state of one ``run_pi``: the checked settings, the operator, the per-step records (``STEP_FIELDS``),
    the snapshots, the sum of the last period's PDFs and its PDFs at the gear phases. One step is ``advance``,
    ``collect`` and ``checkpoint``; ``assemble`` makes the arrays and the metadata."""

    def __init__(self, params, grid, *, dt, periods, init, scheme, save, checkpoint, renormalise, **options):
        self.scheme, self.save_opts, self.ck_opts = pi_options(scheme, save, checkpoint, **options)
        self.K = steps_per_period(dt)
        self.dt = 1.0 / self.K
        self.periods = whole_number("periods", periods, 1)
        self.save_opts.check_steps(self.K)
        self.ck_opts.check_out_dir(self.save_opts.out_dir)
        self.renormalise = true_or_false("renormalise", renormalise)
        self.params, self.grid = params, grid
        self.p0, self.init_spec = _pi_start(params, grid, init)
        self.out = self.save_opts.out_dir
        self.settings = _settings(params, grid, self.K, self.scheme, self.init_spec, self.renormalise, self.save_opts)
        self.ck, self.notes = self._find_checkpoint()

    def _find_checkpoint(self):
        """(checkpoint or None, notes): the checkpoint to resume from, checked against the settings and ``periods``."""
        ck, notes = None, []
        if self.ck_opts.resume:
            path = self.out / CHECKPOINT_NAME
            if path.exists():
                ck, _ = load_checkpoint(path, self.settings)
                if int(ck["step"]) > self.periods * self.K:
                    raise ParamError(f"`resume`: the checkpoint is at period {int(ck['step']) // self.K}, past "
                                     f"`periods` = {self.periods}; allowed: `periods` >= {int(ck['step']) // self.K}")
            else:
                notes.append("no checkpoint found: started at t = 0")
                print(f"pi: resume: no checkpoint in {self.out}; starting at t = 0", file=sys.stderr)
        return ck, notes

    def allocate(self, arch):
        """The operator and the records, from the checkpoint or from t = 0 (with the start's numerical diffusion
        where ``diagnostics`` asks for it)."""
        g, K, ck, sc = self.grid, self.K, self.ck, self.scheme
        self.op = op = PIOperator(self.params, g, self.dt, sc.interp, sc.flow, cache=sc.cache,
                                  clip_negative=sc.clip_negative, arch=arch)
        self.N = N = self.periods * K
        self.snap_steps = _snapshot_steps(K, self.save_opts.snapshots_per_period)
        self.gear_steps = set(gear_phase_steps(K))
        self.gear_pdfs, self.gear_times = [], []    # the PDF at the gear phases of the last period (not saved)
        self.mass0 = g.mass(self.p0)
        if ck is not None:
            self.n0 = n0 = int(ck["step"])
            op.load(ck["pdf"])
            self.rec = {f: np.concatenate([ck[f], np.full(N - n0, 1.0 if f == "renorm_factor" else 0.0)])
                        for f in STEP_FIELDS}
            self.snaps = list(ck["snapshots"])
            self.snap_t = list(ck["snapshot_times"])
            self.mean_acc = ck["mean_acc"].copy() if n0 > N - K else np.zeros(g.shape)
            self.mass0 = float(ck["mass0"])
            self.wall_before = float(ck["wall_s"])
            self.diag_start = json.loads(str(ck["diag_start"]))
        else:
            self.n0 = 0
            op.load(self.p0)
            self.rec = {f: np.zeros(N) for f in STEP_FIELDS}
            self.rec["renorm_factor"][:] = 1.0
            snapping = self.save_opts.snapshots_per_period > 0
            self.snaps = [self.p0.copy()] if snapping else []
            self.snap_t = [0.0] if snapping else []
            self.mean_acc = np.zeros(g.shape)
            self.wall_before = 0.0
            self.diag_start = (diag_mod.numerical_diffusion(op, self.p0, 0, warn=False) if self.save_opts.diagnostics
                               else {})
        if self.out is not None:
            self.out.mkdir(parents=True, exist_ok=True)
        self.t_steps = 0.0     # seconds in the step kernels

    def advance(self, n):
        """Step n (phase n mod K) in the operator's memory: its bookkeeping recorded, and the mass rescaled to the
        initial one where ``renormalise`` (the factor recorded)."""
        ts = time.perf_counter()
        st = self.op.advance(n % self.K)
        self.t_steps += time.perf_counter() - ts
        for f in STEP_FIELDS[:-1]:
            self.rec[f][n] = st[f]
        if self.renormalise:
            fac = self.mass0 / st["mass"] if st["mass"] > 0 else 1.0
            self.op.scale_state(fac)
            self.rec["renorm_factor"][n] = fac

    def collect(self, n):
        """After step n: a snapshot where one is due; in the last period the PDF's sum and its gear phases."""
        K, k, done = self.K, n % self.K, n + 1
        snap = (k + 1) in self.snap_steps and (n // K + 1) % self.save_opts.snapshot_every == 0
        if snap or done > self.N - K:
            cur = self.op.state()
            if snap:
                self.snaps.append(cur)
                self.snap_t.append(done * self.dt)
            if done > self.N - K:
                self.mean_acc += cur
                if (k + 1) in self.gear_steps:
                    self.gear_pdfs.append(cur)
                    self.gear_times.append(done * self.dt)

    def checkpoint(self, n, t_start):
        """After step n, at the end of every ``every``-th period and of the run: the checkpoint written."""
        every, done, K = self.ck_opts.every, n + 1, self.K
        if self.out is not None and every and (n % K + 1 == K) and ((done // K) % every == 0 or done == self.N):
            self.write_checkpoint(done, self.wall_before + time.perf_counter() - t_start)

    def write_checkpoint(self, n, wall):
        snaps = self.snaps
        arrays = dict(pdf=self.op.state(), step=np.array(n), mean_acc=self.mean_acc, mass0=np.array(self.mass0),
                      snapshots=np.array(snaps).reshape(len(snaps), *self.grid.shape),
                      snapshot_times=np.array(self.snap_t), wall_s=np.array(wall), periods=np.array(self.periods),
                      diag_start=np.array(json.dumps(io.jsonable(self.diag_start))),
                      **{f: self.rec[f][:n] for f in STEP_FIELDS})
        save_checkpoint(self.out / CHECKPOINT_NAME, arrays, self.settings)

    def assemble(self, wall):
        """(arrays, meta, warnings) of the run (``run_pi``'s Returns); the warnings say where the numerical
        diffusion is not small against the physical one."""
        g, rec = self.grid, self.rec
        pdf = self.op.state()
        pdf_mean = self.mean_acc / self.K
        mt, mp = _marginals(pdf, g)
        mtm, mpm = _marginals(pdf_mean, g)
        snaps_arr = np.array(self.snaps).reshape(len(self.snaps), *g.shape)
        diag, warn_msgs = self._diagnostics(pdf)
        self.lost = float(np.sum(rec["out_transport"]) + np.sum(rec["out_noise"]))
        arrays = dict(theta=g.theta, phi=g.phi, pdf=pdf, pdf_mean=pdf_mean,
                      step_times=(np.arange(self.N) + 1) * self.dt, snapshots=snaps_arr,
                      snapshot_times=np.array(self.snap_t), marg_theta=mt, marg_phi=mp, marg_theta_mean=mtm,
                      marg_phi_mean=mpm, snap_marg_theta=snaps_arr.sum(axis=2) * g.dphi,
                      snap_marg_phi=snaps_arr.sum(axis=1) * g.dtheta, **{f: rec[f] for f in STEP_FIELDS})
        return arrays, self._meta(pdf, diag, wall), warn_msgs

    def _diagnostics(self, pdf):
        """(diagnostics, warnings): the numerical diffusion at the start and the end (``diagnostics`` asked) against
        the noise, and the noise kernel's width."""
        diag_start = self.diag_start
        diag_end = diag_mod.numerical_diffusion(self.op, pdf, 0, warn=False) if self.save_opts.diagnostics else {}
        diag = dict(noise_width_cells=diag_mod.noise_width_cells(self.params, self.grid, self.dt),
                    noise_half_width=self.op.noise.half_width, start=diag_start, end=diag_end)
        warn_msgs = []
        for when, d in (("start", diag_start), ("end", diag_end)):
            if d.get("warn"):
                warn_msgs.append(f"numerical diffusion not small against the physical one at the {when}: "
                                 f"r = {d['r']:.3g} > R_WARN = {diag_mod.R_WARN}")
        diag["warn"] = bool(warn_msgs)
        return diag, warn_msgs

    def _meta(self, pdf, diag, wall) -> dict:
        g, op, rec, sc, sv, K, N = self.grid, self.op, self.rec, self.scheme, self.save_opts, self.K, self.N
        steps_run = N - self.n0
        nodes = g.n_theta * g.n_phi
        return dict(kind="pi", params=self.params.to_dict(), grid=g.to_dict(), dt=self.dt, steps_per_period=K,
                    periods=self.periods, interp=sc.interp, flow=sc.flow, init=self.init_spec, arch=op.backend_info,
                    dtype="f64", renormalise=bool(self.renormalise), clip_negative=bool(sc.clip_negative),
                    snapshots_per_period=int(sv.snapshots_per_period), snapshot_every=int(sv.snapshot_every),
                    resumed_from_step=self.n0 if self.ck is not None else None,
                    operator=op.describe(), cache_used=op.use_cache,
                    timings=dict(wall_s=wall, wall_total_s=self.wall_before + wall, steps=steps_run,
                                 per_step_s=self.t_steps / max(steps_run, 1),
                                 ns_per_node_update=1e9 * self.t_steps / max(steps_run * nodes, 1),
                                 cache_build_s=op.timings["cache_build_s"]),
                    bookkeeping=dict(mass_initial=self.mass0, mass_final=float(rec["mass"][-1]),
                                     mass_lost_total=self.lost, out_transport_total=float(np.sum(rec["out_transport"])),
                                     out_noise_total=float(np.sum(rec["out_noise"])),
                                     min_value=float(np.min(rec["min_value"])),
                                     max_neg_mass=float(np.max(rec["neg_mass"])),
                                     clip_added_total=float(np.sum(rec["clip_added"])),
                                     renorm_factor_min=float(np.min(rec["renorm_factor"])),
                                     renorm_factor_max=float(np.max(rec["renorm_factor"]))),
                    diagnostics=diag, notes=self.notes,
                    gear=_gear_of_run(self.params, g, self.gear_pdfs, self.gear_times, pdf, N, K))

    def message(self, warn_msgs) -> str:
        g, sc, notes = self.grid, self.scheme, self.notes
        return (f"{self.periods} periods of {self.K} steps on {g.n_theta}x{g.n_phi} ({sc.interp}, {sc.flow}); "
                f"mass {self.mass0:.6g} -> {self.rec['mass'][-1]:.6g}, left the grid {self.lost:.3g}"
                + ("; " + "; ".join(warn_msgs) if warn_msgs else "") + ("; " + "; ".join(notes) if notes else ""))
