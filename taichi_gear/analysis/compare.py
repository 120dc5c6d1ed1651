"""Distance between two results (PI vs MC, MC vs MC, PI vs PI) and whether it exceeds the Monte Carlo noise.

Distances (``l1_distances``): both PDFs are normalised to unit mass on the grid, then

    L1_joint = Σ_ij |p_a − p_b| hθ hΦ,   L1_θ = Σ_i |m_a − m_b| hθ,   L1_Φ = Σ_j |n_a − n_b| hΦ

with the marginals m = Σ_j p hΦ, n = Σ_i p hθ (Figs. 7, 8, 11, 12).

Grids (``match_grids``): results on different boxes or cell counts are compared on the common cells, per axis
the cells of the coarser grid that lie inside both boxes; the other result is integrated over them (``rebin``:
the fraction of each of its cells inside each common cell, so no mass is created or lost inside the common box).
The mass outside the common box is reported, and each result is normalised on the common box.

Sampling noise: the distribution of the distances under H0, "both results estimate the same density".

* MC vs MC (``permutation_null``). ``run_mc`` stores B independent path batches (``pdf_batches``). When all
  batches of both results hold the same number of samples they are exchangeable under H0, and every
  relabelling of the Ba + Bb batches into groups of Ba and Bb is a pair of independent runs of the actual
  sizes. The distances over random relabellings give the H0 distribution without any model: paths stay
  whole (the K·M correlated samples of a path in the period average stay together) and sparse tails are
  handled exactly.

* MC vs PI, or MC results with unequal batches (``noise_model``, parametric bootstrap). The counts are
  modelled as over-dispersed Poisson, X_c = φ_c·Poisson(μ_c/φ_c), Var X_c = φ_c μ_c, with μ_c = S q_c
  (S samples on the grid). φ_c comes from the batches: with batch counts x_bc and batch shares w_b the
  statistic D_c = Σ_b (x_bc − w_b X_c)²/w_b has expectation (B − 1) φ_c μ_c, so
  φ_c = smooth(D)_c / ((B − 1) smooth(X)_c) (box average over DISP_SMOOTH cells, clipped at >= 1; φ = 1 for
  independent samples such as the final histogram). Each distance is simulated at its own aggregation level
  (cells, Θ-bins, Φ-bins, φ estimated at that level: one path's samples are correlated across neighbouring
  cells, so a marginal bin is more over-dispersed than a cell). q is the PI result (H0: MC samples PI); for
  two MC results the pooled counts smoothed where sparse (``adaptive_smooth``), an approximation that can
  overstate the noise of thin structures by ~10 % (the permutation null avoids it).

Accuracy, measured on synthetic ensembles with a known truth (tests/test_compare.py): mean observed/predicted
distance 0.97-1.03 for dense, sparse (0.2 samples per cell) and over-dispersed (20 correlated samples per path)
ensembles, for both nulls. On 150 independent pairs of real ``run_mc`` ensembles (Table 1, 6000 paths, 3
periods, 48x32 cells, permutation null): mean ratio 1.00-1.01, z = (L1 − mean)/sd has mean 0.07 and sd
1.0-1.17 (joint, Θ, Φ; pdf and pdf_mean), max z 3.7, P(z > 3) 0.7-2 % (slightly heavier than Gaussian tails).
Hence Z_CRIT = 5.

Calibration check (``calibration``, parametric case): the MC batches are split into two halves in all ways;
the mean observed half-vs-half distance over the model's prediction for two half-size runs from q. Near 1
when the noise model fits (it checks φ and the spread of q, not the location of q).

Verdict: "difference significant" when L1 > mean_H0 + max(Z_CRIT·sd_H0, NOISE_RTOL·mean_H0), else "within MC
noise" (NOISE_RTOL covers the model error measured in tests/test_compare.py).
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from taichi_gear.grid import MIN_CELLS, Grid
from taichi_gear.io import read_result
from taichi_gear.params import ParamError

__all__ = ["FieldData", "Comparison", "load_field", "l1_distances", "overdispersion", "dispersion_field",
           "adaptive_smooth", "noise_model", "permutation_null", "exchangeable", "calibration", "match_grids",
           "compare_results", "compare_dirs", "overlap_matrix", "rebin", "format_comparison", "FIELDS", "LEVELS",
           "Z_CRIT", "NOISE_RTOL", "N_BOOT", "N_PERM", "clipped_fraction"]

FIELDS = ("pdf", "pdf_mean")
_BATCH_KEYS = {"pdf": ("pdf_batches", "samples_batches"), "pdf_mean": ("pdf_mean_batches", "samples_mean_batches")}
Z_CRIT = 5.0            # significance: standard deviations of the H0 distance above its mean ...
NOISE_RTOL = 0.25       # ... and at least this relative excess (model error of the noise level)
N_BOOT = 200            # bootstrap replicas (fewer on huge grids: at most BOOT_CELL_BUDGET cell draws)
BOOT_CELL_BUDGET = 4e7
MIN_BOOT = 40
GRID_RTOL = 1e-9        # grids are equal when their ranges agree to this fraction of the width
CELL_RTOL = 1e-6        # a box edge this close (in cells) to a cell edge is on it
OVERLAP_SNAP = 1e-9     # overlap fractions this close to 0 or 1 are 0 or 1 (nested cells keep integer counts)
N_PERM = 400            # batch relabellings of the permutation null (all of them when fewer)
EXCHANGE_RTOL = 0.01    # batches are exchangeable when their sample counts agree to this fraction
MAX_SPLITS = 35         # half/half batch splits used by the calibration check (C(8, 4)/2 = 35)
DISP_SMOOTH = 5         # the local overdispersion is averaged over this many cells per axis
ADAPT_MIN_COUNT = 3     # H0 density: cells with fewer pooled counts take a box average holding >= this many ...
ADAPT_MAX_RADIUS = 16   # ... over a box of radius <= this many cells


@dataclass(frozen=True)
class FieldData:
    """One field of one result: ``mass`` (Nθ, NΦ) cell probabilities normalised on the grid (Σ = 1);
    for Monte Carlo also ``batch_counts`` (B, Nθ, NΦ) int and ``phi_disp`` (overdispersion φ)."""

    label: str
    method: str
    grid: Grid
    mass: np.ndarray = field(repr=False)
    batch_counts: np.ndarray | None = field(default=None, repr=False)
    phi_disp: float = 1.0
    paths: int | None = None
    beta: float | None = None
    batch_samples: np.ndarray | None = field(default=None, repr=False)   # (B,) samples per batch, on and off grid
    clipped_mass: float = 0.0   # negative (and non-finite) mass set to zero before normalising, over the net mass
    params: dict | None = field(default=None, repr=False)    # the model parameters of the result (meta.json)
    status: str | None = None          # the result's own status (meta.json) and its reason
    reason: str = ""
    outside_mass: float = 0.0   # mass outside the common box of a comparison (``match_grids``), before normalising

    @property
    def is_mc(self) -> bool:
        return self.batch_counts is not None

    @property
    def counts(self):
        return None if self.batch_counts is None else self.batch_counts.sum(0)

    @property
    def samples(self) -> int:
        return int(self.batch_counts.sum()) if self.is_mc else 0


@dataclass(frozen=True)
class Comparison:
    """Distances (``l1``: joint, theta, phi), the H0 noise level per distance (``noise``: mean, sd, or None
    when both results are deterministic), per-distance and overall ``verdict``, MC ``calibration`` ratios."""

    a: FieldData
    b: FieldData
    field: str
    l1: dict
    noise: dict | None
    verdicts: dict
    verdict: str
    calibration: dict
    regridded: str = ""
    noise_method: str = "none"
    param_diff: tuple = ()     # "name A vs B" for each model parameter the two results do not share


# ---- loading ---------------------------------------------------------------------------------------
def _grid_of(arrays, meta) -> Grid:
    if "grid" in meta:
        return Grid.from_dict(meta["grid"])
    th, ph = np.asarray(arrays["theta"]), np.asarray(arrays["phi"])
    ht, hp = th[1] - th[0], ph[1] - ph[0]
    return Grid(theta_min=th[0] - ht / 2, theta_max=th[-1] + ht / 2, n_theta=len(th),
                phi_min=ph[0] - hp / 2, phi_max=ph[-1] + hp / 2, n_phi=len(ph))


def clipped_fraction(mass) -> float:
    """Mass that ``_normalise`` removes (negative values, e.g. B-spline undershoot), as a fraction of the net
    on-grid mass; inf when non-finite values are present or the net mass is not positive."""
    mass = np.asarray(mass, dtype=float)
    if not np.all(np.isfinite(mass)):
        return math.inf
    net = mass.sum()
    return float(np.maximum(-mass, 0.0).sum() / net) if net > 0 else math.inf


def _normalise(mass, name):
    mass = np.where(np.isfinite(mass), mass, 0.0)
    mass = np.maximum(mass, 0.0)  # PI interpolation undershoot
    s = mass.sum()
    if not s > 0:
        raise ParamError(f"{name}: the field has no positive mass on the grid")
    return mass / s


def load_field(path, field: str = "pdf_mean") -> FieldData:
    """Read ``field`` of the result in ``path`` (io.read_result) as normalised cell masses (+ MC batch counts)."""
    if field not in FIELDS:
        raise ParamError(f"`field` = {field!r} is not supported; allowed: {', '.join(FIELDS)}")
    try:
        arrays, meta = read_result(path)
    except FileNotFoundError:
        raise ParamError(f"result directory {str(path)!r} has no result.npz") from None
    if field not in arrays:
        raise ParamError(f"{path}: the result has no field {field!r}")
    grid = _grid_of(arrays, meta)
    pdf = np.asarray(arrays[field], dtype=float)
    if pdf.shape != grid.shape:
        raise ParamError(f"{path}: field {field} has shape {pdf.shape}, grid is {grid.shape}")
    bkey, skey = _BATCH_KEYS[field]
    method = meta.get("kind", meta.get("method", "mc" if bkey in arrays else "pi"))
    beta = meta.get("params", {}).get("beta")
    label = f"{Path(path).name} ({method})"
    trust = dict(status=meta.get("status"), reason=str(meta.get("message", "")))
    if bkey in arrays and skey in arrays:
        samp = np.asarray(arrays[skey], dtype=float)
        counts = np.rint(np.asarray(arrays[bkey]) * samp[:, None, None] * grid.cell_area).astype(np.int64)
        mass = _normalise(counts.sum(0).astype(float), str(path))
        phi = overdispersion(counts)
        return FieldData(label, method, grid, mass, counts, phi, int(np.asarray(arrays.get("paths", samp.sum()))), beta,
                         samp.astype(np.int64), params=meta.get("params"), **trust)
    return FieldData(label, method, grid, _normalise(pdf * grid.cell_area, str(path)), beta=beta,
                     clipped_mass=clipped_fraction(pdf * grid.cell_area), params=meta.get("params"), **trust)


# ---- grids -----------------------------------------------------------------------------------------
def _same_range(a, b, lo, hi):
    w = getattr(a, hi) - getattr(a, lo)
    return abs(getattr(a, lo) - getattr(b, lo)) <= GRID_RTOL * w and abs(getattr(a, hi) - getattr(b, hi)) <= GRID_RTOL * w


def overlap_matrix(src, dst):
    """(len(dst) − 1, len(src) − 1) fraction of each source cell (edges ``src``) that lies in each destination cell
    (edges ``dst``): W[k, i] = |cell_i ∩ cell_k| / |cell_i|. Fractions within OVERLAP_SNAP of 0 or 1 are set to 0 or 1,
    so cells that nest exactly keep whole (integer) counts."""
    src, dst = np.asarray(src, dtype=float), np.asarray(dst, dtype=float)
    lo = np.maximum(dst[:-1, None], src[None, :-1])
    hi = np.minimum(dst[1:, None], src[None, 1:])
    w = np.clip(hi - lo, 0.0, None) / np.diff(src)[None, :]
    w[w < OVERLAP_SNAP] = 0.0
    w[w > 1.0 - OVERLAP_SNAP] = 1.0
    return w


def rebin(x, w_theta, w_phi):
    """Cell masses or counts ``x`` (..., Nθ, NΦ) integrated over other cells: Σ_ij Wθ[k, i] x[..., i, j] WΦ[l, j].
    Conservative: mass in source cells wholly inside the destination box is kept exactly (columns of W sum to 1)."""
    return np.einsum("ki,...ij,lj->...kl", w_theta, np.asarray(x, dtype=float), w_phi, optimize=True)


def _axis_edges(g: Grid, ax: str):
    return np.linspace(getattr(g, f"{ax}_min"), getattr(g, f"{ax}_max"), getattr(g, f"n_{ax}") + 1)


def _range_text(g: Grid, ax: str) -> str:
    # repr: the shortest text that gives the float back, so two different ranges never print alike
    return f"[{getattr(g, f'{ax}_min')!r}, {getattr(g, f'{ax}_max')!r}]"


def _target_axis(ga: Grid, gb: Grid, ax: str):
    """(lo, hi, n) of the common cells of one axis: the cells of the coarser of the two grids (the first when
    equal) that lie wholly inside the overlap of both ranges; ParamError when fewer than MIN_CELLS remain."""
    lo = max(getattr(ga, f"{ax}_min"), getattr(gb, f"{ax}_min"))
    hi = min(getattr(ga, f"{ax}_max"), getattr(gb, f"{ax}_max"))
    ha, hb = (getattr(g, f"d{ax}") for g in (ga, gb))
    c = ga if ha >= hb * (1 - CELL_RTOL) else gb
    c_lo, h = getattr(c, f"{ax}_min"), getattr(c, f"d{ax}")
    i0 = max(0, math.ceil((lo - c_lo) / h - CELL_RTOL)) if hi > lo else 0
    i1 = min(getattr(c, f"n_{ax}"), math.floor((hi - c_lo) / h + CELL_RTOL)) if hi > lo else 0
    if i1 - i0 < MIN_CELLS:
        raise ParamError(f"the results' {ax} ranges {_range_text(ga, ax)} and {_range_text(gb, ax)} share "
                         f"{max(i1 - i0, 0)} cells of the coarser grid; allowed: boxes that overlap by at least "
                         f"{MIN_CELLS} cells (rerun one with the other's --{ax}-range)")
    return c_lo + i0 * h, c_lo + i1 * h, i1 - i0


def _rebin_field(d: FieldData, g: Grid) -> FieldData:
    """``d`` integrated over the cells of ``g`` (overlap fractions per axis), renormalised on ``g``; the mass of
    ``d`` outside ``g``'s box goes to ``outside_mass``."""
    if d.grid == g:
        return d
    wt = overlap_matrix(_axis_edges(d.grid, "theta"), _axis_edges(g, "theta"))
    wp = overlap_matrix(_axis_edges(d.grid, "phi"), _axis_edges(g, "phi"))
    mass = rebin(d.mass, wt, wp)
    kept = float(mass.sum())
    bc, phi = None, d.phi_disp
    if d.batch_counts is not None:
        bc = rebin(d.batch_counts, wt, wp)
        whole = np.all(np.isin(wt, (0.0, 1.0))) and np.all(np.isin(wp, (0.0, 1.0)))
        bc = np.rint(bc).astype(np.int64) if whole else bc   # nested cells: counts stay counts
        mass = bc.sum(0).astype(float)
        phi = overdispersion(bc)
    return replace(d, grid=g, mass=_normalise(mass, d.label), batch_counts=bc, phi_disp=phi,
                   outside_mass=0.0 if kept > 1.0 - OVERLAP_SNAP else 1.0 - kept)


