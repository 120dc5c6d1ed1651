"""Taichi kernels of one path-integration step (eqs. 12-18); plain-numpy twin: ``taichi_gear.reference.pi``.

One step from phase t to t + Δt on the cell-centred grid (node (i, j) at Θ = θ0 + (i + ½)hθ,
Φ = φ0 + (j + ½)hΦ):

1. ``bspline_prefilter`` (cubic B-spline only): coefficients c of p_old, zero padded, by one Thomas
   solve of (c[i−1] + 4c[i] + c[i+1])/6 = p[i] per grid line (Θ then Φ; a thread per ``LANES`` lines).
2. ``flow_nodes``: the pre-image F⁻¹(y) of every node from ``kernels.flow.flow_step`` over −Δt from
   phase t + Δt, stored as fractional node indices (uθ, uΦ), and a flag for the nodes whose forward image
   F(y) leaves the box (mass that leaves the grid). Without the cache it runs every step into slot 0;
   with the periodic cache once per phase into slot k.
3. The transport q = exp(δΔt)·p_old(F⁻¹(y)) by a separable stencil of S = 2 (bilinear) or 4 (cubic
   B-spline) points per axis whose weights are computed from (uθ, uΦ) on the fly (16 bytes per node
   and phase streamed, against 8 + 16·S for stored bases and weights); zero padding, and 0 for a
   pre-image outside the grid box. Then the Gaussian of eq. 18, p_new[i, j] = Σ_k g[k + K] q[i, j − k],
   zero padded, and per Θ-row sums for the bookkeeping (optional clipping of negative values).
   On the CPU one kernel, ``step_rows``, does all three in one pass per Θ row (a thread per row: the
   row's transport, then its convolution, reading q back from L1); on a GPU, where a thread per
   row leaves the device idle, three: ``transport_cached`` and ``convolve_phi`` (a thread per node)
   and ``row_stats`` (a thread per row: deterministic sums). Both give the same bits.

Taichi compiles with fast math (LLVM may reassociate sums and vectorise reductions), so the bits of a sum depend
on the code around it: ``step_rows`` keeps the convolution and bookkeeping loops of the per-node kernels, and
``tests/density/test_pathint.py`` checks the CPU form against the GPU form and with against without bookkeeping.

All arrays are f64 ``ti.types.ndarray`` (the per-row bookkeeping may be a numpy array, written in place on the
CPU); parameters are scalar kernel arguments; the stencil size S and the loop form (``rows``: a thread per row,
serial along Φ, on the CPU, where a flattened (i, j) loop spends a division per node on its indices) are
compile-time templates.

References
----------
Naess, A., Kolnes, F. E., Mo, E. (2007). Stochastic spur gear dynamics by numerical path integration.
Journal of Sound and Vibration 302(4-5), 936-950. Equation, section and figure numbers are the paper's.
"""

import taichi as ti

from taichi_gear.kernels.flow import flow_step
from taichi_gear.numerics import INVALID

__all__ = ["INVALID", "NSTAT", "STAT_COLUMNS", "bspline_prefilter", "flow_nodes", "build_stencil",
           "transport_cached", "convolve_phi", "row_stats", "step_rows", "interp_points", "scale"]

BIG = 1e300               # start value of a running minimum
# columns of the per-row statistics written by ``row_stats``
STAT_COLUMNS = ("mass", "out_transport", "out_noise", "min_value", "neg_mass")
NSTAT = len(STAT_COLUMNS)

f64a1 = ti.types.ndarray(dtype=ti.f64, ndim=1)
f64a2 = ti.types.ndarray(dtype=ti.f64, ndim=2)
f64a3 = ti.types.ndarray(dtype=ti.f64, ndim=3)
f64a4 = ti.types.ndarray(dtype=ti.f64, ndim=4)
i32a3 = ti.types.ndarray(dtype=ti.i32, ndim=3)
i8a3 = ti.types.ndarray(dtype=ti.i8, ndim=3)


