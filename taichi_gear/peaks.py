"""Local maxima of a 2-D stationary PDF and the probability mass of each: the P-bifurcation marker.

A P-bifurcation of the stochastic gear model (eq. (11)) is where the stationary PDF turns from one peak to two:
coexisting attractors (for instance contact and impacting motion) that share the probability. ``pdf_maxima``
counts the peaks and gives each its mass:

* Discrete watershed by steepest ascent. Every cell points to the highest of itself and its 8 neighbours (ties
  broken by the flat index, so that a plateau or an underflowed tail has one summit, not many); following the
  pointers ends at a local maximum, and the cells that end there are its basin. The highest neighbour is taken in
  index space: Θ and Φ have different units, so the grid gives no metric for a "steepest" slope.
* Significance. Interpolation ringing of the B-splines, round-off and noise-level bumps are local maxima too. A
  maximum counts when its topographic prominence (its height minus the highest saddle through which it reaches a
  higher peak) exceeds ``PROMINENCE_FRACTION`` of its own height and ``PROMINENCE_FLOOR`` of the global maximum;
  one that does not is merged into the basin across that saddle. Then a basin holding less than ``MIN_MASS`` of
  the probability is merged the same way. The prominences come from one pass over the basin saddles from the
  highest down (union-find): where two groups of basins meet, the lower summit dies at that saddle.

For two equal Gaussians of standard deviation σ a distance d apart, the sum is bimodal exactly when d > 2σ (the
second derivative at the midpoint changes sign there); the prominence grows from 0 at d = 2σ, so a rule with
``PROMINENCE_FRACTION`` f counts two peaks from the d at which 1 − p(midpoint)/p(peak) = f
(``tests/analysis/test_peaks.py`` checks both).

References
----------
Naess, A., Kolnes, F. E., Mo, E. (2007). Stochastic spur gear dynamics by numerical path integration.
Journal of Sound and Vibration 302(4-5), 936-950.
Vincent, L., Soille, P. (1991). Watersheds in digital spaces. IEEE Trans. PAMI 13(6), 583-598.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Maxima", "pdf_maxima", "PROMINENCE_FRACTION", "PROMINENCE_FLOOR", "MIN_MASS"]

# ---- tuning constants -----------------------------------------------------------------------
PROMINENCE_FRACTION = 0.05   # a peak whose dip to its saddle is under 5 % of its height is a shoulder, not a peak
PROMINENCE_FLOOR = 1e-3      # ... or under 1e-3 of the global maximum: ringing, round-off, a noise floor
MIN_MASS = 1e-3              # a basin with less of the probability than this is merged into its neighbour
_NEIGHBOURS = tuple((di, dj) for di in (-1, 0, 1) for dj in (-1, 0, 1) if (di, dj) != (0, 0))
_EDGES = ((0, 1), (1, 0), (1, 1), (1, -1))   # each 8-neighbour pair once: the saddles between basins


@dataclass(frozen=True)
class Maxima:
    """The significant local maxima of a PDF on a grid, by decreasing mass.

    Attributes
    ----------
    n_maxima : int, number of significant maxima
    locations : (n, 2) array, (Θ, Φ) of each (the node, refined by a parabola through its neighbours per axis)
    masses : (n,) array, fraction of Σ p attributed to each basin (they sum to 1)
    heights : (n,) array, PDF value at the summit node
    prominences : (n,) array, height minus the saddle to a higher peak (the global maximum: its height)
    labels : (Nθ, NΦ) int array, index into the above of the basin each cell belongs to
    raw_maxima : int, local maxima before the significance rule
    status, message : 'ok', 'warning' (a maximum on the edge of the box) or 'unreliable' (no positive value)
    """

    n_maxima: int
    locations: np.ndarray
    masses: np.ndarray
    heights: np.ndarray
    prominences: np.ndarray
    labels: np.ndarray = field(repr=False)
    raw_maxima: int = 0
    status: str = "ok"
    message: str = ""

    def to_dict(self) -> dict:
        """JSON-able summary (no labels)."""
        return dict(n_maxima=int(self.n_maxima), locations=self.locations.tolist(), masses=self.masses.tolist(),
                    heights=self.heights.tolist(), prominences=self.prominences.tolist(),
                    raw_maxima=int(self.raw_maxima), status=self.status, message=self.message)


def _ranks(v):
    """Rank of every cell by (value, flat index): a strict order, so that ascent has no ties."""
    order = np.argsort(v.ravel(), kind="stable")
    r = np.empty(v.size, dtype=np.int64)
    r[order] = np.arange(v.size)
    return r.reshape(v.shape)


def _ascent(rank):
    """Flat index of the summit reached from every cell by moving to the highest-ranked of itself and its 8
    neighbours; returns (summit (Nθ·NΦ,), summit cells)."""
    n0, n1 = rank.shape
    pad = np.full((n0 + 2, n1 + 2), -1, dtype=np.int64)
    pad[1:-1, 1:-1] = rank
    idx = np.arange(rank.size).reshape(rank.shape)
    best, target = rank.copy(), idx.copy()
    for di, dj in _NEIGHBOURS:
        r = pad[1 + di:1 + di + n0, 1 + dj:1 + dj + n1]
        up = r > best
        best = np.where(up, r, best)
        target = np.where(up, idx + di * n1 + dj, target)
    t = target.ravel()
    while True:                      # pointer jumping: the path lengths halve each pass
        t2 = t[t]
        if np.array_equal(t2, t):
            break
        t = t2
    return t, np.flatnonzero(target.ravel() == idx.ravel())


def _saddles(lab, v):
    """Basin pairs (a, b) that touch and the highest pass between them, max over touching cells of min(v, v')."""
    n0, n1 = lab.shape
    A, B, S = [], [], []
    for di, dj in _EDGES:
        i0, i1 = 0, n0 - di
        j0, j1 = max(0, -dj), n1 - max(0, dj)
        la, lb = lab[i0:i1, j0:j1], lab[i0 + di:i1 + di, j0 + dj:j1 + dj]
        lv = np.minimum(v[i0:i1, j0:j1], v[i0 + di:i1 + di, j0 + dj:j1 + dj])
        m = la != lb
        A.append(np.minimum(la[m], lb[m]))
        B.append(np.maximum(la[m], lb[m]))
        S.append(lv[m])
    a, b, s = np.concatenate(A), np.concatenate(B), np.concatenate(S)
    if a.size == 0:
        return a, b, s
    key = a * (int(lab.max()) + 1) + b
    order = np.lexsort((-s, key))                     # by pair, the highest pass first
    key, a, b, s = key[order], a[order], b[order], s[order]
    first = np.r_[True, key[1:] != key[:-1]]
    a, b, s = a[first], b[first], s[first]
    order = np.argsort(-s, kind="stable")             # the highest saddles first
    return a[order], b[order], s[order]


def _merge_tree(heights, order_rank, a, b, s):
    """Prominence of every summit and the basin across its key saddle (-1 for the global maximum)."""
    m = len(heights)
    root = np.arange(m)
    top = np.arange(m)                                 # the highest summit of each group
    prom = heights.astype(float).copy()
    across = np.full(m, -1)

    def find(x):
        while root[x] != x:
            root[x] = root[root[x]]
            x = root[x]
        return x
    for x, y, level in zip(a.tolist(), b.tolist(), s.tolist()):
        rx, ry = find(x), find(y)
        if rx == ry:
            continue
        tx, ty = top[rx], top[ry]
        if order_rank[tx] < order_rank[ty]:
            dying, other, keep = tx, y, ty
        else:
            dying, other, keep = ty, x, tx
        prom[dying] = heights[dying] - level
        across[dying] = other
        root[rx] = ry
        top[ry] = keep
    return prom, across


def _resolve(keep, across):
    """The kept summit each summit's mass goes to: itself, or the first kept one along the key-saddle links (they
    form no cycle: a link leads into the group a summit dies into, and that group's links stay inside it)."""
    dest = np.where(keep, np.arange(len(keep)), -1)
    for i in range(len(keep)):
        path, j = [], i
        while dest[j] < 0:
            path.append(j)
            j = across[j]
        dest[path] = dest[j]
    return dest


def _refine(v, i, j, x, axis):
    """Node coordinate plus the vertex offset of the parabola through the node and its two neighbours on ``axis``."""
    n = v.shape[axis]
    k = i if axis == 0 else j
    if k == 0 or k == n - 1:
        return float(x[k])
    lo, mid, hi = (v[i - 1, j], v[i, j], v[i + 1, j]) if axis == 0 else (v[i, j - 1], v[i, j], v[i, j + 1])
    curv = lo - 2 * mid + hi
    off = 0.0 if curv >= 0 else float(np.clip(0.5 * (lo - hi) / curv, -0.5, 0.5))
    return float(x[k] + off * (x[1] - x[0]))


def _maxima_2d(v, theta, phi, prominence, floor, min_mass) -> Maxima:
    v = np.asarray(v, dtype=np.float64)
    if v.shape != (len(theta), len(phi)):
        raise ValueError(f"`pdf` has shape {v.shape}; allowed: ({len(theta)}, {len(phi)}) = (len(theta), len(phi))")
    total = float(v.sum())
    if not np.all(np.isfinite(v)) or v.max() <= 0 or total <= 0:
        z = np.zeros(0)
        return Maxima(0, np.zeros((0, 2)), z, z, z, np.full(v.shape, -1), 0, "unreliable",
                      "the PDF has no positive mass or non-finite values: no maxima")
    rank = _ranks(v)
    summit, cells = _ascent(rank)
    m = len(cells)
    sid = np.full(v.size, -1)
    sid[cells] = np.arange(m)
    lab = sid[summit].reshape(v.shape)                 # raw basin of every cell
    heights = v.ravel()[cells]
    srank = rank.ravel()[cells]
    prom, across = _merge_tree(heights, srank, *_saddles(lab, v))
    vmax = float(heights.max())
    keep = (heights > 0) & (prom > prominence * heights) & (prom > floor * vmax)
    keep[int(np.argmax(srank))] = True                 # the global maximum always counts
    raw_mass = np.bincount(lab.ravel(), weights=v.ravel(), minlength=m) / total
    while True:                                        # a merged basin only grows its neighbour: this terminates
        dest = _resolve(keep, across)
        mass = np.bincount(dest, weights=raw_mass, minlength=m)
        small = keep & (mass < min_mass)
        small[int(np.argmax(srank))] = False
        if not small.any():
            break
        keep &= ~small
    kept = np.flatnonzero(keep)
    kept = kept[np.argsort(-mass[kept], kind="stable")]
    new = np.full(m, -1)
    new[kept] = np.arange(len(kept))
    labels = new[dest][lab]
    locs = np.empty((len(kept), 2))
    edge = False
    for n, c in enumerate(kept):
        i, j = divmod(int(cells[c]), v.shape[1])
        edge |= i in (0, v.shape[0] - 1) or j in (0, v.shape[1] - 1)
        locs[n] = _refine(v, i, j, theta, 0), _refine(v, i, j, phi, 1)
    status, msg = ("warning", "a maximum lies on the edge of the box: the PDF may peak outside it") if edge else \
        ("ok", f"{len(kept)} of {m} local maxima significant")
    return Maxima(len(kept), locs, mass[kept], heights[kept], prom[kept], labels, m, status, msg)


def pdf_maxima(pdf, theta, phi, *, prominence=PROMINENCE_FRACTION, floor=PROMINENCE_FLOOR, min_mass=MIN_MASS):
    """Significant local maxima of a PDF on the grid and the probability mass of each (discrete watershed).

    Parameters
    ----------
    pdf : (Nθ, NΦ) or (K, Nθ, NΦ) array
        Node values of the PDF (a stationary PDF at one phase, or every phase of the period as in
        ``solve_pi_stationary(...).phases``); not necessarily normalised, small negative values allowed.
    theta, phi : (Nθ,), (NΦ,) arrays, node coordinates (uniform)
    prominence : float
        A maximum counts only if its prominence exceeds this fraction of its own height.
    floor : float
        ... and this fraction of the global maximum.
    min_mass : float
        Basins with less than this fraction of Σ p are merged into the basin across their key saddle.

    Returns
    -------
    Maxima for a 2-D ``pdf``; a tuple of them, one per phase, for a 3-D one.
    """
    p = np.asarray(pdf)
    th, ph = np.asarray(theta, dtype=float), np.asarray(phi, dtype=float)
    for name, val in (("prominence", prominence), ("floor", floor), ("min_mass", min_mass)):
        if not (np.isfinite(val) and 0 <= val < 1):
            raise ValueError(f"`{name}` = {val!r}; allowed: 0 <= {name} < 1")
    if p.ndim == 3:
        return tuple(_maxima_2d(q, th, ph, prominence, floor, min_mass) for q in p)
    if p.ndim != 2:
        raise ValueError(f"`pdf` has {p.ndim} dimensions; allowed: 2 (Nθ, NΦ) or 3 (K, Nθ, NΦ)")
    return _maxima_2d(p, th, ph, prominence, floor, min_mass)