def match_grids(a: FieldData, b: FieldData):
    """(a, b, note): equal grids pass; otherwise both are integrated (``rebin``, overlap fractions of the cells in
    each axis) onto the common cells: per axis the cells of the coarser grid that lie inside both boxes. Mass
    outside the common box is reported in the note (and in each side's ``outside_mass``); each side is then
    normalised on the common box. A ParamError when the boxes share fewer than MIN_CELLS cells in an axis."""
    ga, gb = a.grid, b.grid
    if ga == gb or (ga.shape == gb.shape and _same_range(ga, gb, "theta_min", "theta_max")
                    and _same_range(ga, gb, "phi_min", "phi_max")):
        return a, b, ""
    t_lo, t_hi, nt = _target_axis(ga, gb, "theta")
    p_lo, p_hi, nph = _target_axis(ga, gb, "phi")
    g = Grid(theta_min=t_lo, theta_max=t_hi, n_theta=nt, phi_min=p_lo, phi_max=p_hi, n_phi=nph)
    a2, b2 = _rebin_field(a, g), _rebin_field(b, g)
    note = f"regridded to {nt}x{nph} by integrating the cells over the coarser cells"
    same_box = (_same_range(ga, gb, "theta_min", "theta_max") and _same_range(ga, gb, "phi_min", "phi_max"))
    if not same_box or a2.outside_mass > 0 or b2.outside_mass > 0:
        note += (f" on the common box theta {_range_text(g, 'theta')}, phi {_range_text(g, 'phi')} (A: theta "
                 f"{_range_text(ga, 'theta')}, phi {_range_text(ga, 'phi')}; B: theta {_range_text(gb, 'theta')}, "
                 f"phi {_range_text(gb, 'phi')}); mass outside it: A {a2.outside_mass:.3g}, B {b2.outside_mass:.3g}, "
                 f"each side normalised on the common box")
    return a2, b2, note