@ti.func
def _axis_stencil(u, n, S: ti.template()):
    """Base index and weights of the S-point stencil at fractional index u (twin: reference.pi.stencil)."""
    base = INVALID
    w = ti.Vector([0.0] * S, dt=ti.f64)
    if u >= -0.5 and u <= ti.cast(n, ti.f64) - 0.5:
        f = ti.floor(u)
        t = u - f
        if ti.static(S == 2):
            base = ti.cast(f, ti.i32)
            w = ti.Vector([1.0 - t, t], dt=ti.f64)
        else:
            base = ti.cast(f, ti.i32) - 1
            s = 1.0 - t
            w = ti.Vector([s * s * s / 6.0,
                           ((3.0 * t - 6.0) * t * t + 4.0) / 6.0,
                           (((-3.0 * t + 3.0) * t + 3.0) * t + 1.0) / 6.0,
                           t * t * t / 6.0], dt=ti.f64)
    return base, w


@ti.func
def _evaluate(src: ti.template(), bt, wt, bp, wp, nth, nph, S: ti.template()):
    """Σ_a wt[a] Σ_b wp[b] src[bt + a, bp + b] with zero padding; 0 when either base is INVALID."""
    val = 0.0
    if bt != INVALID and bp != INVALID:
        if bt >= 0 and bt + S <= nth and bp >= 0 and bp + S <= nph:
            for a in ti.static(range(S)):
                row = 0.0
                for b in ti.static(range(S)):
                    row += wp[b] * src[bt + a, bp + b]
                val += wt[a] * row
        else:
            for a in ti.static(range(S)):
                ia = bt + a
                if ia >= 0 and ia < nth:
                    row = 0.0
                    for b in ti.static(range(S)):
                        jb = bp + b
                        if jb >= 0 and jb < nph:
                            row += wp[b] * src[ia, jb]
                    val += wt[a] * row
    return val


@ti.func
def _outside(th, ph, th0, hth, nth, ph0, hph, nph):
    ut = (th - th0) / hth - 0.5
    up = (ph - ph0) / hph - 0.5
    out = 0
    if not (ut >= -0.5 and ut <= ti.cast(nth, ti.f64) - 0.5 and up >= -0.5 and up <= ti.cast(nph, ti.f64) - 0.5):
        out = 1
    return out


LANES = 8                 # grid lines the prefilter solves in lockstep per thread (8 doubles: one cache line)


@ti.kernel
def bspline_prefilter(p: f64a2, c: f64a2, m_th: f64a1, m_ph: f64a1):
    """Zero-padded cubic B-spline coefficients c (Nθ, NΦ) of node values p (Nθ, NΦ).

    Thomas algorithm for tridiag(1, 4, 1)·c = 6p along Θ, then along Φ (in place). ``m_th`` (Nθ,), ``m_ph`` (NΦ,)
    are the pivots m[0] = 1/4, m[i] = 1/(4 − m[i−1]) (the same for every line). Each thread solves ``LANES``
    neighbouring lines in lockstep: the same operations on each element as one line per thread (the same bits);
    one dependent chain per line left the core idle, and along Θ every element was another cache line. The
    recurrence carries c[i − 1] (forward) and c[i + 1] (backward) in registers: read back from memory, every
    element waited for the store before it (3.3× the time at 512×512, measured in CPU time).
    """
    nth = p.shape[0]
    nph = p.shape[1]
    for b in range((nph + LANES - 1) // LANES):           # along Θ: columns j = b·LANES + l
        v = ti.Vector([0.0] * LANES, dt=ti.f64)           # c[i − 1, j]; 0 before the first row: (6p − 0)·m = 6p·m
        for i in range(nth):
            m = m_th[i]
            for l in ti.static(range(LANES)):
                j = b * LANES + l
                if j < nph:
                    v[l] = (6.0 * p[i, j] - v[l]) * m
                    c[i, j] = v[l]
        for ii in range(1, nth):                          # v holds c[nth − 1, j], final
            i = nth - 1 - ii
            m = m_th[i]
            for l in ti.static(range(LANES)):
                j = b * LANES + l
                if j < nph:
                    v[l] = c[i, j] - m * v[l]
                    c[i, j] = v[l]
    for b in range((nth + LANES - 1) // LANES):           # along Φ: rows i = b·LANES + l
        v = ti.Vector([0.0] * LANES, dt=ti.f64)
        for j in range(nph):
            m = m_ph[j]
            for l in ti.static(range(LANES)):
                i = b * LANES + l
                if i < nth:
                    v[l] = (6.0 * c[i, j] - v[l]) * m
                    c[i, j] = v[l]
        for jj in range(1, nph):
            j = nph - 1 - jj
            m = m_ph[j]
            for l in ti.static(range(LANES)):
                i = b * LANES + l
                if i < nth:
                    v[l] = c[i, j] - m * v[l]
                    c[i, j] = v[l]


@ti.kernel
def flow_nodes(k: ti.i32, scheme: ti.template(), t0: ti.f64, dt: ti.f64,
               th0: ti.f64, hth: ti.f64, ph0: ti.f64, hph: ti.f64,
               beta: ti.f64, delta: ti.f64, eps: ti.f64, kappa: ti.f64, kamp: ti.f64, kph: ti.f64,
               ut: f64a3, up: f64a3, outflag: i8a3, fw_th: f64a2, fw_ph: f64a2, store_fw: ti.i32):
    """Pre-images F⁻¹(y) of all nodes (flow from t0 + Δt over −Δt) as fractional node indices
    u = (x − x0)/h − ½ into ut[k], up[k] (K', Nθ, NΦ), and outflag[k] (K', Nθ, NΦ) int8 = 1 where the
    forward image F(y) over [t0, t0 + Δt] leaves the box; with store_fw ≠ 0 also the forward images into
    fw_th, fw_ph (Nθ, NΦ) (for the diagnostics).

    The only kernel that inlines ``flow_step``, once (a runtime loop over the two directions), for the
    one scheme (template argument: SCHEME_EXACT or SCHEME_RK4): the flow map is large and compiling it
    dominates the first call.
    """
    nth = ut.shape[1]
    nph = ut.shape[2]
    for i, j in ti.ndrange(nth, nph):
        th = th0 + (ti.cast(i, ti.f64) + 0.5) * hth
        ph = ph0 + (ti.cast(j, ti.f64) + 0.5) * hph
        for d in range(2):
            tt = t0 + dt
            h = -dt
            if d == 1:
                tt = t0
                h = dt
            r = flow_step(scheme, th, ph, tt, h, beta, delta, eps, kappa, kamp, kph)
            if d == 0:
                ut[k, i, j] = (r[0] - th0) / hth - 0.5
                up[k, i, j] = (r[1] - ph0) / hph - 0.5
            else:
                outflag[k, i, j] = ti.cast(_outside(r[0], r[1], th0, hth, nth, ph0, hph, nph), ti.i8)
                if store_fw != 0:
                    fw_th[i, j] = r[0]
                    fw_ph[i, j] = r[1]


@ti.kernel
def build_stencil(k: ti.i32, ut: f64a3, up: f64a3, base_t: i32a3, base_p: i32a3, wt: f64a4, wp: f64a4,
                  S: ti.template()):
    """Stencil of phase slot k from its pre-images (``flow_nodes``), for the sparse matrix of a step.

    base_t, base_p : (1, Nθ, NΦ) int32 stencil base indices (INVALID: pre-image outside the box);
    wt, wp : (1, Nθ, NΦ, S) weights: those that the transport kernels compute on the fly.
    """
    nth = ut.shape[1]
    nph = ut.shape[2]
    for i, j in ti.ndrange(nth, nph):
        bt, at = _axis_stencil(ut[k, i, j], nth, S)
        bp, ap = _axis_stencil(up[k, i, j], nph, S)
        base_t[0, i, j] = bt
        base_p[0, i, j] = bp
        for a in ti.static(range(S)):
            wt[0, i, j, a] = at[a]
            wp[0, i, j, a] = ap[a]


@ti.func
def _transport_node(src: ti.template(), ut: ti.template(), up: ti.template(), k, i, j, growth, nth, nph,
                    S: ti.template()):
    """growth · (interpolant of src at the pre-image of node (i, j) in slot k), weights from (uθ, uΦ)."""
    bt, at = _axis_stencil(ut[k, i, j], nth, S)
    bp, ap = _axis_stencil(up[k, i, j], nph, S)
    return growth * _evaluate(src, bt, at, bp, ap, nth, nph, S)


@ti.func
def _convolve_node(q: ti.template(), g: ti.template(), i, j, K, nph):
    """Σ_m g[m] q[i, j + K − m], m = 0..2K, zero padded; the same order of the sum inside and at the edges."""
    s = 0.0
    if j >= K and j + K < nph:
        for m in range(2 * K + 1):
            s += g[m] * q[i, j + K - m]
    else:
        for m in range(2 * K + 1):
            jj = j + K - m
            if jj >= 0 and jj < nph:
                s += g[m] * q[i, jj]
    return s


@ti.kernel
def transport_cached(src: f64a2, q: f64a2, ut: f64a3, up: f64a3, k: ti.i32, growth: ti.f64,
                     S: ti.template(), rows: ti.template()):
    """q = growth · (interpolant of src at the pre-images of phase slot k); shapes (Nθ, NΦ).

    src : node values (bilinear) or B-spline coefficients; growth = exp(δΔt); ut, up (K', Nθ, NΦ) the
    pre-images as fractional node indices (``flow_nodes``). rows: a thread per Θ row (CPU), else per node.
    """
    nth = q.shape[0]
    nph = q.shape[1]
    if ti.static(rows):
        for i in range(nth):
            for j in range(nph):
                q[i, j] = _transport_node(src, ut, up, k, i, j, growth, nth, nph, S)
    else:
        for i, j in ti.ndrange(nth, nph):
            q[i, j] = _transport_node(src, ut, up, k, i, j, growth, nth, nph, S)


@ti.kernel
def convolve_phi(q: f64a2, out: f64a2, g: f64a1, rows: ti.template()):
    """out[i, j] = Σ_k g[k + K] q[i, j − k], k = −K..K, zero padded in Φ; g has 2K + 1 weights.
    rows: a thread per Θ row (CPU), else per node."""
    nth = q.shape[0]
    nph = q.shape[1]
    K = (g.shape[0] - 1) // 2
    if ti.static(rows):
        for i in range(nth):
            for j in range(nph):
                out[i, j] = _convolve_node(q, g, i, j, K, nph)
    else:
        for i, j in ti.ndrange(nth, nph):
            out[i, j] = _convolve_node(q, g, i, j, K, nph)


BATCH = 4                 # nodes of a row whose transports are computed before any of their stores (see _transport_row)


@ti.func
def _transport_row(src: ti.template(), q: ti.template(), ut: ti.template(), up: ti.template(), k, i, growth,
                   nth, nph, S: ti.template()):
    """q[i, j] = ``_transport_node`` for j = 0..NΦ − 1, in batches of ``BATCH`` nodes whose stores come after their
    loads: LLVM cannot tell that a store into an ndarray leaves the kernel's argument buffer alone, so after every
    store it reads the arrays' addresses and shapes again and recomputes the indices; once per batch instead of
    once per node is 0.75× the time of the step at 512×512 (measured on one thread)."""
    nblk = nph // BATCH
    for b in range(nblk):
        v = ti.Vector([0.0] * BATCH, dt=ti.f64)
        for u in ti.static(range(BATCH)):
            v[u] = _transport_node(src, ut, up, k, i, b * BATCH + u, growth, nth, nph, S)
        for u in ti.static(range(BATCH)):
            q[i, b * BATCH + u] = v[u]
    for j in range(nblk * BATCH, nph):
        q[i, j] = _transport_node(src, ut, up, k, i, j, growth, nth, nph, S)


@ti.func
def _convolve_stats(q: ti.template(), g: ti.template(), p_new: ti.template(), p_old: ti.template(),
                    outflag: ti.template(), aux: ti.template(), i, j, k, K, nph, ol, acc, clip,
                    stats: ti.template(), edge: ti.template()):
    """p_new[i, j] = Σ_m g[m] q[i, j + K − m] (eq. 18) and, with ``stats``, node j's terms of the row's bookkeeping
    acc = (mass, out_transport, out_noise, min, neg) (``row_stats``'s sums, in the same order). ``edge``: j within
    K of a Φ edge (zero padding; the leak aux[ol + j] is 0 elsewhere, and its terms +0 leave the sum's bits alone)."""
    s = 0.0
    if ti.static(edge):
        s = _convolve_node(q, g, i, j, K, nph)
    else:
        for m in range(2 * K + 1):
            s += g[m] * q[i, j + K - m]
    if ti.static(stats):
        if ti.static(edge):
            acc[2] += q[i, j] * aux[ol + j]
        if outflag[k, i, j] != 0:
            acc[1] += p_old[i, j]
        acc[3] = ti.min(acc[3], s)
        if s < 0.0:
            acc[4] -= s
            if clip != 0:
                s = 0.0
        acc[0] += s
    p_new[i, j] = s
    return acc


@ti.kernel
def step_rows(p_old: f64a2, src: f64a2, q: f64a2, p_new: f64a2, ut: f64a3, up: f64a3, outflag: i8a3, aux: f64a1,
              rows: f64a2, k: ti.i32, K: ti.i32, growth: ti.f64, clip: ti.i32, stats: ti.template(),
              S: ti.template()):
    """One step's transport, Φ convolution and bookkeeping from p_old to p_new in one pass per Θ row (the CPU form).

    src is what is interpolated: p_old itself (bilinear) or its B-spline coefficients (``bspline_prefilter``, its
    own launch: in this kernel it changes how LLVM compiles the convolution, and so its bits). aux = [g (2K + 1) |
    leak (NΦ)]: the noise weights and ``noise_leak`` in one array (each array argument costs the launch some µs of
    Python). Row i (a thread per row): q[i, :] = growth · (interpolant of src at the pre-images of slot k)
    (``_transport_row``), then p_new[i, j] = Σ_m g[m] q[i, j + K − m] (eq. 18) reading q back from L1 and, with
    ``stats`` (template), the row's bookkeeping into rows (Nθ, NSTAT) as ``row_stats`` computes it (each sum serial
    in j: the same bits) and, with clip ≠ 0, the negative values of p_new set to 0. rows may be a numpy array
    (written in place on the CPU: no copy back).
    """
    for i in range(p_new.shape[0]):
        nth = p_new.shape[0]
        nph = p_new.shape[1]
        _transport_row(src, q, ut, up, k, i, growth, nth, nph, S)
        ol = 2 * K + 1
        lo = ti.min(K, nph)
        hi = ti.max(nph - K, lo)
        acc = ti.Vector([0.0, 0.0, 0.0, BIG, 0.0], dt=ti.f64)
        for j in range(lo):
            acc = _convolve_stats(q, aux, p_new, p_old, outflag, aux, i, j, k, K, nph, ol, acc, clip, stats, True)
        for j in range(lo, hi):
            acc = _convolve_stats(q, aux, p_new, p_old, outflag, aux, i, j, k, K, nph, ol, acc, clip, stats, False)
        for j in range(hi, nph):
            acc = _convolve_stats(q, aux, p_new, p_old, outflag, aux, i, j, k, K, nph, ol, acc, clip, stats, True)
        if ti.static(stats):
            for c in ti.static(range(NSTAT)):
                rows[i, c] = acc[c]


@ti.kernel
def row_stats(p_new: f64a2, q: f64a2, p_old: f64a2, outflag: i8a3, k: ti.i32, leak: f64a1,
              rows: f64a2, clip: ti.i32):
    """Per-row bookkeeping sums (one thread per Θ row, serial over Φ: reproducible to the bit).

    rows (Nθ, NSTAT): Σ p_new, Σ p_old·[forward image leaves the box], Σ q·leak, min p_new,
    −Σ min(p_new, 0) (all node sums, times the cell area by the caller). With clip ≠ 0 the
    negative values of p_new are set to 0 (after they were counted).
    """
    nth = p_new.shape[0]
    nph = p_new.shape[1]
    for i in range(nth):
        mass = 0.0
        out_t = 0.0
        out_n = 0.0
        mn = BIG
        neg = 0.0
        for j in range(nph):
            v = p_new[i, j]
            mn = ti.min(mn, v)
            if v < 0.0:
                neg -= v
                if clip != 0:
                    v = 0.0
                    p_new[i, j] = 0.0
            mass += v
            out_n += q[i, j] * leak[j]
            if outflag[k, i, j] != 0:
                out_t += p_old[i, j]
        rows[i, 0] = mass
        rows[i, 1] = out_t
        rows[i, 2] = out_n
        rows[i, 3] = mn
        rows[i, 4] = neg


@ti.kernel
def interp_points(src: f64a2, ut: f64a1, up: f64a1, out: f64a1, S: ti.template()):
    """Interpolant of src (node values or B-spline coefficients) at fractional indices (ut, up), (M,)."""
    nth = src.shape[0]
    nph = src.shape[1]
    for m in range(ut.shape[0]):
        bt, at = _axis_stencil(ut[m], nth, S)
        bp, ap = _axis_stencil(up[m], nph, S)
        out[m] = _evaluate(src, bt, at, bp, ap, nth, nph, S)


@ti.kernel
def scale(a: f64a2, f: ti.f64):
    """a *= f in place."""
    for i, j in ti.ndrange(a.shape[0], a.shape[1]):
        a[i, j] *= f