# ---- distances and noise ---------------------------------------------------------------------------
LEVELS = ("joint", "theta", "phi")


def _level(x, k):
    """Aggregate (..., Nθ, NΦ) cell values to a level: joint (unchanged), theta (sum over Φ), phi (sum over Θ)."""
    return x if k == "joint" else (x.sum(-1) if k == "theta" else x.sum(-2))


def _l1(a, b, k):
    axes = (-2, -1) if k == "joint" else (-1,)
    return np.abs(a - b).sum(axis=axes)


def l1_distances(ma, mb) -> dict:
    """L1 distances of two normalised cell-mass arrays (Nθ, NΦ) or stacks (..., Nθ, NΦ): joint, theta, phi."""
    return {k: _l1(_level(ma, k), _level(mb, k), k) for k in LEVELS}


def dispersion_field(batch_counts, size=DISP_SMOOTH):
    """Local overdispersion φ (shape of one batch) from (B, ...) batch counts; see the module docstring.

    The dispersion statistic and the counts are both box-smoothed over ``size`` cells per axis before the
    ratio is taken (count-weighted local average), then clipped at >= 1; φ = 1 when B < 2.
    """
    from scipy.ndimage import uniform_filter  # lazy: scipy.ndimage (~0.1 s)
    x = np.asarray(batch_counts, dtype=float)
    B = x.shape[0]
    X = x.sum(0)
    tot = X.sum()
    if B < 2 or tot <= 0:
        return np.ones_like(X)
    w = x.reshape(B, -1).sum(1) / tot
    w = w.reshape((B,) + (1,) * X.ndim)
    dev = ((x - w * X) ** 2 / np.where(w > 0, w, 1.0)).sum(0)
    sd = uniform_filter(dev, size=size, mode="nearest")
    sx = uniform_filter(X, size=size, mode="nearest")
    with np.errstate(invalid="ignore", divide="ignore"):
        phi = np.where(sx > 0, sd / ((B - 1) * sx), 1.0)
    return np.maximum(phi, 1.0)


def overdispersion(batch_counts) -> float:
    """Global (count-weighted) φ of the over-dispersed Poisson model from (B, ...) batch counts; 1 when B < 2."""
    x = np.asarray(batch_counts, dtype=float).reshape(len(batch_counts), -1)
    B = x.shape[0]
    tot = x.sum()
    if B < 2 or tot <= 0:
        return 1.0
    w = x.sum(1) / tot
    X = x.sum(0)
    keep = X > 0
    dev = ((x[:, keep] - w[:, None] * X[keep]) ** 2 / w[:, None]).sum()
    return max(1.0, float(dev / ((B - 1) * tot)))


def _draw(rng, q, S, phi, R):
    """R normalised replicas of φ·Poisson(S q / φ), shape (R,) + q.shape."""
    x = rng.poisson(np.broadcast_to(S * q / phi, (R,) + q.shape)) * phi
    s = x.sum(axis=tuple(range(1, x.ndim)), keepdims=True)
    return x / np.where(s > 0, s, 1.0)


def noise_model(q, sides, n_boot=N_BOOT, seed=0) -> dict:
    """H0 distribution of the three distances by parametric bootstrap.

    Parameters
    ----------
    q : (Nθ, NΦ) normalised cell masses of the common density under H0.
    sides : two entries, each None (an exact, deterministic result) or (S, phis) with S the number of samples
        on the grid and ``phis`` {level: local overdispersion array of that level's shape}.

    Returns {level: dict(mean, sd, q99, n)} for joint, theta, phi; each level is simulated with its own
    aggregated counts and overdispersion (samples of one path are correlated across neighbouring cells, so a
    marginal bin is more over-dispersed than a cell).
    """
    rng = np.random.default_rng(seed)
    R = int(max(MIN_BOOT, min(n_boot, BOOT_CELL_BUDGET / q.size)))
    res = {}
    for k in LEVELS:
        qk = _level(q, k)
        chunk = max(1, int(2e6 // qk.size))
        vals = []
        for r0 in range(0, R, chunk):
            r = min(chunk, R - r0)
            reps = [qk[None] if sd is None else _draw(rng, qk, sd[0], sd[1][k], r) for sd in sides]
            vals.append(np.broadcast_to(_l1(reps[0], reps[1], k), (r,)))
        v = np.concatenate(vals)
        res[k] = dict(mean=float(v.mean()), sd=float(v.std(ddof=1)), q99=float(np.quantile(v, 0.99)), n=len(v))
    return res


def adaptive_smooth(counts, m_min=ADAPT_MIN_COUNT, r_max=ADAPT_MAX_RADIUS):
    """H0 density from pooled counts (Nθ, NΦ): a cell with >= m_min counts keeps its count; a sparser cell gets
    the mean count of the smallest centred box (radius 1..r_max cells, clipped at the edges) holding >= m_min
    counts (a k-nearest-neighbour "balloon" estimate). Returns normalised cell masses.

    Why: in the sparse tails the raw counts put all mass on the few occupied cells, and the simulated
    distance of two replicas drawn from them is too small (each real sample lands in a new cell).
    """
    X = np.asarray(counts, dtype=float)
    n0, n1 = X.shape
    sat = np.zeros((n0 + 1, n1 + 1))
    sat[1:, 1:] = X.cumsum(0).cumsum(1)
    i = np.arange(n0)[:, None]
    j = np.arange(n1)[None, :]
    q = X.copy()
    done = X >= m_min
    box = X
    area = np.ones_like(X)
    for r in range(1, r_max + 1):
        if done.all():
            break
        i0, i1 = np.maximum(i - r, 0), np.minimum(i + r, n0 - 1) + 1
        j0, j1 = np.maximum(j - r, 0), np.minimum(j + r, n1 - 1) + 1
        box = sat[i1, j1] - sat[i0, j1] - sat[i1, j0] + sat[i0, j0]
        area = ((i1 - i0) * (j1 - j0)).astype(float)
        sel = ~done & (box >= m_min)
        q[sel] = box[sel] / area[sel]
        done |= sel
    q[~done] = (box / area)[~done]
    return q / q.sum()


def _phis(batch_counts):
    return {k: dispersion_field(_level(batch_counts, k)) for k in LEVELS}


def exchangeable(a: FieldData, b: FieldData) -> bool:
    """True when the batches of two MC results are exchangeable units: all batches hold the same number of
    samples (within EXCHANGE_RTOL), so under H0 any relabelling of batches gives two equally valid runs."""
    if not (a.is_mc and b.is_mc) or a.batch_samples is None or b.batch_samples is None:
        return False
    s = np.concatenate([a.batch_samples, b.batch_samples]).astype(float)
    return len(a.batch_samples) >= 2 and len(b.batch_samples) >= 2 and s.max() <= s.min() * (1 + EXCHANGE_RTOL)


def permutation_null(a: FieldData, b: FieldData, n_perm=N_PERM, seed=0) -> dict:
    """H0 distribution of the distances by relabelling whole batches between the two MC results.

    Under H0 (same density, same batch size) the Ba + Bb batches are exchangeable; each random split into
    groups of Ba and Bb batches is a pair of independent runs of the actual sizes. Model-free: it covers
    over-dispersion (whole paths stay in their batch) and sparse tails exactly. Returns the same dict as
    ``noise_model``.
    """
    rng = np.random.default_rng(seed)
    allb = np.concatenate([a.batch_counts, b.batch_counts]).astype(float)
    Ba, n = len(a.batch_counts), len(allb)
    total = math.comb(n, Ba)
    if total <= n_perm:
        subsets = [np.array(c) for c in itertools.combinations(range(n), Ba)]
    else:
        subsets = [np.sort(rng.choice(n, Ba, replace=False)) for _ in range(n_perm)]
    vals = {k: [] for k in LEVELS}
    tot = allb.sum(0)
    for idx in subsets:
        xa = allb[idx].sum(0)
        xb = tot - xa
        d = l1_distances(xa / xa.sum(), xb / xb.sum())
        for k in LEVELS:
            vals[k].append(float(d[k]))
    res = {}
    for k, v in vals.items():
        v = np.asarray(v)
        res[k] = dict(mean=float(v.mean()), sd=float(v.std(ddof=1)), q99=float(np.quantile(v, 0.99)), n=len(v))
    return res


def calibration(d: FieldData, q, n_boot=N_BOOT // 2, seed=1) -> dict | None:
    """Observed / predicted mean half-vs-half batch distance of an MC result (all splits, at most MAX_SPLITS)
    under the over-dispersed Poisson model with density ``q``; None if B < 2. Near 1 when the model fits."""
    if not d.is_mc or len(d.batch_counts) < 2:
        return None
    bc = d.batch_counts
    B = len(bc)
    splits = [s for s in itertools.combinations(range(B), B // 2) if 0 in s][:MAX_SPLITS]
    obs = {k: [] for k in LEVELS}
    sizes = []
    for s in splits:
        m = np.zeros(B, bool)
        m[list(s)] = True
        xa, xb = bc[m].sum(0).astype(float), bc[~m].sum(0).astype(float)
        sizes.append((xa.sum(), xb.sum()))
        dd = l1_distances(xa / xa.sum(), xb / xb.sum())
        for k in obs:
            obs[k].append(float(dd[k]))
    Sa, Sb = np.mean(sizes, axis=0)
    ph = _phis(bc)
    pred = noise_model(q, [(Sa, ph), (Sb, ph)], n_boot, seed)
    return {k: float(np.mean(obs[k]) / pred[k]["mean"]) for k in obs}


def compare_results(a: FieldData, b: FieldData, field: str = "pdf_mean", n_boot=N_BOOT, seed=0) -> Comparison:
    """Distances of ``a`` and ``b`` and their significance against the MC noise of whichever side is MC.

    H0 noise: MC vs MC with exchangeable batches -> ``permutation_null`` (model-free); MC vs PI, or MC
    results with unequal batch sizes -> ``noise_model`` (parametric bootstrap; q = the PI result, or the
    adaptively smoothed pooled MC counts).
    """
    a, b, note = match_grids(a, b)
    l1 = {k: float(v) for k, v in l1_distances(a.mass, b.mass).items()}
    noise, method, cal = None, "none", {}
    if exchangeable(a, b):
        noise, method = permutation_null(a, b, max(n_boot, N_PERM), seed), "batch permutation"
    elif a.is_mc or b.is_mc:
        phis = {id(x): _phis(x.batch_counts) for x in (a, b) if x.is_mc}
        if a.is_mc and b.is_mc:
            q = adaptive_smooth(a.counts / phis[id(a)]["joint"] + b.counts / phis[id(b)]["joint"])
            method = "parametric bootstrap (pooled MC density)"
        else:
            q = (b if a.is_mc else a).mass
            method = "parametric bootstrap (PI density)"
        sides = [(x.samples, phis[id(x)]) if x.is_mc else None for x in (a, b)]
        noise = noise_model(q, sides, n_boot, seed)
        cal = {x.label: calibration(x, q) for x in (a, b) if x.is_mc}
    verdicts = {}
    for k, d in l1.items():
        if noise is None:
            verdicts[k] = "no sampling noise (both results deterministic)"
        else:
            m, sd = noise[k]["mean"], noise[k]["sd"]
            thr = m + max(Z_CRIT * sd, NOISE_RTOL * m)
            noise[k]["threshold"] = thr
            verdicts[k] = "difference significant" if d > thr else "within MC noise"
    if noise is None:
        overall = verdicts["joint"]
    else:
        overall = "difference significant" if "difference significant" in verdicts.values() else "within MC noise"
    return Comparison(a, b, field, l1, noise, verdicts, overall, cal, note, method, parameter_differences(a, b))


def parameter_differences(a: FieldData, b: FieldData, rtol: float = 1e-12) -> tuple:
    """The model parameters (meta.json ``params``) on which two results differ, as "name A vs B" strings: comparing
    the PDFs of two different gears is legitimate, but the verdict is then not a check of one against the other."""
    pa, pb = a.params or {}, b.params or {}
    out = []
    for k in sorted(set(pa) & set(pb)):
        x, y = pa[k], pb[k]
        if isinstance(x, (int, float)) and isinstance(y, (int, float)):
            if abs(x - y) > rtol * max(abs(x), abs(y)):
                out.append(f"{k} {x:g} vs {y:g}")
        elif x != y:
            out.append(f"{k} {x} vs {y}")
    return tuple(out)


def compare_dirs(dir_a, dir_b, field: str = "pdf_mean", **kw) -> Comparison:
    return compare_results(load_field(dir_a, field), load_field(dir_b, field), field, **kw)


def format_comparison(c: Comparison) -> str:
    """Human-readable report (the ``taichi-gear compare`` output)."""
    def desc(x):
        st = f"; status {x.status or 'not recorded'}"
        if x.is_mc:
            return (f"{x.label}: Monte Carlo, {x.paths} paths, {x.samples} samples on the grid, overdispersion "
                    f"φ = {x.phi_disp:.3g}{st}")
        return (f"{x.label}: deterministic ({x.method}), negative mass clipped before normalising: "
                f"{x.clipped_mass:.3g} of the net mass{st}")
    lines = [f"compare field {c.field} on grid {c.a.grid.n_theta}x{c.a.grid.n_phi}" + (f" ({c.regridded})" if c.regridded else ""),
             "  A = " + desc(c.a), "  B = " + desc(c.b)]
    names = {"joint": "L1 joint  ", "theta": "L1 Θ-marg ", "phi": "L1 Φ-marg "}
    for k in ("joint", "theta", "phi"):
        s = f"  {names[k]} {c.l1[k]:.4g}"
        if c.noise is not None:
            n = c.noise[k]
            s += f"   MC noise level {n['mean']:.4g} ± {n['sd']:.2g} (threshold {n['threshold']:.4g})   -> {c.verdicts[k]}"
        lines.append(s)
    for lab, cal in c.calibration.items():
        if cal is not None:
            lines.append(f"  noise-model check for {lab}: observed/predicted half-vs-half distance "
                         + ", ".join(f"{k} {v:.2f}" for k, v in cal.items()))
    if c.noise is not None:
        lines.append(f"  noise level from: {c.noise_method} ({c.noise['joint']['n']} replicas)")
    if c.param_diff:
        lines.append("  warning: the two results are of different parameters (" + ", ".join(c.param_diff)
                     + "): the verdict compares two gears, it does not check one result against the other")
    shaky = [f"{n} ({x.reason})" for n, x in (("A", c.a), ("B", c.b)) if x.status == "unreliable"]
    if shaky:
        lines.append("  warning: the verdict stands on an unreliable input: " + "; ".join(shaky))
    lines.append(f"verdict: {c.verdict}" + (" (on an unreliable input)" if shaky else ""))
    return "\n".join(lines)
